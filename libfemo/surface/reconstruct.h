/// @file reconstruct.h
/// @brief Section IV of the method, per label: boundary samples -> PCA normals -> projection
/// smoothing -> plane-fit outlier removal -> PSS level set -> closed mesh (or screened Poisson
/// for samplings with holes, or the naive marching cubes baseline).
///
/// Nesting rule (neighbouring tissues stay consistent). A tissue's surface encloses the tissue
/// and every tissue nested in it, so that priority rasterization ("inner wins") rebuilds the
/// label map: label U is nested in label T when T has a lower priority than U and at least
/// half of U's boundary faces that do not touch U's own nested labels touch T or labels nested
/// in T (e.g. the fetal brain in the fetal body, the fetus in the amniotic fluid). The surface
/// of T is reconstructed from the mask of T and everything nested in it; the level set of a
/// nested U is then clamped by CSG intersection with its parent's, phi_U = max(phi_U, phi_T),
/// so U's smooth surface never leaves T's.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <map>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/core/tissue.h"
#include "libfemo/surface/filtering.h"
#include "libfemo/surface/poisson.h"
#include "libfemo/surface/pss.h"
#include "libfemo/surface/sampling.h"

namespace femo::surface {

/// How a label's surface is made.
enum class Method {
    Pss,      ///< the point-set surface (hermite = 0 simple, 1 Hermite, in between interpolates)
    Poisson,  ///< screened Poisson on the filtered samples
    Naive     ///< marching cubes on the binary mask (the baseline)
};

/// Options of a label's reconstruction (section IV of the method), whichever the method.
struct ReconstructOptions {
    Method method = Method::Pss;  ///< reconstruction method
    int neighbours = 80;          ///< k of the PCA normals and the plane fits, 50-120
    float supportMm = 0.f;        ///< Wendland support h; 0 = the larger of supportFactor x largest
                                  ///< spacing and minSupportFactor x smallest spacing
    /// h = supportFactor x largest label-map spacing when h = 0: 7 mm at 1 x 1 x 4 mm, so that
    /// each kernel reaches about two slices; the best trade-off between the analytic shapes and
    /// the phantom's small organs in bench_surface / bench_surface_phantom (see
    /// docs/performance.md).
    float supportFactor = 1.75f;
    /// h is at least minSupportFactor x the smallest spacing: on an isotropic (US) map 1.75
    /// spacings hold too few samples for a stable fit (see docs/performance.md).
    float minSupportFactor = 2.5f;
    /// The MLS surface: lambda (hermite), projection steps and tolerance, domain test and
    /// normal-compatible neighbourhoods, used by the smoothing of every method's samples and by
    /// the PSS level set. Its @c support is not read: the support is resolved from @c supportMm
    /// or the spacing rule above.
    PssParameters pss;
    float voxelMm = 0.5f;           ///< output level-set voxel size
    float halfWidthVoxels = 3.f;    ///< output narrow band, voxels (>= 3)
    bool confidenceWeights = true;  ///< weight samples by area / spacing^2 (see sampling.h)
    bool mergeSmallFaces = true;    ///< merge faces smaller than the largest (see sampling.h)
    bool smooth = true;             ///< project the samples on the PSS before meshing
    bool removeOutliers = true;     ///< plane-fit outlier removal (3 passes)
    OutlierOptions outliers;        ///< its bounds; k is taken from @c neighbours
    bool autoPoisson = true;        ///< fall back to Poisson when the PSS band has holes
    PoissonOptions poisson;         ///< Poisson options (output voxel taken from @c voxelMm)
    /// Clamp a nested label's level set by its parent's (CSG intersection), so that a nested
    /// organ's surface never leaves its parent's; on the 30 WG phantom every volume stays within
    /// 0.3 ml of the unclamped one and every surface closed.
    bool clampToParent = true;
};

/// @brief Check @a options before a reconstruction (reconstructLabels() and filterSamples() do).
/// @throw femo::InvalidInput whose Subject::parameter names the offending field ("voxelMm",
/// "neighbours", "supportMm", "supportFactor", "minSupportFactor", "pss.hermite", "pss.maxSteps")
void validate(const ReconstructOptions& options);

/// What one label's reconstruction did (the report.json entry, less file names).
struct SurfaceReport {
    int label = 0;
    std::vector<int> members;  ///< labels of the mask (the label and those nested in it)
    int parent = 0;            ///< label it is nested in (0: none)
    std::string method;        ///< method actually used
    std::string note;          ///< why Poisson was chosen, the border closure, ...
    std::size_t maskVoxels = 0;
    double maskVolumeMl = 0.0;          ///< volume of the mask's voxels
    std::size_t boundaryFaces = 0;      ///< boundary faces of the mask
    std::size_t samples = 0;            ///< samples made of them (small faces merged)
    std::size_t outliersRemoved = 0;    ///< plane-fit outliers removed
    std::size_t outsideDomain = 0;      ///< samples dropped by the domain test while smoothing
    double meanIterations = 0.0;        ///< mean MLS projection steps of the smoothing
    int maxIterations = 0;              ///< most MLS projection steps of one sample
    double supportMm = 0.0;             ///< Wendland support used
    std::size_t evaluations = 0;        ///< exact evaluations of f on the band
    std::size_t componentsRemoved = 0;  ///< level-set components holding no mask voxel
    bool touchesBorder = false;         ///< the label reaches the image border
    bool clamped = false;               ///< level set clamped by the parent's (nesting rule)
    double seconds = 0.0;
    std::vector<std::pair<std::string, double>> stageSeconds;  ///< wall time of each stage
};

/// The filtered oriented samples of a mask and the points the PSS band needs.
struct FilteredSamples {
    PointSamples samples;                       ///< smoothed, outliers removed, PCA normals
    PssParameters parameters;                   ///< the PSS of those samples (support resolved)
    std::vector<openvdb::Vec3d> faceCentres;    ///< raw boundary face centres (the band's seeds)
    std::vector<openvdb::Vec3d> insidePoints;   ///< centres of the voxels behind those faces
    std::vector<openvdb::Vec3d> outsidePoints;  ///< centres of the voxels across them
};

/// @brief Section IV steps 1-3 on one mask (active = inside): boundary samples, removal of
/// sample islands smaller than k, PCA normals, MLS projection smoothing, plane-fit outlier
/// removal (each switchable in @a options), timed into @a report. The PSS method and any peer
/// run on the same samples through this one function.
/// @throw femo::InvalidInput (fewer samples than k + 1 at any step; bad options, naming the
///        field, see validate()); femo::Interrupted
FilteredSamples filterSamples(const openvdb::BoolGrid& mask, const ReconstructOptions& options,
                              SurfaceReport* report = nullptr,
                              openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Level set of one mask (active = inside; any transform) and what was done.
/// @throw femo::InvalidInput (empty mask, fewer samples than k + 1; bad options, naming the
///        field, see validate()); femo::SolverError; femo::Interrupted
openvdb::FloatGrid::Ptr reconstructMask(const openvdb::BoolGrid& mask,
                                        const ReconstructOptions& options, SurfaceReport* report,
                                        openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Label -> the label it is nested in (see the nesting rule above); labels nested in
/// nothing are absent. Priorities from @a table.
std::map<int, int> nestingParents(const openvdb::Int32Grid& labels, const TissueTable& table);

/// @brief Smooth level set of one label of a label map (the label alone, no nesting), named
/// "label_<id>". Non-template entry point of reconstruct().
openvdb::FloatGrid::Ptr reconstructLabel(const openvdb::Int32Grid& labels, int label,
                                         const ReconstructOptions& options, SurfaceReport* report,
                                         openvdb::util::NullInterrupter* interrupter);

/// @brief Smooth level set of one label of a label map.
/// @param labels label map (Int32Grid, the image's transform)
/// @param label the label value
/// @param options see ReconstructOptions
/// @param interrupter OpenVDB-style interrupter (derived from util::NullInterrupter), may be null
/// @throw femo::InvalidInput if the label is absent, has a single voxel, or has fewer boundary
/// samples than k + 1, or naming the field of bad @a options (see validate())
template <typename InterrupterT = openvdb::util::NullInterrupter>
openvdb::FloatGrid::Ptr reconstruct(const openvdb::Int32Grid& labels, int label,
                                    const ReconstructOptions& options = {},
                                    InterrupterT* interrupter = nullptr) {
    static_assert(std::is_base_of_v<openvdb::util::NullInterrupter, InterrupterT>,
                  "the interrupter must derive from openvdb::util::NullInterrupter");
    return reconstructLabel(labels, label, options, nullptr, interrupter);
}

/// One tissue's result of reconstructLabels().
struct LabelSurface {
    int label = 0;
    openvdb::FloatGrid::Ptr levelSet;  ///< named after the tissue, femo metadata stamped
    TriangleMesh mesh;                 ///< closed, outward, world mm
    MeshReport meshReport;
    SurfaceReport report;
    std::string error;  ///< non-empty: the label was skipped, and why
};

/// @brief Every label of @a ids (all labels if empty), parents before the labels nested in
/// them, nesting rule applied. A label that cannot be reconstructed (single voxel, too few
/// samples) is returned with @c error set; it does not stop the others.
/// @throw femo::InvalidInput if a requested label is absent, or naming the field of bad
/// @a options (see validate()); femo::Interrupted
std::vector<LabelSurface> reconstructLabels(const openvdb::Int32Grid& labels, std::vector<int> ids,
                                            const TissueTable& table,
                                            const ReconstructOptions& options = {},
                                            openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::surface
