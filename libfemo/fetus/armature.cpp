#include "libfemo/fetus/armature.h"

#include <openvdb/tools/Interpolation.h>

#include <cmath>

#include "libfemo/core/error.h"
#include "libfemo/core/text.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/json_io.h"

namespace femo::fetus {

// The method's armature table (Bibin et al. 2010, sec. VI): 21 pseudobones between the 22
// fetal landmarks, parents listed before their children.
const std::array<BoneSpec, kBoneCount> kBones = {{
    {"pelvis", "sacrum", "bladder", -1},
    {"abdomen", "sacrum", "t10", 0},
    {"thorax", "t10", "c7", 1},
    {"neck", "c7", "c1", 2},
    {"head", "c1", "cortex_center", 3},
    {"shoulder_l", "c7", "humeral_head_l", 2},
    {"arm_l", "humeral_head_l", "elbow_l", 5},
    {"forearm_l", "elbow_l", "wrist_l", 6},
    {"hand_l", "wrist_l", "metacarpus_l", 7},
    {"shoulder_r", "c7", "humeral_head_r", 2},
    {"arm_r", "humeral_head_r", "elbow_r", 9},
    {"forearm_r", "elbow_r", "wrist_r", 10},
    {"hand_r", "wrist_r", "metacarpus_r", 11},
    {"hip_l", "sacrum", "femoral_head_l", 0},
    {"thigh_l", "femoral_head_l", "knee_l", 13},
    {"leg_l", "knee_l", "ankle_l", 14},
    {"foot_l", "ankle_l", "metatarsus_l", 15},
    {"hip_r", "sacrum", "femoral_head_r", 0},
    {"thigh_r", "femoral_head_r", "knee_r", 17},
    {"leg_r", "knee_r", "ankle_r", 18},
    {"foot_r", "ankle_r", "metatarsus_r", 19},
}};

int boneIndex(const std::string& name) {
    for (int j = 0; j < kBoneCount; ++j)
        if (name == kBones[j].name) return j;
    std::string names;
    for (const auto& b : kBones) names += std::string(names.empty() ? "" : ", ") + b.name;
    throw InvalidInput(Subject::object(name), "not a bone of the armature (bones: " + names + ")");
}

std::array<JointLimit, kBoneCount> readJointLimits(const std::string& path) {
    const std::string file = path.empty() ? TissueTable::dataFile("joint_limits.json") : path;
    const nlohmann::json doc = io::readJson(file);
    std::array<JointLimit, kBoneCount> limits;
    std::array<bool, kBoneCount> seen{};
    if (!doc.is_object() || !doc.contains("bones") || !doc["bones"].is_object())
        throw IoError(Subject::file(file), "joint limits need a \"bones\" object");
    const auto vec3 = [&](const nlohmann::json& v, const std::string& what) {
        const openvdb::Vec3d deg = io::vec3FromJson(v, file, what);
        return Eigen::Vector3d(deg[0], deg[1], deg[2]);
    };
    for (const auto& [name, entry] : doc["bones"].items()) {
        int j = -1;
        try {
            j = boneIndex(name);
        } catch (const InvalidInput& e) {
            throw IoError(Subject::file(file), "bones." + name + ": " + e.reason());
        }
        if (!entry.is_object() || !entry.contains("min") || !entry.contains("max"))
            throw IoError(Subject::file(file), "bones." + name + " needs \"min\" and \"max\"");
        io::requireKnownKeys(entry, {"min", "max", "reference"}, file, "bones." + name);
        JointLimit& l = limits[j];
        l.minDeg = vec3(entry["min"], "bones." + name + ".min");
        l.maxDeg = vec3(entry["max"], "bones." + name + ".max");
        const std::string ref = entry.value("reference", std::string("rest"));
        if (ref != "rest" && ref != "straight")
            throw IoError(Subject::file(file),
                          "bones." + name + ".reference must be \"rest\" or \"straight\"");
        l.fromStraight = ref == "straight";
        for (int k = 0; k < 3; ++k)
            if (l.minDeg[k] > l.maxDeg[k])
                throw IoError(Subject::file(file), "bones." + name + ": min above max");
        if (l.minDeg[1] < -90 || l.maxDeg[1] > 90)
            throw IoError(Subject::file(file),
                          "bones." + name + ": the Y (middle Euler) angle lies in [-90, 90]");
        seen[j] = true;
    }
    for (int j = 0; j < kBoneCount; ++j)
        if (!seen[j])
            throw IoError(Subject::file(file), std::string("no limits for bone ") + kBones[j].name);
    return limits;
}

namespace {

/// Rest frame of a bone along @a y (docs in armature.h). A trunk bone's z is @a ventral made
/// orthogonal to y (or @a cranial when the bone points ventrally). A limb's z is the way its end
/// swings in flexion, from caudal through ventral to cranial: right x y, so that +X flexes a hip
/// or an elbow whatever its rest flexion (the ventral direction made orthogonal to a thigh flexed
/// past 90 degrees points caudally, and +X would extend it).
Eigen::Matrix3d restFrame(const Eigen::Vector3d& y, const Eigen::Vector3d& ventral,
                          const Eigen::Vector3d& cranial, const Eigen::Vector3d& left, bool limb) {
    Eigen::Vector3d z = limb ? Eigen::Vector3d((-left).cross(y)) : Eigen::Vector3d::Zero();
    if (z.norm() < 0.3) z = ventral - ventral.dot(y) * y;
    if (z.norm() < 0.3) z = cranial - cranial.dot(y) * y;
    z.normalize();
    Eigen::Matrix3d B;
    B.col(0) = y.cross(z).normalized();
    B.col(1) = y;
    B.col(2) = z;
    return B;
}

/// The bones of the arms and legs (their frames follow flexion: restFrame).
bool isLimb(const std::string& name) {
    for (const char* prefix : {"arm_", "forearm_", "hand_", "thigh_", "leg_", "foot_"})
        if (name.rfind(prefix, 0) == 0) return true;
    return false;
}

}  // namespace

Armature buildArmature(const io::Landmarks& landmarks, const openvdb::FloatGrid* envelope,
                       const std::array<JointLimit, kBoneCount>& limits,
                       const ArmatureOptions& options) {
    std::map<std::string, Eigen::Vector3d> p;
    for (const char* name : io::kFetalLandmarks) {
        if (!landmarks.has(name))
            throw InvalidInput(Subject::object(name),
                               "fetal landmark missing (the armature needs all 22)");
        p[name] = toEigen(landmarks.at(name));
    }
    if (envelope) {
        // The sampler keeps a pointer to the accessor: it must outlive the sampler.
        const openvdb::FloatGrid::ConstAccessor acc = envelope->getConstAccessor();
        openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler>
            sampler(acc, envelope->transform());
        for (const auto& [name, q] : p) {
            const double phi = sampler.wsSample(openvdb::Vec3d(q[0], q[1], q[2]));
            if (phi > options.insideTolMm)
                throw InvalidInput(
                    Subject::object(name),
                    "fetal landmark lies " + formatNumber(phi) + " mm outside the fetal envelope");
        }
    }
    Armature a;
    a.limits = limits;
    const Eigen::Vector3d cr = p["c7"] - p["sacrum"];
    if (cr.norm() < options.minBoneMm)
        throw InvalidInput(Subject::object("c7"), "coincides with the sacrum: no cranial axis");
    a.cranial = cr.normalized();
    Eigen::Vector3d left =
        (p["humeral_head_l"] - p["humeral_head_r"]) + (p["femoral_head_l"] - p["femoral_head_r"]);
    left -= left.dot(a.cranial) * a.cranial;
    if (left.norm() < options.minBoneMm)
        throw InvalidInput(Subject::object("humeral_head_l"),
                           "left and right landmarks coincide: no lateral axis");
    a.left = left.normalized();
    // Fetal frame x left, y dorsal, z cranial (LPS-like): ventral = -y = x cross z.
    a.ventral = a.left.cross(a.cranial).normalized();
    for (int j = 0; j < kBoneCount; ++j) {
        Bone& b = a.bones[j];
        b.joint = p[kBones[j].joint];
        b.end = p[kBones[j].end];
        if (b.length() < options.minBoneMm)
            throw InvalidInput(Subject::object(kBones[j].end),
                               std::string("bone ") + kBones[j].name + " has zero length (" +
                                   kBones[j].joint + " and " + kBones[j].end + " coincide)");
        b.frame = restFrame((b.end - b.joint).normalized(), a.ventral, a.cranial, a.left,
                            isLimb(kBones[j].name));
    }
    return a;
}

Eigen::Matrix3d rotationFromEulerXyzDeg(const Eigen::Vector3d& deg) {
    const Eigen::Vector3d r = deg * (M_PI / 180.0);
    return (Eigen::AngleAxisd(r[0], Eigen::Vector3d::UnitX()) *
            Eigen::AngleAxisd(r[1], Eigen::Vector3d::UnitY()) *
            Eigen::AngleAxisd(r[2], Eigen::Vector3d::UnitZ()))
        .toRotationMatrix();
}

Eigen::Vector3d eulerXyzDegFromRotation(const Eigen::Matrix3d& R) {
    // R = Rx(a) Ry(b) Rz(c): R(0,2) = sin b, R(1,2) = -sin a cos b, R(2,2) = cos a cos b,
    // R(0,1) = -cos b sin c, R(0,0) = cos b cos c.
    const double b = std::asin(std::clamp(R(0, 2), -1.0, 1.0));
    double a, c;
    if (std::abs(R(0, 2)) < 1.0 - 1e-12) {
        a = std::atan2(-R(1, 2), R(2, 2));
        c = std::atan2(-R(0, 1), R(0, 0));
    } else {  // gimbal lock: only a + c (or a - c) is defined; put it all in a
        a = std::atan2(R(2, 1), R(1, 1));
        c = 0.0;
    }
    return Eigen::Vector3d(a, b, c) * (180.0 / M_PI);
}

bool Pose::isIdentity() const {
    for (const auto& e : eulerDeg)
        if (e != Eigen::Vector3d::Zero()) return false;
    return root.matrix() == Eigen::Isometry3d::Identity().matrix();
}

std::array<Eigen::Isometry3d, kBoneCount> forwardKinematics(const Armature& armature,
                                                            const Pose& pose) {
    std::array<Eigen::Isometry3d, kBoneCount> G;
    for (int j = 0; j < kBoneCount; ++j) {
        const Bone& b = armature.bones[j];
        Eigen::Isometry3d local = Eigen::Isometry3d::Identity();  // rotate about the rest pivot
        if (pose.eulerDeg[j] != Eigen::Vector3d::Zero()) {        // B B^T is I only to rounding
            const Eigen::Matrix3d D =
                b.frame * rotationFromEulerXyzDeg(pose.eulerDeg[j]) * b.frame.transpose();
            local.linear() = D;
            local.translation() = b.joint - D * b.joint;
        }
        G[j] = (kBones[j].parent < 0 ? pose.root : G[kBones[j].parent]) * local;
    }
    return G;
}

std::vector<ClampedJoint> clampToLimits(const Armature& armature, Pose& pose) {
    std::vector<ClampedJoint> clamped;
    for (int j = 0; j < kBoneCount; ++j) {
        const JointLimit& l = armature.limits[j];
        const int parent = kBones[j].parent;
        // The range of each angle as applied to the pose: from the rest pose, except the X
        // (hinge) angle of a "straight" joint, whose range is measured from the bone continuing
        // its parent: the rest flexion (the angle between the two bones, on the side the range
        // extends further to: + for elbows and the spine, - for knees) uses part of it.
        Eigen::Vector3d lo = l.minDeg, hi = l.maxDeg;
        if (l.fromStraight && parent >= 0) {
            const Eigen::Vector3d
                a = (armature.bones[parent].end - armature.bones[parent].joint).normalized(),
                b = (armature.bones[j].end - armature.bones[j].joint).normalized();
            const double rest = std::acos(std::clamp(a.dot(b), -1.0, 1.0)) * 180.0 / M_PI *
                                (std::abs(l.maxDeg[0]) >= std::abs(l.minDeg[0]) ? 1.0 : -1.0);
            lo[0] -= rest;
            hi[0] -= rest;
        }
        Eigen::Vector3d applied = pose.eulerDeg[j];
        bool outside = false;
        for (int k = 0; k < 3; ++k) {
            // The rest pose (0) is always allowed: the fetus was seen in it.
            const double a = std::min(lo[k], 0.0) - 1e-9, b = std::max(hi[k], 0.0) + 1e-9;
            if (applied[k] < a || applied[k] > b) {
                applied[k] = std::clamp(applied[k], a, b);
                outside = true;
            }
        }
        if (!outside) continue;
        clamped.push_back({kBones[j].name, pose.eulerDeg[j], applied});
        pose.eulerDeg[j] = applied;
    }
    return clamped;
}

}  // namespace femo::fetus
