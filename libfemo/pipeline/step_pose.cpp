// femo pose SURFACES.vdb|DIR --landmarks JSON (--pose FILE | --preset NAME | --ik TARGETS.json)
//           [--skinning lbs|dqs] [--clearance MM] [--strict] [--rigid-uterus] [--allow-outside]
//           --out DIR
// -> DIR/model.vdb (the whole UFU, posed), DIR/<tissue>.ply (the posed fetus and organs),
//    DIR/fetus.gltf (rigged, posed), DIR/pose.json (the pose applied), DIR/report.json
// (Bibin et al., IEEE TBME 2010, sec. VI; the algorithm is in libfemo/fetus/reposition.h)
#include <chrono>
#include <filesystem>

#include "libfemo/core/metadata.h"
#include "libfemo/core/process.h"
#include "libfemo/fetus/gltf.h"
#include "libfemo/fetus/reposition.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "steps.h"

namespace femo::pipeline {
namespace {

class PoseStep final : public Step {
  public:
    PoseStep() {
        param("input", &input_, "The UFU's level sets (surfaces.vdb) or a femo mesh folder")
            .need()
            .asPositional()
            .input();
        param("landmarks", &landmarks_,
              "The 22 fetal landmarks (landmarks.json of femo phantom, or a Slicer .mrk.json)")
            .need()
            .input();
        param("pose", &pose_, "Pose file (JSON: bone rotations, presentation, root) or a glTF pose")
            .input();
        param("preset", &preset_,
              "original, cephalic, breech_frank, breech_complete, transverse, flexed, extended");
        param("ik", &ik_, "IK targets {\"targets\": {effector: [x, y, z]}}").input();
        param("skinning", &skinning_, "lbs or dqs (default dqs)");
        param("clearance", &options_.clearanceMm,
              "Least distance of the fetus to the cavity wall, mm (default 1)")
            .field("clearanceMm");
        param("joint-limits", &jointLimits_, "Joint-limit file (default femo's)").input();
        param("strict", &options_.strict, "A pose outside the joint limits is an error");
        param("rigid-uterus", &options_.rigidUterus,
              "The uterus as segmented: a posed fetus that does not fit is refused (default: "
              "the uterus yields)");
        param("allow-outside", &options_.allowOutside,
              "Keep a pose that cannot be fitted in the cavity");
        param("out", &out_, "Output folder").need().outputFolder();
    }
    std::string name() const override { return "pose"; }
    std::string description() const override {
        return "Pose a segmented fetus with its 21-bone armature and make its UFU consistent "
               "(sec. VI)";
    }

    StepOutcome run(const StepContext& ctx) override {
        const auto t0 = std::chrono::steady_clock::now();
        if (out_.empty())
            throw ParameterError(Subject::parameter("out"), "an output folder is required");
        if (pose_.empty() && preset_.empty() && ik_.empty())
            throw ParameterError(Subject::parameter("pose"),
                                 "give a pose file, a preset or IK targets (ik)");
        if (!pose_.empty() && !preset_.empty())
            throw ParameterError(Subject::parameter("preset"),
                                 "give a pose file or a preset, not both");
        fetus::RepositionOptions options = options_;
        options.skinning = fetus::skinningMethodFromName(skinning_);
        options.jointLimits = jointLimits_;
        std::string surfaces = input_;
        if (std::filesystem::is_directory(input_)) {
            surfaces = input_ + "/surfaces.vdb";
            if (!std::filesystem::exists(surfaces)) surfaces = input_ + "/model.vdb";
        }
        io::requireFile(surfaces);
        const openvdb::GridPtrVec ufu = io::readVdb(surfaces);
        const io::Landmarks lm = io::readLandmarks(landmarks_);

        // The pose request; a glTF pose needs the armature, so it is read after a first build.
        fetus::PoseRequest request;
        const std::string poseExt = io::extensionOf(pose_);
        const bool gltfPose = poseExt == ".gltf" || poseExt == ".glb";
        if (!preset_.empty()) request.spec = fetus::readPreset(preset_);
        if (!pose_.empty() && !gltfPose) request.spec = fetus::readPoseFile(pose_);
        if (!ik_.empty()) request.targets = fetus::readIkTargets(ik_);
        if (gltfPose) {
            io::requireFile(pose_);
            openvdb::FloatGrid::Ptr body;
            for (const auto& g : ufu)
                if (tissueIdOf(*g) == 20) body = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
            const fetus::Armature arm =
                fetus::buildArmature(lm, body.get(), fetus::readJointLimits(options.jointLimits));
            request.spec.pose = fetus::readGltfPose(pose_, arm);
            request.spec.absoluteRoot = request.spec.pose.root;  // the file's root, in world terms
            request.spec.pose.root = Eigen::Isometry3d::Identity();
            request.spec.name = pose_;
        }

        auto* intr = ctx.bar();
        if (intr) intr->start("pose: weights, pose, fit and the UFU around the fetus");
        fetus::RepositionResult r = fetus::repositionFetus(ufu, lm, request, options, intr);
        if (intr) intr->end();

        nlohmann::json report = fetus::toJson(r.report);
        report["command"] = "pose";
        report["femo_version"] = version();
        report["inputs"] = {{"ufu", surfaces},
                            {"landmarks", landmarks_},
                            {"pose", pose_},
                            {"preset", preset_},
                            {"ik", ik_}};
        report["options"] = {{"skinning", skinning_},
                             {"clearance_mm", options.clearanceMm},
                             {"strict", options.strict},
                             {"rigid_uterus", options.rigidUterus},
                             {"allow_outside", options.allowOutside}};
        // The IK target furthest from its effector, when one is further than 1 mm.
        const fetus::IkResult* ikShort = nullptr;
        for (const auto& t : r.report.ik)
            if (t.residualMm > 1.0 && (!ikShort || t.residualMm > ikShort->residualMm))
                ikShort = &t;

        // Everything is computed: write (each file atomically).
        io::makeDirectories(out_);
        openvdb::MetaMap fileMeta;
        fileMeta.insertMeta(meta::kSource, openvdb::StringMetadata("femo pose"));
        io::writeVdb(out_ + "/model.vdb", r.grids, fileMeta);
        io::writeMesh(out_ + "/fetal_body.ply", r.posedEnvelope);
        nlohmann::json meshes = nlohmann::json::array({"fetal_body.ply"});
        for (const auto& [id, mesh] : r.posedOrgans) {
            std::string name;
            for (const auto& g : r.grids)
                if (tissueIdOf(*g) == id) name = g->getName();
            io::writeMesh(out_ + "/" + name + ".ply", mesh);
            meshes.push_back(name + ".ply");
        }
        report["meshes"] = meshes;
        fetus::writeRiggedGltf(out_ + "/fetus.gltf", r.restEnvelope, r.weights, r.armature, r.pose);
        io::writeJson(out_ + "/pose.json", report["pose"]);
        report["peak_memory_mb"] = peakMemoryMb();
        const double secondsTotal = secondsSince(t0);
        report["seconds_total"] = secondsTotal;
        io::writeJson(out_ + "/report.json", report);
        if (ikShort)
            ctx.tell("femo: warning: " + ik_ + ": " + ikShort->effector +
                     formatted(" ends %.1f mm from its target (unreachable within the joint "
                               "limits; report.json, ik)",
                               ikShort->residualMm));
        if (const auto& c = r.report.jointLimitsClamped; !c.empty())
            ctx.tell("femo: warning: " + (pose_.empty() ? preset_ : pose_) + ": " +
                     std::to_string(c.size()) + " joint" + (c.size() > 1 ? "s" : "") +
                     " beyond the limits clamped (" + c.front().bone +
                     formatted(" [%.0f, %.0f, %.0f] -> [%.0f, %.0f, %.0f] deg",
                               c.front().requestedDeg[0], c.front().requestedDeg[1],
                               c.front().requestedDeg[2], c.front().appliedDeg[0],
                               c.front().appliedDeg[1], c.front().appliedDeg[2]) +
                     (c.size() > 1 ? ", ..." : "") + "; --strict refuses it)");
        return {report,
                formatted("femo pose: volume %+.2f %%, least clearance %.2f mm, %zu clamped "
                          "joints, %.1f s -> %s",
                          r.report.envelope.levelSetVolumeChangePercent,
                          r.report.cavity.leastClearanceMm, r.report.jointLimitsClamped.size(),
                          secondsTotal, out_.c_str())};
    }

  private:
    std::string input_, landmarks_, pose_, preset_, ik_, skinning_ = "dqs", jointLimits_, out_;
    fetus::RepositionOptions options_;
};

}  // namespace

std::unique_ptr<Step> makePoseStep() {
    return std::make_unique<PoseStep>();
}

}  // namespace femo::pipeline
