// femo fat MODEL.vdb (--preset NAME | --strokes FILE) [--thickness MM] [--skin MM]
//          [--lattice MM] [--posture supine|standing] [--landmarks JSON] [--no-settle] --out DIR
// -> DIR/model.vdb (every grid of MODEL.vdb, the body now the muscle, plus maternal_fat and
//    maternal_skin), DIR/envelope.ply, DIR/fat.vtu, DIR/report.json
// (Bibin et al., IEEE TBME 2010, sec. V.B; the algorithm is in libfemo/fat/fat_layer.h)
#include <chrono>
#include <filesystem>

#include "libfemo/core/level_set_check.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/process.h"
#include "libfemo/core/tissue.h"
#include "libfemo/fat/fat_layer.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "steps.h"

namespace femo::pipeline {
namespace {

class FatStep final : public Step {
  public:
    FatStep() {
        auto& o = options_;
        param("model", &model_,
              "A model.vdb with a body level set (femo insert's), or a femo insert or femo body "
              "folder")
            .need()
            .asPositional()
            .input();
        param("preset", &preset_,
              "slim, average, obese, or an emphasis: abdomen, back, hips, thighs, arms, chest");
        param("strokes", &strokes_, "A stroke file (JSON; see docs/design.md)").input();
        param("thickness", &thickness_, "Base thickness of the layer, mm (default the preset's)")
            .field("baseThicknessMm");
        param("skin", &o.skinMm, "Skin thickness, mm (default 1.5)").field("skinMm");
        param("lattice", &o.stuffing.latticeMm,
              "Isosurface-stuffing lattice spacing, mm (default 6)")
            .field("latticeMm");
        param("posture", &posture_, "supine (default) or standing: the direction of gravity");
        param("young", &o.fem.youngKPa, "Young's modulus of fat, kPa (default 3.25)")
            .field("youngKPa");
        param("poisson", &o.fem.poisson, "Poisson ratio of fat (default 0.45)");
        param("landmarks", &landmarks_, "Maternal landmarks (default: those the model carries)")
            .input();
        param("no-settle", &noSettle_, "Keep the sculpted layer (no gravity)");
        param("out", &out_, "Output folder").need().outputFolder();
    }
    std::string name() const override { return "fat"; }
    std::string description() const override {
        return "Sculpt the subcutaneous fat layer, let it settle under gravity and add the skin "
               "(sec. V.B)";
    }

    StepOutcome run(const StepContext& ctx) override {
        const auto t0 = std::chrono::steady_clock::now();
        if (preset_.empty() == strokes_.empty())
            throw ParameterError(Subject::parameter("preset"),
                                 "give a preset or a stroke file (one of them)");
        fat::FatOptions o = options_;
        if (thickness_) o.baseThicknessMm = *thickness_;
        o.posture = fat::postureFromName(posture_);
        o.settle = !noSettle_;
        std::string model = model_;
        o.modelName = model;
        const fat::StrokeSet strokes =
            preset_.empty() ? fat::readStrokes(strokes_) : fat::readFatPreset(preset_);

        // A folder: femo insert's (model.vdb) or femo body's (body.vdb + landmarks.json).
        std::string folderLandmarks;
        if (std::filesystem::is_directory(model)) {
            const std::string dir = model;
            model =
                dir + (std::filesystem::exists(dir + "/model.vdb") ? "/model.vdb" : "/body.vdb");
            if (std::filesystem::exists(dir + "/landmarks.json"))
                folderLandmarks = dir + "/landmarks.json";
            o.modelName = model;
        }
        io::requireFile(model);
        openvdb::MetaMap fileMeta;
        const openvdb::GridPtrVec grids = io::readVdb(model, &fileMeta);
        openvdb::FloatGrid::Ptr body;
        for (const auto& g : grids)
            if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
                f && isLevelSet(*f) &&
                tissueIdOf(*f, f->getName() == "body" ? tissue::kMaternalBody : -1) ==
                    tissue::kMaternalBody)
                body = f;
        if (!body)
            throw InvalidInput(Subject::file(model),
                               "no body level set (tissue 1) in the model: give the "
                               "model.vdb of femo insert");
        io::Landmarks lm = landmarks_.empty() ? io::modelLandmarks(fileMeta, model)
                                              : io::readLandmarks(landmarks_);
        if (lm.points.empty() && !folderLandmarks.empty()) lm = io::readLandmarks(folderLandmarks);
        if (lm.points.empty())
            throw InvalidInput(Subject::file(model),
                               "the model carries no maternal landmarks: give landmarks");

        auto* intr = ctx.bar();
        if (intr) intr->start("fat: sculpt, stuff, settle and skin the fat layer");
        fat::FatResult r = fat::buildFatLayer(*body, lm, strokes, o, intr);
        if (intr) intr->end();

        nlohmann::json report = fat::toJson(r.report);
        report["command"] = "fat";
        report["femo_version"] = version();
        report["inputs"] = {{"model", model},
                            {"preset", preset_},
                            {"strokes", strokes_},
                            {"landmarks", landmarks_}};

        // Every grid of the input (a fat or skin grid it had is replaced), then fat and skin.
        openvdb::GridPtrVec out;
        for (const auto& g : grids) {
            const int id = tissueIdOf(*g);
            if (id == tissue::kMaternalFat || id == tissue::kMaternalSkin) continue;
            out.push_back(g);
        }
        out.push_back(r.fat);
        out.push_back(r.skin);
        replaceMeta(fileMeta, meta::kSource, openvdb::StringMetadata("femo fat"));
        replaceMeta(fileMeta, "femo:posture", openvdb::StringMetadata(fat::postureName(o.posture)));
        replaceMeta(fileMeta, "femo:skin_mm", openvdb::DoubleMetadata(o.skinMm));
        io::storeModelLandmarks(fileMeta, lm);
        io::makeDirectories(out_);
        io::writeVdb(out_ + "/model.vdb", out, fileMeta);
        io::writeMesh(out_ + "/envelope.ply", r.envelopeMesh);
        sim::writeTetVtu(out_ + "/fat.vtu", r.tets, r.settled, r.fixed);
        report["peak_memory_mb"] = peakMemoryMb();
        const double secondsTotal = secondsSince(t0);
        report["seconds_total"] = secondsTotal;
        io::writeJson(out_ + "/report.json", report);
        return {
            report,
            formatted("femo fat: %s, layer %.0f ml (abdomen median %.1f mm), %zu tetrahedra "
                      "(min dihedral %.1f deg), %.1f s -> %s",
                      strokes.name.c_str(), r.report.volumesMl.layer,
                      r.report.thicknessMm.at("abdomen").median, r.tets.tets.size(),
                      r.report.layer.stuffing.quality.minDihedralDeg, secondsTotal, out_.c_str())};
    }

  private:
    std::string model_, preset_, strokes_, landmarks_, posture_ = "supine", out_;
    std::optional<double> thickness_;
    bool noSettle_ = false;
    fat::FatOptions options_;
};

}  // namespace

std::unique_ptr<Step> makeFatStep() {
    return std::make_unique<FatStep>();
}

}  // namespace femo::pipeline
