#include "json_io.h"

#include "atomic_file.h"
#include "libfemo/core/error.h"

namespace femo::io {

nlohmann::json readJson(const std::string& path) {
    const std::string text = readFile(path);
    try {
        return nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range (406:
                                                    // a number too large for a double)
        throw IoError(path, "bad JSON: " + jsonReason(e));
    }
}

std::string jsonReason(const nlohmann::json::exception& e) {
    // nlohmann's message starts with "[json.exception.parse_error.101] "; keep the reason.
    std::string what = e.what();
    const auto close = what.find("] ");
    return close == std::string::npos ? what : what.substr(close + 2);
}

void throwMalformedJson(const std::string& path, const nlohmann::json::exception& e) {
    throw IoError(path, "malformed: " + jsonReason(e));
}

void writeJson(const std::string& path, const nlohmann::json& value) {
    writeFileAtomic(path, value.dump(2) + "\n");
}

}  // namespace femo::io
