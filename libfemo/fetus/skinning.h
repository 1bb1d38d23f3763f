/// @file skinning.h
/// @brief Posing a skinned mesh: linear blend skinning (as the method, sec. VI) and dual
/// quaternion skinning (Kavan, Collins, Zara & O'Sullivan, "Geometric skinning with
/// approximate dual quaternion blending", ACM TOG 27(4), 2008), which keeps the volume that
/// linear blending loses at flexed and twisted joints.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/fetus/armature.h"
#include "libfemo/fetus/bone_heat.h"

namespace femo::fetus {

enum class SkinningMethod {
    Linear,         ///< LBS: x' = sum_j w_j G_j x
    DualQuaternion  ///< DQS: x' = DQ(sum_j w_j s_j q_j / |.|) x, s_j the hemisphere signs
};

/// @brief "lbs" or "dqs" -> the method. @throw femo::InvalidInput otherwise
SkinningMethod skinningMethodFromName(const std::string& name);
const char* skinningMethodName(SkinningMethod method);

/// @brief The points of @a rest moved by the bone transforms @a G (rest -> posed, e.g. from
/// forwardKinematics()) under the skin weights @a weights. TBB-parallel.
/// @throw femo::InvalidInput if the weights do not match the points
std::vector<openvdb::Vec3s> skinPoints(const std::vector<openvdb::Vec3s>& rest,
                                       const SkinWeights& weights,
                                       const std::array<Eigen::Isometry3d, kBoneCount>& G,
                                       SkinningMethod method);

/// @brief @a mesh with its points skinned (skinPoints()); the triangles are unchanged.
TriangleMesh skinMesh(const TriangleMesh& mesh, const SkinWeights& weights,
                      const std::array<Eigen::Isometry3d, kBoneCount>& G, SkinningMethod method);

}  // namespace femo::fetus
