// femo pose SURFACES.vdb|DIR --landmarks JSON (--pose FILE | --preset NAME | --ik TARGETS.json)
//           [--skinning lbs|dqs] [--clearance MM] [--strict] [--allow-outside] --out DIR
// -> DIR/model.vdb (the whole UFU, posed), DIR/<tissue>.ply (the posed fetus and organs),
//    DIR/fetus.gltf (rigged, posed), DIR/pose.json (the pose applied), DIR/report.json
// (Bibin et al., IEEE TBME 2010, sec. VI; the algorithm is in libfemo/fetus/reposition.h)
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/fetus/gltf.h"
#include "libfemo/fetus/reposition.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct PoseArgs {
    std::string input, landmarks, pose, preset, ik, skinning = "dqs", jointLimits, out;
    fetus::RepositionOptions options;
};

void run(PoseArgs a) {
    const auto t0 = std::chrono::steady_clock::now();
    if (a.out.empty()) throw UsageError("--out", "an output folder is required");
    if (a.pose.empty() && a.preset.empty() && a.ik.empty())
        throw UsageError("--pose", "give --pose FILE, --preset NAME or --ik TARGETS.json");
    if (!a.pose.empty() && !a.preset.empty())
        throw UsageError("--preset", "give --pose or --preset, not both");
    a.options.skinning = fetus::skinningMethodFromName(a.skinning);
    a.options.jointLimits = a.jointLimits;
    std::string surfaces = a.input;
    if (std::filesystem::is_directory(a.input)) {
        surfaces = a.input + "/surfaces.vdb";
        if (!std::filesystem::exists(surfaces)) surfaces = a.input + "/model.vdb";
    }
    io::requireFile(surfaces);
    const openvdb::GridPtrVec ufu = io::readVdb(surfaces);
    const io::Landmarks lm = io::readLandmarks(a.landmarks);

    // The pose request; a glTF pose needs the armature, so it is read after a first build.
    fetus::PoseRequest request;
    const std::string poseExt = io::extensionOf(a.pose);
    const bool gltfPose = poseExt == ".gltf" || poseExt == ".glb";
    if (!a.preset.empty()) request.spec = fetus::readPreset(a.preset);
    if (!a.pose.empty() && !gltfPose) request.spec = fetus::readPoseFile(a.pose);
    if (!a.ik.empty()) request.targets = fetus::readIkTargets(a.ik);
    if (gltfPose) {
        io::requireFile(a.pose);
        openvdb::FloatGrid::Ptr body;
        for (const auto& g : ufu)
            if (tissueIdOf(*g) == 20) body = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        const fetus::Armature arm =
            fetus::buildArmature(lm, body.get(), fetus::readJointLimits(a.options.jointLimits));
        request.spec.pose = fetus::readGltfPose(a.pose, arm);
        request.spec.absoluteRoot = request.spec.pose.root;  // the file's root, in world terms
        request.spec.pose.root = Eigen::Isometry3d::Identity();
        request.spec.name = a.pose;
    }

    auto progress = makeProgress();
    auto* intr = globalOptions().quiet ? nullptr : &progress;
    if (intr) intr->start("pose: weights, pose, fit and the UFU around the fetus");
    fetus::RepositionResult r = fetus::repositionFetus(ufu, lm, request, a.options, intr);
    if (intr) intr->end();

    nlohmann::json report = r.report;
    report["command"] = "pose";
    report["femo_version"] = version();
    report["inputs"] = {{"ufu", surfaces},
                        {"landmarks", a.landmarks},
                        {"pose", a.pose},
                        {"preset", a.preset},
                        {"ik", a.ik}};
    report["options"] = {{"skinning", a.skinning},
                         {"clearance_mm", a.options.clearanceMm},
                         {"strict", a.options.strict},
                         {"allow_outside", a.options.allowOutside}};
    bool ikShort = false;
    for (const auto& t : report["ik"])
        if (t["residual_mm"].get<double>() > 1.0) ikShort = true;

    // Everything is computed: write (each file atomically).
    io::makeDirectories(a.out);
    openvdb::MetaMap fileMeta;
    fileMeta.insertMeta(meta::kSource, openvdb::StringMetadata("femo pose"));
    io::writeVdb(a.out + "/model.vdb", r.grids, fileMeta);
    io::writeMesh(a.out + "/fetal_body.ply", r.posedEnvelope);
    nlohmann::json meshes = nlohmann::json::array({"fetal_body.ply"});
    for (const auto& [id, mesh] : r.posedOrgans) {
        std::string name;
        for (const auto& g : r.grids)
            if (tissueIdOf(*g) == id) name = g->getName();
        io::writeMesh(a.out + "/" + name + ".ply", mesh);
        meshes.push_back(name + ".ply");
    }
    report["meshes"] = meshes;
    fetus::writeRiggedGltf(a.out + "/fetus.gltf", r.restEnvelope, r.weights, r.armature, r.pose);
    io::writeJson(a.out + "/pose.json", r.report["pose"]);
    report["peak_memory_mb"] = peakMemoryMb();
    report["seconds_total"] =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    io::writeJson(a.out + "/report.json", report);
    if (ikShort)
        std::fprintf(stderr,
                     "femo: warning: %s: an IK target was not reached within 1 mm (see "
                     "report.json, ik)\n",
                     a.ik.c_str());
    if (!globalOptions().quiet)
        std::printf(
            "femo pose: volume %+.2f %%, least clearance %.2f mm, %zu clamped joints, "
            "%.1f s -> %s\n",
            report["envelope"]["volume_change_percent"].get<double>(),
            report["cavity"]["least_clearance_mm"].get<double>(),
            report["joint_limits_clamped"].size(), report["seconds_total"].get<double>(),
            a.out.c_str());
}

void setupPose(CLI::App& parent) {
    auto a = std::make_shared<PoseArgs>();
    auto* cmd = parent.add_subcommand(
        "pose",
        "Pose a segmented fetus with its 21-bone armature and make its UFU consistent (sec. VI)");
    cmd->add_option("input", a->input, "The UFU's level sets (surfaces.vdb) or a femo mesh folder")
        ->required();
    cmd->add_option(
           "--landmarks", a->landmarks,
           "The 22 fetal landmarks (landmarks.json of femo phantom, or a Slicer .mrk.json)")
        ->required();
    cmd->add_option("--pose", a->pose,
                    "Pose file (JSON: bone rotations, presentation, root) or a glTF pose");
    cmd->add_option("--preset", a->preset,
                    "original, cephalic, breech_frank, breech_complete, transverse, flexed, "
                    "extended");
    cmd->add_option("--ik", a->ik, "IK targets {\"targets\": {effector: [x, y, z]}}");
    cmd->add_option("--skinning", a->skinning, "lbs or dqs (default dqs)");
    auto& o = a->options;
    cmd->add_option("--clearance", o.clearanceMm,
                    "Least distance of the fetus to the cavity wall, mm (default 1)");
    cmd->add_option("--joint-limits", a->jointLimits, "Joint-limit file (default femo's)");
    cmd->add_flag("--strict", o.strict, "A pose outside the joint limits is an error");
    cmd->add_flag("--allow-outside", o.allowOutside,
                  "Keep a pose that cannot be fitted in the cavity");
    cmd->add_option("--out", a->out, "Output folder")->required();
    nameFlags(cmd, {{"clearanceMm", "--clearance"}, {"skinning", "--skinning"}});
    cmd->callback([a] { run(*a); });
}

CommandRegistrar reg("pose", 57, &setupPose);

}  // namespace
}  // namespace femo::tools
