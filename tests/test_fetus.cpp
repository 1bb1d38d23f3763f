// Tests of libfemo/fetus (armature, bone heat, skinning, posing, glTF) and of `femo pose`, on a
// synthetic stick-figure fetus whose geometry is known exactly.
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/fetus/armature.h"
#include "libfemo/fetus/bone_heat.h"
#include "libfemo/fetus/gltf.h"
#include "libfemo/fetus/pose.h"
#include "libfemo/fetus/reposition.h"
#include "libfemo/fetus/skinning.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"
#include "test_support.h"

namespace femo::fetus {
namespace {

using openvdb::Vec3d;

/// A stick-figure fetus standing head up (fetal frame = world: x left, y dorsal, z cranial),
/// limbs held away from the trunk so each segment's skin is its own.
io::Landmarks stickLandmarks(const Vec3d& offset = Vec3d(0.0)) {
    const std::map<std::string, Vec3d> p = {{"sacrum", {0, 0, 0}},
                                            {"bladder", {0, -12, -8}},
                                            {"t10", {0, 0, 45}},
                                            {"c7", {0, 0, 90}},
                                            {"c1", {0, 0, 104}},
                                            {"cortex_center", {0, -4, 128}},
                                            {"humeral_head_l", {22, 0, 86}},
                                            {"elbow_l", {48, 0, 70}},
                                            {"wrist_l", {72, 0, 56}},
                                            {"metacarpus_l", {82, 0, 50}},
                                            {"humeral_head_r", {-22, 0, 86}},
                                            {"elbow_r", {-48, 0, 70}},
                                            {"wrist_r", {-72, 0, 56}},
                                            {"metacarpus_r", {-82, 0, 50}},
                                            {"femoral_head_l", {14, 0, -6}},
                                            {"knee_l", {26, 0, -50}},
                                            {"ankle_l", {34, 0, -92}},
                                            {"metatarsus_l", {34, -14, -98}},
                                            {"femoral_head_r", {-14, 0, -6}},
                                            {"knee_r", {-26, 0, -50}},
                                            {"ankle_r", {-34, 0, -92}},
                                            {"metatarsus_r", {-34, -14, -98}}};
    io::Landmarks lm;
    for (const auto& [k, v] : p) lm.points[k] = v + offset;
    return lm;
}

/// The envelope: round cones along the bones, a head sphere, a thick trunk.
shape::ShapePtr stickBody(const io::Landmarks& lm) {
    const auto P = [&](const char* n) { return lm.at(n); };
    std::vector<shape::ShapePtr> parts = {shape::roundCone(P("sacrum"), P("c7"), 20, 17),
                                          shape::sphere(P("cortex_center"), 24),
                                          shape::capsule(P("c7"), P("c1"), 9)};
    for (const char* s : {"l", "r"}) {
        const std::string x(s);
        parts.push_back(shape::capsule(P("c7"), P(("humeral_head_" + x).c_str()), 8));
        parts.push_back(
            shape::roundCone(P(("humeral_head_" + x).c_str()), P(("elbow_" + x).c_str()), 7, 6));
        parts.push_back(
            shape::roundCone(P(("elbow_" + x).c_str()), P(("wrist_" + x).c_str()), 6, 5));
        parts.push_back(
            shape::roundCone(P(("wrist_" + x).c_str()), P(("metacarpus_" + x).c_str()), 5, 4));
        parts.push_back(
            shape::roundCone(P(("femoral_head_" + x).c_str()), P(("knee_" + x).c_str()), 9, 7));
        parts.push_back(
            shape::roundCone(P(("knee_" + x).c_str()), P(("ankle_" + x).c_str()), 7, 5));
        parts.push_back(
            shape::roundCone(P(("ankle_" + x).c_str()), P(("metatarsus_" + x).c_str()), 5, 4));
    }
    return shape::smoothUnion(parts, 2.0);
}

struct Stick {
    io::Landmarks lm;
    openvdb::FloatGrid::Ptr levelSet;
    TriangleMesh mesh;
    Armature armature;
};

const Stick& stick() {
    static const Stick s = [] {
        Stick t;
        t.lm = stickLandmarks();
        t.levelSet = shape::levelSetOfShape(*stickBody(t.lm), 1.0, 3.f);
        t.mesh = meshFromLevelSet(*t.levelSet);
        t.armature = buildArmature(t.lm, t.levelSet.get(), readJointLimits());
        return t;
    }();
    return s;
}

const SkinWeights& stickWeights() {
    static const SkinWeights w = [] {
        BoneHeatOptions o;
        o.solveVoxelMm = 0;
        return boneHeatWeights(stick().mesh, stick().armature, stick().levelSet.get(), o);
    }();
    return w;
}

TEST(Armature, BonesFollowTheLandmarksAndTheHierarchy) {
    const Armature& a = stick().armature;
    EXPECT_EQ(boneIndex("forearm_l"), 7);
    EXPECT_NEAR(a.bones[boneIndex("forearm_l")].length(),
                (stick().lm.at("wrist_l") - stick().lm.at("elbow_l")).length(), 1e-12);
    for (int j = 0; j < kBoneCount; ++j) {
        // Each bone pivots where its parent ends or starts (the joint it shares).
        const int p = kBones[j].parent;
        if (p >= 0) {
            EXPECT_TRUE((a.bones[j].joint - a.bones[p].end).norm() < 1e-12 ||
                        (a.bones[j].joint - a.bones[p].joint).norm() < 1e-12)
                << kBones[j].name;
        }
        EXPECT_NEAR(a.bones[j].frame.determinant(), 1.0, 1e-12);
        EXPECT_NEAR(
            (a.bones[j].frame.transpose() * a.bones[j].frame - Eigen::Matrix3d::Identity()).norm(),
            0.0, 1e-12);
    }
    EXPECT_NEAR(a.cranial.dot(Eigen::Vector3d(0, 0, 1)), 1.0, 1e-12);
    EXPECT_NEAR(a.left.dot(Eigen::Vector3d(1, 0, 0)), 1.0, 1e-12);
    EXPECT_NEAR(a.ventral.dot(Eigen::Vector3d(0, -1, 0)), 1.0, 1e-12);
}

TEST(Armature, BadLandmarksAreErrors) {
    io::Landmarks lm = stickLandmarks();
    lm.points["wrist_l"] = lm.points["elbow_l"];
    EXPECT_THROW(buildArmature(lm, nullptr, readJointLimits()), InvalidInput);
    lm = stickLandmarks();
    lm.points.erase("knee_r");
    EXPECT_THROW(buildArmature(lm, nullptr, readJointLimits()), InvalidInput);
    lm = stickLandmarks();
    lm.points["knee_r"] = Vec3d(-26, 80, -50);  // 80 mm behind the leg
    try {
        buildArmature(lm, stick().levelSet.get(), readJointLimits());
        FAIL() << "a landmark outside the envelope was accepted";
    } catch (const InvalidInput& e) {
        EXPECT_EQ(e.subject(), Subject::object("knee_r"));
    }
}

TEST(Armature, EulerRoundTripAndForwardKinematicsMovesOnlyTheSubtree) {
    const Eigen::Vector3d e(30, -40, 75);
    EXPECT_NEAR((eulerXyzDegFromRotation(rotationFromEulerXyzDeg(e)) - e).norm(), 0.0, 1e-9);
    const Armature& a = stick().armature;
    Pose pose;
    pose.eulerDeg[boneIndex("thigh_l")] = Eigen::Vector3d(40, 0, 0);
    const auto G = forwardKinematics(a, pose);
    const int thigh = boneIndex("thigh_l");
    for (int j = 0; j < kBoneCount; ++j) {
        bool inSubtree = false;
        for (int k = j; k >= 0; k = kBones[k].parent) inSubtree |= k == thigh;
        const double moved = (G[j] * a.bones[j].end - a.bones[j].end).norm();
        if (inSubtree)
            EXPECT_GT(moved, 5.0) << kBones[j].name;
        else
            EXPECT_EQ(moved, 0.0) << kBones[j].name;
    }
    // +X flexes the hip: the knee swings ventrally (-y), about the femoral head.
    const Eigen::Vector3d knee = G[thigh] * a.bones[thigh].end;
    EXPECT_LT(knee[1], -10.0);
    EXPECT_NEAR((knee - a.bones[thigh].joint).norm(), a.bones[thigh].length(), 1e-9);
}

TEST(Armature, PlusXFlexesAThighAndAForearmFlexedPastNinetyDegreesAtRest) {
    // The segmented fetus holds its thighs flexed about 135 degrees (the knees by the chest) and
    // its forearms about 120: +X must still flex them (the knee and the wrist swing on
    // cranially), not extend them back toward caudal.
    io::Landmarks lm = stickLandmarks();
    lm.points["knee_l"] = lm.at("femoral_head_l") + Vec3d(4, -30, 30);  // ventral is -y
    lm.points["ankle_l"] = lm.at("knee_l") + Vec3d(2, -6, -40);         // the shank hangs
    lm.points["metatarsus_l"] = lm.at("ankle_l") + Vec3d(0, -12, -4);
    lm.points["wrist_l"] = lm.at("elbow_l") + Vec3d(-6, -20, 14);
    lm.points["metacarpus_l"] = lm.at("wrist_l") + Vec3d(-2, -6, 4);
    const Armature a = buildArmature(lm, nullptr, readJointLimits());
    for (const char* name : {"thigh_l", "forearm_l"}) {
        const int j = boneIndex(name);
        const Eigen::Vector3d rest = a.bones[j].end - a.bones[j].joint;
        for (const double deg : {20.0, -20.0}) {
            Pose pose;
            pose.eulerDeg[j] = Eigen::Vector3d(deg, 0, 0);
            const Eigen::Vector3d moved = forwardKinematics(a, pose)[j] * a.bones[j].end;
            // Flexion turns the bone from caudal through ventral to cranial: its end rises.
            if (deg > 0)
                EXPECT_GT(moved[2], a.bones[j].end[2] + 0.1 * rest.norm()) << name;
            else
                EXPECT_LT(moved[2], a.bones[j].end[2] - 0.1 * rest.norm()) << name;
        }
    }
    // A limb pointing caudally keeps the trunk's rule: the same frame as before.
    const Armature s = stick().armature;
    const int leg = boneIndex("leg_r");
    const Eigen::Vector3d y = (s.bones[leg].end - s.bones[leg].joint).normalized();
    Eigen::Vector3d z = s.ventral - s.ventral.dot(y) * y;
    EXPECT_NEAR((s.bones[leg].frame.col(2) - z.normalized()).norm(), 0.0, 1e-9);
}

TEST(Armature, JointLimitsClampAndReport) {
    const Armature& a = stick().armature;
    Pose pose;
    pose.eulerDeg[boneIndex("leg_l")] = Eigen::Vector3d(60, 0, 0);  // knee hyperextended
    pose.eulerDeg[boneIndex("neck")] = Eigen::Vector3d(20, 0, 0);   // within range
    const auto clamped = clampToLimits(a, pose);
    ASSERT_EQ(clamped.size(), 1u);
    EXPECT_EQ(clamped[0].bone, "leg_l");
    // "straight" reference: the knee's range [-150, 10] counts the rest bend (the angle
    // between thigh and leg, a knee bends with -X) against it.
    const Eigen::Vector3d th =
        (a.bones[boneIndex("thigh_l")].end - a.bones[boneIndex("thigh_l")].joint).normalized();
    const Eigen::Vector3d lg =
        (a.bones[boneIndex("leg_l")].end - a.bones[boneIndex("leg_l")].joint).normalized();
    const double rest = std::acos(th.dot(lg)) * 180.0 / M_PI;
    EXPECT_NEAR(pose.eulerDeg[boneIndex("leg_l")][0], 10.0 + rest, 1e-6);
    EXPECT_EQ(pose.eulerDeg[boneIndex("neck")][0], 20.0);
}

TEST(BoneHeat, WeightsArePartitionsOfUnityAndLocal) {
    const SkinWeights& w = stickWeights();
    const TriangleMesh& m = stick().mesh;
    ASSERT_EQ(w.size(), m.points.size());
    const Armature& a = stick().armature;
    const int forearm = boneIndex("forearm_l");
    std::size_t onForearm = 0, forearmWins = 0;
    for (std::size_t v = 0; v < w.size(); ++v) {
        double sum = 0;
        for (int k = 0; k < SkinWeights::kMaxInfluences; ++k) {
            EXPECT_GE(w.weights[v][k], 0.f);
            EXPECT_LE(w.weights[v][k], 1.f);
            sum += w.weights[v][k];
        }
        ASSERT_NEAR(sum, 1.0, 1e-5);
        // Vertices around the middle of the forearm: its weight must be the largest.
        const Eigen::Vector3d p(m.points[v][0], m.points[v][1], m.points[v][2]);
        Eigen::Vector3d q;
        const double d = distanceToSegment(p, a.bones[forearm].joint, a.bones[forearm].end, &q);
        const double t = (q - a.bones[forearm].joint).norm() / a.bones[forearm].length();
        if (d < 8.0 && t > 0.3 && t < 0.7) {
            ++onForearm;
            forearmWins += w.dominant(v) == forearm;
            EXPECT_GT(w.weight(v, forearm), 0.8f);
        }
    }
    ASSERT_GT(onForearm, 50u);
    EXPECT_EQ(forearmWins, onForearm);
}

TEST(BoneHeat, ACoarseSolveInterpolatedAgreesWithTheFullSolve) {
    BoneHeatOptions o;
    o.solveVoxelMm = 2.0;
    BoneHeatReport rep;
    const SkinWeights coarse =
        boneHeatWeights(stick().mesh, stick().armature, stick().levelSet.get(), o, &rep);
    EXPECT_LT(rep.solveVertices, stick().mesh.points.size() / 2);
    const SkinWeights& full = stickWeights();
    double mean = 0;
    std::size_t sameDominant = 0;
    for (std::size_t v = 0; v < full.size(); ++v) {
        double diff = 0;
        for (int j = 0; j < kBoneCount; ++j)
            diff += std::abs(full.weight(v, j) - coarse.weight(v, j));
        mean += diff;
        sameDominant += full.dominant(v) == coarse.dominant(v);
    }
    mean /= double(full.size());
    EXPECT_LT(mean, 0.05);  // L1 over the bones, per vertex
    EXPECT_GT(double(sameDominant) / double(full.size()), 0.97);
}

TEST(Skinning, IdentityPoseReproducesTheMeshExactly) {
    const Pose rest;
    const auto G = forwardKinematics(stick().armature, rest);
    for (SkinningMethod m : {SkinningMethod::Linear, SkinningMethod::DualQuaternion}) {
        const TriangleMesh out = skinMesh(stick().mesh, stickWeights(), G, m);
        ASSERT_EQ(out.points.size(), stick().mesh.points.size());
        for (std::size_t v = 0; v < out.points.size(); ++v)
            ASSERT_EQ(out.points[v], stick().mesh.points[v]) << skinningMethodName(m);
    }
}

TEST(Skinning, ABoneMovesOnlyTheVerticesItsSubtreeWeighs) {
    Pose pose;
    pose.eulerDeg[boneIndex("forearm_l")] = Eigen::Vector3d(45, 0, 0);
    const auto G = forwardKinematics(stick().armature, pose);
    const SkinWeights& w = stickWeights();
    const TriangleMesh out = skinMesh(stick().mesh, w, G, SkinningMethod::DualQuaternion);
    std::size_t moved = 0;
    for (std::size_t v = 0; v < out.points.size(); ++v) {
        const float sub = w.weight(v, boneIndex("forearm_l")) + w.weight(v, boneIndex("hand_l"));
        const double d = (out.points[v] - stick().mesh.points[v]).length();
        if (sub == 0.f)
            ASSERT_EQ(d, 0.0) << v;
        else if (d > 1.0)
            ++moved;
    }
    EXPECT_GT(moved, 200u);
}

/// A closed tube along z from 0 to 2L, two bones meeting at z = L, weights blended over the
/// middle third: the classic candy-wrapper and collapsing-elbow setting of Kavan et al. 2008.
TEST(Skinning, DualQuaternionsKeepTheVolumeOfABentTwistedTubeWhereLinearBlendingLosesIt) {
    const double R = 10, L = 60;
    TriangleMesh tube;
    const int nz = 120, na = 48;
    for (int i = 0; i <= nz; ++i)
        for (int k = 0; k < na; ++k) {
            const double a = 2 * M_PI * k / na, z = 2 * L * i / nz;
            tube.points.emplace_back(float(R * std::cos(a)), float(R * std::sin(a)), float(z));
        }
    const auto id = [&](int i, int k) { return std::uint32_t(i * na + (k % na)); };
    for (int i = 0; i < nz; ++i)
        for (int k = 0; k < na; ++k) {
            tube.triangles.emplace_back(id(i, k), id(i, k + 1), id(i + 1, k + 1));
            tube.triangles.emplace_back(id(i, k), id(i + 1, k + 1), id(i + 1, k));
        }
    const std::uint32_t c0 = std::uint32_t(tube.points.size()), c1 = c0 + 1;
    tube.points.emplace_back(0.f, 0.f, 0.f);
    tube.points.emplace_back(0.f, 0.f, float(2 * L));
    for (int k = 0; k < na; ++k) {
        tube.triangles.emplace_back(c0, id(0, k + 1), id(0, k));
        tube.triangles.emplace_back(c1, id(nz, k), id(nz, k + 1));
    }
    const double v0 = enclosedVolume(tube);
    ASSERT_NEAR(v0, M_PI * R * R * 2 * L, 0.01 * v0);
    // Two bones: 0 fixed, 1 rotated about (0, 0, L) by a 90 deg bend and a 90 deg twist.
    SkinWeights w;
    for (const auto& p : tube.points) {
        const double t = std::clamp((p[2] - 2 * L / 3) / (2 * L / 3), 0.0, 1.0);
        w.bones.push_back({0, 1, 0, 0});
        w.weights.push_back({float(1 - t), float(t), 0.f, 0.f});
    }
    std::array<Eigen::Isometry3d, kBoneCount> G;
    G.fill(Eigen::Isometry3d::Identity());
    const Eigen::Vector3d pivot(0, 0, L);
    const Eigen::Matrix3d Rb = (Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()) *
                                Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()))
                                   .toRotationMatrix();
    G[1].linear() = Rb;
    G[1].translation() = pivot - Rb * pivot;
    const double lbs = enclosedVolume(skinMesh(tube, w, G, SkinningMethod::Linear)) / v0 - 1;
    const double dqs =
        enclosedVolume(skinMesh(tube, w, G, SkinningMethod::DualQuaternion)) / v0 - 1;
    std::printf("bent twisted tube: volume change LBS %.2f %%, DQS %.2f %%\n", 100 * lbs,
                100 * dqs);
    EXPECT_LT(lbs, -0.05);  // linear blending collapses the joint
    EXPECT_LT(std::abs(dqs), 0.5 * std::abs(lbs));
}

TEST(Ik, ReachesAReachableTargetAndReportsAnUnreachableOne) {
    const Armature& a = stick().armature;
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-25, 25);
    for (const char* eff : {"hand_l", "foot_r", "head"}) {
        Pose goal;
        for (int j : ikChain(eff)) goal.eulerDeg[j] = Eigen::Vector3d(u(rng), u(rng), u(rng));
        clampToLimits(a, goal);
        const int tip = ikChain(eff).back();
        const Eigen::Vector3d target = forwardKinematics(a, goal)[tip] * a.bones[tip].end;
        Pose pose;
        const auto r = solveIk(a, pose, {{eff, target}});
        ASSERT_EQ(r.size(), 1u);
        EXPECT_LT(r[0].residualMm, 1.0) << eff;
        Pose limited = pose;
        EXPECT_TRUE(clampToLimits(a, limited).empty()) << eff;
    }
    Pose pose;
    const Eigen::Vector3d far(500, 0, 0);
    const auto r = solveIk(a, pose, {{"hand_l", far}});
    EXPECT_GT(r[0].residualMm, 300.0);
    EXPECT_LT(r[0].residualMm, (far - Eigen::Vector3d(82, 0, 50)).norm());  // it got closer
    EXPECT_THROW(solveIk(a, pose, {{"elbow_l", far}}), InvalidInput);
}

TEST(PoseFile, EulerAndAxisAngleAgreeAndBadKeysAreNamed) {
    const PoseSpec a = poseFromJson(
        nlohmann::json::parse(R"({"bones": {"arm_l": {"euler_xyz_deg": [30, 0, 0]}}})"), "a");
    const PoseSpec b = poseFromJson(
        nlohmann::json::parse(
            R"({"bones": {"arm_l": {"axis_angle_deg": {"axis": [1, 0, 0], "angle": 30}}}})"),
        "b");
    EXPECT_NEAR((a.pose.eulerDeg[6] - b.pose.eulerDeg[6]).norm(), 0.0, 1e-9);
    try {
        poseFromJson(nlohmann::json::parse(R"({"bones": {"tail": {"euler_xyz_deg": [1, 2, 3]}}})"),
                     "p.json");
        FAIL();
    } catch (const IoError& e) {
        EXPECT_NE(e.reason().find("bones.tail"), std::string::npos) << e.reason();
    }
    // An unknown key is named with the keys the object may hold (io::requireKnownKeys).
    try {
        poseFromJson(nlohmann::json::parse(R"({"bone": {}})"), "p");
        FAIL();
    } catch (const InvalidInput& e) {
        EXPECT_EQ(e.reason(),
                  "unknown key 'bone' (keys: presentation, bones, root, notes, source, "
                  "convention)");
    }
    try {
        poseFromJson(nlohmann::json::parse(R"({"root": {"euler_xyz_deg": [0, 0, 0], "shift": 1}})"),
                     "p");
        FAIL();
    } catch (const InvalidInput& e) {
        EXPECT_EQ(e.reason(),
                  "root: unknown key 'shift' (keys: euler_xyz_deg, axis_angle_deg, "
                  "translation_mm)");
    }
    // A point that is not three finite numbers is a malformed file (io::vec3FromJson).
    try {
        poseFromJson(nlohmann::json::parse(R"({"root": {"translation_mm": [0, "1", 0]}})"), "p");
        FAIL();
    } catch (const IoError& e) {
        EXPECT_EQ(e.reason(), "root.translation_mm: must be an array of 3 finite numbers");
    }
    EXPECT_THROW(poseFromJson(nlohmann::json::parse(R"({"presentation": "sideways"})"), "p"),
                 IoError);
    for (const auto& name : presetNames()) EXPECT_NO_THROW(readPreset(name)) << name;
    EXPECT_GE(presetNames().size(), 7u);
    EXPECT_THROW(readPreset("cartwheel"), InvalidInput);
}

TEST(PoseFile, PresentationTurnsTheFetalAxisRelativeToTheUterus) {
    const Eigen::Vector3d up(0, 0, 1), pivot(0, 0, 50), cranial(0.2, 0, 0.98);
    const Eigen::Vector3d c = cranial.normalized();
    const auto ceph = presentationRoot(Presentation::Cephalic, c, up, pivot);
    EXPECT_NEAR((ceph.linear() * c).dot(-up), 1.0, 1e-9);
    EXPECT_NEAR((ceph * pivot - pivot).norm(), 0.0, 1e-9);
    const auto breech = presentationRoot(Presentation::Breech, c, up, pivot);
    EXPECT_NEAR((breech.linear() * c).dot(up), 1.0, 1e-9);
    const auto tr = presentationRoot(Presentation::Transverse, c, up, pivot);
    EXPECT_NEAR((tr.linear() * c).dot(up), 0.0, 1e-9);
    EXPECT_GT((tr.linear() * c)[0], 0.99);  // on the side it leaned to
}

TEST(Gltf, TheFileValidatesAndRoundTripsAPose) {
    test::ScratchDir dir("gltf");
    Pose pose;
    pose.eulerDeg[boneIndex("thigh_r")] = Eigen::Vector3d(35, 10, -5);
    pose.eulerDeg[boneIndex("neck")] = Eigen::Vector3d(-10, 20, 0);
    pose.root.linear() =
        Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    pose.root.translation() = Eigen::Vector3d(5, -7, 11);
    const std::string path = dir.file("fetus.gltf");
    writeRiggedGltf(path, stick().mesh, stickWeights(), stick().armature, pose);

    tinygltf::Model model;
    tinygltf::TinyGLTF loader;
    std::string err, warn;
    ASSERT_TRUE(loader.LoadASCIIFromFile(&model, &err, &warn, path)) << err;
    ASSERT_EQ(model.skins.size(), 1u);
    EXPECT_EQ(model.skins[0].joints.size(), std::size_t(kBoneCount));
    const auto& prim = model.meshes.at(0).primitives.at(0);
    const std::size_t n = stick().mesh.points.size();
    for (const char* attr : {"POSITION", "JOINTS_0", "WEIGHTS_0"})
        EXPECT_EQ(model.accessors[std::size_t(prim.attributes.at(attr))].count, n) << attr;
    EXPECT_EQ(model.accessors[std::size_t(prim.indices)].count, 3 * stick().mesh.triangles.size());
    const auto& wa = model.accessors[std::size_t(prim.attributes.at("WEIGHTS_0"))];
    const auto& wv = model.bufferViews[std::size_t(wa.bufferView)];
    const float* wf = reinterpret_cast<const float*>(model.buffers[0].data.data() + wv.byteOffset);
    for (std::size_t v = 0; v < n; ++v)
        ASSERT_NEAR(wf[4 * v] + wf[4 * v + 1] + wf[4 * v + 2] + wf[4 * v + 3], 1.0f, 1e-5f);
    const auto& ibmAcc = model.accessors[std::size_t(model.skins[0].inverseBindMatrices)];
    EXPECT_EQ(ibmAcc.count, std::size_t(kBoneCount));
    // The frame: glTF (x, y, z) = femo (x, z, -y) / 1000, so the file's +Y is superior and its
    // +Z anterior; the POSITION bounds say so.
    const auto& pa = model.accessors[std::size_t(prim.attributes.at("POSITION"))];
    const MeshReport mr = analyzeMesh(stick().mesh);
    EXPECT_NEAR(pa.maxValues[0], mr.bounds.max()[0] / 1000.0, 1e-6);
    EXPECT_NEAR(pa.maxValues[1], mr.bounds.max()[2] / 1000.0, 1e-6);
    EXPECT_NEAR(pa.minValues[1], mr.bounds.min()[2] / 1000.0, 1e-6);
    EXPECT_NEAR(pa.maxValues[2], -mr.bounds.min()[1] / 1000.0, 1e-6);

    const Pose back = readGltfPose(path, stick().armature);
    const auto G0 = forwardKinematics(stick().armature, pose);
    const auto G1 = forwardKinematics(stick().armature, back);
    for (int j = 0; j < kBoneCount; ++j)
        EXPECT_NEAR((G0[j].matrix() - G1[j].matrix()).norm(), 0.0, 1e-3) << kBones[j].name;
    for (int j = 0; j < kBoneCount; ++j)
        EXPECT_NEAR((pose.eulerDeg[j] - back.eulerDeg[j]).norm(), 0.0, 1e-3) << kBones[j].name;
}

/// A UFU around the stick fetus: an ellipsoidal cavity (fluid), a wall shell, a placenta at the
/// fundus, a cord from it to the fetal belly, disjoint; stamped as `femo mesh` stamps its grids.
openvdb::GridPtrVec stickUfu(const io::Landmarks& lm, double semiZ = 150, double voxel = 1.0) {
    const TissueTable& table = TissueTable::builtin();
    const auto stamp = [&](openvdb::FloatGrid::Ptr g, int id) {
        g->setName(table.nameOf(id));
        g->setGridClass(openvdb::GRID_LEVEL_SET);
        stampTissueMetadata(*g, id, table.byId(id)->priority);
        return g;
    };
    const Vec3d centre(0, -10, 15);
    const shape::ShapePtr cavity =
        shape::ellipsoid(centre, shape::Mat3d::identity(), Vec3d(110, 90, semiZ));
    const shape::ShapePtr body = stickBody(lm);
    // The placenta on the fundus, to the fetus's left (clear of the head and hands).
    const Vec3d site = centre + Vec3d(70, 0, 0.75 * semiZ);
    const shape::ShapePtr placenta = shape::intersect({shape::sphere(site, 35), cavity});
    const shape::ShapePtr cord = shape::capsule(site, lm.at("t10") + Vec3d(0, -18, -15), 4);
    const double v = voxel;
    openvdb::GridPtrVec out;
    out.push_back(stamp(
        shape::levelSetOfShape(*shape::subtract(shape::offset(cavity, 8), {cavity}), v, 3.f), 10));
    out.push_back(stamp(shape::levelSetOfShape(*placenta, v, 3.f), 11));
    out.push_back(stamp(
        shape::levelSetOfShape(*shape::subtract(cavity, {body, placenta, cord}), v, 3.f), 12));
    out.push_back(
        stamp(shape::levelSetOfShape(*shape::subtract(cord, {body, placenta}), v, 3.f), 13));
    out.push_back(stamp(shape::levelSetOfShape(*body, v, 3.f), 20));
    out.push_back(
        stamp(shape::levelSetOfShape(*shape::sphere(lm.at("cortex_center"), 15), v, 3.f), 21));
    out.push_back(
        stamp(shape::levelSetOfShape(*shape::ellipsoid(lm.at("t10") + Vec3d(0, 0, 22),
                                                       shape::Mat3d::identity(), Vec3d(12, 8, 12)),
                                     v, 3.f),
              25));
    return out;
}

/// The command's tests read the stick UFU at 2 mm voxels: the command's work is the library's,
/// tested at 1 mm above, and every run costs an eighth as much.
struct UfuFiles {
    test::ScratchDir dir{"pose_ufu"};
    std::string vdb, landmarks;
    UfuFiles() {
        vdb = dir.file("surfaces.vdb");
        landmarks = dir.file("landmarks.json");
        io::writeVdb(vdb, stickUfu(stickLandmarks(), 150, 2.0));
        io::writeLandmarks(landmarks, stickLandmarks());
    }
};
const UfuFiles& ufuFiles() {
    static const UfuFiles f;
    return f;
}

TEST(Reposition, IdentityPoseLeavesTheUfuUntouched) {
    const openvdb::GridPtrVec ufu = stickUfu(stickLandmarks());
    PoseRequest req;
    req.spec = readPreset("original");
    const RepositionResult r = repositionFetus(ufu, stickLandmarks(), req);
    ASSERT_EQ(r.grids.size(), ufu.size());
    for (std::size_t i = 0; i < ufu.size(); ++i) EXPECT_EQ(r.grids[i], ufu[i]);  // the same grids
    EXPECT_EQ(r.report.envelope.volumeChangePercent, 0.0);
    EXPECT_FALSE(r.report.cord.rerouted);
}

TEST(Reposition, BreechTurnsTheFetusKeepsItsVolumeAndTheUfuConsistent) {
    const openvdb::GridPtrVec ufu = stickUfu(stickLandmarks());
    PoseRequest req;
    req.spec = readPreset("breech_frank");
    const RepositionResult r = repositionFetus(ufu, stickLandmarks(), req);
    const RepositionReport& rep = r.report;
    // Head toward the fundus (+z here): the posed cranial axis along the uterus axis.
    const Eigen::Vector3d cranial = posedCranialAxis(r.armature, r.bones);
    const Eigen::Vector3d& u = rep.cavity.uterusAxis;
    EXPECT_GT(u[2], 0.99);
    EXPECT_GT(cranial.dot(u), 0.9);
    EXPECT_LT(std::abs(rep.envelope.volumeChangePercent), 1.0);
    EXPECT_TRUE(rep.envelope.closed);
    EXPECT_TRUE(rep.cavity.fits);
    EXPECT_GE(rep.cavity.leastClearanceMm, 0.5);
    for (const auto& o : rep.organs) EXPECT_EQ(o.voxelsOutsideEnvelope, 0) << o.name;
    EXPECT_TRUE(rep.cord.rerouted);
    EXPECT_GT(rep.cord.leastClearanceToFetusMm, 0.0);
    // The fluid is the cavity minus the posed fetus and cord: its volume plus theirs is the
    // cavity's (to the voxel resolution).
    double fluid = 0, fetus = 0, cord = 0;
    for (const auto& g : r.grids) {
        const auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        const int id = tissueIdOf(*g);
        if (id == 12) fluid = levelSetVolume(*f);
        if (id == 20) fetus = levelSetVolume(*f);
        if (id == 13) cord = levelSetVolume(*f);
    }
    const double cavity = 4.0 / 3.0 * M_PI * 110 * 90 * 150;
    double placenta = 0;
    for (const auto& g : ufu)
        if (tissueIdOf(*g) == 11)
            placenta = levelSetVolume(*openvdb::gridPtrCast<openvdb::FloatGrid>(g));
    EXPECT_NEAR(fluid + fetus + cord + placenta, cavity, 0.02 * cavity);
}

// The posed envelope's self-intersections are counted over every pair that can cross anew: a
// limb that turns rigidly into the trunk included, not only the skinned blends at the joints.
// Then they are resolved (self_contact.h): the stick fetus is fused (its limbs and trunk one
// union of capsules), as a real segmentation is.
TEST(Reposition, SelfIntersectionsCountEveryPairThatMovedApartAndAreResolved) {
    const openvdb::GridPtrVec ufu = stickUfu(stickLandmarks());
    ASSERT_EQ(
        findSelfIntersections(meshFromLevelSet(*openvdb::gridPtrCast<openvdb::FloatGrid>(ufu[4])))
            .pairs,
        0u);
    PoseRequest req;
    req.spec = readPreset("original");
    // The left arm swung across the chest and the left thigh into the belly, beyond what
    // skinning can keep apart.
    req.spec.pose.eulerDeg[boneIndex("arm_l")] = Eigen::Vector3d(0, 0, -120);
    req.spec.pose.eulerDeg[boneIndex("thigh_l")] = Eigen::Vector3d(120, 0, 0);
    RepositionOptions o;
    o.allowOutside = true;
    o.resolveSelfContact = false;
    const RepositionResult skinned = repositionFetus(ufu, stickLandmarks(), req, o);
    const SelfIntersectionReport whole = findSelfIntersections(skinned.posedEnvelope);
    EXPECT_GT(whole.pairs, 0u);
    EXPECT_EQ(skinned.report.envelope.selfIntersections.pairs, whole.pairs);
    EXPECT_FALSE(skinned.report.envelope.selfContact.resolved);

    o.resolveSelfContact = true;
    const RepositionResult r = repositionFetus(ufu, stickLandmarks(), req, o);
    const PosedEnvelopeReport& e = r.report.envelope;
    EXPECT_EQ(e.selfIntersections.pairs, whole.pairs);  // of the skinned mesh, as before
    const SelfContactReport& c = e.selfContact;
    ASSERT_TRUE(c.resolved);
    EXPECT_EQ(findSelfIntersections(r.posedEnvelope, nullptr, 0).pairs, 0u);
    EXPECT_EQ(c.selfIntersectingPairs, 0u);
    const MeshReport m = analyzeMesh(r.posedEnvelope);
    EXPECT_TRUE(m.closed);
    EXPECT_EQ(m.components, 1);
    EXPECT_GT(c.contactAreaResolvedMm2, 100.0);  // the arm on the chest, the thigh on the belly
    EXPECT_LT(std::abs(c.volumeChangePercent), 1.0);
    EXPECT_LT(std::abs(e.levelSetVolumeChangePercent), 1.0);
    EXPECT_NEAR(e.levelSetVolumeChangePercent, c.volumeChangePercent, 1e-9);
    // The model's fetal body is that level set.
    for (const auto& g : r.grids) {
        if (tissueIdOf(*g) != 20) continue;
        EXPECT_NEAR(levelSetVolume(*openvdb::gridPtrCast<openvdb::FloatGrid>(g)),
                    c.volumeMl * 1000.0, 1e-6 * c.volumeMl * 1000.0);
    }
    ASSERT_EQ(r.report.organs.size(), 2u);
    for (const auto& organ : r.report.organs) {
        EXPECT_EQ(organ.voxelsOutsideEnvelope, 0) << organ.name;
        EXPECT_EQ(organ.mlClippedToEnvelope, 0.0) << organ.name;
        EXPECT_NEAR(organ.levelSetVolumePosedMl, organ.levelSetVolumeRestMl,
                    0.01 * organ.levelSetVolumeRestMl)
            << organ.name;
    }
}

TEST(PoseCli, WritesTheModelAndRefusesBadInput) {
    const UfuFiles& f = ufuFiles();
    test::ScratchDir out("pose_cli");
    const std::string dir = out.file("posed");
    auto r = test::runFemo("-q pose " + f.vdb + " --landmarks " + f.landmarks +
                           " --preset cephalic --out " + dir);
    ASSERT_EQ(r.status, 0) << r.err;
    for (const char* name : {"model.vdb", "fetal_body.ply", "fetal_brain.ply", "fetus.gltf",
                             "pose.json", "report.json"})
        EXPECT_TRUE(std::filesystem::exists(dir + "/" + name)) << name;
    const nlohmann::json rep = io::readJson(dir + "/report.json");
    EXPECT_EQ(rep["bones"].size(), std::size_t(kBoneCount));
    EXPECT_TRUE(rep["cavity"]["fits"].get<bool>());
    EXPECT_EQ(io::readVdb(dir + "/model.vdb").size(), 7u);
    // The applied pose reads back and reproduces the same report when given as a file.
    const std::string again = out.file("again");
    r = test::runFemo("-q pose " + f.vdb + " --landmarks " + f.landmarks + " --pose " + dir +
                      "/fetus.gltf --out " + again);
    ASSERT_EQ(r.status, 0) << r.err;
    const nlohmann::json rep2 = io::readJson(again + "/report.json");
    EXPECT_NEAR(rep2["envelope"]["volume_posed_ml"].get<double>(),
                rep["envelope"]["volume_posed_ml"].get<double>(), 0.01);
    // The same final pose: the file's root and bones, and no further fit needed.
    const auto& p1 = rep["pose"]["root_world"];
    const auto& p2 = rep2["pose"]["root_world"];
    EXPECT_NEAR(p1["angle_deg"].get<double>(), p2["angle_deg"].get<double>(), 1e-3);
    for (int k = 0; k < 3; ++k)
        EXPECT_NEAR(p1["translation_mm"][k].get<double>(), p2["translation_mm"][k].get<double>(),
                    1e-2);
    EXPECT_EQ(rep2["cavity"]["fit_rotation_deg"].get<double>(), 0.0);

    // Bad input: one line, exit 1, nothing written.
    io::Landmarks lm = stickLandmarks();
    lm.points.erase("ankle_l");
    const std::string bad = out.file("bad.json");
    io::writeLandmarks(bad, lm);
    const std::string none = out.file("none");
    r = test::runFemo("-q pose " + f.vdb + " --landmarks " + bad + " --preset flexed --out " +
                      none);
    EXPECT_EQ(r.status, 1);
    EXPECT_NE(r.err.find("femo: error: ankle_l:"), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(std::filesystem::exists(none));
    const std::string limits = out.file("limits.json");
    io::writeJson(limits, {{"bones", {{"leg_l", {{"euler_xyz_deg", {90, 0, 0}}}}}}});
    r = test::runFemo("-q pose " + f.vdb + " --landmarks " + f.landmarks + " --pose " + limits +
                      " --strict --out " + none);
    EXPECT_EQ(r.status, 1);
    EXPECT_NE(r.err.find("leg_l"), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(none));
    // Without --strict the same pose is clamped, with one warning line naming the joint.
    const std::string clamped = out.file("clamped");
    r = test::runFemo("-q pose " + f.vdb + " --landmarks " + f.landmarks + " --pose " + limits +
                      " --allow-outside --out " + clamped);
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.err.find("femo: warning: " + limits + ": 1 joint beyond the limits clamped (leg_l"),
              std::string::npos)
        << r.err;
    EXPECT_EQ(io::readJson(clamped + "/report.json")["joint_limits_clamped"].size(), 1u);
    // A turn that cannot fit: the cavity of this UFU is long, a transverse stick is longer
    // than it is wide. A rigid uterus refuses it; by default the uterus yields.
    r = test::runFemo("-q pose " + f.vdb + " --landmarks " + f.landmarks +
                      " --preset transverse --rigid-uterus --out " + none);
    EXPECT_EQ(r.status, 1);
    EXPECT_NE(r.err.find("does not fit"), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(none));
    const std::string yielded = out.file("yielded");
    r = test::runFemo("-q pose " + f.vdb + " --landmarks " + f.landmarks +
                      " --preset transverse --out " + yielded);
    ASSERT_EQ(r.status, 0) << r.err;
    const nlohmann::json y = io::readJson(yielded + "/report.json");
    EXPECT_TRUE(y["cavity"]["fits"].get<bool>());
    EXPECT_TRUE(y["uterus"]["deformed"].get<bool>());
    EXPECT_TRUE(y["uterus"]["fitted"].get<bool>());
    EXPECT_NEAR(y["uterus"]["cavity_volume_change_percent"].get<double>(), 0.0, 3.0);
    r = test::runFemo("-q pose " + f.vdb + " --landmarks " + f.landmarks +
                      " --preset transverse --allow-outside --out " + none);
    EXPECT_EQ(r.status, 0) << r.err;
    // An unreachable IK target: exit 0, a warning, the residual in the report.
    const std::string ik = out.file("ik.json");
    io::writeJson(ik, {{"targets", {{"hand_l", {400, 0, 0}}}}});
    const std::string ikDir = out.file("ik");
    r = test::runFemo("-q pose " + f.vdb + " --landmarks " + f.landmarks + " --ik " + ik +
                      " --allow-outside --out " + ikDir);
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.err.find("femo: warning: " + ik + ": hand_l ends "), std::string::npos) << r.err;
    EXPECT_GT(io::readJson(ikDir + "/report.json")["ik"][0]["residual_mm"].get<double>(), 100.0);
}

}  // namespace
}  // namespace femo::fetus
