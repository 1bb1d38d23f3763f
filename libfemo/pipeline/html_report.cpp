#include "html_report.h"

#include <filesystem>
#include <sstream>

#include "libfemo/io/atomic_file.h"

namespace femo::pipeline {

std::string base64(const std::string& in) {
    static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    out.reserve((in.size() + 2) / 3 * 4);
    std::size_t i = 0;
    for (; i + 2 < in.size(); i += 3) {
        const unsigned v =
            (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8 | (unsigned char)in[i + 2];
        for (int k = 3; k >= 0; --k) out += table[(v >> (6 * k)) & 63];
    }
    if (i + 1 == in.size()) {
        const unsigned v = (unsigned char)in[i] << 16;
        out += table[(v >> 18) & 63];
        out += table[(v >> 12) & 63];
        out += "==";
    } else if (i + 2 == in.size()) {
        const unsigned v = (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8;
        out += table[(v >> 18) & 63];
        out += table[(v >> 12) & 63];
        out += table[(v >> 6) & 63];
        out += '=';
    }
    return out;
}

namespace {

std::string escape(const std::string& s) {
    std::string o;
    for (char c : s) {
        switch (c) {
            case '&':
                o += "&amp;";
                break;
            case '<':
                o += "&lt;";
                break;
            case '>':
                o += "&gt;";
                break;
            case '"':
                o += "&quot;";
                break;
            default:
                o += c;
        }
    }
    return o;
}

std::string num(const nlohmann::json& v, int decimals = 1) {
    if (!v.is_number()) return v.is_null() ? "-" : escape(v.dump());
    std::ostringstream s;
    s.setf(std::ios::fixed);
    s.precision(decimals);
    s << v.get<double>();
    return s.str();
}

std::string text(const nlohmann::json& v) {
    return v.is_string() ? escape(v.get<std::string>()) : escape(v.dump());
}

/// A point as (x, y, z) to 0.1 mm.
std::string point(const nlohmann::json& v) {
    if (!v.is_array() || v.size() != 3) return text(v);
    return "(" + num(v[0]) + ", " + num(v[1]) + ", " + num(v[2]) + ")";
}

}  // namespace

void writeHtmlReport(const std::string& path, const nlohmann::json& r) {
    namespace fs = std::filesystem;
    const fs::path dir = fs::path(path).parent_path();
    std::ostringstream h;
    const std::string title = r.contains("pipeline") ? text(r["pipeline"].value("name", "")) : "";
    h << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>femo: " << title
      << "</title>\n<style>body{font-family:sans-serif;margin:2em;max-width:75em}"
         "table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #bbb;"
         "padding:0.2em 0.6em;text-align:right}th{background:#eee}td:first-child,"
         "th:first-child{text-align:left}figure{display:inline-block;margin:0 1em 1em 0;"
         "vertical-align:top}img{max-height:36em;border:1px solid #ccc}</style></head><body>\n";
    h << "<h1>" << (title.empty() ? "femo model" : title) << "</h1>\n";
    if (r.contains("pipeline"))
        h << "<p>" << text(r["pipeline"].value("description", "")) << "</p>\n<p>Pipeline "
          << text(r["pipeline"].value("file", "")) << "; femo " << text(r.value("femo_version", ""))
          << "; steps " << num(r.value("seconds_steps", 0.0)) << " s, peak memory "
          << num(r.value("peak_memory_mb", 0.0), 0) << " MB.</p>\n";

    for (const auto& p : r.value("pictures", nlohmann::json::array())) {
        const std::string file = p.value("file", "");
        const std::string png = io::readFile((dir / file).string());
        h << "<figure><img alt=\"" << text(p.value("caption", ""))
          << "\" src=\"data:image/png;base64," << base64(png) << "\"><figcaption>"
          << text(p.value("caption", "")) << "</figcaption></figure>\n";
    }

    h << "<h2>Fetal exposure geometry</h2>\n<table><tr><th>Region</th><th>Least distance to "
         "the maternal skin (mm)</th><th>Skin point (LPS mm)</th><th>Region point</th></tr>\n";
    // .items() refers to its json: keep each section alive for its loop.
    const nlohmann::json distances = r.value("skin_distance", nlohmann::json::object());
    for (const auto& [name, d] : distances.items()) {
        if (!d.is_object()) continue;
        h << "<tr><td>" << escape(name) << "</td><td>" << num(d["mm"]) << "</td><td>"
          << point(d["skin_point"]) << "</td><td>" << point(d["tissue_point"]) << "</td></tr>\n";
    }
    h << "</table>\n<p>Least wall margin (depth of the uterofetal unit under the skin): "
      << num(r.value("least_wall_margin_mm", nlohmann::json())) << " mm.</p>\n";

    h << "<h2>Tissues</h2>\n<table><tr><th>Tissue</th><th>Id</th><th>Volume (ml)</th>"
         "<th>Density (kg/m&sup3;)</th><th>Mass (g)</th></tr>\n";
    for (const auto& t : r.value("tissues", nlohmann::json::array()))
        h << "<tr><td>" << text(t["tissue"]) << "</td><td>" << t.value("id", 0) << "</td><td>"
          << num(t["volume_ml"]) << "</td><td>"
          << num(t.value("density_kg_m3", nlohmann::json()), 0) << "</td><td>"
          << num(t.value("mass_g", nlohmann::json())) << "</td></tr>\n";
    h << "</table>\n<p>Total mass " << num(r.value("total_mass_kg", nlohmann::json()), 2)
      << " kg, voxel " << text(r.value("voxel_mm", nlohmann::json())) << " mm.</p>\n";

    h << "<h2>Fetal biometry</h2>\n";
    const nlohmann::json biometry = r.value("biometry", nlohmann::json::object());
    for (const auto& [fetus, m] : biometry.items()) {
        if (!m.is_object()) {
            h << "<p>" << text(m) << "</p>\n";
            continue;
        }
        h << "<h3>" << escape(fetus)
          << "</h3><table><tr><th>Measure</th><th>Value</th>"
             "<th>Chart "
             "5th</th><th>Median</th><th>95th</th><th>Percentile</th><th>Chart</th></tr>\n";
        for (const auto& [name, v] : m.items()) {
            if (!v.is_object() || !v.contains("chart_median")) continue;
            h << "<tr><td>" << escape(name) << "</td><td>" << num(v["value"]) << "</td><td>"
              << num(v["chart_p5"]) << "</td><td>" << num(v["chart_median"]) << "</td><td>"
              << num(v["chart_p95"]) << "</td><td>"
              << num(v.value("percentile", nlohmann::json()), 0) << "</td><td>"
              << text(v.value("source", "")) << "</td></tr>\n";
        }
        h << "</table>\n";
    }

    h << "<h2>Steps</h2>\n<table><tr><th>Step</th><th>Folder</th><th>Up to date</th>"
         "<th>Time (s)</th><th>Peak memory (MB)</th></tr>\n";
    for (const auto& s : r.value("steps", nlohmann::json::array()))
        h << "<tr><td>" << text(s["step"]) << "</td><td>" << text(s["dir"]) << "</td><td>"
          << (s.value("cached", false) ? "yes" : "no") << "</td><td>" << num(s["seconds"])
          << "</td><td>" << num(s["peak_memory_mb"], 0) << "</td></tr>\n";
    h << "</table>\n<p>The numbers are those of report.json in the same folder.</p>\n"
         "</body></html>\n";
    io::writeFileAtomic(path, h.str());
}

}  // namespace femo::pipeline
