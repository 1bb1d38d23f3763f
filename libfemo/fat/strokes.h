/// @file strokes.h
/// @brief The sculpting of the fat layer from files (section V.B of Bibin et al., IEEE TBME
/// 2010, where it was done with a mouse in SOFA): a base thickness, strokes that grow or thin
/// the layer under a Wendland profile, and anchors where it cannot grow. Presets are stroke
/// files shipped in libfemo/data/fat_presets/.
///
/// Stroke file (JSON; unknown keys are errors):
///     {"name": "average", "description": "...", "base_thickness_mm": 8,
///      "aims_mm": {"abdomen": 13, ...}, "sources": ["..."],
///      "strokes": [{"landmark": "l3_l4_disc", "offset_mm": [0, 0, 0], "toward": [0, -1, 0],
///                   "hit": "first", "radius_mm": 180, "alpha_mm": 5}, {"point": [x, y, z], ...}],
///      "anchors": [{"landmark": ..., "toward": ..., "radius_mm": 30}]}
/// A centre is a point (LPS mm, projected onto the surface: it must lie within its radius of
/// it), or a landmark of the model plus an offset, cast along "toward" to the surface (the
/// first or the last crossing out of the body: "last" reaches an arm beside the trunk), or
/// projected when "toward" is absent.
#pragma once

#include <openvdb/openvdb.h>

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "libfemo/io/landmarks.h"

namespace femo::fat {

/// Where a stroke or anchor sits.
struct Centre {
    std::optional<openvdb::Vec3d> point;   ///< a world point, or
    std::string landmark;                  ///< a landmark of the model
    openvdb::Vec3d offsetMm{0.0};          ///< added to the landmark
    std::optional<openvdb::Vec3d> toward;  ///< cast along this direction to the surface
    bool lastHit = false;                  ///< the last crossing out of the body, not the first
    std::string describe() const;          ///< for errors: "stroke 2 (landmark l3_l4_disc)"
};

/// A stroke: every outer vertex q moves by alpha w(|q - p| / r) along its normal.
struct Stroke {
    Centre centre;
    double radiusMm = 100.0;  ///< support r (> 0)
    double alphaMm = 0.0;     ///< displacement at the centre (negative thins)
};

/// An anchor: within its radius the strokes do not move the surface and the settling holds the
/// layer (skin and muscle stay attached); it fades in over the next half radius.
struct Anchor {
    Centre centre;
    double radiusMm = 30.0;
};

/// A stroke file.
struct StrokeSet {
    std::string name;
    std::string description;
    double baseThicknessMm = 8.0;  ///< the offset of the muscle surface, mm (>= 0)
    std::vector<Stroke> strokes;
    std::vector<Anchor> anchors;
    nlohmann::json aims;     ///< the thicknesses the preset aims at (reported, not used)
    nlohmann::json sources;  ///< their citations
};

/// @brief Parse a stroke file.
/// @throw femo::IoError if unreadable or not JSON; femo::InvalidInput (subject: the file @a path)
/// naming the key for an unknown key, a wrong type, a radius that is not positive or a negative
/// base thickness
StrokeSet readStrokes(const std::string& path);
/// @brief The same from parsed JSON; @a name is used in errors.
StrokeSet strokesFromJson(const nlohmann::json& j, const std::string& name);

/// The shipped presets' names (libfemo/data/fat_presets/*.json), sorted.
std::vector<std::string> fatPresetNames();
/// @brief A shipped preset.
/// @throw femo::InvalidInput (subject: the object @a name) for an unknown preset, listing the
/// presets
StrokeSet readFatPreset(const std::string& name);

}  // namespace femo::fat
