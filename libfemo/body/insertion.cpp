// Insertion of the UFU and enlargement of the abdomen (Bibin et al., IEEE TBME 2010, sec. V.A);
// the algorithm is described in insertion.h.
#include "libfemo/body/insertion.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_for.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <optional>
#include <sstream>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/moved_mesh_level_set.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/tissue.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/json_io.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/sim/contact.h"
#include "libfemo/sim/corotational_hex.h"
#include "libfemo/sim/ffd_pullback.h"

namespace femo::body {
namespace {

using Clock = std::chrono::steady_clock;
using openvdb::Vec3d;

void require(bool ok, const std::string& name, const std::string& reason) {
    if (!ok) throw InvalidInput(Subject::parameter(name), reason);
}

}  // namespace

void validate(const InsertOptions& o) {
    require(std::isfinite(o.marginMm) && o.marginMm >= 0.0, "marginMm", "must be >= 0 mm");
    require(std::isfinite(o.cellMm) && o.cellMm >= 2.0 && o.cellMm <= 100.0, "cellMm",
            "must be in [2, 100] mm");
    require(o.trunkBelowMm >= 0.0, "trunkBelowMm", "must be >= 0 mm");
    require(std::isfinite(o.bottomClearanceMm) && o.bottomClearanceMm >= 0.0, "bottomClearanceMm",
            "must be >= 0 mm (0 = never lowered)");
    require(o.shoulderFraction > 0.0 && o.shoulderFraction <= 1.0, "shoulderFraction",
            "must be in (0, 1]");
    require(o.trunkHalfWidthMm >= 0.0, "trunkHalfWidthMm", "must be >= 0 mm (0 = auto)");
    require(o.posteriorStiffness >= 0.0, "posteriorStiffness", "must be >= 0 (0 = held fixed)");
    require(std::isfinite(o.marginSafetyMm) && o.marginSafetyMm >= 0.0, "marginSafetyMm",
            "must be >= 0 mm");
    require(o.relaxation > 0.0 && o.relaxation < 2.0, "relaxation", "must be in (0, 2)");
    require(o.growthDepthMm > 0.0, "growthDepthMm", "must be > 0 mm");
    require(o.maxStepMm >= 0.0, "maxStepMm", "must be >= 0 mm (0 = one cell)");
    require(o.tetherNPerMm > 0.0, "tetherNPerMm", "must be > 0 N/mm");
    require(o.refineEdgeMm >= 0.0, "refineEdgeMm", "must be >= 0 mm (0 = never subdivide)");
    require(o.youngKPa > 0.0, "youngKPa", "must be > 0 kPa");
    require(o.poisson > -1.0 && o.poisson < 0.5, "poisson", "must be in (-1, 0.5)");
    require(o.startScale == 0.0 || (o.startScale >= 0.3 && o.startScale <= 1.0), "startScale",
            "must be 0 (auto) or in [0.3, 1]");
    require(o.growthSteps >= 1, "growthSteps", "must be >= 1");
    require(o.maxSteps >= 1, "maxSteps", "must be >= 1");
    require(o.newtonIterations >= 1, "newtonIterations", "must be >= 1");
    require(o.yToleranceMm3 > 0.0, "yToleranceMm3", "must be > 0 mm^3");
    require(o.motionToleranceMm > 0.0, "motionToleranceMm", "must be > 0 mm");
    require(o.levelSetVoxelMm >= 0.25 && o.levelSetVoxelMm <= 10.0, "levelSetVoxelMm",
            "must be in [0.25, 10] mm");
    require(o.contactVoxelMm > 0.0, "contactVoxelMm", "must be > 0 mm");
    require(std::isfinite(o.rotationDeg) && std::abs(o.rotationDeg) <= 90.0, "rotationDeg",
            "must be in [-90, 90] degrees");
    require(o.rotationDeg == 0.0 || o.rotationAxis.length() > 0.0, "rotationAxis",
            "must not be zero");
}

namespace {

/// World box of a grid's active voxel centres.
openvdb::BBoxd activeWorldBounds(const openvdb::GridBase& g) {
    return worldBounds(g.transform(), g.evalActiveVoxelBoundingBox(), 0.0);
}

const char* solverName(sim::LinearSolverKind k) {
    switch (k) {
        case sim::LinearSolverKind::SimplicialLDLT:
            return "ldlt";
        case sim::LinearSolverKind::Cholmod:
            return "cholmod";
        case sim::LinearSolverKind::ConjugateGradient:
            return "cg";
        case sim::LinearSolverKind::CholmodCG:
            return "cholmod-cg";
        case sim::LinearSolverKind::MultigridCG:
            return "multigrid";
    }
    return "?";
}

/// The grid @a g (shallow copy, tree shared) with its transform scaled by @a s about @a c:
/// the object scaled by s (insertion.h, step 4).
openvdb::FloatGrid::ConstPtr scaledAbout(const openvdb::FloatGrid& g, const Vec3d& c, double s,
                                         const shape::Rigid& pose = {}) {
    // x = pose(c + s (x0 - c)), x0 the grid's own world position (axis-aligned, no rotation).
    const double v = g.voxelSize()[0];
    const Vec3d t = g.indexToWorld(Vec3d(0.0));     // world position of index 0
    openvdb::Mat4d m = openvdb::Mat4d::identity();  // row-vector convention: x' = x m
    for (int r = 0; r < 3; ++r)
        for (int k = 0; k < 3; ++k) m(r, k) = s * v * pose.rotation(k, r);
    const Vec3d origin = pose.apply(c + s * (t - c));
    m.setTranslation(origin);
    return g.copyReplacingMetadataAndTransform(g,
                                               openvdb::math::Transform::createLinearTransform(m));
}

/// World box of the surface voxels (|phi| at most a voxel) of @a parts, each moved by @a pose:
/// the extent of the posed surface itself, where the posed box's corners would overstate it by
/// up to sin(angle) times the box's size.
openvdb::BBoxd posedSurfaceBounds(const std::vector<openvdb::FloatGrid::Ptr>& parts,
                                  const shape::Rigid& pose) {
    openvdb::BBoxd box;
    for (const auto& g : parts) {
        const float band = float(g->voxelSize()[0]);
        for (auto v = g->cbeginValueOn(); v; ++v)
            if (v.isVoxelValue() && std::abs(*v) <= band)
                box.expand(pose.apply(g->indexToWorld(v.getCoord())));
    }
    return box;
}

/// The pose of the posture's rotation at the fraction @a p of its angle, followed by @a then.
shape::Rigid turnedBy(const InsertOptions& o, double p, const shape::Rigid& then) {
    if (o.rotationDeg == 0.0 || p == 0.0) return then;
    shape::Rigid r;
    const Vec3d axis = o.rotationAxis / o.rotationAxis.length();
    r.rotation = shape::rotationAbout(axis, p * o.rotationDeg * M_PI / 180.0);
    r.translation = o.rotationPivot - r.rotation * o.rotationPivot;
    shape::Rigid out;
    out.rotation = then.rotation * r.rotation;
    out.translation = then.rotation * r.translation + then.translation;
    return out;
}

/// The tethered rigid UFU (InsertOptions::freeUfu): the quasi-static pose under the contact's
/// reaction force @a force and torque @a torque (about @a c; mN, mN mm) against three springs of
/// stiffness @a k (mN/mm) at the landmarks @a p, zero-length at the registered pose. A motion
/// (d, w) moves landmark l by d + w x r_l (r_l = p_l - c), and the linearised equilibrium
///     k sum_l (d + w x r_l) = F,   k sum_l r_l x (d + w x r_l) = T
/// is a 6 x 6 system (w x r = -[r]x w). Returns (d, w).
Eigen::Matrix<double, 6, 1> tetheredMotion(const std::array<Vec3d, 3>& p, const Vec3d& c, double k,
                                           const Vec3d& force, const Vec3d& torque) {
    const auto cross = [](const Vec3d& r) {
        Eigen::Matrix3d X;
        X << 0, -r[2], r[1], r[2], 0, -r[0], -r[1], r[0], 0;
        return X;
    };
    Eigen::Matrix3d sumX = Eigen::Matrix3d::Zero(), sumXX = Eigen::Matrix3d::Zero();
    for (const Vec3d& pl : p) {
        const Eigen::Matrix3d X = cross(pl - c);
        sumX += X;
        sumXX += X * X;
    }
    Eigen::Matrix<double, 6, 6> A;
    A.topLeftCorner<3, 3>() = 3.0 * k * Eigen::Matrix3d::Identity();
    A.topRightCorner<3, 3>() = -k * sumX;
    A.bottomLeftCorner<3, 3>() = k * sumX;
    A.bottomRightCorner<3, 3>() = -k * sumXX;
    Eigen::Matrix<double, 6, 1> b;
    b << force[0], force[1], force[2], torque[0], torque[1], torque[2];
    const Eigen::FullPivLU<Eigen::Matrix<double, 6, 6>> lu(A);
    if (!lu.isInvertible())
        throw SolverError(Subject::object("tether"),
                          "the landmark springs do not hold the UFU (collinear?)");
    return lu.solve(b);
}

/// The rigid map of a motion (d, w): rotation by |w| about w / |w| through @a c, then d.
shape::Rigid rigidOfMotion(const Eigen::Matrix<double, 6, 1>& m, const Vec3d& c) {
    const Vec3d d(m[0], m[1], m[2]), w(m[3], m[4], m[5]);
    shape::Rigid r;
    const double angle = w.length();
    if (angle > 0.0) {  // Eigen's angle-axis: column vectors, as shape::Rigid
        const Eigen::Matrix3d R =
            Eigen::AngleAxisd(angle, Eigen::Vector3d(w[0], w[1], w[2]) / angle).toRotationMatrix();
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) r.rotation(i, j) = R(i, j);
    }
    r.translation = c + d - r.rotation * c;
    return r;
}

/// The --maternal labels warped by the final FFD (nearest label, sim::pullBackLabels), then
/// removed where the UFU's outer surface (@a outer, phi < 0) takes their place; res gets the
/// warped grid, the return value the per-tissue figures.
InsertMaternal warpMaternal(const MaternalTissues& maternal, const sim::HexLattice& lattice,
                            const std::vector<Vec3d>& nodes, const openvdb::FloatGrid& outer,
                            InsertResult& res) {
    // Voxels, not tiles, so that every count below is a voxel count.
    const auto restCopy = maternal.labels->deepCopy();
    restCopy->tree().voxelizeActiveTiles();
    const openvdb::Int32Grid& rest = *restCopy;
    auto warped = sim::pullBackLabels(rest, lattice, nodes);
    warped->tree().voxelizeActiveTiles();
    const openvdb::Vec3d vs = rest.voxelSize();
    const double voxelMl = vs[0] * vs[1] * vs[2] / 1000.0;
    struct Tally {
        std::size_t before = 0, warped = 0, overwritten = 0;
        double motionSum = 0.0, motionMax = 0.0;
    };
    std::map<int, Tally> tally;
    {  // the FFD motion of each tissue's voxel centres
        std::vector<Vec3d> centres;
        std::vector<int> labelOf;
        for (auto v = rest.cbeginValueOn(); v; ++v) {
            if (!v.isVoxelValue() || *v == 0) continue;
            ++tally[*v].before;
            centres.push_back(rest.indexToWorld(v.getCoord()));
            labelOf.push_back(*v);
        }
        const sim::Embedding em = sim::embed(lattice, centres);
        const std::vector<Vec3d> moved = sim::deform(em, nodes);
        for (std::size_t i = 0; i < centres.size(); ++i) {
            const double d = (moved[i] - centres[i]).length();
            Tally& t = tally[labelOf[i]];
            t.motionSum += d;
            t.motionMax = std::max(t.motionMax, d);
        }
    }
    const openvdb::FloatGrid::ConstAccessor ua = outer.getConstAccessor();
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> phi(
        ua, outer.transform());
    std::vector<openvdb::Coord> removed;
    for (auto v = warped->cbeginValueOn(); v; ++v) {
        if (!v.isVoxelValue() || *v == 0) continue;
        ++tally[*v].warped;
        if (phi.wsSample(warped->indexToWorld(v.getCoord())) < 0.0) {
            ++tally[*v].overwritten;
            removed.push_back(v.getCoord());
        }
    }
    for (const auto& c : removed) warped->tree().setValueOff(c, 0);
    InsertMaternal out;
    out.source = maternal.name;
    for (const auto& [label, t] : tally)
        out.tissues[label] = {.volumeBeforeMl = double(t.before) * voxelMl,
                              .volumeWarpedMl = double(t.warped) * voxelMl,
                              .overwrittenByUfuMl = double(t.overwritten) * voxelMl,
                              .volumeAfterMl = double(t.warped - t.overwritten) * voxelMl,
                              .meanDisplacementMm = t.before ? t.motionSum / double(t.before) : 0.0,
                              .maxDisplacementMm = t.motionMax};
    warped->setName(rest.getName());
    warped->insertMeta(rest);
    res.maternalLabels = warped;
    return out;
}

}  // namespace

namespace {

/// One evaluation of the contact at a UFU scale (InsertionRun::contactAt): Y and g, and the
/// vertices' penetration into the dilated UFU, its area-weighted mean and its maximum.
struct ContactAtScale {
    sim::ContactForces c;
    double meanPen = 0.0, maxPen = 0.0;
};

/// The corotational solver's options of the enlargement (insertion.h, step 5).
sim::CorotationalOptions enlargementSolverOptions(const InsertOptions& o) {
    sim::CorotationalOptions so;
    so.youngKPa = o.youngKPa;
    so.poisson = o.poisson;
    so.method = sim::Integration::QuasiStatic;
    so.maxIterations = o.newtonIterations;
    so.linearSolver = o.linearSolver;
    so.chordContraction = o.linearSolver == sim::LinearSolverKind::Cholmod ||
                                  o.linearSolver == sim::LinearSolverKind::SimplicialLDLT
                              ? 0.9
                              : 0.0;
    so.linearTolerance = o.linearTolerance;
    return so;
}

/// The state that the phases of insertUfu() share, in the order of the steps of insertion.h
/// that set it. Each phase is one member function; insertUfu() calls them in order.
struct InsertionRun {
    InsertionRun(const TriangleMesh& inputMesh, const io::Landmarks& bodyLandmarks,
                 const InsertOptions& o, openvdb::util::NullInterrupter* interrupter);

    /// Record the time since the last lap as the phase @a phase of the report.
    void lap(double InsertTiming::*phase);
    /// Steps 1-2: deep-copy and register the UFU, and build its outer surface's contact grid.
    void registerUfu(const openvdb::GridPtrVec& ufuGrids, const io::Landmarks* ufuLandmarks);
    /// Step 3, first part: the trunk region and the body's rest level set.
    void trunkRegionAndLevelSet();
    /// Y at rest of the UFU at full size and fully turned (with the real margin).
    void initialOverlap();
    /// Y of the UFU scaled by @a scale (at the current turn and pose) against @a bodyLevelSet,
    /// with the margin @a margin.
    double overlapAt(const openvdb::FloatGrid& bodyLevelSet, double scale, double margin) const;
    /// Throw unless the UFU can be held: placed by default it must fit, and it must not cross a
    /// fixed face.
    void checkCanFit(bool registered) const;
    /// Step 3: the body mesh subdivided if coarse, the lattice, its constraints and embedding.
    void buildLattice();
    /// The report's parameters, trunk region and lattice.
    void reportSetup();
    /// Step 4: the start scale s0 (or the start of the turn).
    void chooseStartScale();
    /// Step 5: the solver, then (when the UFU does not fit) the growth loop until converged or
    /// maxSteps.
    void grow();
    /// Step 5, before the loop: the pulled-back level set, the loads, the faces around the
    /// moving vertices.
    void startGrowth();
    /// Step 5, one iteration's contact: Y and g at the current state, the scale and the turn
    /// advanced while the abdomen holds the UFU.
    ContactAtScale contactOfIteration();
    /// Y and g at the scale @a scale, and the penetration of the vertices pts.
    ContactAtScale contactAt(double scale);
    /// The world box in which the contact at @a scale reads the body level set: the posed UFU
    /// scaled about its centre, widened by the margin and the samplers' reach.
    openvdb::BBoxd contactRegion(double scale) const;
    /// Bring the pulled-back level set to the lattice's state within pulledRegion.
    void updatePulled();
    /// The pressure increment dp of the load -g, capped so that no node moves more than
    /// maxStepMm; sets the per-vertex and per-node unit loads.
    double pressureIncrement(const ContactAtScale& e, std::vector<Vec3d>& unitLoad,
                             std::vector<Vec3d>& loadNodes);
    /// One solver step under the accumulated load plus @a dp times @a loadNodes, @a dp halved
    /// while the step inverts an element.
    sim::StepReport solveStep(double& dp, const std::vector<Vec3d>& loadNodes);
    /// The free UFU's tethered pose under the reaction of the accumulated penalty.
    void moveFreeUfu(InsertIteration& it);
    /// The body mesh and level set moved with the lattice's new nodes.
    void followLattice(InsertIteration& it);
    /// Per-vertex values of the embedded vertices, mapped to the lattice nodes (FFD transpose).
    std::vector<Vec3d> toNodes(const std::vector<Vec3d>& perVertex) const;
    /// Step 6: the outputs (the free UFU's grids moved to its final pose, the body's mesh and
    /// level set, the lattice).
    void outputs();
    /// The report's measurements of the result.
    void measurements(const MaternalTissues* maternal);

    // The inputs.
    const TriangleMesh& inputMesh;
    const io::Landmarks& bodyLandmarks;
    const InsertOptions& o;
    openvdb::util::NullInterrupter* interrupter;
    const MeshReport before;
    InsertResult res;
    InsertReport& rep = res.report;
    Clock::time_point tPhase = Clock::now();

    // Steps 1-2: the UFU.
    openvdb::BBoxd ufuBox;
    openvdb::BBoxd turnedBox;  // the outer surface's box fully turned (ufuBox without a turn)
    Vec3d centre{0.0};         // the scaling centre (bounding-box centre)
    double cv = 0.0, simMargin = 0.0;
    openvdb::FloatGrid::Ptr contactUfu;

    // Step 3: the trunk region, the body and the lattice.
    Vec3d fl{0.0}, fr{0.0}, disc{0.0};  // femoral heads and L3/L4 disc
    double halfWidth = 0.0, trunkBelow = 0.0;
    Vec3d rmin{0.0}, rmax{0.0};
    openvdb::BBoxd region;
    TriangleMesh mesh;
    openvdb::FloatGrid::ConstPtr restBody;
    shape::Rigid ufuPose;  // the free UFU's motion from its registered pose (identity if held)
    // The posture's turn, as a fraction of rotationDeg (InsertOptions::rotationDeg): the
    // deformation is needed if the fully turned UFU does not fit.
    bool turning = false;
    double turn = 0.0;
    double y1 = 0.0;
    sim::HexLattice lattice;
    std::size_t faceNodes = 0, posteriorNodes = 0, stiff = 0;
    std::vector<double> scales;
    std::vector<std::size_t> inside;
    sim::Embedding embedding;

    // Steps 4-5: the growth.
    double s0 = 1.0;
    std::string note;
    std::vector<Vec3d> nodes;
    TriangleMesh current;
    double finalY = 0.0, pressure = 0.0;
    openvdb::FloatGrid::ConstPtr body;
    // The growth loop's own state.
    std::optional<sim::CorotationalSolver> solver;
    std::optional<sim::PulledBackLevelSet> pulled;
    openvdb::BBoxd pulledRegion;   // where `pulled` follows the lattice (the contact's reach)
    double pullBackSeconds = 0.0;  // since the last iteration's report
    std::vector<Vec3d> nodeForce;
    std::vector<Vec3d> vertexForce;  // accumulated f_i, mN
    std::array<Vec3d, 3> tether;     // the springs' anchors
    Eigen::Matrix<double, 6, 1> motion = Eigen::Matrix<double, 6, 1>::Zero();
    double lastPoseMotion = 0.0;
    double lastMotion = std::numeric_limits<double>::infinity();
    std::vector<Vec3d> pts, normals, allNormals;
    std::vector<double> areas, allAreas;
    TriangleMesh aroundInside;
    std::vector<Vec3d> currentPoints;
    double growthStep = 0.0, maxStepMm = 0.0, s = 1.0;
    // The bar: the growth to 80 %, then the settling (the inner loops' own percentages
    // say nothing of the whole).
    SerialInterrupter bar;

    // Step 6: the outputs.
    openvdb::FloatGrid::ConstPtr posedUfu;
};

InsertionRun::InsertionRun(const TriangleMesh& inputMesh, const io::Landmarks& bodyLandmarks,
                           const InsertOptions& o, openvdb::util::NullInterrupter* interrupter)
    : inputMesh(inputMesh),
      bodyLandmarks(bodyLandmarks),
      o(o),
      interrupter(interrupter),
      before(analyzeMesh(inputMesh)),
      bar(interrupter) {
    if (!before.closed || before.volumeMm3 <= 0.0)
        throw TopologyError(Subject::file(o.registration.bodyName),
                            "the body mesh is not closed and outward");
}

void InsertionRun::lap(double InsertTiming::*phase) {
    rep.timingSeconds.*phase = secondsSince(tPhase);
    tPhase = Clock::now();
}

void InsertionRun::registerUfu(const openvdb::GridPtrVec& ufuGrids,
                               const io::Landmarks* ufuLandmarks) {
    // 1. Every UFU level set deep-copied; registered, or placed by default (first trimester).
    std::vector<openvdb::GridBase::Ptr> copies;
    openvdb::FloatGrid::Ptr wall;
    std::vector<openvdb::FloatGrid::Ptr> levelSets;
    for (const auto& g : ufuGrids) {
        if (!g) continue;
        // The images' maternal body (tissue 1, around the UFU in an MRI) is replaced by the
        // whole-body envelope.
        if (tissueIdOf(*g) == tissue::kMaternalBody) {
            rep.droppedGrids.push_back(g->getName());
            continue;
        }
        copies.push_back(g->deepCopyGrid());
        auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(copies.back());
        if (!f || !isLevelSet(*f, {.nonEmpty = true})) continue;
        levelSets.push_back(f);
        if (tissueIdOf(*f) == tissue::kUterineWall) wall = f;
    }
    if (levelSets.empty())
        throw InvalidInput(Subject::file(o.ufuName),
                           "no level set (FloatGrid of class level set) in the UFU");
    // 2. The outer surface: the uterine wall united with the images' maternal organs (tissue ids
    // below 10, e.g. the bladder), which the wall does not enclose; every id from 10 up is
    // nested in the wall by the tissue table's nesting rule. Without a wall, every level set.
    std::vector<openvdb::FloatGrid::Ptr> outerParts;
    for (const auto& g : levelSets)
        if (!wall || g == wall || tissueIdOf(*g) < tissue::kUterineWall) outerParts.push_back(g);
    openvdb::BBoxd ufuImageBox;
    for (const auto& g : outerParts) ufuImageBox.expand(activeWorldBounds(*g));
    if (ufuLandmarks) {
        rep.registration = registerLandmarks(*ufuLandmarks, bodyLandmarks, o.registration);
    } else {
        rep.registration.transform = defaultPelvicPlacement(bodyLandmarks, ufuImageBox.getCenter());
        rep.registration.method = "default pelvic placement (no UFU landmarks)";
    }
    for (auto& g : copies) applyRigid(*g, rep.registration.transform);
    res.ufuGrids.assign(copies.begin(), copies.end());
    for (const auto& g : outerParts) ufuBox.expand(activeWorldBounds(*g));
    centre = ufuBox.getCenter();
    turnedBox =
        o.rotationDeg != 0.0 ? posedSurfaceBounds(outerParts, turnedBy(o, 1.0, {})) : ufuBox;

    // The contact grid: the outer surface resampled axis-aligned at the contact spacing (a
    // multiple of the first part's voxel), its exterior band then extended to the largest
    // margin (m + safety) / s_min.
    const double uv = outerParts.front()->voxelSize()[0];
    cv = uv * std::max(1.0, std::round(o.contactVoxelMm / uv));
    simMargin = o.marginMm + o.marginSafetyMm;
    const double sMin = o.startScale > 0.0 ? o.startScale : 0.3;
    const double maxMargin = simMargin / sMin;
    contactUfu = shape::resampledLevelSet(*outerParts.front(), cv);
    for (std::size_t i = 1; i < outerParts.size(); ++i)
        openvdb::tools::csgUnion(*contactUfu, *shape::resampledLevelSet(*outerParts[i], cv));
    for (const auto& g : outerParts) rep.outerSurface.push_back(g->getName());
    sim::ContactOptions wo;
    wo.marginMm = maxMargin;
    contactUfu = sim::widenedForMargin(*contactUfu, wo);
}

void InsertionRun::trunkRegionAndLevelSet() {
    // 3. Trunk region, lattice, constraints, posterior region, embedding.
    fl = bodyLandmarks.at("femoral_head_left");
    fr = bodyLandmarks.at("femoral_head_right");
    disc = bodyLandmarks.at("l3_l4_disc");
    const Vec3d mid = 0.5 * (fl + fr);
    halfWidth = o.trunkHalfWidthMm > 0.0 ? o.trunkHalfWidthMm : 1.8 * 0.5 * (fl - fr).length();
    const openvdb::BBoxd& bb = before.bounds;
    const double stature = bb.max()[2] - bb.min()[2];
    rmin =
        Vec3d(mid[0] - halfWidth, bb.min()[1] - o.cellMm, std::min(fl[2], fr[2]) - o.trunkBelowMm);
    rmax = Vec3d(mid[0] + halfWidth, bb.max()[1] + o.cellMm,
                 bb.min()[2] + o.shoulderFraction * stature);
    // The bottom face is held fixed: lowered so that the UFU pressing the wall (turned, for the
    // posture) leaves the elements above it room (InsertOptions::bottomClearanceMm).
    if (o.bottomClearanceMm > 0.0)
        rmin[2] = std::min(rmin[2], turnedBox.min()[2] - simMargin - o.bottomClearanceMm);
    trunkBelow = std::min(fl[2], fr[2]) - rmin[2];
    require(rmax[2] > rmin[2] + 2.0 * o.cellMm, "shoulderFraction",
            "the trunk region's top is not above its bottom (femoral heads minus trunkBelowMm)");
    for (int k = 0; k < 3; ++k)  // whole cells, so that the faces are lattice planes
        rmax[k] = rmin[k] + o.cellMm * std::ceil((rmax[k] - rmin[k]) / o.cellMm - 1e-9);
    region = openvdb::BBoxd(rmin, rmax);

    mesh = inputMesh;

    restBody = o.bodyLevelSet;
    const bool reuseLevelSet =
        restBody && isLevelSet(*restBody, {.nonEmpty = true, .linear = true}) &&
        std::abs(restBody->voxelSize()[0] - o.levelSetVoxelMm) < 1e-6 * o.levelSetVoxelMm;
    if (!reuseLevelSet) restBody = levelSetFromMesh(mesh, o.levelSetVoxelMm, 3.0f);
    rep.bodyLevelSetGiven = reuseLevelSet;
}

double InsertionRun::overlapAt(const openvdb::FloatGrid& bodyLevelSet, double scale,
                               double margin) const {
    sim::ContactOptions co;
    co.marginMm = margin / scale;
    return sim::intersectionVolume(
               *scaledAbout(*contactUfu, centre, scale, turnedBy(o, turn, ufuPose)), bodyLevelSet,
               co, interrupter)
        .volumeMm3;
}

void InsertionRun::initialOverlap() {
    turning = o.rotationDeg != 0.0;
    turn = turning ? 1.0 : 0.0;
    y1 = overlapAt(*restBody, 1.0, o.marginMm);
}

void InsertionRun::checkCanFit(bool registered) const {
    if (!registered && y1 > o.yToleranceMm3) {
        std::ostringstream msg;
        msg.precision(0);
        msg << std::fixed << "without UFU landmarks the UFU is placed at the default pelvic "
            << "position (first trimester) and must lie inside the body with the " << o.marginMm
            << " mm margin, but " << y1 << " mm^3 of it does not: give --ufu-landmarks";
        throw InvalidInput(Subject::file(o.ufuName), msg.str());
    }
    // A UFU whose dilated outer surface crosses a fixed face (lateral, top or bottom) cannot be
    // held; the posture's UFU at its full turn.
    if (y1 > o.yToleranceMm3) {
        const openvdb::BBoxd& u = turnedBox;
        const double m = simMargin;
        if (u.min()[0] - m <= rmin[0] || u.max()[0] + m >= rmax[0] || u.max()[2] + m >= rmax[2] ||
            u.min()[2] - m <= rmin[2]) {
            std::ostringstream msg;
            msg.precision(1);
            msg << std::fixed << "the UFU cannot fit: its outer surface"
                << (turning ? " turned by " + std::to_string(int(std::lround(o.rotationDeg))) +
                                  " degrees"
                            : std::string())
                << " plus the " << m << " mm margin spans x [" << u.min()[0] - m << ", "
                << u.max()[0] + m << "], z [" << u.min()[2] - m << ", " << u.max()[2] + m
                << "] mm, beyond the trunk region x [" << rmin[0] << ", " << rmax[0] << "], z ["
                << rmin[2] << ", " << rmax[2] << "] mm whose faces are held fixed";
            throw InvalidInput(Subject::file(o.ufuName), msg.str());
        }
    }
}

void InsertionRun::buildLattice() {
    // The contact is sampled at the vertices, so a coarse body (a game-resolution mesh) is
    // subdivided at its edge midpoints until its trunk-region edges average at most
    // refineEdgeMm: the same surface, with vertices dense enough to feel the UFU and to bend
    // smoothly with the lattice.
    int refinements = 0;
    for (; y1 > o.yToleranceMm3 && o.refineEdgeMm > 0.0 && refinements < 4; ++refinements) {
        double sum = 0.0;
        std::size_t count = 0;
        for (const auto& t : mesh.triangles) {
            const Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
            if (!region.isInside(a)) continue;
            sum += (b - a).length() + (c - b).length() + (a - c).length();
            count += 3;
        }
        if (count == 0 || sum / double(count) <= o.refineEdgeMm) break;
        mesh = subdivideMidpoint(mesh);
    }
    rep.bodyMesh = {.inputVertices = inputMesh.points.size(),
                    .inputFaces = inputMesh.triangles.size(),
                    .midpointSubdivisions = refinements,
                    .faces = mesh.triangles.size()};
    lattice = sim::HexLattice::fromLevelSet(*restBody, region, o.cellMm, interrupter);
    if (lattice.empty())
        throw InvalidInput(Subject::file(o.registration.bodyName), "no body in the trunk region");
    const double tol = 1e-6 * o.cellMm;
    faceNodes = lattice.fixWhere([&](const Vec3d& p) {
        return std::abs(p[0] - rmin[0]) < tol || std::abs(p[0] - rmax[0]) < tol ||
               std::abs(p[2] - rmin[2]) < tol || std::abs(p[2] - rmax[2]) < tol;
    });
    const double spineY = disc[1] - o.spineOffsetMm;
    scales.assign(lattice.elementCount(), 1.0);
    if (o.posteriorStiffness == 0.0) {
        posteriorNodes = lattice.fixWhere([&](const Vec3d& p) { return p[1] > spineY; });
    } else {
        for (std::size_t e = 0; e < lattice.elementCount(); ++e)
            if (lattice.cellBox(e).getCenter()[1] > spineY) {
                scales[e] = o.posteriorStiffness;
                ++stiff;
            }
    }
    // Vertices strictly inside the region in x and z move with the lattice; the others never.
    std::vector<Vec3d> insidePts;
    for (std::size_t i = 0; i < mesh.points.size(); ++i) {
        const Vec3d p(mesh.points[i]);
        if (p[0] > rmin[0] && p[0] < rmax[0] && p[2] > rmin[2] && p[2] < rmax[2]) {
            inside.push_back(i);
            insidePts.push_back(p);
        }
    }
    embedding = sim::embed(lattice, insidePts);
}

void InsertionRun::reportSetup() {
    rep.parameters = {.marginMm = o.marginMm,
                      .marginSafetyMm = o.marginSafetyMm,
                      .cellMm = o.cellMm,
                      .trunkBelowMm = trunkBelow,
                      .bottomClearanceMm = o.bottomClearanceMm,
                      .shoulderFraction = o.shoulderFraction,
                      .trunkHalfWidthMm = halfWidth,
                      .spineOffsetMm = o.spineOffsetMm,
                      .posteriorStiffness = o.posteriorStiffness,
                      .youngKPa = o.youngKPa,
                      .poisson = o.poisson,
                      .growthSteps = o.growthSteps,
                      .maxSteps = o.maxSteps,
                      .yToleranceMm3 = o.yToleranceMm3,
                      .motionToleranceMm = o.motionToleranceMm,
                      .relaxation = o.relaxation,
                      .levelSetVoxelMm = o.levelSetVoxelMm,
                      .contactVoxelMm = cv,
                      .newtonIterations = o.newtonIterations,
                      .linearSolver = o.linearSolver};
    rep.trunkRegion = openvdb::BBoxd(rmin, rmax);
    rep.lattice = {.elements = lattice.elementCount(),
                   .nodes = lattice.nodeCount(),
                   .fixedFaceNodes = faceNodes,
                   .fixedPosteriorNodes = posteriorNodes,
                   .stiffElements = stiff,
                   .embeddedVertices = inside.size() - embedding.outside,
                   .verticesInNoElement = embedding.outside};
    rep.ufuCentre = centre;
}

void InsertionRun::chooseStartScale() {
    // 4. The start scale.
    if (y1 <= o.yToleranceMm3) {
        note = turning ? "the turned UFU fits with the margin: no deformation"
                       : "the UFU fits with the margin at full size: no deformation";
    } else if (turning) {
        turn = 0.0;  // full size, turned step by step
    } else if (o.startScale > 0.0) {
        s0 = o.startScale;
    } else {
        double lo = 0.3, hi = 1.0;
        if (overlapAt(*restBody, lo, simMargin) > o.yToleranceMm3) {
            s0 = lo;
            note = "the UFU does not fit even at scale 0.3: growth starts there";
        } else {
            for (int k = 0; k < 8; ++k) {
                const double m = 0.5 * (lo + hi);
                (overlapAt(*restBody, m, simMargin) <= o.yToleranceMm3 ? lo : hi) = m;
            }
            s0 = lo;
        }
    }
    rep.startScale = s0;
}

std::vector<Vec3d> InsertionRun::toNodes(const std::vector<Vec3d>& perVertex) const {
    std::vector<Vec3d> f(lattice.nodeCount(), Vec3d(0.0));
    for (std::size_t j = 0; j < inside.size(); ++j) {
        if (embedding.element[j] < 0) continue;
        for (int a = 0; a < 8; ++a)
            f[std::size_t(embedding.nodes[j][a])] += embedding.weights[j][a] * perVertex[j];
    }
    return f;
}

void InsertionRun::grow() {
    // 5. The enlargement.
    solver.emplace(lattice, enlargementSolverOptions(o));
    solver->setStiffnessScales(scales);
    lap(&InsertTiming::solverSetup);
    nodes = lattice.restPositions();
    current = mesh;
    finalY = y1;
    body = restBody;
    if (!(y1 > o.yToleranceMm3)) {
        rep.converged = true;
        return;
    }
    rep.deformed = true;
    startGrowth();
    for (int k = 1; k <= o.maxSteps; ++k) {
        const double grown = s0 < 1.0 ? (s - s0) / (1.0 - s0) : turning ? turn : 1.0;
        bar.setPercent(std::min(99, int(80.0 * grown + 20.0 * double(k) / o.maxSteps)));
        checkInterrupt(&bar);
        const auto ti = Clock::now();
        InsertIteration it;
        const ContactAtScale e = contactOfIteration();
        const sim::ContactForces& c = e.c;
        it.scale = s;
        it.turnDeg = turn * o.rotationDeg;
        it.maxPenetrationMm = e.maxPen;
        it.contactSeconds = secondsSince(ti);
        it.yMm3 = finalY = c.volume.volumeMm3;
        it.overlapAreaMm2 = c.overlapAreaMm2;
        const bool holds = it.yMm3 <= o.yToleranceMm3 || it.maxPenetrationMm <= o.marginSafetyMm;
        if (s == 1.0 && (!turning || turn == 1.0) && holds && lastMotion <= o.motionToleranceMm &&
            lastPoseMotion <= o.motionToleranceMm) {
            rep.converged = true;
            it.pressureKPa = pressure;
            it.seconds = secondsSince(ti);
            rep.iterations.push_back(it);
            break;
        }
        const auto ts = Clock::now();
        // The pressure increment dp (insertion.h, step 5), capped so that no node is predicted
        // to move more than maxStepMm, halved while the step inverts an element.
        double dp = 0.0;
        std::vector<Vec3d> loadNodes, unitLoad;
        if (!holds && it.yMm3 > 0.0 && c.overlapAreaMm2 > 0.0)
            dp = pressureIncrement(e, unitLoad, loadNodes);
        const sim::StepReport step = solveStep(dp, loadNodes);
        if (dp > 0.0) {
            it.lambda = dp / it.yMm3;
            pressure += dp;
            for (std::size_t j = 0; j < inside.size(); ++j) vertexForce[j] += dp * unitLoad[j];
        }
        if (o.freeUfu) moveFreeUfu(it);
        it.newtonIterations = step.iterations;
        it.factorisations = step.factorisations;
        lastMotion = it.maxNodeDisplacementMm = step.maxStep;
        it.solverSeconds = secondsSince(ts);
        it.pressureKPa = pressure;
        followLattice(it);
        it.seconds = secondsSince(ti);
        rep.iterations.push_back(it);
    }
    if (!rep.converged)
        note += std::string(note.empty() ? "" : "; ") +
                "not converged within maxSteps: the last state is returned";
}

void InsertionRun::startGrowth() {
    sim::PullBackOptions po;
    po.movedToleranceMm = 0.05 * o.levelSetVoxelMm;  // each image within 1/20 voxel
    pulled.emplace(restBody, lattice, po);
    pulledRegion = contactRegion(1.0);
    pulledRegion.expand(o.cellMm);
    nodeForce.assign(lattice.nodeCount(), Vec3d(0.0));
    vertexForce.assign(inside.size(), Vec3d(0.0));
    tether = {fl, fr, disc};
    // The normals and areas of the moving vertices need only the faces around them (in the
    // mesh's order, so the sums are the same), and the positions of the moved vertices.
    {
        std::vector<char> isInside(current.points.size(), 0);
        for (const auto i : inside) isInside[i] = 1;
        for (const auto& t : current.triangles)
            if (isInside[t[0]] || isInside[t[1]] || isInside[t[2]])
                aroundInside.triangles.push_back(t);
    }
    currentPoints = toVec3d(current.points);
    growthStep = (1.0 - s0) / double(o.growthSteps);
    maxStepMm = o.maxStepMm > 0.0 ? o.maxStepMm : o.cellMm;
    s = s0;
}

ContactAtScale InsertionRun::contactOfIteration() {
    // Y and g at the current state (the pulled-back body level set).
    pts.resize(inside.size());
    for (std::size_t j = 0; j < inside.size(); ++j) pts[j] = currentPoints[inside[j]];
    vertexNormalsAndAreas(aroundInside, currentPoints, allNormals, allAreas);
    normals.resize(inside.size());
    areas.resize(inside.size());
    for (std::size_t j = 0; j < inside.size(); ++j) {
        normals[j] = allNormals[inside[j]];
        areas[j] = allAreas[inside[j]];
    }
    ContactAtScale e = contactAt(s);
    // The UFU grows by one step once the abdomen holds it at the current scale (mean
    // vertex penetration at most growthDepthMm), so that the lattice never lags far.
    while (s < 1.0 && e.meanPen <= o.growthDepthMm) {
        s = std::min(1.0, s + growthStep);
        if (1.0 - s < 1e-9) s = 1.0;
        e = contactAt(s);
        if (e.c.volume.volumeMm3 > o.yToleranceMm3) break;
    }
    // The posture's turn advances the same way.
    while (turning && turn < 1.0 && e.meanPen <= o.growthDepthMm) {
        turn = std::min(1.0, turn + 1.0 / double(o.growthSteps));
        if (1.0 - turn < 1e-9) turn = 1.0;
        e = contactAt(s);
        if (e.c.volume.volumeMm3 > o.yToleranceMm3) break;
    }
    return e;
}

ContactAtScale InsertionRun::contactAt(double scale) {
    // Y and g at a scale, and the vertices' penetration into the dilated UFU,
    // m' - phi_u(x_i) (phi_u of the scaled UFU is s times the grid's value): its
    // area-weighted mean over the overlap drives the pressure step, its maximum the
    // stop. Y alone would also count the sub-voxel disagreement of the pulled-back level
    // set with the mesh, and the overlap of the smoothed Heavisides where the skin lies
    // within a sample voxel of the margin.
    ContactAtScale e;
    sim::ContactOptions co;
    co.marginMm = simMargin / scale;
    const auto scaled = scaledAbout(*contactUfu, centre, scale, turnedBy(o, turn, ufuPose));
    if (const openvdb::BBoxd reads = contactRegion(scale);
        pulled && !pulledRegion.isInside(reads)) {
        pulledRegion.expand(reads);
        pulledRegion.expand(o.cellMm);
        updatePulled();
    }
    e.c = sim::contactForces(*scaled, *body, pts, normals, areas, co, &bar);
    const openvdb::FloatGrid::ConstAccessor acc = scaled->getConstAccessor();
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> phiU(
        acc, scaled->transform());
    double sum = 0.0;
    e.maxPen = -std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < inside.size(); ++j) {
        const double pen = simMargin - scale * double(phiU.wsSample(pts[j]));
        e.maxPen = std::max(e.maxPen, pen);
        if (pen > 0.0) sum += e.c.gradient[j].length() * pen;
    }
    e.meanPen = e.c.overlapAreaMm2 > 0.0 ? sum / e.c.overlapAreaMm2 : 0.0;
    return e;
}

double InsertionRun::pressureIncrement(const ContactAtScale& e, std::vector<Vec3d>& unitLoad,
                                       std::vector<Vec3d>& loadNodes) {
    const sim::ContactForces& c = e.c;
    double dp = 0.0;
    unitLoad.resize(inside.size());
    for (std::size_t j = 0; j < inside.size(); ++j) unitLoad[j] = -c.gradient[j];
    loadNodes = toNodes(unitLoad);
    const std::vector<Vec3d> response = solver->linearResponse(loadNodes);
    const std::vector<Vec3d> u = sim::deform(embedding, response);
    double work = 0.0, largest = 0.0;  // sum_i G_i . u_G(x_i); max_n |u_G,n|
    for (std::size_t j = 0; j < inside.size(); ++j)
        if (embedding.element[j] >= 0) work += unitLoad[j].dot(u[j]);
    for (const auto& r : response) largest = std::max(largest, r.length());
    const double delta = work / c.overlapAreaMm2;  // mm per kPa
    const double depth = e.meanPen;
    if (delta > 0.0) {
        dp = o.relaxation * depth / delta;
        if (largest * dp > maxStepMm) dp = maxStepMm / largest;
    }
    return dp;
}

sim::StepReport InsertionRun::solveStep(double& dp, const std::vector<Vec3d>& loadNodes) {
    for (int attempt = 0;; ++attempt) {
        std::vector<Vec3d> f = nodeForce;
        if (dp > 0.0)
            for (std::size_t n = 0; n < f.size(); ++n) f[n] += dp * loadNodes[n];
        try {
            const sim::StepReport step = solver->step(f, &bar);  // the state is kept on failure
            nodeForce = std::move(f);
            return step;
        } catch (const TopologyError& e) {
            if (attempt == 4 || dp == 0.0) {
                // Where the growth or the turn stopped, so that the one line names the step.
                std::ostringstream at;
                at.precision(2);
                if (turning)
                    at << std::fixed << "turned " << turn * o.rotationDeg << " of " << o.rotationDeg
                       << " degrees, ";
                else
                    at << std::fixed << "at scale " << s << ", ";
                throw InvalidInput(Subject::file(o.ufuName),
                                   "the UFU cannot fit: " + at.str() + e.reason());
            }
            dp *= 0.5;
        }
    }
}

void InsertionRun::moveFreeUfu(InsertIteration& it) {
    // The reaction of the accumulated penalty on the UFU, about its centre, and the
    // tethered pose it takes, half-way each iteration (the contact moves with it).
    Vec3d F(0.0), T(0.0);
    for (std::size_t j = 0; j < inside.size(); ++j) {
        F -= vertexForce[j];
        T += (Vec3d(current.points[inside[j]]) - centre).cross(-vertexForce[j]);
    }
    const Eigen::Matrix<double, 6, 1> target =
        tetheredMotion(tether, centre, 1000.0 * o.tetherNPerMm, F, T);
    const Eigen::Matrix<double, 6, 1> next = 0.5 * (motion + target);
    const double radius = 0.5 * (ufuBox.max() - ufuBox.min()).length();
    lastPoseMotion = (next - motion).head<3>().norm() + radius * (next - motion).tail<3>().norm();
    motion = next;
    ufuPose = rigidOfMotion(motion, centre);
    it.ufuTranslationMm = motion.head<3>().norm();
    it.ufuRotationDeg = motion.tail<3>().norm() * 180.0 / M_PI;
}

void InsertionRun::followLattice(InsertIteration& it) {
    nodes = solver->positions();
    const std::vector<Vec3d> moved = sim::deform(embedding, nodes);
    for (std::size_t j = 0; j < inside.size(); ++j)
        current.points[inside[j]] = openvdb::Vec3s(moved[j]);
    for (const auto i : inside) currentPoints[i] = Vec3d(current.points[i]);
    updatePulled();
    it.pullBackSeconds = pullBackSeconds;
    pullBackSeconds = 0.0;
}

openvdb::BBoxd InsertionRun::contactRegion(double scale) const {
    const shape::Rigid pose = turnedBy(o, turn, ufuPose);
    openvdb::BBoxd box;  // the posed box's corners hold the posed box
    for (int k = 0; k < 8; ++k) {
        const Vec3d corner(k & 1 ? ufuBox.max()[0] : ufuBox.min()[0],
                           k & 2 ? ufuBox.max()[1] : ufuBox.min()[1],
                           k & 4 ? ufuBox.max()[2] : ufuBox.min()[2]);
        box.expand(pose.apply(centre + scale * (corner - centre)));
    }
    box.expand(simMargin + 2.0 * restBody->voxelSize()[0] + scale * contactUfu->voxelSize()[0]);
    return box;
}

void InsertionRun::updatePulled() {
    const auto tp = Clock::now();
    pulled->update(nodes, &bar, &pulledRegion);
    body = pulled->grid();
    pullBackSeconds += secondsSince(tp);
}

void InsertionRun::outputs() {
    // 6. Outputs and measurements (the free UFU's grids moved to its final pose).
    turn = turning ? 1.0 : 0.0;
    if (turning)
        for (auto& g : res.ufuGrids) applyRigid(*g, turnedBy(o, 1.0, shape::Rigid{}));
    if (o.freeUfu)
        for (auto& g : res.ufuGrids) applyRigid(*g, ufuPose);
    posedUfu = scaledAbout(*contactUfu, centre, 1.0, turnedBy(o, turn, ufuPose));
    res.mesh = current;
    // The deformed mesh's level set, recomputed near the faces that moved (the FFD moves the
    // trunk region's only); the rest keeps the rest level set's values.
    res.levelSet =
        rep.deformed ? levelSetOfMovedMesh(*restBody, mesh, current) : restBody->deepCopy();
    res.levelSet->setName("body");
    stampTissueMetadata(*res.levelSet, tissue::kMaternalBody,
                        TissueTable::builtin().priorityOf(tissue::kMaternalBody));
    res.levelSet->insertMeta(meta::kSource, openvdb::StringMetadata("femo insert"));
    res.lattice = lattice;
    res.nodePositions = nodes;
}

void InsertionRun::measurements(const MaternalTissues* maternal) {
    // The final Y with the real margin on the exact level set of the deformed mesh.
    const double finalExactY = overlapAt(*res.levelSet, 1.0, o.marginMm);

    // Least wall margin: the least distance from the skin to the outer UFU surface, the minimum
    // over the body's vertices of phi_u (the outer UFU's signed distance, exact in its widened
    // band, which reaches past the margin); where phi_u < 0 the skin cuts the UFU.
    double least = std::numeric_limits<double>::infinity();
    Vec3d leastAt(0.0);
    {
        const openvdb::FloatGrid::ConstAccessor acc = posedUfu->getConstAccessor();
        openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler>
            sampler(acc, posedUfu->transform());
        for (const auto& p : current.points) {
            const double d = sampler.wsSample(Vec3d(p));
            if (d < least) {
                least = d;
                leastAt = Vec3d(p);
            }
        }
    }
    const MeshReport after = analyzeMesh(current);
    // Self-intersections and folds, on the faces that moved (the rest did not change).
    std::vector<std::uint8_t> movedFaces(current.triangles.size(), 0);
    for (std::size_t f = 0; f < current.triangles.size(); ++f)
        for (int k = 0; k < 3; ++k) {
            const auto v = current.triangles[f][k];
            if (current.points[v] != mesh.points[v]) movedFaces[f] = 1;
        }
    // The same faces of the input: a fold the body mesh came with is not the FFD's.
    const SelfIntersectionReport selfX =
        rep.deformed ? findSelfIntersections(current, &movedFaces) : SelfIntersectionReport{};
    const SelfIntersectionReport selfXBefore =
        rep.deformed ? findSelfIntersections(mesh, &movedFaces) : SelfIntersectionReport{};
    const BendReport bendAfter = maxBendAngle(current, &movedFaces);
    const BendReport bendBefore = maxBendAngle(mesh, &movedFaces);
    double outsideMove = 0.0;
    {
        std::vector<char> isInside(mesh.points.size(), 0);
        for (auto i : inside) isInside[i] = 1;
        for (std::size_t i = 0; i < mesh.points.size(); ++i)
            if (!isInside[i])
                outsideMove =
                    std::max(outsideMove, double((current.points[i] - mesh.points[i]).length()));
    }
    rep.ufuPose = {.free = o.freeUfu,
                   .tetherNPerMm = o.tetherNPerMm,
                   .motion = ufuPose,
                   .centreMotionMm = ufuPose.apply(centre) - centre};
    rep.note = note;
    rep.finalYMm3 = finalY;
    rep.finalYExactMm3 = finalExactY;
    rep.leastWallMarginMm = least;
    rep.leastWallMarginAt = leastAt;
    rep.bodyVolumeBeforeMl = before.volumeMm3 / 1000.0;
    rep.bodyVolumeAfterMl = after.volumeMm3 / 1000.0;
    rep.outsideRegionMaxDisplacementMm = outsideMove;
    double maxDisp = 0.0;
    for (std::size_t n = 0; n < nodes.size(); ++n)
        maxDisp = std::max(maxDisp, (nodes[n] - lattice.restPositions()[n]).length());
    rep.maxNodeDisplacementMm = maxDisp;
    rep.deformedMesh = {
        .closed = after.closed,
        .components = after.components,
        .movedFaces = std::size_t(std::count(movedFaces.begin(), movedFaces.end(), 1)),
        .selfIntersections = selfX,
        .selfIntersectingPairsBefore = selfXBefore.pairs,
        .largestBend = bendAfter,
        .largestBendBeforeDeg = bendBefore.maxBendDegrees};
    if (maternal && maternal->labels)
        rep.maternal = warpMaternal(*maternal, lattice, nodes, *posedUfu, res);
}

}  // namespace

InsertResult insertUfu(const TriangleMesh& inputMesh, const io::Landmarks& bodyLandmarks,
                       const openvdb::GridPtrVec& ufuGrids, const io::Landmarks* ufuLandmarks,
                       const InsertOptions& o, const MaternalTissues* maternal,
                       openvdb::util::NullInterrupter* interrupter) {
    const auto t0 = Clock::now();
    validate(o);
    InsertionRun run(inputMesh, bodyLandmarks, o, interrupter);
    // The phases, timed as the report's timingSeconds.
    run.registerUfu(ufuGrids, ufuLandmarks);
    run.lap(&InsertTiming::ufuSetup);
    checkInterrupt(interrupter);
    run.trunkRegionAndLevelSet();
    run.lap(&InsertTiming::bodyLevelSet);
    checkInterrupt(interrupter);
    run.initialOverlap();
    run.lap(&InsertTiming::initialY);
    run.rep.initialYMm3 = run.y1;
    run.checkCanFit(ufuLandmarks != nullptr);
    run.buildLattice();
    run.lap(&InsertTiming::lattice);
    run.reportSetup();
    run.chooseStartScale();
    run.lap(&InsertTiming::startScale);
    run.grow();
    checkInterrupt(interrupter);
    run.lap(&InsertTiming::iterations);
    run.outputs();
    run.measurements(maternal);
    run.lap(&InsertTiming::measurements);
    run.rep.seconds = secondsSince(t0);
    return std::move(run.res);
}

namespace {

nlohmann::json iterationRows(const std::vector<InsertIteration>& iterations) {
    nlohmann::json rows = nlohmann::json::array();
    for (const auto& it : iterations)
        rows.push_back({{"y_mm3", it.yMm3},
                        {"scale", it.scale},
                        {"turn_deg", it.turnDeg},
                        {"max_node_displacement_mm", it.maxNodeDisplacementMm},
                        {"overlap_area_mm2", it.overlapAreaMm2},
                        {"max_penetration_mm", it.maxPenetrationMm},
                        {"lambda_kpa_per_mm3", it.lambda},
                        {"pressure_kpa", it.pressureKPa},
                        {"contact_seconds", it.contactSeconds},
                        {"solver_seconds", it.solverSeconds},
                        {"pull_back_seconds", it.pullBackSeconds},
                        {"ufu_translation_mm", it.ufuTranslationMm},
                        {"ufu_rotation_deg", it.ufuRotationDeg},
                        {"newton_iterations", it.newtonIterations},
                        {"factorisations", it.factorisations},
                        {"seconds", it.seconds}});
    return rows;
}

nlohmann::json parametersJson(const InsertParameters& p) {
    return {{"margin_mm", p.marginMm},
            {"margin_safety_mm", p.marginSafetyMm},
            {"cell_mm", p.cellMm},
            {"trunk_below_mm", p.trunkBelowMm},
            {"bottom_clearance_mm", p.bottomClearanceMm},
            {"shoulder_fraction", p.shoulderFraction},
            {"trunk_half_width_mm", p.trunkHalfWidthMm},
            {"spine_offset_mm", p.spineOffsetMm},
            {"posterior_stiffness", p.posteriorStiffness},
            {"posterior", p.posteriorStiffness == 0.0 ? "fixed" : "stiff"},
            {"young_kpa", p.youngKPa},
            {"poisson", p.poisson},
            {"growth_steps", p.growthSteps},
            {"max_steps", p.maxSteps},
            {"y_tolerance_mm3", p.yToleranceMm3},
            {"motion_tolerance_mm", p.motionToleranceMm},
            {"relaxation", p.relaxation},
            {"level_set_voxel_mm", p.levelSetVoxelMm},
            {"contact_voxel_mm", p.contactVoxelMm},
            {"newton_iterations", p.newtonIterations},
            {"linear_solver", solverName(p.linearSolver)}};
}

nlohmann::json ufuPoseJson(const InsertUfuPose& p) {
    const openvdb::Mat3d& r = p.motion.rotation;
    return {
        {"free", p.free},
        {"tether_n_per_mm", p.tetherNPerMm},
        {"rotation",
         {{r(0, 0), r(0, 1), r(0, 2)}, {r(1, 0), r(1, 1), r(1, 2)}, {r(2, 0), r(2, 1), r(2, 2)}}},
        {"translation_mm", io::vec3Json(p.motion.translation)},
        {"centre_motion_mm", io::vec3Json(p.centreMotionMm)}};
}

nlohmann::json maternalJson(const InsertMaternal& m) {
    nlohmann::json tissues = nlohmann::json::object();
    for (const auto& [label, t] : m.tissues)
        tissues[std::to_string(label)] = {{"volume_before_ml", t.volumeBeforeMl},
                                          {"volume_warped_ml", t.volumeWarpedMl},
                                          {"overwritten_by_ufu_ml", t.overwrittenByUfuMl},
                                          {"volume_after_ml", t.volumeAfterMl},
                                          {"mean_displacement_mm", t.meanDisplacementMm},
                                          {"max_displacement_mm", t.maxDisplacementMm}};
    return {{"source", m.source},
            {"method", "nearest label at the inverse FFD of each voxel; removed inside the UFU"},
            {"tissues", tissues}};
}

}  // namespace

nlohmann::json toJson(const InsertLattice& l) {
    return {{"elements", l.elements},
            {"nodes", l.nodes},
            {"fixed_face_nodes", l.fixedFaceNodes},
            {"fixed_posterior_nodes", l.fixedPosteriorNodes},
            {"stiff_elements", l.stiffElements},
            {"embedded_vertices", l.embeddedVertices},
            {"vertices_in_no_element", l.verticesInNoElement}};
}

nlohmann::json toJson(const InsertBodyMesh& m) {
    return {{"input_vertices", m.inputVertices},
            {"input_faces", m.inputFaces},
            {"midpoint_subdivisions", m.midpointSubdivisions},
            {"faces", m.faces}};
}

nlohmann::json toJson(const InsertDeformedMesh& m) {
    nlohmann::json examples = nlohmann::json::array();
    for (const auto& pr : m.selfIntersections.examples) examples.push_back({pr[0], pr[1]});
    const auto& at = m.largestBend.at;
    return {{"closed", m.closed},
            {"components", m.components},
            {"moved_faces", m.movedFaces},
            {"self_intersecting_pairs", m.selfIntersections.pairs},
            {"self_intersection_examples", examples},
            {"self_intersection_count_truncated", m.selfIntersections.truncated},
            {"self_intersecting_pairs_before", m.selfIntersectingPairsBefore},
            {"largest_bend_deg", m.largestBend.maxBendDegrees},
            {"largest_bend_at", {at[0], at[1], at[2]}},
            {"largest_bend_before_deg", m.largestBendBeforeDeg}};
}

nlohmann::json toJson(const InsertTiming& t) {
    return {{"ufu_setup", t.ufuSetup},     {"body_level_set", t.bodyLevelSet},
            {"initial_y", t.initialY},     {"lattice", t.lattice},
            {"start_scale", t.startScale}, {"solver_setup", t.solverSetup},
            {"iterations", t.iterations},  {"measurements", t.measurements}};
}

nlohmann::json toJson(const InsertReport& r) {
    nlohmann::json j = {
        {"registration", r.registration.toJson()},
        {"dropped_grids", r.droppedGrids},
        {"outer_surface", r.outerSurface},
        {"body_level_set", r.bodyLevelSetGiven ? "given" : "built from the mesh"},
        {"body_mesh", toJson(r.bodyMesh)},
        {"parameters", parametersJson(r.parameters)},
        {"trunk_region",
         {{"min", io::vec3Json(r.trunkRegion.min())}, {"max", io::vec3Json(r.trunkRegion.max())}}},
        {"lattice", toJson(r.lattice)},
        {"ufu_centre", io::vec3Json(r.ufuCentre)},
        {"initial_y_mm3", r.initialYMm3},
        {"start_scale", r.startScale},
        {"ufu_pose", ufuPoseJson(r.ufuPose)},
        {"deformed", r.deformed},
        {"note", r.note},
        {"iterations", iterationRows(r.iterations)},
        {"converged", r.converged},
        {"final_y_mm3", r.finalYMm3},
        {"final_y_exact_mm3", r.finalYExactMm3},
        {"least_wall_margin_mm", r.leastWallMarginMm},
        {"least_wall_margin_at", io::vec3Json(r.leastWallMarginAt)},
        {"body_volume_ml", {{"before", r.bodyVolumeBeforeMl}, {"after", r.bodyVolumeAfterMl}}},
        {"outside_region_max_displacement_mm", r.outsideRegionMaxDisplacementMm},
        {"max_node_displacement_mm", r.maxNodeDisplacementMm},
        {"deformed_mesh", toJson(r.deformedMesh)},
        {"timing_seconds", toJson(r.timingSeconds)},
        {"seconds", r.seconds}};
    if (r.maternal) j["maternal"] = maternalJson(*r.maternal);
    return j;
}

}  // namespace femo::body
