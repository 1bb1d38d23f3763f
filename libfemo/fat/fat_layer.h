/// @file fat_layer.h
/// @brief The subcutaneous fat layer and the skin of a whole-body model (section V.B of Bibin
/// et al., "Whole-body pregnant woman modeling by digital geometry processing with detailed
/// uterofetal unit based on medical images", IEEE TBME 57(10), 2010), from files.
///
/// buildFatLayer():
///  1. The body's envelope is the muscle layer (inner surface). Its signed distance with an
///     exterior band wide enough for the base thickness t0 (openvdb::tools::
///     meshToSignedDistanceField of its mesh) gives the outer surface at rest, the iso-surface
///     phi = t0: a VDB level-set dilation by t0.
///  2. Sculpting (strokes.h): every vertex q of that surface moves by
///     m(q) sum_s alpha_s w(|q - p_s| / r_s) along its area-weighted normal, w Wendland's
///     function, p_s the stroke centres on the surface, m the anchors' mask
///     (prod_a S((|q - p_a| - r_a) / (r_a / 2)), S the smoothstep 3x^2 - 2x^3 clamped to
///     [0, 1]). The sculpted outer level set is the union of that surface's and the muscle's
///     (the fat is never negative).
///  3. The layer {phi_outer < 0 < phi_muscle}, f = max(phi_outer, -phi_muscle), is filled with
///     tetrahedra by isosurface stuffing (sim/isosurface_stuffing.h).
///  4. Settling: quasi-static corotational linear FEM of the fat under gravity
///     (sim/corotational_tet.h), the nodes on the muscle side (phi_muscle < h / 10) and those
///     within an anchor's radius fixed. Gravity points along the body's axis for the posture:
///     supine posterior (LPS +y), standing inferior (-z). The sculpted outer surface follows
///     the tetrahedra (barycentric interpolation, extrapolated for the vertices just outside
///     the stuffed mesh) and becomes the envelope; its level set is again united with the
///     muscle's.
///  5. Skin: the outermost skinMm of the envelope (tissue 3), the region between the envelope
///     and its iso-surface -skinMm (the envelope's distances shifted by skinMm, or
///     openvdb::tools::levelSetRebuild for a skin too thick for the band); fat (tissue 2): the
///     region between that and the muscle. Three disjoint regions, so the tissue priorities
///     never decide between them.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/fat/body_regions.h"
#include "libfemo/fat/strokes.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/sim/corotational_tet.h"
#include "libfemo/sim/isosurface_stuffing.h"

namespace femo::fat {

/// The posture a model is in: it sets the direction of gravity.
enum class Posture { Supine, Standing };
/// @throw femo::InvalidInput (parameter "posture") for a name other than supine or standing
Posture postureFromName(const std::string& name);
const char* postureName(Posture p);
/// Gravity in LPS, mm/s^2: supine (0, +9810, 0) (posterior), standing (0, 0, -9810).
openvdb::Vec3d gravityOf(Posture p);

/// Options of buildFatLayer().
struct FatOptions {
    /// Base thickness t0, mm (>= 0); unset = the stroke set's.
    std::optional<double> baseThicknessMm;
    /// Skin thickness, mm (> 0). 1.5 mm: the dermis plus epidermis measured by high-frequency
    /// ultrasound at the trunk and limbs lies at about 1.4-2.0 mm (Laurent et al., "Echographic
    /// measurement of skin thickness in adults by high frequency ultrasound to assess the
    /// appropriate microneedle length for intradermal delivery of vaccines", Vaccine 25, 2007).
    double skinMm = 1.5;
    /// Voxel of the layer's level sets, mm; 0 = the body level set's.
    double voxelMm = 0.0;
    /// The BCC lattice (cube edge 6 mm: two to five elements across a 10-30 mm layer).
    sim::StuffingOptions stuffing;
    /// Adipose tissue. E = 3.25 kPa: normal breast fat by indentation (Samani, Zubovits &
    /// Plewes, "Elastic moduli of normal and pathological human breast tissues: an
    /// inversion-technique-based investigation of 169 samples", Phys. Med. Biol. 52, 2007:
    /// 3.25 +- 0.91 kPa); nu = 0.45 (nearly incompressible; closer to 0.5 linear tetrahedra
    /// lock); density 911 kg/m^3 (IT'IS tissue database, fat).
    sim::TetFemOptions fem;
    Posture posture = Posture::Supine;
    bool settle = true;               ///< false: the sculpted layer as it is
    std::string modelName = "model";  ///< for errors
};

/// A place where the layer is held (an anchor): nodes within radiusMm of centre are fixed.
struct LayerAnchor {
    openvdb::Vec3d centre;
    double radiusMm = 0.0;
};

/// The isosurface stuffing of the layer (settleLayer(), step 3).
struct StuffingReport {
    std::size_t cells = 0;  ///< BCC cubes considered
    std::size_t latticeNodes = 0;
    std::size_t warpedNodes = 0;
    std::size_t cutPoints = 0;          ///< cut points that became vertices
    std::size_t degenerateDropped = 0;  ///< output tetrahedra of zero volume
    std::size_t vertices = 0;
    /// Dihedral angles (degrees) against the paper's bounds for its safe parameters, 10.7 to
    /// 164.8 degrees (Labelle & Shewchuk 2007, table 1), slivers below 5 degrees; volume mm^3.
    sim::TetQuality quality;
    double seconds = 0.0;  ///< s
};

/// The settling of the layer under gravity (settleLayer(), step 4).
struct SettlingReport {
    openvdb::Vec3d gravityMmS2{0.0};  ///< mm/s^2
    double youngKPa = 0.0;            ///< kPa
    double poisson = 0.0;
    double densityKgM3 = 0.0;  ///< kg/m^3
    sim::TetFemReport fem;     ///< the solver's figures (displacements mm, time s)
    std::size_t fixedNodes = 0;
    double envelopeMaxDisplacementMm = 0.0;       ///< of the outer mesh's vertices, mm
    double envelopeMeanDisplacementMm = 0.0;      ///< mm
    std::size_t envelopeVerticesOutsideTets = 0;  ///< extrapolated from the nearest element
};

/// What settleLayer() found.
struct LayerSettlingReport {
    StuffingReport stuffing;
    std::optional<SettlingReport> settling;  ///< unset when FatOptions::settle is off
};

/// @brief {"stuffing" {cells, lattice_nodes, warped_nodes, cut_points, degenerate_dropped,
/// elements, vertices, min/max_dihedral_deg, min_dihedral_at, slivers_below_5_deg,
/// paper_bounds_deg, outside_paper_bounds, inverted, volume_ml, seconds}, "settling"
/// {gravity_mm_s2, young_kpa, poisson, density_kg_m3, iterations, factorisations,
/// cg_iterations, converged, residual_ratio, free_nodes, fixed_nodes, max/mean_node_
/// displacement_mm, min_jacobian, tet_volume_change_percent, envelope_max/mean_displacement_mm,
/// envelope_vertices_outside_tets, seconds}, or {"settled": false} without the settling}.
nlohmann::json toJson(const LayerSettlingReport& report);

/// A stroke as placed on the body (FatStrokesReport::strokes).
struct PlacedStroke {
    openvdb::Vec3d centre{0.0};  ///< on the rest outer surface, mm
    double radiusMm = 0.0;       ///< mm
    double alphaMm = 0.0;        ///< mm
};

/// The stroke set as applied (FatReport::strokes).
struct FatStrokesReport {
    std::string name;
    double baseThicknessMm = 0.0;  ///< as used (FatOptions::baseThicknessMm or the set's), mm
    std::vector<PlacedStroke> strokes;
    std::vector<LayerAnchor> anchors;  ///< centres on the rest outer surface, mm
    nlohmann::json aimsMm;             ///< StrokeSet::aims, as the stroke file gives them
    nlohmann::json sources;            ///< StrokeSet::sources, likewise
};

/// The options of buildFatLayer() as used (FatReport::parameters).
struct FatParameters {
    double skinMm = 0.0;     ///< mm
    double voxelMm = 0.0;    ///< as used (0 in the options = the body's), mm
    double latticeMm = 0.0;  ///< mm
    double alphaLong = 0.0;
    double alphaShort = 0.0;
    Posture posture = Posture::Supine;
};

/// The volumes of the layer, ml, from the level sets' meshes (FatReport::volumesMl).
struct FatVolumes {
    double muscle = 0.0;
    double sculptedEnvelope = 0.0;  ///< the sculpted outer surface, before the settling
    double envelope = 0.0;          ///< the settled one
    double layerSculpted = 0.0;     ///< sculpted envelope - muscle: the preset's target
    double layer = 0.0;             ///< skin + fat = envelope - muscle
    double skin = 0.0;
    double fat = 0.0;
    double firstOrderTarget = 0.0;  ///< the muscle surface's area x the intended thickness
    double changePercent = 0.0;     ///< the settled layer against the sculpted one, %
};

/// Wall time of each phase of buildFatLayer(), s.
struct FatTiming {
    double muscle = 0.0;  ///< the muscle's mesh and wide-band distance
    double sculpt = 0.0;
    double stuffing = 0.0;
    double settling = 0.0;  ///< 0 without the settling
    double skin = 0.0;      ///< the envelope, the skin and the fat
    double report = 0.0;    ///< the volumes and thicknesses
};

/// What buildFatLayer() found (femo fat's report.json, through toJson()).
struct FatReport {
    FatStrokesReport strokes;
    FatParameters parameters;
    LayerSettlingReport layer;  ///< stuffing and settling
    FatVolumes volumesMl;
    /// Skin + fat, from each vertex of the muscle surface to the envelope (closest point), mm,
    /// by region (every entry of kRegions, and "all").
    std::map<std::string, Distribution> thicknessMm;
    MeshReport envelopeMesh;
    FatTiming timingSeconds;
    double seconds = 0.0;  ///< the whole of buildFatLayer(), s
};

/// @brief @a report as femo fat's report.json holds it: {"strokes" {name, base_thickness_mm,
/// strokes [{centre, radius_mm, alpha_mm}], anchors [{centre, radius_mm}], aims_mm, sources},
/// "parameters" {skin_mm, voxel_mm, lattice_mm, alpha_long, alpha_short, posture}, "stuffing",
/// "settling" (as toJson(const LayerSettlingReport&)), "volumes_ml" {muscle,
/// sculpted_envelope, envelope, layer_sculpted, layer, skin, fat, first_order_target,
/// change_percent, note}, "thickness_mm" {region: distribution, note}, "envelope_mesh" {closed,
/// components, vertices, faces}, "timing_seconds", "seconds"}.
nlohmann::json toJson(const FatReport& report);

/// What buildFatLayer() returns.
struct FatResult {
    openvdb::FloatGrid::Ptr muscle;       ///< the input body level set (tissue 1), unchanged
    openvdb::FloatGrid::Ptr envelope;     ///< the settled outer surface (the skin's outside)
    openvdb::FloatGrid::Ptr fat;          ///< "maternal_fat", tissue 2 (region)
    openvdb::FloatGrid::Ptr skin;         ///< "maternal_skin", tissue 3 (region)
    TriangleMesh envelopeMesh;            ///< of `envelope`
    sim::TetMesh tets;                    ///< the stuffed layer at rest
    std::vector<openvdb::Vec3d> settled;  ///< its settled node positions
    std::vector<std::uint8_t> fixed;      ///< its fixed nodes
    FatReport report;
};

/// What settleLayer() returns.
struct LayerSettling {
    sim::TetMesh tets;                    ///< the stuffed layer at rest
    std::vector<openvdb::Vec3d> settled;  ///< its settled node positions
    std::vector<std::uint8_t> fixed;      ///< its fixed nodes
    TriangleMesh outer;                   ///< the outer mesh moved with the tetrahedra
    LayerSettlingReport report;
};

/// @brief Steps 3 and 4 of the file comment: stuff the layer between @a muscle and @a outer
/// (level sets on one transform), settle it under @a gravity (mm/s^2) with the muscle side and
/// @a anchors fixed, and move @a outerMesh (the outer surface, finer than the tetrahedra) with
/// it. options.stuffing, options.fem, options.settle and options.modelName are used.
/// @throw as buildFatLayer()
LayerSettling settleLayer(const openvdb::FloatGrid& muscle, const openvdb::FloatGrid& outer,
                          const TriangleMesh& outerMesh, const std::vector<LayerAnchor>& anchors,
                          const openvdb::Vec3d& gravity, const FatOptions& options,
                          openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Step 5 of the file comment: the skin (@a skin, tissue 3) and fat (@a fat, tissue 2)
/// regions between @a envelope and @a muscle. Returns the envelope eroded by @a skinMm: its
/// values shifted by @a skinMm when the band keeps two voxels inside, which is exact where they
/// are distances to the skin (@a envelope the union of the outer surface's levelSetFromMesh band
/// with the muscle, as buildFatLayer() and the standing posture make it); else rebuilt.
/// @throw femo::InvalidInput (parameter "skinMm") if @a skinMm is not positive
openvdb::FloatGrid::Ptr skinAndFat(const openvdb::FloatGrid& envelope,
                                   const openvdb::FloatGrid& muscle, double skinMm,
                                   openvdb::FloatGrid::Ptr& skin, openvdb::FloatGrid::Ptr& fat);

/// @brief Sculpt, mesh, settle and skin the fat layer of a body (see the file comment).
/// @param body the body's level set (tissue 1: the muscle layer), LPS mm, uniform voxels
/// @param landmarks the maternal landmarks (femoral heads, L3/L4 disc), for the stroke centres
/// and the region breakdown
/// @throw femo::InvalidInput naming the option (a parameter) or the stroke (the stroke set's file):
/// a negative thickness, a skin that is not positive, a stroke centre off the body by more
/// than its radius or a ray that never leaves it, a missing landmark, anchors that leave no
/// free region; femo::SolverError from the settling; femo::Interrupted
FatResult buildFatLayer(const openvdb::FloatGrid& body, const io::Landmarks& landmarks,
                        const StrokeSet& strokes, const FatOptions& options = {},
                        openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::fat
