#include "json_io.h"

#include <algorithm>
#include <cmath>

#include "atomic_file.h"
#include "libfemo/core/error.h"

namespace femo::io {

nlohmann::json readJson(const std::string& path) {
    const std::string text = readFile(path);
    try {
        return nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range (406:
                                                    // a number too large for a double)
        throw IoError(Subject::file(path), "bad JSON: " + jsonReason(e));
    }
}

std::string jsonReason(const nlohmann::json::exception& e) {
    // nlohmann's message starts with "[json.exception.parse_error.101] "; keep the reason.
    std::string what = e.what();
    const auto close = what.find("] ");
    return close == std::string::npos ? what : what.substr(close + 2);
}

void throwMalformedJson(const std::string& path, const nlohmann::json::exception& e) {
    throw IoError(Subject::file(path), "malformed: " + jsonReason(e));
}

void writeJson(const std::string& path, const nlohmann::json& value) {
    writeFileAtomic(path, value.dump(2) + "\n");
}

nlohmann::json vec3Json(const openvdb::Vec3d& v) {
    return nlohmann::json::array({v[0], v[1], v[2]});
}

openvdb::Vec3d vec3FromJson(const nlohmann::json& value, const std::string& file,
                            const std::string& key) {
    const auto bad = [&] {
        throw IoError(Subject::file(file), key + ": must be an array of 3 finite numbers");
    };
    if (!value.is_array() || value.size() != 3) bad();
    openvdb::Vec3d v;
    for (int k = 0; k < 3; ++k) {
        if (!value[k].is_number()) bad();
        v[k] = value[k].get<double>();
        if (!std::isfinite(v[k])) bad();
    }
    return v;
}

void requireKnownKeys(const nlohmann::json& object, const std::vector<std::string>& allowed,
                      const std::string& file, const std::string& where) {
    const std::string at = where.empty() ? "" : where + ": ";
    if (!object.is_object()) throw InvalidInput(Subject::file(file), at + "must be an object");
    for (const auto& item : object.items()) {
        if (std::find(allowed.begin(), allowed.end(), item.key()) != allowed.end()) continue;
        std::string keys;
        for (const auto& k : allowed) keys += (keys.empty() ? "" : ", ") + k;
        throw InvalidInput(Subject::file(file),
                           at + "unknown key '" + item.key() + "' (keys: " + keys + ")");
    }
}

}  // namespace femo::io
