/// @file pose.h
/// @brief Pose files, the presets of data/fetal_poses/, presentations relative to the uterus
/// axis, and inverse kinematics of the end effectors (damped least squares: Wampler 1986,
/// Buss, "Introduction to inverse kinematics with Jacobian transpose, pseudoinverse and damped
/// least squares methods", 2004).
///
/// A pose file is JSON:
///     {"presentation": "keep" | "cephalic" | "breech" | "transverse",   (optional, "keep")
///      "bones": {"thigh_l": {"euler_xyz_deg": [x, y, z]},
///                "arm_r":   {"axis_angle_deg": {"axis": [x, y, z], "angle": a}}, ...},
///      "root":  {"euler_xyz_deg" | "axis_angle_deg": ..., "translation_mm": [x, y, z]}}
/// Bone rotations are in the bone's rest frame (armature.h); the root's rotation is in world
/// axes about the fetal centroid, its translation in world mm. Unknown keys are errors.
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "libfemo/fetus/armature.h"

namespace femo::fetus {

/// Where the fetal head points, relative to the uterus axis (cervix -> fundus).
enum class Presentation { Keep, Cephalic, Breech, Transverse };

/// A parsed pose file.
struct PoseSpec {
    Pose pose;  ///< the bones (pose.root is identity: the root is resolved with the armature)
    Presentation presentation = Presentation::Keep;
    Eigen::Matrix3d rootRotation = Eigen::Matrix3d::Identity();  ///< world axes, about the centroid
    Eigen::Vector3d rootTranslationMm = Eigen::Vector3d::Zero();
    /// A root motion given in world terms (a glTF pose): used as it is, instead of the
    /// presentation and the centroid-relative rotation above.
    std::optional<Eigen::Isometry3d> absoluteRoot;
    std::string name;  ///< file or preset name
};

/// @brief Mean of the armature's bone joints and ends (the pivot of root rotations).
Eigen::Vector3d armatureCentroid(const Armature& armature,
                                 const std::array<Eigen::Isometry3d, kBoneCount>* G = nullptr);

/// @brief The longitudinal axis (sacrum -> C7, unit) of the armature moved by @a G.
Eigen::Vector3d posedCranialAxis(const Armature& armature,
                                 const std::array<Eigen::Isometry3d, kBoneCount>& G);

/// @brief Parse a pose file (format in the file comment).
/// @throw femo::IoError naming the file and the key (unknown bone or key, wrong type)
PoseSpec readPoseFile(const std::string& path);
/// @brief The same from parsed JSON; @a name names it in errors.
PoseSpec poseFromJson(const nlohmann::json& doc, const std::string& name);
/// @brief A pose as JSON (Euler angles per non-zero bone, the root), the form readPoseFile reads.
nlohmann::json poseToJson(const Pose& pose);

/// @brief The preset @a name from femo's data/fetal_poses/NAME.json.
/// @throw femo::InvalidInput listing the presets when it does not exist
PoseSpec readPreset(const std::string& name);
/// The names of the shipped presets.
std::vector<std::string> presetNames();

/// @brief The root rotation (about @a pivot) that turns the fetal longitudinal axis of the
/// bones-posed fetus (@a cranial, sacrum -> C7) into @a presentation relative to @a uterusAxis:
/// cephalic, the head toward the cervix (-U); breech, toward the fundus (+U); transverse,
/// perpendicular to U, on the side the fetus leans to already. The smallest such rotation, so the
/// fetal back keeps its side.
Eigen::Isometry3d presentationRoot(Presentation presentation, const Eigen::Vector3d& cranial,
                                   const Eigen::Vector3d& uterusAxis, const Eigen::Vector3d& pivot);

/// End effectors of inverse kinematics and the chains that move them.
/// "hand_l"/"hand_r": arm, forearm, hand -> the metacarpus; "foot_l"/"foot_r": thigh, leg,
/// foot -> the metatarsus; "head": neck, head -> the cortex centre.
struct IkTarget {
    std::string effector;
    Eigen::Vector3d target;
};

/// @brief Read {"targets": {"hand_l": [x, y, z], ...}} (world mm).
/// @throw femo::IoError (unknown effector, bad coordinates)
std::vector<IkTarget> readIkTargets(const std::string& path);

/// Options of solveIk().
struct IkOptions {
    int maxIterations = 200;
    double toleranceMm = 0.01;  ///< stop when the effector is this close
    double dampingMm = 5.0;     ///< lambda of the damped least squares
    double maxStepDeg = 10.0;   ///< per iteration and joint angle
};

/// One target's outcome.
struct IkResult {
    std::string effector;
    Eigen::Vector3d target, reached;
    double residualMm = 0;
    int iterations = 0;
};

/// @brief Move the chains of @a targets (joint limits respected) so their effectors reach the
/// targets; the rest of @a pose is unchanged. Unreachable targets end at the closest pose found.
/// @throw femo::InvalidInput an unknown effector or two targets on one effector
std::vector<IkResult> solveIk(const Armature& armature, Pose& pose,
                              const std::vector<IkTarget>& targets, const IkOptions& options = {});

/// @brief Bones of the chain of @a effector, root side first, and the landmark it ends on.
std::vector<int> ikChain(const std::string& effector);

}  // namespace femo::fetus
