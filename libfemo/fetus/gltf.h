/// @file gltf.h
/// @brief glTF 2.0 export of the rigged fetus (Khronos glTF 2.0 specification, sec. 3.7 skins):
/// the rest envelope as a skinned mesh (POSITION, JOINTS_0, WEIGHTS_0), the 21 joints as nodes
/// under a root node that carries the fetus's rigid motion, inverse bind matrices, and the joint
/// rotations of a pose, so Blender opens it posed and a user can pose it further. A glTF pose
/// reads back as a femo pose.
///
/// Frames: glTF is +Y up, +Z forward, metres; femo is LPS mm. A point (x, y, z) of femo is
/// (x, z, -y) / 1000 in the file (left stays +X, superior becomes +Y, anterior +Z).
/// Each joint's bind (rest) frame is its bone's rest frame B at its pivot (armature.h).
#pragma once

#include <string>

#include "libfemo/core/mesh.h"
#include "libfemo/fetus/armature.h"
#include "libfemo/fetus/bone_heat.h"

namespace femo::fetus {

/// @brief Write the rigged fetus to @a path (.gltf, buffers embedded), atomically.
/// @param mesh the rest envelope the weights belong to
/// @param pose the joint rotations and root motion the file opens in
/// @throw femo::InvalidInput weights that do not match the mesh; femo::IoError on write
void writeRiggedGltf(const std::string& path, const TriangleMesh& mesh, const SkinWeights& weights,
                     const Armature& armature, const Pose& pose);

/// @brief The pose a glTF file holds: its joints found by bone name, their global transforms
/// composed down the node hierarchy and taken relative to the file's inverse bind matrices,
/// expressed as femo bone rotations on @a armature.
/// @throw femo::IoError unreadable or malformed, or a bone's joint missing from the skin
Pose readGltfPose(const std::string& path, const Armature& armature);

}  // namespace femo::fetus
