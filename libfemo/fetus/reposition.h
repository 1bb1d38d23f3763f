/// @file reposition.h
/// @brief Posing a segmented fetus inside its UFU (Bibin et al. 2010, sec. VI): the armature on
/// its landmarks, bone-heat weights, the pose (file, preset or IK), skinning of the envelope and
/// the organs, a rigid correction into the amniotic cavity, and the UFU made consistent around
/// the posed fetus (fluid recomputed, umbilical cord re-routed; wall and placenta unchanged).
///
/// Organs. The organs of the head and trunk follow the *axial* bones (pelvis, abdomen, thorax,
/// neck, head) only. An organ is rigid with the bone nearest most of its vertices (shape and
/// volume kept exactly) unless three or more bones are each nearest to at least `spanShare`
/// (10 %) of its vertices: the spine, which is then skinned with weights by its distance to
/// each bone (inverse fourth power, Shepard 1968) so that it bends with the trunk. Why not
/// blend the compact organs: two bones' motions differ by millimetres across a heart-sized
/// organ, and a blend spreads that over it and changes its volume (the skin weights of its
/// nearest envelope vertices also carry a fused chin's and arms' motion into it). Where the
/// skinned envelope folds away from a rigid organ,
/// the organ is clipped to it (reported).
///
/// Cavity. The amniotic cavity is the uterine wall's interior minus the placenta, i.e. the union
/// of the fluid, the fetus (with its organs) and the cord as segmented. The posed fetus must keep
/// `clearanceMm` from its boundary, or the least clearance of the fetus as segmented where that
/// was smaller already (a segmentation whose fetus touches the wall cannot be made to hold more).
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <map>
#include <nlohmann/json.hpp>
#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/fetus/armature.h"
#include "libfemo/fetus/bone_heat.h"
#include "libfemo/fetus/pose.h"
#include "libfemo/fetus/skinning.h"
#include "libfemo/io/landmarks.h"

namespace femo::fetus {

/// What to pose: a pose file or preset, then IK targets (either may be empty).
struct PoseRequest {
    PoseSpec spec;
    std::vector<IkTarget> targets;
};

/// Options of repositionFetus() (defaults in brackets).
struct RepositionOptions {
    SkinningMethod skinning = SkinningMethod::DualQuaternion;  ///< [dqs]
    BoneHeatOptions heat;
    IkOptions ik;
    std::string jointLimits;            ///< joint-limit file ["" = femo's data/joint_limits.json]
    bool strict = false;                ///< a pose outside the joint limits is an error [clamped]
    double clearanceMm = 1.0;           ///< least distance of the fetus to the cavity wall [1]
    bool allowOutside = false;          ///< a pose that cannot be fitted is kept, not an error
    double cavityVoxelMm = 1.0;         ///< voxel of the cavity's fitting level set [1]
    double maxFitTranslationMm = 20.0;  ///< the rigid correction's reach: centroid shift [20]
    double maxFitRotationDeg = 15.0;    ///< and rotation [15]
    int fitIterations = 40;             ///< Gauss-Newton steps of the rigid correction [40]
    double spanShare = 0.1;  ///< a bone nearest this share of an organ's vertices is spanned [0.1]
    int cordSegments = 48;   ///< polyline segments of the re-routed cord [48]
};

/// The posed UFU.
struct RepositionResult {
    Armature armature;
    SkinWeights weights;
    Pose pose;                                        ///< final (limits, presentation, IK, fit)
    std::array<Eigen::Isometry3d, kBoneCount> bones;  ///< rest -> posed per bone
    TriangleMesh restEnvelope, posedEnvelope;
    std::map<int, TriangleMesh> posedOrgans;  ///< by tissue id (21-28)
    openvdb::GridPtrVec grids;                ///< the whole UFU, posed, same names/metadata
    nlohmann::json report;
};

/// @brief Pose the fetus of the UFU @a ufu (level sets as `femo mesh` writes them, with
/// femo:tissue_id) by @a request, using the fetal landmarks @a landmarks.
/// @throw femo::InvalidInput no fetal body, twins, missing landmarks, a zero-length bone, a pose
///        outside the joint limits with options.strict, a pose that does not fit in the cavity
///        (without options.allowOutside)
/// @throw femo::SolverError a failed factorisation
/// @throw femo::Interrupted
RepositionResult repositionFetus(const openvdb::GridPtrVec& ufu, const io::Landmarks& landmarks,
                                 const PoseRequest& request, const RepositionOptions& options = {},
                                 openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief The uterus axis (cervix -> fundus, unit): the principal axis of the cavity's voxels,
/// pointing away from the maternal femoral-head midpoint when the landmarks have it, else
/// superior (+z).
Eigen::Vector3d uterusAxis(const openvdb::FloatGrid& cavity, const io::Landmarks& landmarks);

/// @brief A rigid motion (about the points' centroid) that brings @a points to at least
/// @a clearanceMm inside @a cavity (Gauss-Newton on sum max(0, phi + c)^2, phi sampled
/// trilinearly). @a cavity needs an exterior band as wide as the motion it may have to undo.
/// The motion is bounded (a correction, not a new pose): steps that would shift the centroid
/// more than @a maxTranslationMm or rotate more than @a maxRotationDeg are refused.
/// @param leastClearance set to the least clearance -max phi after the motion
Eigen::Isometry3d fitInside(const std::vector<openvdb::Vec3s>& points,
                            const openvdb::FloatGrid& cavity, double clearanceMm, int iterations,
                            double maxTranslationMm, double maxRotationDeg, double* leastClearance);

/// @brief Least clearance -max phi of @a points in @a levelSet (negative when outside).
double leastClearance(const std::vector<openvdb::Vec3s>& points, const openvdb::FloatGrid& levelSet,
                      openvdb::Vec3d* where = nullptr);

}  // namespace femo::fetus
