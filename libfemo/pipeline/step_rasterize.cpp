// femo rasterize MODEL --voxel MM [--fractions] [--origin X,Y,Z] [--size NX,NY,NZ]
//                [--frequency HZ] [--force] --out labels.vdb
#include <chrono>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "libfemo/core/dielectric.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/raster/model.h"
#include "libfemo/raster/rasterize.h"
#include "steps.h"

namespace femo::pipeline {
namespace {

/// Three numbers (X,Y,Z) of @a key.
openvdb::Vec3d triple(const std::vector<double>& v, const char* key) {
    if (v.size() != 3)
        throw ParameterError(
            Subject::parameter(key),
            "must be three comma-separated numbers (got " + std::to_string(v.size()) + ")");
    return {v[0], v[1], v[2]};
}

class RasterizeStep final : public Step {
  public:
    RasterizeStep() {
        param("model", &model_,
              ".vdb of level sets (surfaces.vdb, truth.vdb, model.vdb) or a folder of "
              "<tissue>.ply meshes")
            .need()
            .asPositional()
            .input();
        param("voxel", &voxel_, "Voxel size, mm (0.5-8 validated)").need().field("voxelMm");
        param("fractions", &fractions_,
              "Per-tissue volume fractions (fraction/<tissue> grids); labels become the dominant "
              "tissue");
        param("origin", &origin_,
              "World LPS mm of voxel (0,0,0)'s centre, X,Y,Z (align with a solver grid)");
        param("size", &size_, "Grid dimensions NX,NY,NZ (default: cover the model)");
        param("padding", &padding_, "Outside voxels around the model (default 1)")
            .field("paddingVoxels");
        param("supersample", &supersample_,
              "Subsamples per axis in boundary voxels, 1-8 (default 4)")
            .field("supersampling");
        param("no-thin", &noThin_, "Skip the thin-structure report");
        param("frequency", &frequency_,
              "Report eps_r and sigma at this frequency, Hz (10 Hz - 100 GHz)");
        param("mesh-voxel", &meshVoxel_,
              "Level-set voxel for mesh folders, mm (default: voxel/2 within 0.5-1)")
            .field("meshVoxelMm");
        param("report", &report_, "Report JSON (default: <out without .vdb>.json)");
        param("force", &force_, "Overwrite existing outputs");
        param("out", &out_, "Output labels.vdb").need().outputFile();
    }
    std::string name() const override { return "rasterize"; }
    std::string description() const override {
        return "Labeled voxel grid (no staircase) from level sets or closed meshes";
    }

    StepOutcome run(const StepContext& ctx) override {
        namespace fs = std::filesystem;
        const auto t0 = std::chrono::steady_clock::now();
        std::error_code ec;
        const std::string reportPath =
            !report_.empty() ? report_ : (fs::path(out_).replace_extension("").string() + ".json");
        if (!force_) {
            for (const auto& p : {out_, reportPath}) {
                if (fs::exists(p, ec))
                    throw InvalidInput(Subject::file(p), "exists (use --force to overwrite)");
            }
        }
        if (frequency_ != 0.0) checkFrequency(frequency_);

        raster::RasterOptions options;
        options.voxelMm = voxel_;
        options.fractions = fractions_;
        options.thinStructures = !noThin_;
        options.supersampling = supersample_;
        options.paddingVoxels = padding_;
        if (!origin_.empty()) options.origin = triple(origin_, "origin");
        if (!size_.empty()) {
            const openvdb::Vec3d s = triple(size_, "size");
            for (int i = 0; i < 3; ++i) {
                if (s[i] != std::floor(s[i]) || s[i] <= 0)
                    throw ParameterError(Subject::parameter("size"), "must be positive integers");
            }
            options.size = openvdb::Coord(int(s[0]), int(s[1]), int(s[2]));
        }
        // Validate the voxel size before any slow loading.
        if (!std::isfinite(voxel_) || voxel_ <= 0.0) {
            std::ostringstream s;
            s << "--voxel must be positive (got " << voxel_ << " mm)";
            throw InvalidInput(Subject::file(model_), s.str());
        }

        const TissueTable& table = *ctx.tissues;
        raster::ModelLoadOptions load;
        load.meshVoxelMm = meshVoxel_ > 0.0 ? meshVoxel_ : std::clamp(voxel_ * 0.5, 0.5, 1.0);
        std::vector<std::string> warnings;
        const raster::Model model = raster::loadModel(model_, table, load, &warnings);
        const auto t1 = std::chrono::steady_clock::now();

        raster::RasterResult result = raster::rasterize(model, options, ctx.progress);
        const auto t2 = std::chrono::steady_clock::now();

        openvdb::GridPtrVec grids{result.labels};
        for (const auto& f : result.fractions) grids.push_back(f);
        openvdb::MetaMap fileMeta;
        fileMeta.insertMeta(meta::kSource, openvdb::StringMetadata("femo rasterize"));
        fileMeta.insertMeta(meta::kVersion, openvdb::StringMetadata(version()));
        io::writeVdb(out_, grids, fileMeta);
        const auto t3 = std::chrono::steady_clock::now();

        auto seconds = [](auto x, auto y) { return std::chrono::duration<double>(y - x).count(); };
        nlohmann::json report;
        report["command"] = "rasterize";
        report["femo_version"] = version();
        report["input"] = model_;
        report["output"] = out_;
        report["parameters"] = {{"voxel_mm", voxel_},
                                {"fractions", fractions_},
                                {"supersampling", supersample_},
                                {"thin_structures", !noThin_},
                                {"padding_voxels", padding_},
                                {"mesh_voxel_mm", load.meshVoxelMm},
                                {"tissue_table", table.source()}};
        if (options.origin)
            report["parameters"]["origin_mm"] = {options.origin->x(), options.origin->y(),
                                                 options.origin->z()};
        report["model"] = nlohmann::json::array();
        for (const auto& t : model.tissues()) {
            report["model"].push_back({{"id", t.id},
                                       {"tissue", t.name},
                                       {"priority", t.priority},
                                       {"source", t.source},
                                       {"level_set_voxel_mm", t.levelSet->voxelSize()[0]}});
        }
        report["result"] = result.toJson();
        for (const auto& w : warnings) report["result"]["warnings"].push_back(w);
        // Properties of the tissues present: density always, eps_r and sigma at the frequency.
        nlohmann::json props = nlohmann::json::array();
        for (const auto& s : result.tissues) {
            nlohmann::json e = {{"id", s.id}, {"tissue", s.name}};
            if (const Tissue* t = table.byId(s.id)) {
                e["density_kg_m3"] = t->densityKgM3;
                if (frequency_ > 0.0) {
                    const auto p = tissueProperties(*t, frequency_);
                    e["eps_r"] = p.epsR;
                    e["sigma_S_m"] = p.sigma;
                    e["model"] = p.model;
                }
                if (!t->standIn.empty()) e["stand_in"] = t->standIn;
            }
            props.push_back(e);
        }
        report["properties"] = props;
        if (frequency_ > 0.0) report["frequency_hz"] = frequency_;
        report["seconds"] = {{"load", seconds(t0, t1)},
                             {"rasterize", seconds(t1, t2)},
                             {"write", seconds(t2, t3)},
                             {"total", seconds(t0, t3)}};
        io::writeJson(reportPath, report);

        if (!ctx.quiet) {
            const auto& g = result.geometry;
            ctx.tell(formatted("femo: %s: %d x %d x %d voxels of %.3g mm, %zu tissues, %.2f s",
                               out_.c_str(), g.size.x(), g.size.y(), g.size.z(), voxel_,
                               result.tissues.size(), seconds(t0, t3)));
            for (const auto& w : report["result"]["warnings"])
                ctx.tell("femo: warning: " + w.get<std::string>());
            for (const auto& t : result.thin)
                ctx.tell(
                    formatted("femo: thin: %s is thinner than one voxel in %lld voxels (%lld "
                              "regions, min %.2f mm)",
                              t.name.c_str(), static_cast<long long>(t.voxels),
                              static_cast<long long>(t.regionCount), t.minThicknessMm));
        }
        return {report, ""};  // the summary is on stderr, before the warnings
    }

  private:
    std::string model_, out_, report_;
    std::vector<double> origin_, size_;
    double voxel_ = 0.0;
    bool fractions_ = false, noThin_ = false, force_ = false;
    int supersample_ = 4, padding_ = 1;
    double frequency_ = 0.0;
    double meshVoxel_ = 0.0;
};

}  // namespace

std::unique_ptr<Step> makeRasterizeStep() {
    return std::make_unique<RasterizeStep>();
}

}  // namespace femo::pipeline
