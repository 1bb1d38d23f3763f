/// @file bone_heat.h
/// @brief Skin weights of a mesh on the armature by bone heat (Baran & Popovic, "Automatic
/// rigging and animation of 3D characters", SIGGRAPH 2007): per bone j, the equilibrium of
/// heat diffusing over the surface from the nearest visible bone,
///     (-L + H) w_j = H p_j,
/// L the cotangent Laplacian normalised by the lumped (barycentric) vertex areas, H_ii = c/d_i^2
/// with d_i the distance to the nearest bone visible from vertex i, p_ij = 1 when bone j is it.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <Eigen/SparseCore>
#include <array>
#include <cstdint>
#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/fetus/armature.h"

namespace femo::fetus {

/// Skin weights: per vertex up to kMaxInfluences bones, weights in [0, 1] summing to 1,
/// sorted by decreasing weight; unused slots have weight 0 (and bone 0).
struct SkinWeights {
    static constexpr int kMaxInfluences = 4;  ///< glTF's JOINTS_0/WEIGHTS_0 hold 4
    std::vector<std::array<std::uint8_t, kMaxInfluences>> bones;
    std::vector<std::array<float, kMaxInfluences>> weights;
    std::size_t size() const { return bones.size(); }
    /// Weight of bone @a j at vertex @a v (0 when it is not an influence).
    float weight(std::size_t v, int j) const;
    /// The bone with the largest weight at @a v.
    int dominant(std::size_t v) const { return bones[v][0]; }
};

/// Options of boneHeatWeights().
struct BoneHeatOptions {
    double heat = 1.0;             ///< c of H_ii = c / d_i^2 (Baran & Popovic use 1)
    float pruneBelow = 0.01f;      ///< weights below this are dropped before renormalising
    int maxInfluences = 4;         ///< bones kept per vertex, 1..4
    bool visibility = true;        ///< false: the nearest bone, seen or not
    int visibilityCandidates = 4;  ///< nearest bones tried for visibility before falling back
    /// Voxel of the envelope the weights are solved on, mm: the level set is rebuilt at this
    /// voxel, meshed, solved there and the weights interpolated back to the input mesh (skin
    /// weights vary over the length of bones, tens of mm, so a 1 mm solve mesh loses nothing a
    /// 0.5 mm one holds, at a quarter of the vertices). 0 = solve on the input mesh itself.
    double solveVoxelMm = 1.0;
};

/// What boneHeatWeights() measured.
struct BoneHeatReport {
    std::size_t vertices = 0, components = 0;
    std::size_t solveVertices = 0;  ///< vertices of the mesh the system was solved on
    double remeshSeconds = 0, transferSeconds = 0;
    std::size_t verticesSeeingNoBone = 0;    ///< fell back to the nearest bone
    std::size_t componentsSeeingNoBone = 0;  ///< whole components that fell back
    double laplacianSeconds = 0, visibilitySeconds = 0, factorSeconds = 0, solveSeconds = 0;
    const char* backend = "";
};

/// @brief Bone-heat skin weights of @a mesh on @a armature.
/// @param levelSet the mesh's own level set, for the visibility rays (OpenVDB's
///        LevelSetRayIntersector: the segment from the bone point to the vertex must not leave
///        the body); may be null when options.visibility is false
/// @param report filled when non-null
/// @throw femo::InvalidInput an empty mesh, a missing level set, bad options
/// @throw femo::SolverError if the factorisation or a solve fails
/// @throw femo::Interrupted
SkinWeights boneHeatWeights(const TriangleMesh& mesh, const Armature& armature,
                            const openvdb::FloatGrid* levelSet, const BoneHeatOptions& options = {},
                            BoneHeatReport* report = nullptr,
                            openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Weights at @a targets interpolated from the @a neighbours nearest @a sourcePoints
/// (inverse-distance weights, Shepard 1968), restricted to the bones for which @a allowed is
/// true (all when null), the largest kMaxInfluences kept and renormalised; a point whose
/// neighbours hold none of the allowed bones takes the nearest allowed bone of @a armature.
SkinWeights interpolateWeights(const std::vector<openvdb::Vec3s>& sourcePoints,
                               const SkinWeights& source,
                               const std::vector<openvdb::Vec3s>& targets, const Armature& armature,
                               int neighbours = 4,
                               const std::array<bool, kBoneCount>* allowed = nullptr);

/// @brief Distance from @a p to the segment [a, b] and the closest point on it.
double distanceToSegment(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                         const Eigen::Vector3d& b, Eigen::Vector3d* closest = nullptr);

/// @brief The cotangent Laplacian stiffness C (C_ij = (cot a_ij + cot b_ij) / 2, C_ii = -sum)
/// and the lumped barycentric vertex areas (a third of each incident triangle) of @a mesh.
/// (Pinkall & Polthier 1993; Meyer et al. 2003 for the lumped mass.)
void cotangentLaplacian(const TriangleMesh& mesh, Eigen::SparseMatrix<double>& C,
                        Eigen::VectorXd& areas);

/// @brief Connected components of @a mesh by shared vertices: a component id per vertex.
std::vector<int> vertexComponents(const TriangleMesh& mesh, int* count = nullptr);

}  // namespace femo::fetus
