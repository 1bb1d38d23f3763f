/// @file armature.h
/// @brief The method's 21-bone fetal armature (Bibin et al., IEEE TBME 2010, sec. VI and its
/// armature tables): bones between the 22 fetal landmarks of docs/design.md, a hierarchy rooted
/// at the pelvis, rest frames, joint limits from a data file, and forward kinematics.
///
/// Conventions. Each bone pivots about its *joint* landmark, the end it shares with its parent
/// (the abdomen about the sacrum, the thigh about the femoral head, ...), and points to its *end*
/// landmark. Its rest frame B = [x y z] has y along the bone (joint -> end) and x = y cross z.
/// A trunk bone's z is the fetal ventral direction made orthogonal to y (the cranial one when the
/// bone points ventrally); a limb's z is where its end swings in flexion (caudal -> ventral ->
/// cranial): right cross y, the same as the trunk's rule for a limb pointing caudally, and still
/// flexion for a thigh or a forearm flexed past 90 degrees at rest.
/// A bone's pose is a rotation R in that frame (intrinsic X-Y-Z Euler angles: R = Rx Ry Rz), so
/// +X swings the bone's end toward its z (ventral: flexion of the trunk, neck, head, shoulders,
/// hips and elbows; the knee flexes with -X), Y twists it about itself and Z abducts it.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <map>
#include <string>
#include <vector>

#include "libfemo/io/landmarks.h"

namespace femo::fetus {

inline constexpr int kBoneCount = 21;

/// OpenVDB <-> Eigen vectors (meshes and landmarks are OpenVDB, the kinematics Eigen).
inline Eigen::Vector3d toEigen(const openvdb::Vec3s& v) {
    return {v[0], v[1], v[2]};
}
inline Eigen::Vector3d toEigen(const openvdb::Vec3d& v) {
    return {v[0], v[1], v[2]};
}
inline openvdb::Vec3d toVdb(const Eigen::Vector3d& v) {
    return {v[0], v[1], v[2]};
}

/// One bone of the armature table.
struct BoneSpec {
    const char* name;
    const char* joint;  ///< landmark the bone pivots about (shared with its parent)
    const char* end;    ///< landmark at the bone's other end
    int parent;         ///< index of the parent bone, -1 for the root (pelvis)
};

/// The method's 21 pseudobones, parents before children.
extern const std::array<BoneSpec, kBoneCount> kBones;

/// @brief Index of the bone named @a name.
/// @throw femo::InvalidInput naming the bone and listing the valid names
int boneIndex(const std::string& name);

/// The anatomical range of one joint, as X-Y-Z Euler angles (deg) of the bone in its rest frame,
/// measured from the segmented rest pose; with reference "straight" (hinge-like joints whose
/// neutral is straight: the spine, neck, elbow, wrist, knee) the X range is measured from the
/// bone continuing its parent, so the fetus's rest flexion (the angle between the two bones)
/// uses part of it. The range applied always contains the rest pose, which the fetus was seen in.
struct JointLimit {
    Eigen::Vector3d minDeg{-180, -90, -180};
    Eigen::Vector3d maxDeg{180, 90, 180};
    bool fromStraight = false;  ///< reference "straight" (true) or "rest" (false)
};

/// @brief Joint limits of the 21 bones from a JSON data file {"bones": {name: {"min": [x,y,z],
/// "max": [x,y,z]}}} (every bone listed; degrees; min <= max).
/// @param path the file; empty = femo's data/joint_limits.json
/// @throw femo::IoError (unreadable, malformed, a bone missing or unknown, min > max)
std::array<JointLimit, kBoneCount> readJointLimits(const std::string& path = "");

/// A bone placed on one fetus.
struct Bone {
    Eigen::Vector3d joint;  ///< pivot, mm
    Eigen::Vector3d end;    ///< other end, mm
    Eigen::Matrix3d frame;  ///< rest frame B (columns x, y, z), y along the bone
    double length() const { return (end - joint).norm(); }
};

/// The armature fitted to one fetus (world frame, LPS mm).
struct Armature {
    std::array<Bone, kBoneCount> bones;
    Eigen::Vector3d cranial, ventral, left;  ///< the fetal axes at rest (unit)
    std::array<JointLimit, kBoneCount> limits;
};

/// Options of buildArmature().
struct ArmatureOptions {
    double minBoneMm = 1.0;    ///< shorter bones are an error (coincident landmarks)
    double insideTolMm = 2.0;  ///< landmarks may lie this far outside the fetal envelope
};

/// @brief Place the generic armature on a fetus: the bones between its landmarks, rest frames
/// from its fetal axes (cranial sacrum -> C7; left from the humeral and femoral heads).
/// @param envelope the fetal body's level set; every landmark must lie inside it (within
///        options.insideTolMm), may be null to skip the check
/// @throw femo::InvalidInput a missing landmark, a bone shorter than options.minBoneMm, or a
///        landmark outside the envelope (the message names it)
Armature buildArmature(const io::Landmarks& landmarks, const openvdb::FloatGrid* envelope,
                       const std::array<JointLimit, kBoneCount>& limits,
                       const ArmatureOptions& options = {});

/// @brief Rotation R = Rx(x) Ry(y) Rz(z) of intrinsic X-Y-Z Euler angles in degrees.
Eigen::Matrix3d rotationFromEulerXyzDeg(const Eigen::Vector3d& deg);
/// @brief The X-Y-Z Euler angles (deg) of @a R, the middle one in [-90, 90].
Eigen::Vector3d eulerXyzDegFromRotation(const Eigen::Matrix3d& R);

/// A pose: each bone's Euler angles in its rest frame, and a rigid motion of the whole fetus
/// (applied after the bones; about the world origin).
struct Pose {
    std::array<Eigen::Vector3d, kBoneCount> eulerDeg;
    Eigen::Isometry3d root = Eigen::Isometry3d::Identity();
    Pose() { eulerDeg.fill(Eigen::Vector3d::Zero()); }
    bool isIdentity() const;
};

/// @brief Per-bone transforms from the rest pose to @a pose (forward kinematics): bone j moves
/// rest points x to G_parent(p_j + B_j R_j B_j^T (x - p_j)), the root's G then the whole by
/// pose.root. A transform on a bone carries its subtree.
std::array<Eigen::Isometry3d, kBoneCount> forwardKinematics(const Armature& armature,
                                                            const Pose& pose);

/// A joint angle moved into its range.
struct ClampedJoint {
    std::string bone;
    Eigen::Vector3d requestedDeg, appliedDeg;
};

/// @brief Clamp every bone's angles into its joint limits.
/// @return the joints that were outside (empty when the pose was within limits)
std::vector<ClampedJoint> clampToLimits(const Armature& armature, Pose& pose);

}  // namespace femo::fetus
