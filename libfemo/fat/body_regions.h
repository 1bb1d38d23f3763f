/// @file body_regions.h
/// @brief The body regions the fat report is broken down by (abdomen, back, hips, thighs, arms,
/// chest), from the maternal landmarks and the body's height, and thickness statistics.
///
/// Heights are fractions of the stature H above the soles from Drillis & Contini's segment
/// proportions as tabulated by Winter ("Biomechanics and Motor Control of Human Movement", 4th
/// ed., 2009, fig. 4.1): shoulder 0.818 H, chest (nipple) 0.720 H, knee 0.285 H. With z_f the
/// femoral heads' height, z_3 the L3/L4 disc's, x_m the femoral-head midpoint's x, w = 1.8 x half
/// the inter-femoral-head distance (the trunk half width of femo insert) and y_3 the disc's y
/// (LPS: y < y_3 is anterior of the spine):
///   other: above the shoulders, below the knees;   arms: |x - x_m| > w above z_3;
///   thighs: below z_f - 80 mm;   between that and z_3: abdomen if anterior and
///   |x - x_m| < 0.6 w, hips otherwise (the lateral hips and the buttocks);
///   z_3 to the chest height: abdomen anterior, back posterior; chest height to the shoulders:
///   chest anterior, back posterior.
#pragma once

#include <openvdb/openvdb.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/io/landmarks.h"

namespace femo::fat {

/// The regions, in report order.
inline const std::vector<std::string> kRegions = {"abdomen", "back",  "hips", "thighs",
                                                  "arms",    "chest", "other"};

/// What the classification needs.
struct BodyFrame {
    openvdb::Vec3d femoralLeft, femoralRight, l3l4;
    double soleZ = 0.0;    ///< lowest z of the body, mm
    double stature = 0.0;  ///< its height, mm
};

/// @brief The frame of a body with the maternal landmarks and the z-range [@a soleZ, @a topZ].
/// @throw femo::InvalidInput (subject: the file @a name) if a landmark is missing or the range is
/// empty
BodyFrame bodyFrame(const io::Landmarks& landmarks, double soleZ, double topZ,
                    const std::string& name);

/// The region (an entry of kRegions) of the point @a p.
const std::string& bodyRegion(const openvdb::Vec3d& p, const BodyFrame& frame);

/// The spread of a set of values (thicknesses, mm).
struct Distribution {
    std::size_t count = 0;
    double min = 0.0, median = 0.0, p95 = 0.0, max = 0.0;  ///< 0 when count is 0
};

/// @brief The distribution of @a values (percentiles linearly interpolated between ranks).
Distribution distribution(std::vector<double> values);

/// @brief {count, min, median, p95, max}; {count: 0} when empty.
nlohmann::json toJson(const Distribution& distribution);

}  // namespace femo::fat
