#include "libfemo/fat/strokes.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "libfemo/core/error.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/json_io.h"

namespace femo::fat {

std::string Centre::describe() const {
    if (point) return "point";
    return "landmark " + landmark;
}

namespace {

[[noreturn]] void bad(const std::string& file, const std::string& key, const std::string& why) {
    throw InvalidInput(Subject::file(file), key + ": " + why);
}

double number(const nlohmann::json& j, const std::string& file, const std::string& key) {
    if (!j.is_number()) bad(file, key, "must be a number");
    const double v = j.get<double>();
    if (!std::isfinite(v)) bad(file, key, "must be finite");
    return v;
}

openvdb::Vec3d vec3(const nlohmann::json& j, const std::string& file, const std::string& key) {
    return io::vec3FromJson(j, file, key);
}

/// The centre keys of a stroke or anchor object (the others are the caller's).
Centre centreOf(const nlohmann::json& j, const std::string& file, const std::string& where) {
    Centre c;
    if (j.contains("point")) c.point = vec3(j["point"], file, where + ".point");
    if (j.contains("landmark")) {
        if (!j["landmark"].is_string()) bad(file, where + ".landmark", "must be a string");
        c.landmark = j["landmark"].get<std::string>();
    }
    if (c.point.has_value() == !c.landmark.empty())
        bad(file, where, "give exactly one of \"point\" and \"landmark\"");
    if (j.contains("offset_mm")) c.offsetMm = vec3(j["offset_mm"], file, where + ".offset_mm");
    if (j.contains("toward")) {
        const openvdb::Vec3d d = vec3(j["toward"], file, where + ".toward");
        if (!(d.length() > 0.0)) bad(file, where + ".toward", "must not be zero");
        c.toward = d / d.length();
    }
    if (j.contains("hit")) {
        if (!j["hit"].is_string() || (j["hit"] != "first" && j["hit"] != "last"))
            bad(file, where + ".hit", "must be \"first\" or \"last\"");
        c.lastHit = j["hit"] == "last";
    }
    return c;
}

}  // namespace

StrokeSet strokesFromJson(const nlohmann::json& j, const std::string& file) {
    io::requireKnownKeys(j,
                         {"name", "description", "base_thickness_mm", "aims_mm", "sources",
                          "strokes", "anchors", "note"},
                         file, "");
    StrokeSet s;
    if (j.contains("name")) {
        if (!j["name"].is_string()) bad(file, "name", "must be a string");
        s.name = j["name"].get<std::string>();
    }
    if (j.contains("description")) {
        if (!j["description"].is_string()) bad(file, "description", "must be a string");
        s.description = j["description"].get<std::string>();
    }
    if (j.contains("base_thickness_mm")) {
        s.baseThicknessMm = number(j["base_thickness_mm"], file, "base_thickness_mm");
        if (s.baseThicknessMm < 0.0) bad(file, "base_thickness_mm", "must not be negative");
    }
    if (j.contains("aims_mm")) s.aims = j["aims_mm"];
    if (j.contains("sources")) s.sources = j["sources"];
    const std::vector<std::string> centreKeys = {"point", "landmark", "offset_mm", "toward", "hit"};
    if (j.contains("strokes")) {
        if (!j["strokes"].is_array()) bad(file, "strokes", "must be an array");
        for (std::size_t i = 0; i < j["strokes"].size(); ++i) {
            const auto& e = j["strokes"][i];
            const std::string where = "strokes[" + std::to_string(i) + "]";
            auto keys = centreKeys;
            keys.insert(keys.end(), {"radius_mm", "alpha_mm", "note"});
            io::requireKnownKeys(e, keys, file, where);
            Stroke st;
            st.centre = centreOf(e, file, where);
            if (!e.contains("radius_mm")) bad(file, where + ".radius_mm", "is required");
            if (!e.contains("alpha_mm")) bad(file, where + ".alpha_mm", "is required");
            st.radiusMm = number(e["radius_mm"], file, where + ".radius_mm");
            st.alphaMm = number(e["alpha_mm"], file, where + ".alpha_mm");
            if (!(st.radiusMm > 0.0)) bad(file, where + ".radius_mm", "must be positive");
            s.strokes.push_back(st);
        }
    }
    if (j.contains("anchors")) {
        if (!j["anchors"].is_array()) bad(file, "anchors", "must be an array");
        for (std::size_t i = 0; i < j["anchors"].size(); ++i) {
            const auto& e = j["anchors"][i];
            const std::string where = "anchors[" + std::to_string(i) + "]";
            auto keys = centreKeys;
            keys.insert(keys.end(), {"radius_mm", "note"});
            io::requireKnownKeys(e, keys, file, where);
            Anchor a;
            a.centre = centreOf(e, file, where);
            if (!e.contains("radius_mm")) bad(file, where + ".radius_mm", "is required");
            a.radiusMm = number(e["radius_mm"], file, where + ".radius_mm");
            if (!(a.radiusMm > 0.0)) bad(file, where + ".radius_mm", "must be positive");
            s.anchors.push_back(a);
        }
    }
    return s;
}

StrokeSet readStrokes(const std::string& path) {
    StrokeSet s =
        io::readJsonWith(path, [&](const nlohmann::json& j) { return strokesFromJson(j, path); });
    if (s.name.empty()) s.name = std::filesystem::path(path).stem().string();
    return s;
}

std::vector<std::string> fatPresetNames() {
    return TissueTable::dataNames("fat_presets", "average.json");
}

StrokeSet readFatPreset(const std::string& name) {
    StrokeSet s =
        readStrokes(TissueTable::dataPreset("fat_presets", "average.json", name, "fat preset"));
    s.name = name;
    return s;
}

}  // namespace femo::fat
