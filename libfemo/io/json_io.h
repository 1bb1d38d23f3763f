/// @file json_io.h
/// @brief JSON files (reports, landmarks, parameters) read with clear errors, written
/// atomically.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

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

/// @brief Write @a value, pretty-printed, atomically.
void writeJson(const std::string& path, const nlohmann::json& value);

}  // namespace femo::io
