#include "tissue.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>

#include "error.h"

namespace femo {
namespace fs = std::filesystem;

std::vector<std::string> TissueTable::dataNames(const std::string& folder,
                                                const std::string& probe) {
    const std::filesystem::path dir =
        std::filesystem::path(dataFile(folder + "/" + probe)).parent_path();
    std::vector<std::string> names;
    for (const auto& e : std::filesystem::directory_iterator(dir))
        if (e.path().extension() == ".json") names.push_back(e.path().stem().string());
    std::sort(names.begin(), names.end());
    return names;
}

std::string TissueTable::dataPreset(const std::string& folder, const std::string& probe,
                                    const std::string& name, const std::string& what) {
    const auto names = dataNames(folder, probe);
    if (std::find(names.begin(), names.end(), name) == names.end()) {
        std::string list;
        for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
        throw InvalidInput(Subject::object(name), "no such " + what + " (presets: " + list + ")");
    }
    return dataFile(folder + "/" + name + ".json");
}

std::string TissueTable::dataFile(const std::string& name) {
    std::vector<std::string> roots;
    if (const char* env = std::getenv("FEMO_DATA_DIR")) roots.emplace_back(env);
    roots.emplace_back(FEMO_INSTALL_DATA_DIR);
    roots.emplace_back(FEMO_SOURCE_DATA_DIR);
    for (const auto& root : roots) {
        const fs::path p = fs::path(root) / name;
        if (fs::is_regular_file(p)) return p.string();
    }
    throw IoError(Subject::file(name), "femo data file not found (looked in $FEMO_DATA_DIR, " +
                                           std::string(FEMO_INSTALL_DATA_DIR) + ", " +
                                           FEMO_SOURCE_DATA_DIR + ")");
}

TissueTable TissueTable::load(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw IoError(Subject::file(path), "no such file");
    nlohmann::json doc;
    try {
        doc = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
        throw IoError(Subject::file(path), std::string("bad JSON: ") + e.what());
    }
    TissueTable table;
    table.source_ = path;
    try {
        if (!doc.contains("tissues") || !doc["tissues"].is_array()) {
            throw IoError(Subject::file(path), "not a tissue table: no \"tissues\" array");
        }
        for (const auto& t : doc["tissues"]) {
            Tissue tissue;
            tissue.id = t.at("id").get<int>();
            tissue.name = t.at("name").get<std::string>();
            tissue.description = t.value("description", tissue.name);
            tissue.priority = t.value("priority", 0);
            if (t.contains("color")) {
                const auto& c = t["color"];
                if (!c.is_array() || c.size() != 3)
                    throw IoError(Subject::file(path),
                                  "color of " + tissue.name + " is not [r,g,b]");
                for (int k = 0; k < 3; ++k)
                    tissue.color[k] = static_cast<std::uint8_t>(c[k].get<int>());
            }
            if (t.contains("dielectric")) {
                const auto& d = t["dielectric"];
                tissue.gabriel = d.value("gabriel", "");
                tissue.standIn = d.value("stand_in", "");
                if (d.contains("constant")) {
                    tissue.constantEpsR = d["constant"].value("eps_r", 1.0);
                    tissue.constantSigma = d["constant"].value("sigma", 0.0);
                }
            }
            if (t.contains("density")) {
                tissue.densityKgM3 = t["density"].value("kg_m3", 1000.0);
                tissue.densitySource = t["density"].value("source", "");
            }
            if (table.byId(tissue.id))
                throw IoError(Subject::file(path),
                              "tissue id " + std::to_string(tissue.id) + " appears twice");
            if (table.byName(tissue.name))
                throw IoError(Subject::file(path), "tissue name " + tissue.name + " appears twice");
            table.tissues_.push_back(std::move(tissue));
        }
    } catch (const nlohmann::json::exception& e) {
        throw IoError(Subject::file(path), std::string("bad tissue table: ") + e.what());
    }
    return table;
}

const TissueTable& TissueTable::builtin() {
    static const TissueTable table = load(dataFile("tissues.json"));
    return table;
}

const Tissue* TissueTable::byId(int id) const {
    for (const auto& t : tissues_)
        if (t.id == id) return &t;
    return nullptr;
}

const Tissue* TissueTable::byName(const std::string& name) const {
    for (const auto& t : tissues_)
        if (t.name == name) return &t;
    return nullptr;
}

std::string TissueTable::nameOf(int id) const {
    if (const Tissue* t = byId(id)) return t->name;
    return "label_" + std::to_string(id);
}

int TissueTable::priorityOf(int id) const {
    if (const Tissue* t = byId(id)) return t->priority;
    return 0;
}

std::array<std::uint8_t, 3> TissueTable::colorOf(int id) const {
    if (const Tissue* t = byId(id)) return t->color;
    // Unknown ids get a stable, distinguishable colour (golden-ratio hue walk).
    const double h = std::fmod(id * 0.618033988749895, 1.0) * 6.0;
    const int sector = static_cast<int>(h);
    const double f = h - sector;
    const auto v = [](double x) { return static_cast<std::uint8_t>(60 + 160 * x); };
    switch (sector) {
        case 0:
            return {v(1), v(f), v(0)};
        case 1:
            return {v(1 - f), v(1), v(0)};
        case 2:
            return {v(0), v(1), v(f)};
        case 3:
            return {v(0), v(1 - f), v(1)};
        case 4:
            return {v(f), v(0), v(1)};
        default:
            return {v(1), v(0), v(1 - f)};
    }
}

}  // namespace femo
