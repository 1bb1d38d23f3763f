/// @file json_io.h
/// @brief JSON files (reports, landmarks, parameters) read with clear errors, written
/// atomically.
#pragma once

#include <openvdb/openvdb.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace femo::io {

/// @brief Parse a JSON file.
/// @throw femo::IoError with "bad JSON: ..." on a parse error, "no such file" if missing
nlohmann::json readJson(const std::string& path);

/// @brief nlohmann's message without its "[json.exception.type_error.302] " prefix.
std::string jsonReason(const nlohmann::json::exception& e);

/// @brief Throw the femo::IoError(path, "malformed: <reason>") of readJsonWith().
[[noreturn]] void throwMalformedJson(const std::string& path, const nlohmann::json::exception& e);

/// @brief Parse @a path and give its JSON to @a read. A member of the wrong JSON type anywhere
/// in it (nlohmann's type_error, out_of_range: a label that is a list, a count that is text)
/// becomes femo::IoError(path, "malformed: <reason>") instead of escaping the reader.
template <typename Reader>
auto readJsonWith(const std::string& path, Reader&& read) {
    const nlohmann::json doc = readJson(path);
    try {
        return read(doc);
    } catch (const nlohmann::json::exception& e) {
        throwMalformedJson(path, e);
    }
}

/// @brief The JSON form of a point or vector: [x, y, z].
nlohmann::json vec3Json(const openvdb::Vec3d& v);

/// @brief The point or vector [x, y, z] that @a value holds: three finite numbers.
/// @param file, key name the value in the error
/// @throw femo::IoError(file, "<key>: must be an array of 3 finite numbers"), a malformed file
openvdb::Vec3d vec3FromJson(const nlohmann::json& value, const std::string& file,
                            const std::string& key);

/// @brief Require that @a object is a JSON object whose every key is in @a allowed.
/// @param where the object's place in the file ("inputs", "bones.arm_l"), empty at its top
/// @throw femo::InvalidInput(file, "<where>: unknown key 'k' (keys: a, b, c)"), or
///        "<where>: must be an object"
void requireKnownKeys(const nlohmann::json& object, const std::vector<std::string>& allowed,
                      const std::string& file, const std::string& where);

/// @brief Write @a value, pretty-printed, atomically.
void writeJson(const std::string& path, const nlohmann::json& value);

}  // namespace femo::io
