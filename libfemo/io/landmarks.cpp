#include "landmarks.h"

#include <cmath>

#include "atomic_file.h"
#include "json_io.h"
#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"

namespace femo::io {
namespace {

openvdb::Vec3d parsePoint(const std::string& path, const std::string& name,
                          const nlohmann::json& v) {
    return vec3FromJson(v, path, "landmark '" + name + "'");
}

/// 3D Slicer markups: {"markups": [{"type": "Fiducial", "coordinateSystem": "LPS"|"RAS",
/// "coordinateUnits": "mm", "controlPoints": [{"label": "...", "position": [x, y, z]}]}]}.
Landmarks readSlicerMarkups(const std::string& path, const nlohmann::json& doc) {
    Landmarks lm;
    if (!doc["markups"].is_array())
        throw IoError(Subject::file(path), "Slicer markups: \"markups\" is not an array");
    for (const auto& markup : doc["markups"]) {
        const std::string system = markup.value("coordinateSystem", std::string("LPS"));
        if (system != "LPS" && system != "RAS")
            throw IoError(Subject::file(path),
                          "Slicer markups: unknown coordinateSystem " + system);
        const std::string units = markup.value("coordinateUnits", std::string("mm"));
        if (units != "mm")
            throw IoError(Subject::file(path),
                          "Slicer markups: coordinateUnits " + units + " (only mm)");
        if (!markup.contains("controlPoints")) continue;
        int unnamed = 0;
        for (const auto& cp : markup["controlPoints"]) {
            std::string label = cp.value("label", std::string());
            if (label.empty()) label = "F-" + std::to_string(++unnamed);
            if (!cp.contains("position")) continue;  // undefined points have no position
            openvdb::Vec3d p = parsePoint(path, label, cp["position"]);
            if (system == "RAS") p = openvdb::Vec3d(-p[0], -p[1], p[2]);
            lm.points[label] = p;
        }
    }
    return lm;
}

Landmarks readLandmarksJson(const std::string& path, const nlohmann::json& doc,
                            const Frame* frameOverride) {
    if (!doc.is_object()) throw IoError(Subject::file(path), "landmarks: expected a JSON object");
    Landmarks lm;
    if (doc.contains("markups")) {
        lm = readSlicerMarkups(path, doc);
    } else {
        if (!doc.contains("landmarks") || !doc["landmarks"].is_object()) {
            throw IoError(Subject::file(path), "landmarks: no \"landmarks\" object");
        }
        Frame frame;
        try {
            if (frameOverride)
                frame = *frameOverride;
            else if (doc.contains("frame"))
                frame = Frame::fromJson(doc["frame"]);
        } catch (const Error& e) {
            throw IoError(Subject::file(path), e.reason());
        }
        for (const auto& [name, v] : doc["landmarks"].items()) {
            lm.points[name] = frame.toLps(parsePoint(path, name, v));
        }
    }
    if (lm.points.empty()) throw IoError(Subject::file(path), "no landmarks in the file");
    return lm;
}

}  // namespace

const openvdb::Vec3d& Landmarks::at(const std::string& name) const {
    auto it = points.find(name);
    if (it == points.end())
        throw InvalidInput(Subject::none(), "landmark '" + name + "' is missing");
    return it->second;
}

Landmarks readLandmarks(const std::string& path, const Frame* frameOverride) {
    return readJsonWith(path, [&](const nlohmann::json& doc) {
        return readLandmarksJson(path, doc, frameOverride);
    });
}

void writeLandmarks(const std::string& path, const Landmarks& landmarks,
                    const nlohmann::json& extra) {
    nlohmann::json doc = nlohmann::json::object();
    doc["frame"] = {
        {"name", "LPS"}, {"units", "mm"}, {"left", "+x"}, {"posterior", "+y"}, {"up", "+z"}};
    nlohmann::json pts = nlohmann::json::object();
    for (const auto& [name, p] : landmarks.points) pts[name] = {p[0], p[1], p[2]};
    doc["landmarks"] = pts;
    for (const auto& [k, v] : extra.items()) doc[k] = v;
    doc["generator"] = "femo " + version();
    writeJson(path, doc);
}

void storeModelLandmarks(openvdb::MetaMap& meta, const Landmarks& landmarks) {
    nlohmann::json lm = nlohmann::json::object();
    for (const auto& [name, p] : landmarks.points) lm[name] = {p[0], p[1], p[2]};
    replaceMeta(meta, kMaternalLandmarksKey, openvdb::StringMetadata(lm.dump()));
}

Landmarks modelLandmarks(const openvdb::MetaMap& meta, const std::string& name) {
    Landmarks out;
    const auto m = meta.getMetadata<openvdb::StringMetadata>(kMaternalLandmarksKey);
    if (!m) return out;
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(m->value());
    } catch (const nlohmann::json::exception&) {
        throw IoError(Subject::file(name), std::string(kMaternalLandmarksKey) + " is not JSON");
    }
    if (!j.is_object())
        throw IoError(Subject::file(name),
                      std::string(kMaternalLandmarksKey) + " is not an object");
    for (const auto& [key, v] : j.items()) {
        out.points[key] = vec3FromJson(v, name, std::string(kMaternalLandmarksKey) + "." + key);
    }
    return out;
}

}  // namespace femo::io
