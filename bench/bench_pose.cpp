// bench_pose SURFACES.vdb LANDMARKS.json
// The goals of `femo pose` (docs/performance.md, "Fetal pose"), on a `femo mesh` surfaces.vdb and
// the phantom's landmarks: the bone-heat weights of the fetal envelope (time, at the default 1 mm
// solve voxel and on the full mesh), every preset under DQS and LBS (fetal volume change, organ
// voxels crossing the posed envelope, inverted faces, self-intersections and their contact
// area, whether it fits in the cavity) and IK residuals for reachable targets. One JSON object.
// bench/pose.sh makes the inputs (the 30 WG phantom) and runs it.
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <random>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/fetus/bone_heat.h"
#include "libfemo/fetus/pose.h"
#include "libfemo/fetus/reposition.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/vdb_io.h"

namespace {
double seconds(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

int main(int argc, char** argv) {
    using namespace femo;
    using namespace femo::fetus;
    if (argc < 3) {
        std::fprintf(stderr, "usage: bench_pose SURFACES.vdb LANDMARKS.json\n");
        return 2;
    }
    try {
        openvdb::initialize();
        const auto ufu = io::readVdb(argv[1]);
        const auto lm = io::readLandmarks(argv[2]);
        openvdb::FloatGrid::Ptr body;
        for (const auto& g : ufu)
            if (tissueIdOf(*g) == 20) body = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        if (!body) throw InvalidInput(Subject::file(argv[1]), "no fetal body");
        nlohmann::json out;
        const TriangleMesh mesh = meshFromLevelSet(*body);
        const Armature arm = buildArmature(lm, body.get(), readJointLimits());
        out["envelope_vertices"] = mesh.points.size();
        for (double solve : {1.0, 0.0}) {
            BoneHeatOptions o;
            o.solveVoxelMm = solve;
            BoneHeatReport rep;
            const auto t0 = std::chrono::steady_clock::now();
            boneHeatWeights(mesh, arm, body.get(), o, &rep);
            out["weights"].push_back({{"solve_voxel_mm", solve},
                                      {"solve_vertices", rep.solveVertices},
                                      {"seconds", seconds(t0)},
                                      {"factor_seconds", rep.factorSeconds},
                                      {"visibility_seconds", rep.visibilitySeconds},
                                      {"vertices_seeing_no_bone", rep.verticesSeeingNoBone}});
        }
        for (const std::string& name : presetNames())
            for (SkinningMethod m : {SkinningMethod::DualQuaternion, SkinningMethod::Linear}) {
                PoseRequest req;
                req.spec = readPreset(name);
                RepositionOptions o;
                o.skinning = m;
                o.allowOutside = true;
                const auto t0 = std::chrono::steady_clock::now();
                const auto r = repositionFetus(ufu, lm, req, o);
                std::int64_t crossing = 0;
                nlohmann::json clipped = nlohmann::json::object();
                for (const auto& organ : r.report.organs) {
                    crossing += organ.voxelsCrossingEnvelope;
                    if (organ.mlClippedToEnvelope > 0)
                        clipped[organ.name] = organ.mlClippedToEnvelope;
                }
                const CavityReport& c = r.report.cavity;
                const PosedEnvelopeReport& e = r.report.envelope;
                out["presets"].push_back(
                    {{"preset", name},
                     {"skinning", skinningMethodName(m)},
                     {"seconds", seconds(t0)},
                     {"volume_change_percent", e.volumeChangePercent},
                     {"level_set_volume_change_percent", e.levelSetVolumeChangePercent},
                     {"organ_voxels_crossing_envelope", crossing},
                     {"inverted_faces", e.invertedFaces},
                     {"self_intersecting_pairs", e.selfIntersections.pairs},
                     {"contact_area_mm2", e.selfIntersections.intersectingAreaMm2},
                     {"closed", e.closed},
                     {"organ_ml_clipped", clipped},
                     {"fits", c.fits},
                     {"least_clearance_mm", c.leastClearanceMm},
                     {"clearance_as_segmented_mm", c.clearanceAsSegmentedMm},
                     {"fit_centroid_shift_mm", c.fitCentroidShiftMm},
                     {"fit_rotation_deg", c.fitRotationDeg},
                     {"timing", toJson(r.report)["timing"]}});
            }
        // IK: targets the effectors reach under random poses within the joint limits.
        std::mt19937 rng(2026);
        std::uniform_real_distribution<double> u(-30, 30);
        double worst = 0;
        int trials = 0;
        for (int t = 0; t < 20; ++t)
            for (const char* eff : {"hand_l", "hand_r", "foot_l", "foot_r", "head"}) {
                Pose goal;
                for (int j : ikChain(eff))
                    goal.eulerDeg[j] = Eigen::Vector3d(u(rng), u(rng), u(rng));
                clampToLimits(arm, goal);
                const int tip = ikChain(eff).back();
                Pose pose;
                const auto r = solveIk(
                    arm, pose, {{eff, forwardKinematics(arm, goal)[tip] * arm.bones[tip].end}});
                worst = std::max(worst, r[0].residualMm);
                ++trials;
            }
        out["ik"] = {{"reachable_targets", trials}, {"worst_residual_mm", worst}};
        rusage ru{};
        getrusage(RUSAGE_SELF, &ru);
        out["peak_memory_mb"] = double(ru.ru_maxrss) / 1024.0;
        std::printf("%s\n", out.dump().c_str());
    } catch (const femo::Error& e) {
        std::fprintf(stderr, "bench_pose: %s\n", e.what());
        return 1;
    }
    return 0;
}
