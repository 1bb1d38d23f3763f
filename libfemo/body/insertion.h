/// @file insertion.h
/// @brief Insertion of the uterofetal unit (UFU) into a whole body and enlargement of the abdomen
/// until it holds the UFU: section V.A of Bibin et al. ("Whole-body pregnant woman modeling by
/// digital geometry processing with detailed uterofetal unit based on medical images", IEEE TBME
/// 57(10), 2010).
///
/// The method registers the rigid UFU on the three maternal pelvic landmarks, then deforms the
/// body's trunk with a physics simulation (an FFD lattice driven by corotational FEM, SOFA in the
/// paper) under penalty forces f_i = -lambda Y dY/dx_i, where Y is the volume of the UFU outside
/// the body, while the UFU grows from a reduced size to its full size. insertUfu() does:
///
///  1. Registration (registerLandmarks()), or without UFU landmarks the default pelvic placement
///     of a first-trimester UFU (defaultPelvicPlacement()), which must then fit as it is. Every
///     UFU grid is deep-copied and moved by applyRigid() (its transform only).
///  2. The outer UFU surface: the grid of tissue 10 (uterine wall, which encloses the rest by the
///     nesting rule) or, if absent, the CSG union of every grid. It is rebuilt at the contact
///     spacing with an exterior band that covers the largest margin of the growth
///     (sim::widenedForMargin()).
///  3. The lattice (sim::HexLattice::fromLevelSet) over the trunk region of the body's rest level
///     set: from the femoral heads' height minus trunkBelowMm (lower where bottomClearanceMm
///     asks it) up to shoulderFraction x stature above the soles, |x - x_mid| <= trunkHalfWidthMm,
///     the whole depth of the body; rounded up to whole cells so that its faces are lattice planes.
///     The nodes on its top, bottom and lateral faces are fixed (the head and limbs cannot move).
///     The posterior region (node or element centre behind, LPS +y, the L3/L4 disc's y minus
///     spineOffsetMm) is held fixed by default (posteriorStiffness = 0: the limit of a stiff spine
///     and back), or has its Young's modulus scaled by posteriorStiffness. The body's vertices
///     inside the region are embedded (trilinear FFD); the others are never touched (bit-identical
///     on output).
///  4. The UFU scale s: startScale, or (0 = auto) the largest s in [0.3, 1] at which the UFU,
///     scaled by s about its bounding-box centre c, has Y = 0 at rest (bisection). It grows
///     linearly to 1 over growthSteps iterations. Scaling costs no copy: the contact grid's
///     transform is scaled about c (x -> c + s (x - c)) and the margin becomes m / s in its value
///     units, so the contact returns the real Y and dY/dx_i directly.
///  5. Each iteration: the body level set of the current lattice state by pulling the rest level
///     set back through the FFD, only in the elements that moved (sim::pullBackLevelSet); Y and
///     g_i = dY/dx_i (sim::contactForces at the embedded vertices, with their area-weighted
///     normals and dual areas A_i) with the margin m + marginSafetyMm; the method's penalty
///     force f_i = -lambda Y g_i = lambda Y A_i H_i n_i, a pressure lambda Y on the part of the
///     body surface inside the dilated UFU, mapped to the lattice nodes by the transpose of the
///     FFD (node force = sum_i w_ia f_i) and ACCUMULATED over the iterations (an Uzawa /
///     augmented-Lagrangian multiplier update: Uzawa 1958; Nocedal & Wright, "Numerical
///     Optimization", 2nd ed., sec. 17.3), so that the abdomen is held out once Y reaches 0.
///     The paper leaves lambda to the user; here each iteration's lambda is a Newton step on
///     the mean penetration depth d = Y / A (A the overlap area): the linear response u_G of the
///     lattice to the unit-pressure load G_i = A_i H_i n_i (one solve with the current
///     factorisation) gives the mean normal motion per unit pressure
///     delta = sum_i G_i . u_G(x_i) / A, and lambda Y = relaxation x d / delta. Then quasi-static
///     corotational Newton (chord) iterations (sim::CorotationalSolver) and the FFD of the
///     vertices.
///  6. Stop when s = 1, Y <= yToleranceMm3 and the largest node motion of the last step is at
///     most motionToleranceMm (converged), or after maxSteps iterations (converged = false, the
///     last state is returned). If the UFU fits at s = 1 from the start (e.g. first trimester),
///     nothing is deformed.
///
/// The UFU's pose is held by its landmarks, or (freeUfu) it moves as a tethered rigid body.
/// Not done (compared with the paper): no self-collision of the abdomen, no friction.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "libfemo/body/registration.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/sim/corotational_hex.h"
#include "libfemo/sim/hex_lattice.h"

namespace femo::body {

/// Options of insertUfu() (lengths mm, Young's modulus kPa).
struct InsertOptions {
    RegistrationOptions registration;  ///< method, residual tolerance, names of the two sets
    /// Least depth of the outer UFU surface under the skin, mm (the abdominal wall).
    double marginMm = 10.0;
    /// The penalty pushes the skin to marginMm plus this, mm, and stops pushing once every
    /// vertex is at least marginMm from the UFU (the lattice then settles): a target beyond the
    /// stop converges in fewer iterations than one at it.
    double marginSafetyMm = 1.0;
    /// Lattice cell edge, mm.
    double cellMm = 10.0;
    /// The trunk region starts this far below the lower femoral head, mm.
    double trunkBelowMm = 60.0;
    /// The trunk region's bottom is lowered, where needed, so that the outer UFU surface at full
    /// size (with rotationDeg, fully turned) plus the margin lies at least this far above it,
    /// mm; 0 = never lowered (the region is as trunkBelowMm gives it; femo insert's default).
    /// The bottom face is held fixed, so a UFU pressing the wall within a cell of it crushes
    /// the elements between (femo posture sets two cells: fat/posture.h).
    double bottomClearanceMm = 0.0;
    /// Its top: this fraction of the stature above the soles (the shoulders), in (0, 1].
    double shoulderFraction = 0.80;
    /// Half its width about the femoral-head midpoint, mm; 0 = 1.8 x half the inter-femoral-head
    /// distance (about the hip breadth, so that the arms stay outside).
    double trunkHalfWidthMm = 0.0;
    /// The posterior region: behind the L3/L4 disc's y minus this, mm.
    double spineOffsetMm = 10.0;
    /// Young's modulus scale of the posterior elements; 0 = its nodes are held fixed (default).
    double posteriorStiffness = 0.0;
    /// Young's modulus of the trunk, kPa. 15 kPa: abdominal soft tissue (fat and muscle in
    /// compression) lies at about 5-30 kPa (Samur et al., "A robotic indenter for minimally
    /// invasive measurement and characterization of soft tissue response", Med. Image Anal. 11,
    /// 2007; Song et al., J. Biomech. 39, 2006, abdominal wall ~ 10-40 kPa). The equilibrium
    /// shape under a prescribed contact does not depend on it (only the forces do).
    double youngKPa = 15.0;
    /// Poisson ratio (nearly incompressible soft tissue).
    double poisson = 0.45;
    /// Initial UFU scale in [0.3, 1]; 0 = auto (see the file comment).
    double startScale = 0.0;
    /// Iterations over which the scale grows linearly to 1 (>= 1).
    int growthSteps = 6;
    /// Iteration cap.
    int maxSteps = 40;
    /// Convergence: Y (with the safety margin) at most this, mm^3.
    double yToleranceMm3 = 20.0;
    /// Convergence: the largest node motion of the last step at most this, mm.
    double motionToleranceMm = 0.05;
    /// Fraction of the Newton pressure step taken per iteration, in (0, 2).
    double relaxation = 1.0;
    /// The UFU grows by one step when the mean penetration depth Y / A at its current scale is
    /// at most this, mm.
    double growthDepthMm = 2.0;
    /// The body mesh is subdivided (midpoints, up to 4 times) until the mean edge of its
    /// trunk-region faces is at most this, mm; 0 = never (the output keeps the input topology).
    double refineEdgeMm = 6.0;
    /// The UFU as a rigid body (6 degrees of freedom, as in the method) instead of held at its
    /// registered pose: quasi-static under the reaction of the penalty forces, tethered to its
    /// registered pose by three springs at the pelvic landmarks (the contact is with the skin
    /// only, the inside being homogeneous as in the method, so an untethered UFU would be pushed
    /// back without bound).
    bool freeUfu = false;
    /// Stiffness of each tether spring, N/mm.
    double tetherNPerMm = 50.0;
    /// Cap on the predicted motion of any node per iteration, mm (0 = one cell).
    double maxStepMm = 0.0;
    /// Voxel of the body level sets, mm (femo body's default).
    double levelSetVoxelMm = 2.5;
    /// The body's level set if the caller has it (femo body's body.vdb: the level set of the
    /// same mesh), used when its voxel is levelSetVoxelMm; otherwise built from the mesh.
    openvdb::FloatGrid::ConstPtr bodyLevelSet;
    /// Spacing of the contact integration, mm: the multiple of the outer UFU grid's voxel nearest
    /// to this (at least one voxel).
    double contactVoxelMm = 2.0;
    /// Linear solver of the FEM: conjugate gradients preconditioned by geometric multigrid on
    /// the lattice (Cholmod: the direct solver, its factor reused by the chord method while it
    /// converges; CholmodCG: CG on a reused factor).
    sim::LinearSolverKind linearSolver = sim::LinearSolverKind::MultigridCG;
    /// Relative residual of each CG solve (the iterative solvers). At 1e-3 the 30 WG envelope
    /// is within 0.001 mm of the one solved to 1e-6 (bench/insert.sh).
    double linearTolerance = 1e-3;
    /// Newton (chord) iterations per quasi-static step (the outer iterations continue the solve).
    int newtonIterations = 2;
    /// Name the UFU's errors are given (the command passes the file path).
    std::string ufuName = "ufuGrids";
    /// The standing posture (femo posture, fat/posture.h): with rotationDeg != 0 the UFU does
    /// not grow (s = 1 throughout) but turns by rotationDeg about the axis through
    /// rotationPivot along rotationAxis (right-handed), by equal steps over growthSteps
    /// iterations gated as the growth is (the next step once the abdomen holds the current
    /// angle), while the same lattice and contact push the abdominal wall. The returned UFU
    /// grids are turned by the full angle.
    double rotationDeg = 0.0;
    openvdb::Vec3d rotationPivot{0.0};
    openvdb::Vec3d rotationAxis{1.0, 0.0, 0.0};
};

/// A label map of the non-pregnant body's internal tissues (`--maternal`), warped with the
/// abdomen.
struct MaternalTissues {
    openvdb::Int32Grid::Ptr labels;  ///< in the body's frame (LPS mm), 0 = not a listed tissue
    std::string name = "maternal";   ///< for errors and the report
};

/// One iteration of the enlargement.
struct InsertIteration {
    double yMm3 = 0.0;                   ///< Y at the iteration's scale, before its step
    double scale = 1.0;                  ///< UFU scale s
    double turnDeg = 0.0;                ///< posture: the UFU's turn so far, degrees
    double maxNodeDisplacementMm = 0.0;  ///< largest node motion during the step, mm
    double overlapAreaMm2 = 0.0;         ///< body surface inside the dilated UFU, mm^2
    double maxPenetrationMm = 0.0;       ///< largest depth of a vertex inside the dilated UFU, mm
    double contactSeconds = 0.0;         ///< of which the body level set and the contact
    double solverSeconds = 0.0;          ///< of which the solver step
    int newtonIterations = 0;            ///< Newton iterations of the step
    int factorisations = 0;              ///< numeric factorisations of the step
    double lambda = 0.0;                 ///< the penalty parameter of the step, kPa / mm^3
    double pressureKPa = 0.0;            ///< the accumulated penalty pressure after the step
    double pullBackSeconds = 0.0;        ///< of which the level-set pull-back
    double ufuTranslationMm = 0.0;       ///< free UFU: its translation after the step
    double ufuRotationDeg = 0.0;         ///< free UFU: its rotation after the step
    double seconds = 0.0;                ///< wall time of the iteration
};

/// The enlargement's parameters as used (InsertReport::parameters): the options, with the
/// automatic trunk half width and the contact spacing resolved.
struct InsertParameters {
    double marginMm = 0.0;            ///< InsertOptions::marginMm, mm
    double marginSafetyMm = 0.0;      ///< mm
    double cellMm = 0.0;              ///< mm
    double trunkBelowMm = 0.0;        ///< as used (lowered for bottomClearanceMm), mm
    double bottomClearanceMm = 0.0;   ///< mm
    double shoulderFraction = 0.0;    ///< of the stature
    double trunkHalfWidthMm = 0.0;    ///< as used (0 in the options = 1.8 x half the hip span), mm
    double spineOffsetMm = 0.0;       ///< mm
    double posteriorStiffness = 0.0;  ///< 0 = the posterior nodes held fixed
    double youngKPa = 0.0;            ///< kPa
    double poisson = 0.0;
    int growthSteps = 0;
    int maxSteps = 0;
    double yToleranceMm3 = 0.0;      ///< mm^3
    double motionToleranceMm = 0.0;  ///< mm
    double relaxation = 0.0;
    double levelSetVoxelMm = 0.0;  ///< mm
    double contactVoxelMm = 0.0;   ///< as used: a multiple of the outer UFU grid's voxel, mm
    int newtonIterations = 0;
    sim::LinearSolverKind linearSolver = sim::LinearSolverKind::MultigridCG;
};

/// The trunk lattice (InsertReport::lattice).
struct InsertLattice {
    std::size_t elements = 0;
    std::size_t nodes = 0;
    std::size_t fixedFaceNodes = 0;       ///< on the top, bottom and lateral faces
    std::size_t fixedPosteriorNodes = 0;  ///< behind the spine (posteriorStiffness = 0)
    std::size_t stiffElements = 0;        ///< behind the spine (posteriorStiffness > 0)
    std::size_t embeddedVertices = 0;     ///< body vertices that move with the lattice
    std::size_t verticesInNoElement = 0;  ///< inside the region but in no element: never moved
};

/// The body mesh the enlargement moves (InsertReport::bodyMesh).
struct InsertBodyMesh {
    std::size_t inputVertices = 0;
    std::size_t inputFaces = 0;
    int midpointSubdivisions = 0;  ///< of the trunk's coarse faces (InsertOptions::refineEdgeMm)
    std::size_t faces = 0;         ///< after the subdivisions
};

/// The UFU's final pose (InsertReport::ufuPose).
struct InsertUfuPose {
    bool free = false;          ///< InsertOptions::freeUfu
    double tetherNPerMm = 0.0;  ///< N/mm
    /// The free UFU's motion from its registered pose (the identity when held).
    shape::Rigid motion;
    openvdb::Vec3d centreMotionMm{0.0};  ///< the motion of the UFU's centre, mm
};

/// The deformed body mesh's checks (InsertReport::deformedMesh), on the faces that moved.
struct InsertDeformedMesh {
    bool closed = false;
    int components = 0;
    std::size_t movedFaces = 0;
    SelfIntersectionReport selfIntersections;     ///< of the moved faces
    std::size_t selfIntersectingPairsBefore = 0;  ///< the same faces of the input mesh
    BendReport largestBend;                       ///< of the moved faces (degrees, mm)
    double largestBendBeforeDeg = 0.0;            ///< the same faces of the input mesh
};

/// One tissue of the warped --maternal labels (InsertMaternal::tissues).
struct InsertMaternalTissue {
    double volumeBeforeMl = 0.0;      ///< ml
    double volumeWarpedMl = 0.0;      ///< after the FFD, ml
    double overwrittenByUfuMl = 0.0;  ///< of the warped volume, inside the UFU, ml
    double volumeAfterMl = 0.0;       ///< warped less overwritten, ml
    double meanDisplacementMm = 0.0;  ///< of its voxel centres, mm
    double maxDisplacementMm = 0.0;   ///< mm
};

/// The warped --maternal labels (InsertReport::maternal).
struct InsertMaternal {
    std::string source;                           ///< MaternalTissues::name
    std::map<int, InsertMaternalTissue> tissues;  ///< by label
};

/// Wall time of each phase of insertUfu(), s.
struct InsertTiming {
    double ufuSetup = 0.0;      ///< steps 1-2: the UFU copied, registered, its contact grid
    double bodyLevelSet = 0.0;  ///< the trunk region and the body's rest level set
    double initialY = 0.0;      ///< Y at rest
    double lattice = 0.0;       ///< step 3
    double startScale = 0.0;    ///< step 4
    double solverSetup = 0.0;   ///< the FEM solver
    double iterations = 0.0;    ///< step 5
    double measurements = 0.0;  ///< step 6
};

/// What insertUfu() found (femo insert's report.json, through toJson()).
struct InsertReport {
    Registration registration;
    std::vector<std::string> droppedGrids;  ///< the UFU's maternal-body grids, not inserted
    std::vector<std::string> outerSurface;  ///< the grids whose union is the outer UFU surface
    bool bodyLevelSetGiven = false;         ///< InsertOptions::bodyLevelSet used (else built)
    InsertBodyMesh bodyMesh;
    InsertParameters parameters;
    openvdb::BBoxd trunkRegion;  ///< mm
    InsertLattice lattice;
    openvdb::Vec3d ufuCentre{0.0};  ///< the scaling centre: the outer UFU's box centre, mm
    double initialYMm3 = 0.0;       ///< Y at rest at full size (with the margin), mm^3
    double startScale = 1.0;        ///< s0
    bool deformed = false;          ///< false when the UFU fitted from the start
    std::string note;               ///< why nothing was deformed, or what did not converge
    std::vector<InsertIteration> iterations;
    bool converged = false;
    double finalYMm3 = 0.0;          ///< Y of the last iteration (with the safety margin), mm^3
    double finalYExactMm3 = 0.0;     ///< Y on the deformed mesh's own level set (the margin), mm^3
    double leastWallMarginMm = 0.0;  ///< least skin-to-UFU distance, mm
    openvdb::Vec3d leastWallMarginAt{0.0};        ///< the skin vertex where it is reached, mm
    double bodyVolumeBeforeMl = 0.0;              ///< ml
    double bodyVolumeAfterMl = 0.0;               ///< ml
    double outsideRegionMaxDisplacementMm = 0.0;  ///< vertices outside the trunk region: 0, mm
    double maxNodeDisplacementMm = 0.0;           ///< over the lattice, mm
    InsertUfuPose ufuPose;
    InsertDeformedMesh deformedMesh;
    std::optional<InsertMaternal> maternal;  ///< with MaternalTissues
    InsertTiming timingSeconds;
    double seconds = 0.0;  ///< the whole of insertUfu(), s
};

/// @brief @a report as femo insert's report.json holds it: {"registration", "dropped_grids",
/// "outer_surface", "body_level_set", "body_mesh", "parameters", "trunk_region" {min, max},
/// "lattice", "ufu_centre", "initial_y_mm3", "start_scale", "deformed", "note", "iterations",
/// "converged", "final_y_mm3", "final_y_exact_mm3", "least_wall_margin_mm",
/// "least_wall_margin_at", "body_volume_ml" {before, after},
/// "outside_region_max_displacement_mm", "max_node_displacement_mm", "ufu_pose",
/// "deformed_mesh", "maternal" (with --maternal), "timing_seconds", "seconds"}, the members'
/// names in snake case.
nlohmann::json toJson(const InsertReport& report);
/// @brief The parts of toJson(const InsertReport&).
nlohmann::json toJson(const InsertLattice& lattice);
nlohmann::json toJson(const InsertBodyMesh& mesh);
nlohmann::json toJson(const InsertDeformedMesh& mesh);
nlohmann::json toJson(const InsertTiming& timing);

/// What insertUfu() returns.
struct InsertResult {
    TriangleMesh mesh;                 ///< the deformed body, LPS mm
    openvdb::FloatGrid::Ptr levelSet;  ///< its level set: "body", tissue 1
    openvdb::GridPtrVec ufuGrids;      ///< every UFU grid in the body frame (metadata kept)
    sim::HexLattice lattice;           ///< the trunk lattice at rest (fixed masks set)
    std::vector<openvdb::Vec3d> nodePositions;  ///< its final node positions
    openvdb::Int32Grid::Ptr maternalLabels;     ///< the warped --maternal labels (if given)
    InsertReport report;  ///< the registration, the iterations, convergence and the checks
};

/// @brief Check @a options before any work (insertUfu() calls it too), so that a command can
/// refuse a bad flag before it reads its inputs or draws a progress bar.
/// @throw femo::InvalidInput (its subject the option, a parameter) for an option out of range
void validate(const InsertOptions& options);

/// @brief Register the UFU into the body and enlarge the abdomen until it holds it (see the file
/// comment).
/// @param mesh the body, closed and outward, LPS mm
/// @param bodyLandmarks its maternal landmarks
/// @param ufuGrids the UFU's level sets (FloatGrid, GRID_LEVEL_SET, in the UFU images' frame),
/// e.g. the grids of `femo mesh`'s surfaces.vdb
/// @param ufuLandmarks the maternal landmarks in the UFU images' frame, or null for the
/// first-trimester default pelvic placement (the UFU must then fit without deformation)
/// @param maternal the body's internal tissues to warp with the abdomen, may be null
/// @param interrupter polled between iterations and inside the contact evaluation, may be null
/// @return the result (its report: see InsertReport)
/// @throw femo::InvalidInput (its subject the option, a parameter) for an option out of range;
/// (its subject the file options.ufuName) for no usable UFU grid, a default-placed UFU that does
/// not fit, or "the UFU cannot fit: ..." when the dilated UFU (fully turned, with rotationDeg)
/// reaches beyond the trunk region's fixed faces or the solver inverts an element even with
/// halved steps (the message then says the scale or the turn reached); as registerLandmarks();
/// femo::TopologyError if the body mesh is not closed; femo::SolverError from the FEM;
/// femo::Interrupted
InsertResult insertUfu(const TriangleMesh& mesh, const io::Landmarks& bodyLandmarks,
                       const openvdb::GridPtrVec& ufuGrids, const io::Landmarks* ufuLandmarks,
                       const InsertOptions& options = {}, const MaternalTissues* maternal = nullptr,
                       openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::body
