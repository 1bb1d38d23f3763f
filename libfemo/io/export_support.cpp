// What the export writers share (see export_support.h), and presentLabels() of export.h.
#include "libfemo/io/export_support.h"

#include <cmath>
#include <iomanip>
#include <set>
#include <sstream>

namespace femo::io {

namespace detail {

const TissueTable& tissueTableOf(const ExportOptions& options) {
    return options.tissues ? *options.tissues : TissueTable::builtin();
}

openvdb::Coord imageBase(const openvdb::Int32Grid& labels, const ImageGeometry& geometry) {
    const openvdb::Vec3d p = labels.transform().worldToIndex(geometry.origin);
    return openvdb::Coord(int(std::lround(p.x())), int(std::lround(p.y())),
                          int(std::lround(p.z())));
}

std::vector<int> solverLabels(const openvdb::Int32Grid& labels, const ImageGeometry& geometry,
                              const std::string& path, const std::string& format,
                              double frequencyHz) {
    const openvdb::Mat3d& d = geometry.direction;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            if (std::abs(d(r, c) - (r == c ? 1.0 : 0.0)) > 1e-9) {
                throw InvalidInput(Subject::file(path),
                                   format +
                                       " needs an axis-aligned LPS grid (identity "
                                       "direction); this label map is oblique: rasterize "
                                       "the model first");
            }
    checkFrequency(frequencyHz, "frequencyHz");
    return presentLabels(labels, geometry);
}

void writeLabelsLittleEndian(std::ostream& out, const openvdb::Int32Grid& labels,
                             const ImageGeometry& geometry, int bytes, bool negativeAsZero,
                             openvdb::util::NullInterrupter* interrupter) {
    std::vector<unsigned char> buffer;
    forEachSlab<openvdb::tools::LayoutXYZ>(
        labels, geometry, 2, interrupter, [&](int, int count, const std::int32_t* v) {
            const std::size_t n = std::size_t(count) * geometry.size.y() * geometry.size.x();
            buffer.resize(n * bytes);
            for (std::size_t i = 0; i < n; ++i) {
                const std::uint32_t x =
                    static_cast<std::uint32_t>(negativeAsZero ? std::max(0, v[i]) : v[i]);
                for (int b = 0; b < bytes; ++b)
                    buffer[i * bytes + b] = static_cast<unsigned char>((x >> (8 * b)) & 0xff);
            }
            out.write(reinterpret_cast<const char*>(buffer.data()), std::streamsize(buffer.size()));
        });
}

LabelRemap makeRemap(const std::vector<int>& ids, std::int32_t outside, std::int32_t firstIndex) {
    LabelRemap r;
    r.missing = outside;
    const int maxId = ids.empty() ? 0 : *std::max_element(ids.begin(), ids.end());
    r.table.assign(std::size_t(maxId) + 1, outside);
    for (std::size_t i = 0; i < ids.size(); ++i) r.table[ids[i]] = firstIndex + std::int32_t(i);
    return r;
}

nlohmann::json geometryJson(const ImageGeometry& g) {
    nlohmann::json dir = nlohmann::json::array();
    for (int c = 0; c < 3; ++c)
        dir.push_back({g.direction(0, c), g.direction(1, c), g.direction(2, c)});
    return {{"dimensions", {g.size.x(), g.size.y(), g.size.z()}},
            {"spacing_mm", {g.spacing.x(), g.spacing.y(), g.spacing.z()}},
            {"origin_mm", {g.origin.x(), g.origin.y(), g.origin.z()}},
            {"origin_is", "centre of voxel (0,0,0), world LPS mm"},
            {"direction_columns", dir},
            {"frame", "LPS"}};
}

nlohmann::json materialsJson(const std::vector<TissueProperties>& materials, double frequencyHz) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& p : materials) {
        nlohmann::json e = {{"id", p.id}, {"tissue", p.name}, {"density_kg_m3", p.densityKgM3}};
        if (frequencyHz > 0.0) {
            e["eps_r"] = p.epsR;
            e["sigma_S_m"] = p.sigma;
            e["model"] = p.model;
        }
        if (!p.standIn.empty()) e["stand_in"] = p.standIn;
        out.push_back(e);
    }
    return out;
}

std::string formatNumber(double value) {
    std::ostringstream s;
    s << std::setprecision(7) << value;
    return s.str();
}

}  // namespace detail

std::vector<int> presentLabels(const openvdb::Int32Grid& labels, const ImageGeometry& geometry) {
    const openvdb::Coord base = detail::imageBase(labels, geometry);
    const openvdb::CoordBBox box(base, base + geometry.size - openvdb::Coord(1));
    std::set<int> ids;
    for (auto it = labels.cbeginValueOn(); it; ++it) {
        if (*it == 0) continue;
        openvdb::CoordBBox b;
        it.getBoundingBox(b);
        if (!b.hasOverlap(box)) continue;
        ids.insert(*it);
    }
    return {ids.begin(), ids.end()};
}

}  // namespace femo::io
