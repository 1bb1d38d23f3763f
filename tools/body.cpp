// femo body [--height CM] [--chest MM ...] [--from MESH --frame F --landmarks JSON] --out DIR
// -> DIR/body.ply, DIR/landmarks.json, DIR/body.vdb, DIR/body.json
#include <cstdio>

#include "libfemo/body/envelope.h"
#include "libfemo/core/error.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct BodyArgs {
    double heightCm = 167.0;
    body::BodyOptions opts;
    std::string from, frame, landmarks, out;
};

void run(BodyArgs a) {
    if (a.out.empty()) throw UsageError("--out", "an output folder is required");
    auto progress = makeProgress();
    auto* intr = globalOptions().quiet ? nullptr : &progress;
    body::Envelope e;
    if (!a.from.empty()) {
        if (a.landmarks.empty()) throw UsageError("--landmarks", "--from needs --landmarks JSON");
        const io::Frame frame = io::Frame::parse(a.frame.empty() ? "lps" : a.frame);
        e = body::meshEnvelope(a.from, frame, a.landmarks, a.opts.voxelMm);
    } else {
        a.opts.heightMm = 10.0 * a.heightCm;
        e = body::parametricEnvelope(a.opts, intr);
    }
    io::makeDirectories(a.out);
    io::writeMesh(a.out + "/body.ply", e.mesh);
    io::writeLandmarks(a.out + "/landmarks.json", e.landmarks, e.landmarksExtra);
    io::writeVdb(a.out + "/body.vdb", {e.levelSet});
    io::writeJson(a.out + "/body.json", e.report);
    if (!globalOptions().quiet) {
        std::printf("femo body: height %.1f mm, volume %.2f L, %zu faces -> %s\n",
                    e.report["height_mm"].get<double>(), e.report["volume_l"].get<double>(),
                    e.meshReport.faces, a.out.c_str());
    }
}

void setupBody(CLI::App& parent) {
    auto a = std::make_shared<BodyArgs>();
    auto* cmd = parent.add_subcommand(
        "body", "Whole-body female envelope: parametric, or checked from a user mesh");
    cmd->add_option("--height", a->heightCm, "Stature, cm (parametric body)");
    cmd->add_option("--chest", a->opts.chestGirthMm, "Chest (bust) girth, mm");
    cmd->add_option("--waist", a->opts.waistGirthMm, "Waist girth, mm");
    cmd->add_option("--hip", a->opts.hipGirthMm, "Hip (buttock) girth, mm");
    cmd->add_option("--thigh", a->opts.thighGirthMm, "Thigh girth, mm");
    cmd->add_option("--neck", a->opts.neckGirthMm, "Neck girth, mm");
    cmd->add_option("--shoulders", a->opts.shoulderBreadthMm, "Biacromial breadth, mm");
    cmd->add_option("--arm-abduction", a->opts.armAbductionDeg,
                    "Arms away from the trunk, degrees");
    cmd->add_option("--leg-gap", a->opts.legGapMm, "Gap between the thighs, mm");
    cmd->add_option("--voxel", a->opts.voxelMm, "Level-set voxel, mm");
    cmd->add_option("--from", a->from, "A closed body mesh (PLY/OBJ/STL) to use instead");
    cmd->add_option(
        "--frame", a->frame,
        "Frame of --from: lps, ras, makehuman, blender or units=..,left=..,up=..,anterior=..");
    cmd->add_option("--landmarks", a->landmarks,
                    "Landmarks JSON of --from (femoral heads, L3/L4 disc)");
    cmd->add_option("--out", a->out, "Output folder")->required();
    // the library's errors name BodyOptions fields; report them under these flags (the range
    // of --height is reported in mm, heightMm's unit, though the flag takes cm)
    nameFlags(cmd, {{"heightMm", "--height"},
                    {"chestGirthMm", "--chest"},
                    {"waistGirthMm", "--waist"},
                    {"hipGirthMm", "--hip"},
                    {"thighGirthMm", "--thigh"},
                    {"voxelMm", "--voxel"},
                    {"legGapMm", "--leg-gap"}});
    cmd->callback([a] { run(*a); });
}

CommandRegistrar reg("body", 31, &setupBody);

}  // namespace
}  // namespace femo::tools
