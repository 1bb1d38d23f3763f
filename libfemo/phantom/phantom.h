/// @file phantom.h
/// @brief Growth-chart-driven uterofetal-unit phantoms with analytic ground truth.
///
/// A phantom is a set of tissues, each an implicit shape with an exact (or near-exact) signed
/// distance, sized from public growth charts by gestational age (growth.h), with the
/// articulated fetus of fetus_shape.h. From it:
///  - sampleLabels() gives the label map an MRI (SSFP, 1 x 1 x 4 mm, optionally oblique) or a
///    3-D ultrasound (0.6 mm) acquisition would be segmented into: each voxel centre takes the
///    highest-priority tissue whose distance is negative;
///  - truthLevelSets() gives each tissue's true level set (the labelled region of the tissue:
///    its shape minus the higher-priority shapes, clipped to the field of view) on a fine
///    isotropic grid, evaluated from the analytic distance in a narrow band only;
///  - applyRealism() degrades the label map like a real segmentation (boundary noise, outlier
///    islands, holes, a missing slab), deterministically from the seed.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/core/tissue.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/shape/implicit.h"

namespace femo::phantom {

using shape::BBoxd;
using shape::Mat3d;
using shape::Shape;
using shape::ShapePtr;
using shape::Vec3d;

enum class Modality { Mri, Us };
enum class Presentation { Cephalic, Breech, Transverse };
enum class PlacentaSite { Anterior, Posterior, Fundal, Left, Right };
enum class BladderState { Empty, Full };

/// @brief Parse "mri"/"us", "cephalic"/"breech"/"transverse", ... (case-sensitive, the CLI's
/// spelling). @throw femo::InvalidInput naming the PhantomOptions field ("modality", ...) and
/// the accepted values
Modality parseModality(const std::string& s);
Presentation parsePresentation(const std::string& s);
PlacentaSite parsePlacentaSite(const std::string& s);
BladderState parseBladderState(const std::string& s);
std::string toString(Modality m);
std::string toString(Presentation p);
std::string toString(PlacentaSite p);
std::string toString(BladderState b);

/// Segmentation-realism degradations (all off by default).
struct RealismOptions {
    double boundaryNoise = 0.0;  ///< probability that a boundary voxel takes a neighbour's label
    int islands = 0;             ///< isolated outlier islands (small blobs of a wrong label)
    int holes = 0;               ///< small holes (blobs set to the enclosing tissue's label)
    int missingSlab = 0;         ///< slices (along the slice axis) emptied through the uterus
    bool any() const { return boundaryNoise > 0.0 || islands > 0 || holes > 0 || missingSlab > 0; }
};

/// Options of a phantom (defaults: a 30-week cephalic singleton MRI).
struct PhantomOptions {
    double gaWeeks = 30.0;              ///< gestational (menstrual) age, weeks
    Modality modality = Modality::Mri;  ///< MRI: 24-40 weeks; US: 6-13 weeks
    Presentation presentation = Presentation::Cephalic;
    PlacentaSite placenta = PlacentaSite::Anterior;
    BladderState maternalBladder = BladderState::Empty;
    bool twins = false;      ///< two fetuses, each in its own sac
    std::uint64_t seed = 1;  ///< all random draws derive from it
    double variation = 0.5;  ///< SD (in chart z-scores) of the seeded biometry draws, |z|<=1.2
    openvdb::Vec3d spacingMm{0.0, 0.0, 0.0};  ///< 0 = modality default (1x1x4, 0.6 iso)
    double obliqueXDeg = 0.0;      ///< tilt of the slice direction about the left-right axis
    double obliqueYDeg = 0.0;      ///< tilt of the slice direction about the antero-posterior axis
    double fovMarginMm = 25.0;     ///< margin of the field of view around the uterus / landmarks
    double truthVoxelMm = 0.25;    ///< finest truth voxel
    double truthMaxVoxelMm = 1.0;  ///< coarsest truth voxel allowed
    std::int64_t truthMaxBandVoxels = 8'000'000;  ///< per tissue; the voxel doubles until met
    float truthHalfWidthVoxels = 3.0f;            ///< narrow band half width (>= 3)
    std::vector<int> truthIds;                    ///< tissues to compute truth for; empty = all
    RealismOptions realism;
};

/// One tissue of a phantom: the label, its priority, and its implicit shape.
struct TissueShape {
    int id = 0;
    std::string name;
    int priority = 0;
    ShapePtr shape;
};

/// A built phantom.
struct Phantom {
    PhantomOptions options;
    std::vector<TissueShape> tissues;  ///< sorted by priority, highest first
    ImageGeometry geometry;            ///< the acquisition (label map) geometry, LPS mm
    ShapePtr fieldOfView;              ///< the image extent as an oriented box
    io::Landmarks landmarks;           ///< maternal + fetal (twins: "fetus2_" prefix)
    nlohmann::json report;             ///< parameters, biometry vs charts, targets
    /// @brief Label at a world point (0 outside every tissue).
    int labelAt(const openvdb::Vec3d& p) const;
    /// @brief Label at @a p ignoring tissue @a excludedId.
    int labelAtExcluding(const openvdb::Vec3d& p, int excludedId) const;
    /// The tissue with this id, or null.
    const TissueShape* tissue(int id) const;
};

/// @brief Build the phantom's geometry from the growth charts.
/// @throw femo::InvalidInput naming the PhantomOptions field (a Subject::parameter, e.g. "gaWeeks",
/// "realism.boundaryNoise") if the GA is outside the modality's range (MRI 24-40, US 6-13
/// weeks) or an option is out of range; naming the table if it lacks one of the phantom's ids
/// (core/tissue.h's femo::tissue constants).
Phantom buildPhantom(const PhantomOptions& options, const TissueTable& table);

/// @brief Sample the label map over the phantom's geometry (Int32Grid "labels", background 0,
/// the image transform, femo:image_size metadata). Blocks of 8^3 voxels are culled with the
/// shapes' Lipschitz bounds; TBB-parallel; deterministic.
openvdb::Int32Grid::Ptr sampleLabels(const Phantom& phantom,
                                     openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Degrade @a labels in place as requested by phantom.options.realism (deterministic in
/// the seed). @return what was changed (counts per degradation) for the report.
nlohmann::json applyRealism(openvdb::Int32Grid& labels, const Phantom& phantom);

/// Information about one truth grid.
struct TruthInfo {
    int id = 0;
    std::string name;
    double voxelMm = 0.0;
    double volumeMl = 0.0;
    std::int64_t activeVoxels = 0;
    bool clippedByFov = false;
};

/// @brief The true level set of each tissue present in the field of view: FloatGrid
/// GRID_LEVEL_SET named after the tissue, negative inside, on an isotropic transform, with
/// femo:tissue_id / femo:priority. The voxel starts at options.truthVoxelMm and doubles (up to
/// truthMaxVoxelMm) while the narrow band would exceed truthMaxBandVoxels.
/// @param info if non-null, receives one entry per grid
openvdb::GridPtrVec truthLevelSets(const Phantom& phantom, std::vector<TruthInfo>* info = nullptr,
                                   openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::phantom
