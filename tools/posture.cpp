// femo posture MODEL.vdb|DIR [--angle DEG] [--landmarks JSON] [--margin MM] [--cell MM] --out DIR
// -> DIR/model.vdb (the standing model), DIR/body.ply (its envelope), DIR/landmarks.json,
//    DIR/lattice.vtu, DIR/report.json
// (Bibin et al., IEEE TBME 2010, sec. V.B; the algorithm is in libfemo/fat/posture.h)
#include "libfemo/fat/posture.h"

#include <chrono>
#include <cstdio>
#include <filesystem>

#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/sim/hex_lattice.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct PostureArgs {
    std::string model, landmarks, out;
    fat::PostureOptions options;
};

void run(PostureArgs a) {
    const auto t0 = std::chrono::steady_clock::now();
    if (std::filesystem::is_directory(a.model)) a.model += "/model.vdb";
    io::requireFile(a.model);
    openvdb::MetaMap fileMeta;
    const openvdb::GridPtrVec grids = io::readVdb(a.model, &fileMeta);
    const io::Landmarks lm = a.landmarks.empty() ? io::modelLandmarks(fileMeta, a.model)
                                                 : io::readLandmarks(a.landmarks);
    if (lm.points.empty())
        throw InvalidInput(a.model,
                           "the model carries no maternal landmarks (no femoral heads "
                           "for the posture): give --landmarks");
    a.options.modelName = a.model;
    if (const auto p = fileMeta.getMetadata<openvdb::StringMetadata>("femo:posture")) {
        if (p->value() == "standing")
            throw InvalidInput(a.model, "the model is already standing (femo:posture)");
        a.options.from = fat::postureFromName(p->value());
    }
    if (const auto s = fileMeta.getMetadata<openvdb::DoubleMetadata>("femo:skin_mm"))
        a.options.skinMm = s->value();

    auto progress = makeProgress();
    auto* intr = globalOptions().quiet ? nullptr : &progress;
    if (intr) intr->start("posture: turn the UFU and let the wall and the fat follow");
    fat::PostureResult r = fat::standingPosture(grids, lm, a.options, intr);
    if (intr) intr->end();

    nlohmann::json report = r.report;
    report["command"] = "posture";
    report["femo_version"] = version();
    report["inputs"] = {{"model", a.model}, {"landmarks", a.landmarks}};
    io::makeDirectories(a.out);
    replaceMeta(fileMeta, meta::kSource, openvdb::StringMetadata("femo posture"));
    replaceMeta(fileMeta, "femo:posture", openvdb::StringMetadata("standing"));
    replaceMeta(fileMeta, "femo:standing_angle_deg", openvdb::DoubleMetadata(a.options.angleDeg));
    io::storeModelLandmarks(fileMeta, lm);
    io::writeVdb(a.out + "/model.vdb", r.grids, fileMeta);
    io::writeMesh(a.out + "/body.ply", r.envelopeMesh);
    io::writeLandmarks(a.out + "/landmarks.json", lm,
                       {{"source", "femo posture (the maternal landmarks, unchanged)"}});
    sim::writeVtu(a.out + "/lattice.vtu", r.insertion.lattice, r.insertion.nodePositions);
    report["peak_memory_mb"] = peakMemoryMb();
    report["seconds_total"] =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    io::writeJson(a.out + "/report.json", report);
    if (!globalOptions().quiet)
        std::printf("femo posture: UFU turned %.1f deg, least wall margin %.1f mm, %.1f s -> %s\n",
                    report["ufu_rotation"]["about_axis_deg"].get<double>(),
                    report["least_wall_margin_mm"].get<double>(),
                    report["seconds_total"].get<double>(), a.out.c_str());
}

void setupPosture(CLI::App& parent) {
    auto a = std::make_shared<PostureArgs>();
    auto* cmd = parent.add_subcommand(
        "posture",
        "Standing posture: turn the UFU forward about the femoral heads while the "
        "abdominal wall yields and the fat settles standing (sec. V.B)");
    cmd->add_option("model", a->model, "model.vdb of femo insert or femo fat (or its folder)")
        ->required();
    auto& o = a->options;
    cmd->add_option("--angle", o.angleDeg,
                    "Rotation of the UFU about the femoral-head axis, degrees, 0-50 (default 20; "
                    "the fundus moves anteriorly and inferiorly)");
    cmd->add_option("--landmarks", a->landmarks,
                    "Maternal landmarks (default: those the model carries)");
    cmd->add_option("--margin", o.insert.marginMm,
                    "Least depth of the UFU under the skin, mm (default 10)");
    cmd->add_option("--cell", o.insert.cellMm, "FFD lattice cell, mm (default 10)");
    cmd->add_option("--out", a->out, "Output folder")->required();
    nameFlags(cmd, {{"angleDeg", "--angle"}, {"marginMm", "--margin"}, {"cellMm", "--cell"}});
    cmd->callback([a] { run(*a); });
}

CommandRegistrar reg("posture", 59, &setupPosture);

}  // namespace
}  // namespace femo::tools
