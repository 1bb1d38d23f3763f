/// @file html_report.h
/// @brief report.html of `femo run`: one static page (no scripts, no network; the pictures
/// inlined) with the model's pictures and the report's tables, to judge a model at a glance.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace femo::pipeline {

/// @brief Write @a report (the report.json of a run) as a page at @a path; the pictures it
/// lists under "pictures" (paths relative to the page's folder) are inlined as data URIs.
/// @throw femo::IoError if a picture cannot be read or the page cannot be written
void writeHtmlReport(const std::string& path, const nlohmann::json& report);

/// @brief RFC 4648 base64 of @a bytes.
std::string base64(const std::string& bytes);

}  // namespace femo::pipeline
