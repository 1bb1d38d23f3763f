// femo posture MODEL.vdb|DIR [--angle DEG] [--landmarks JSON] [--margin MM] [--cell MM]
//     [--trunk-below MM] [--bottom-clearance MM] [--shoulder-fraction F]
//     [--trunk-half-width MM] --out DIR
// -> DIR/model.vdb (the standing model), DIR/body.ply (its envelope), DIR/landmarks.json,
//    DIR/lattice.vtu, DIR/report.json
// (Bibin et al., IEEE TBME 2010, sec. V.B; the algorithm is in libfemo/fat/posture.h)
#include <chrono>
#include <filesystem>

#include "libfemo/core/metadata.h"
#include "libfemo/core/process.h"
#include "libfemo/fat/posture.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/sim/hex_lattice.h"
#include "steps.h"

namespace femo::pipeline {
namespace {

class PostureStep final : public Step {
  public:
    PostureStep() {
        auto& o = options_;
        param("model", &model_, "model.vdb of femo insert or femo fat (or its folder)")
            .need()
            .asPositional()
            .input();
        param("angle", &o.angleDeg,
              "Rotation of the UFU about the femoral-head axis, degrees, 0-50 (default 20; the "
              "fundus moves anteriorly and inferiorly)")
            .field("angleDeg");
        param("landmarks", &landmarks_, "Maternal landmarks (default: those the model carries)")
            .input();
        param("margin", &o.insert.marginMm,
              "Least depth of the UFU under the skin, mm (default 10)")
            .field("marginMm");
        param("cell", &o.insert.cellMm, "FFD lattice cell, mm (default 15)").field("cellMm");
        // The trunk region as femo insert's: a model inserted with a widened region (the twins)
        // needs the same region to turn.
        param("trunk-below", &o.insert.trunkBelowMm,
              "Trunk region starts this far below the femoral heads, mm (default 60; lower "
              "where the turned UFU needs it, see --bottom-clearance)")
            .field("trunkBelowMm");
        param("bottom-clearance", &o.insert.bottomClearanceMm,
              "Least room between the turned UFU plus the margin and the trunk region's fixed "
              "bottom face, mm (default 30, two cells; 0 = the region as --trunk-below gives it)")
            .field("bottomClearanceMm");
        param("shoulder-fraction", &o.insert.shoulderFraction,
              "Trunk region top, as a fraction of the stature (default 0.80)")
            .field("shoulderFraction");
        param("trunk-half-width", &o.insert.trunkHalfWidthMm,
              "Trunk region half width, mm (default 0: 1.8 x half the femoral-head distance; as "
              "given to femo insert)")
            .field("trunkHalfWidthMm");
        param("out", &out_, "Output folder").need().outputFolder();
    }
    std::string name() const override { return "posture"; }
    std::string description() const override {
        return "Standing posture: turn the UFU forward about the femoral heads while the "
               "abdominal wall yields and the fat settles standing (sec. V.B)";
    }

    StepOutcome run(const StepContext& ctx) override {
        const auto t0 = std::chrono::steady_clock::now();
        fat::PostureOptions o = options_;
        fat::validate(o);  // a bad flag is refused before the model is read or a bar is drawn
        std::string model = model_;
        if (std::filesystem::is_directory(model)) model += "/model.vdb";
        io::requireFile(model);
        openvdb::MetaMap fileMeta;
        const openvdb::GridPtrVec grids = io::readVdb(model, &fileMeta);
        const io::Landmarks lm = landmarks_.empty() ? io::modelLandmarks(fileMeta, model)
                                                    : io::readLandmarks(landmarks_);
        if (lm.points.empty())
            throw InvalidInput(Subject::file(model),
                               "the model carries no maternal landmarks (no femoral heads for "
                               "the posture): give landmarks");
        o.modelName = model;
        if (const auto p = fileMeta.getMetadata<openvdb::StringMetadata>("femo:posture")) {
            if (p->value() == "standing")
                throw InvalidInput(Subject::file(model),
                                   "the model is already standing (femo:posture)");
            o.from = fat::postureFromName(p->value());
        }
        if (const auto s = fileMeta.getMetadata<openvdb::DoubleMetadata>("femo:skin_mm"))
            o.skinMm = s->value();

        auto* intr = ctx.bar();
        if (intr) intr->start("posture: turn the UFU and let the wall and the fat follow");
        fat::PostureResult r = fat::standingPosture(grids, lm, o, intr);
        if (intr) intr->end();

        nlohmann::json report = fat::toJson(r.report);
        report["command"] = "posture";
        report["femo_version"] = version();
        report["inputs"] = {{"model", model}, {"landmarks", landmarks_}};
        io::makeDirectories(out_);
        replaceMeta(fileMeta, meta::kSource, openvdb::StringMetadata("femo posture"));
        replaceMeta(fileMeta, "femo:posture", openvdb::StringMetadata("standing"));
        replaceMeta(fileMeta, "femo:standing_angle_deg", openvdb::DoubleMetadata(o.angleDeg));
        io::storeModelLandmarks(fileMeta, lm);
        io::writeVdb(out_ + "/model.vdb", r.grids, fileMeta);
        io::writeMesh(out_ + "/body.ply", r.envelopeMesh);
        io::writeLandmarks(out_ + "/landmarks.json", lm,
                           {{"source", "femo posture (the maternal landmarks, unchanged)"}});
        sim::writeVtu(out_ + "/lattice.vtu", r.insertion.lattice, r.insertion.nodePositions);
        report["peak_memory_mb"] = peakMemoryMb();
        const double secondsTotal = secondsSince(t0);
        report["seconds_total"] = secondsTotal;
        io::writeJson(out_ + "/report.json", report);
        return {report,
                formatted("femo posture: UFU turned %.1f deg, least wall margin %.1f mm, %.1f s "
                          "-> %s",
                          r.report.ufuRotation.aboutAxisDeg, r.report.leastWallMarginMm,
                          secondsTotal, out_.c_str())};
    }

  private:
    std::string model_, landmarks_, out_;
    fat::PostureOptions options_;
};

}  // namespace

std::unique_ptr<Step> makePostureStep() {
    return std::make_unique<PostureStep>();
}

}  // namespace femo::pipeline
