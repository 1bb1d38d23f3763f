#include "model_report.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/export.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/picture.h"
#include "libfemo/io/render.h"
#include "libfemo/io/vdb_io.h"

namespace femo::pipeline {
namespace fs = std::filesystem;

double chartPercentile(double value, double p5, double median, double p95) {
    // Hadlock's charts give the median and a symmetric 5th-95th band of a normal distribution.
    const double sd = (p95 - p5) / (2.0 * 1.6448536269514722);
    if (!(sd > 0.0)) return 50.0;
    const double z = (value - median) / sd;
    const double p = 50.0 * std::erfc(-z / std::sqrt(2.0));
    return std::clamp(p, 0.1, 99.9);
}

namespace {

/// The least distance from the surface of @a region to the mesh @a skin, and where.
nlohmann::json leastSkinDistance(const openvdb::FloatGrid& region, const TriangleMesh& skin) {
    const TriangleMesh m = meshFromLevelSet(region);
    if (m.points.empty() || skin.points.empty()) return nullptr;
    const std::vector<openvdb::Vec3d> pts = toVec3d(m.points);
    const std::vector<openvdb::Vec3d> onSkin = closestPointsOnMesh(pts, skin);
    std::size_t best = 0;
    double d = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < pts.size(); ++i) {
        const double di = (onSkin[i] - pts[i]).length();
        if (di < d) {
            d = di;
            best = i;
        }
    }
    return {{"mm", d},
            {"skin_point", io::vec3Json(onSkin[best])},
            {"tissue_point", io::vec3Json(pts[best])}};
}

/// The phantom's biometry with each chart measure's percentile.
nlohmann::json biometry(const std::string& phantomReport) {
    if (phantomReport.empty())
        return {{"note", "a user segmentation: the biometry is not measured by femo run"}};
    nlohmann::json b = io::readJson(phantomReport).value("biometry", nlohmann::json::object());
    for (auto& [fetus, measures] : b.items()) {
        for (auto& [name, m] : measures.items()) {
            if (!m.is_object() || !m.contains("chart_p5")) continue;
            m["percentile"] =
                chartPercentile(m["value"].get<double>(), m["chart_p5"].get<double>(),
                                m["chart_median"].get<double>(), m["chart_p95"].get<double>());
        }
    }
    b["percentile_note"] =
        "percentile on the chart taken as normal, SD = (p95 - p5) / 3.29 (Hadlock 1984)";
    return b;
}

}  // namespace

nlohmann::json assembleModel(const ModelInputs& in, const std::string& dir,
                             const TissueTable& tissues,
                             openvdb::util::NullInterrupter* interrupter) {
    nlohmann::json report;
    nlohmann::json files = nlohmann::json::array();
    openvdb::MetaMap fileMeta;
    openvdb::GridPtrVec grids;
    if (!in.model.empty()) grids = io::readVdb(in.model, &fileMeta);
    openvdb::Int32Grid::Ptr labels;
    openvdb::GridPtrVec fractions;
    if (!in.raster.empty()) {
        for (const auto& g : io::readVdb(in.raster)) {
            if (auto l = openvdb::gridPtrCast<openvdb::Int32Grid>(g); l && g->getName() == "labels")
                labels = l;
            else
                fractions.push_back(g);
        }
        if (!labels)
            throw InvalidInput(Subject::file(in.raster), "no Int32Grid named 'labels' in the file");
    }
    if (interrupter) interrupter->wasInterrupted(10);

    // model.vdb: every level set, the label grid and its fractions.
    openvdb::GridPtrVec all = grids;
    if (labels) all.push_back(labels);
    for (const auto& f : fractions) all.push_back(f);
    if (!all.empty()) {
        replaceMeta(fileMeta, meta::kSource, openvdb::StringMetadata("femo run"));
        io::writeVdb(dir + "/model.vdb", all, fileMeta);
        files.push_back("model.vdb");
    }
    // Pictures for a person: the body translucent from the front, cut away from the side, and
    // the label map's slices through the fetus.
    if (labels && !grids.empty()) {
        struct View {
            const char *view, *cut, *file, *caption;
        };
        const View views[] = {
            {"front", "none", "front.png", "Front view, the maternal body translucent"},
            {"left", "sagittal", "left_cut.png",
             "Left view, the maternal tissues cut away at the fetus's sagittal plane"},
            {"coronal", "none", "coronal.png", "Coronal slice of the label map through the fetus"},
            {"sagittal", "none", "sagittal.png",
             "Sagittal slice of the label map through the fetus"}};
        io::makeDirectories(dir + "/pictures");
        nlohmann::json pictures = nlohmann::json::array();
        for (const View& v : views) {
            io::RenderOptions o;
            o.cut = io::parseRenderCut(v.cut);
            const io::Picture pic = io::renderView(all, tissues, v.view, o, interrupter);
            io::writePng(dir + "/pictures/" + v.file, pic.width, pic.height, pic.rgb);
            pictures.push_back({{"file", std::string("pictures/") + v.file},
                                {"caption", v.caption},
                                {"pixel_mm", pic.pixelMm}});
            files.push_back(std::string("pictures/") + v.file);
        }
        report["pictures"] = pictures;
    }
    if (labels) {
        io::ExportOptions nifti;
        nifti.format = io::ExportFormat::Nifti;
        nifti.force = true;
        nifti.tissues = &tissues;
        io::exportLabels(*labels, dir + "/labels.nii.gz", nifti);
        files.push_back("labels.nii.gz");
    }
    for (const auto& f : in.exports) {
        const std::string name = fs::path(f).filename().string();
        const std::string target = dir + "/" + name;
        std::error_code ec;
        fs::remove(target + ".tmp", ec);
        fs::copy_file(f, target + ".tmp", fs::copy_options::overwrite_existing, ec);
        if (!ec) fs::rename(target + ".tmp", target, ec);
        if (ec) throw IoError(Subject::file(target), "cannot copy the export: " + ec.message());
        files.push_back(name);
    }
    if (interrupter) interrupter->wasInterrupted(40);

    // Tissues: volumes from the label map (and from the fractions when there are any), masses
    // from the tissue table's densities (IT'IS).
    if (labels) {
        const openvdb::Vec3d v = labels->voxelSize();
        const double voxelMl = v.x() * v.y() * v.z() * 1e-3;
        std::map<int, double> fractionMl;
        for (const auto& g : fractions) {
            const auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
            const int id = tissueIdOf(*g);
            if (!f || id < 0) continue;
            double sum = 0.0;
            for (auto it = f->cbeginValueOn(); it; ++it)
                sum += double(*it) * double(it.getVoxelCount());
            fractionMl[id] = sum * voxelMl;
        }
        nlohmann::json t = nlohmann::json::array();
        double total = 0.0;
        for (const auto& [id, n] : labelVoxelCounts(*labels)) {
            if (id == tissue::kOutside) continue;
            const double ml = double(n) * voxelMl;
            nlohmann::json e = {
                {"id", id}, {"tissue", tissues.nameOf(id)}, {"voxels", n}, {"volume_ml", ml}};
            if (const Tissue* x = tissues.byId(id)) {
                e["density_kg_m3"] = x->densityKgM3;
                e["mass_g"] = ml * x->densityKgM3 * 1e-3;  // ml x kg/m^3 x 1e-3 = g
                total += ml * x->densityKgM3 * 1e-3;
            }
            if (fractionMl.count(id)) e["volume_ml_fractions"] = fractionMl[id];
            t.push_back(e);
        }
        report["tissues"] = t;
        report["total_mass_kg"] = total * 1e-3;
        report["voxel_mm"] = {v.x(), v.y(), v.z()};
        const openvdb::CoordBBox box = labels->evalActiveVoxelBoundingBox();
        report["label_grid_size"] = {box.dim().x(), box.dim().y(), box.dim().z()};
    }
    report["biometry"] = biometry(in.phantomReport);

    // What drives fetal exposure: how deep the fetus and its brain lie under the skin.
    if (!in.envelope.empty()) {
        const TriangleMesh skin = io::readMesh(in.envelope);
        nlohmann::json d = nlohmann::json::object();
        for (const auto& g : grids) {
            const int id = tissueIdOf(*g);
            const auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
            if (!f || !isLevelSet(*f)) continue;
            const bool body =
                id == tissue::kFetalBody || id == tissue::kFetalBody + tissue::kSecondFetusOffset;
            const bool brain =
                id == tissue::kFetalBrain || id == tissue::kFetalBrain + tissue::kSecondFetusOffset;
            if (body || brain) d[g->getName()] = leastSkinDistance(*f, skin);
        }
        report["skin_distance"] = d;
        report["skin_distance_note"] =
            "least distance from the surface of each region to the maternal skin (the outer "
            "envelope), with the points where it is reached (LPS mm)";
    }
    if (in.leastWallMarginMm) report["least_wall_margin_mm"] = *in.leastWallMarginMm;
    report["files"] = files;
    return report;
}

}  // namespace femo::pipeline
