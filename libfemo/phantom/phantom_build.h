/// @file phantom_build.h
/// @brief Internal to libfemo/phantom: what the steps of buildPhantom() share. buildPhantom()
/// (phantom.cpp) validates the options, builds the uterofetal unit of the modality
/// (buildMriUnit() in phantom_mri.cpp for 24-40 weeks, buildUsUnit() in phantom_us.cpp for the
/// first trimester), then lays the acquisition over it (acquisition.cpp).
#pragma once

#include <algorithm>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "libfemo/core/random.h"
#include "libfemo/core/tissue.h"
#include "libfemo/phantom/growth.h"
#include "libfemo/phantom/phantom.h"

namespace femo::phantom::detail {

using nlohmann::json;

/// @brief The seeded biometry draws of a phantom: chart z-scores, normal with SD @a sd and
/// clamped to +/-1.2 (about the 12th-88th percentiles), in the order the builders ask for them.
class ZScoreDraws {
  public:
    ZScoreDraws(std::uint64_t seed, double sd) : rng_(seed), sd_(sd) {}
    /// The next z-score.
    double next() { return std::clamp(rng_.normal() * sd_, -1.2, 1.2); }

  private:
    Rng rng_;
    double sd_;
};

/// @brief The chart value at z-score @a z, with asymmetric bands: the median plus z times the
/// distance from the median to the 95th (z >= 0) or 5th (z < 0) percentile over 1.6449, the
/// standard normal quantile of 0.95.
double atZ(const growth::ChartValue& chart, double z);

/// @brief A measurement beside its chart for the report: value, median, 5th / 95th
/// percentiles, whether the value is within them, and the chart's @a source.
json chartJson(double value, const growth::ChartValue& chart, const char* source);

/// @brief Points on the zero set of @a shape about @a h apart: the grid points of spacing
/// @a h within h/2 of the surface, each moved onto it by up to three Newton steps along the
/// central-difference gradient (for containment fits).
std::vector<Vec3d> surfacePoints(const Shape& shape, double h);

/// @brief The rotation from the fetal frame (x fetal left, y dorsal, z cranial) to the uterus
/// frame (x maternal left, y posterior, z the long axis) for a presentation: cephalic and
/// breech with the back to the mother's left-anterior (30 degrees from left), transverse with
/// the head to the mother's left and the back anterior.
Mat3d presentationRotation(Presentation presentation);

/// The direction (uterus frame) of the wall the placenta sits on.
Vec3d placentaDirection(PlacentaSite site);

/// @brief Append tissue @a id with @a shape to @a phantom, its name and priority from @a table.
/// @throw femo::InvalidInput naming the table when it lacks the id
void addTissue(Phantom& phantom, const TissueTable& table, int id, ShapePtr shape);

/// Density of tissue @a id in g/ml (1 when the table lacks it).
double tissueDensity(const TissueTable& table, int id);

/// @brief The report's name of fetus @a index (0-based): "fetus1", "fetus2".
inline const char* fetusKey(int index) {
    return index == 0 ? "fetus1" : "fetus2";
}
/// The landmark-name prefix of fetus @a index: none for the first, "fetus2_" for the second.
inline const char* fetusLandmarkPrefix(int index) {
    return index == 0 ? "" : "fetus2_";
}
/// The tissue id of the body of fetus @a index (20, 40).
inline int fetalBodyId(int index) {
    return tissue::kFetalBody + index * tissue::kSecondFetusOffset;
}

/// @brief The maternal pelvis landmarks (world LPS mm; origin between the femoral heads): the
/// femoral-head centres 170 mm apart, the L3/L4 disc 140 mm above and 35 mm behind them.
struct MaternalPelvis {
    Vec3d femoralHeadLeft{85.0, 0.0, 0.0};
    Vec3d femoralHeadRight{-85.0, 0.0, 0.0};
    Vec3d l3l4Disc{0.0, 35.0, 140.0};
};

/// @brief Build the second/third-trimester (MRI, 24-40 weeks) uterofetal unit into @a phantom:
/// fetuses, uterus, placentas, cords, the maternal body and bladder, their landmarks and the
/// report's "biometry", "uterus", "volumes_ml" and "cord".
/// @param draws the phantom's biometry draws (this step's come first)
/// @return the world region the field of view must cover (before the margin is added)
BBoxd buildMriUnit(const PhantomOptions& options, const TissueTable& table,
                   const MaternalPelvis& pelvis, ZScoreDraws& draws, Phantom& phantom,
                   json& report);

/// @brief Build the first-trimester (3-D ultrasound, 6-13 weeks) unit into @a phantom: the
/// gestational sac with trophoblast, decidua and myometrium, the placenta, one amnion and
/// embryo (with its cord) per fetus, the yolk sac, their landmarks and the report's
/// "biometry", "gestational_sac" and "uterus".
/// @return the world region the field of view must cover
BBoxd buildUsUnit(const PhantomOptions& options, const TissueTable& table, ZScoreDraws& draws,
                  Phantom& phantom, json& report);

/// The acquisition laid over a phantom.
struct Acquisition {
    ImageGeometry geometry;  ///< the label map's geometry
    ShapePtr fieldOfView;    ///< its extent as an oriented box (voxel faces, not centres)
};

/// @brief The acquisition covering @a region: the modality's default spacing where
/// options.spacingMm is 0, slices tilted by the oblique angles, and the smallest image in that
/// orientation whose voxel centres span the region.
Acquisition acquisitionGeometry(const PhantomOptions& options, const BBoxd& region);

/// The report's "geometry" entry of @a geometry.
json geometryJson(const ImageGeometry& geometry);

}  // namespace femo::phantom::detail
