/// @file reposition.h
/// @brief Posing a segmented fetus inside its UFU (Bibin et al. 2010, sec. VI): the armature on
/// its landmarks, bone-heat weights, the pose (file, preset or IK), skinning of the envelope and
/// the organs, a rigid correction into the amniotic cavity, and the UFU made consistent around
/// the posed fetus (fluid recomputed, umbilical cord re-routed; wall and placenta unchanged).
///
/// Organs. The organs of the head and trunk follow the *axial* bones (pelvis, abdomen, thorax,
/// neck, head) only. An organ is rigid with the bone nearest most of its vertices (shape and
/// volume kept exactly: its level set moved rigidly, shape::rigidlyMovedLevelSet) unless three or
/// more bones are each nearest to at least `spanShare` (10 %) of its vertices: the spine, which is
/// then skinned with weights by its distance to each bone (inverse fourth power, Shepard 1968) so
/// that it bends with the trunk. Why not blend the compact organs: two bones' motions differ by
/// millimetres across a heart-sized organ, and a blend spreads that over it and changes its volume
/// (the skin weights of its nearest envelope vertices also carry a fused chin's and arms' motion
/// into it). Where the skinned envelope folds away from a rigid organ, the organ is clipped to it
/// (reported).
///
/// Cavity. The amniotic cavity is the uterine wall's interior minus the placenta, i.e. the union
/// of the fluid, the fetus (with its organs) and the cord as segmented. The posed fetus must keep
/// `clearanceMm` from its boundary, or the least clearance of the fetus as segmented where that
/// was smaller already (a segmentation whose fetus touches the wall cannot be made to hold more).
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/fetus/armature.h"
#include "libfemo/fetus/bone_heat.h"
#include "libfemo/fetus/pose.h"
#include "libfemo/fetus/self_contact.h"
#include "libfemo/fetus/skinning.h"
#include "libfemo/fetus/uterus_yield.h"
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
    std::string jointLimits;   ///< joint-limit file ["" = femo's data/joint_limits.json]
    bool strict = false;       ///< a pose outside the joint limits is an error [clamped]
    double clearanceMm = 1.0;  ///< least distance of the fetus to the cavity wall [1]
    /// The wall and the placenta as segmented: the posed fetus must fit the cavity as it is,
    /// within the clearance of the fetus as segmented where that was smaller [false: the uterus
    /// yields to a posed fetus that does not fit (uterus_yield.h)]
    bool rigidUterus = false;
    UterusYieldOptions uterus;          ///< the yielding uterus (its clearanceMm is clearanceMm)
    bool allowOutside = false;          ///< a pose that cannot be fitted is kept, not an error
    double cavityVoxelMm = 1.0;         ///< voxel of the cavity's fitting level set [1]
    double maxFitTranslationMm = 20.0;  ///< the rigid correction's reach: centroid shift [20]
    double maxFitRotationDeg = 15.0;    ///< and rotation [15]
    int fitIterations = 40;             ///< Gauss-Newton steps of the rigid correction [40]
    double spanShare = 0.1;  ///< a bone nearest this share of an organ's vertices is spanned [0.1]
    int cordSegments = 48;   ///< polyline segments of the re-routed cord [48]
    /// Resolve the skinned envelope's self-contact on a level set, its volume restored and the
    /// organs held inside (self_contact.h) [true]
    bool resolveSelfContact = true;
    SelfContactOptions selfContact;  ///< its options
};

/// A bone of the armature and its skin weights (RepositionReport::bones).
struct BoneWeightsReport {
    std::string name;
    std::string parent;                ///< "" for the root
    double lengthMm = 0.0;             ///< mm
    std::size_t dominantVertices = 0;  ///< envelope vertices whose largest weight is this bone's
    double maxWeight = 0.0;            ///< its largest weight at any vertex
};

/// The bone-heat weights (RepositionReport::weights).
struct WeightsReport {
    BoneHeatReport heat;        ///< the solve's figures (times s)
    int maxInfluences = 0;      ///< BoneHeatOptions::maxInfluences
    float pruneBelow = 0.0f;    ///< BoneHeatOptions::pruneBelow
    double solveVoxelMm = 0.0;  ///< BoneHeatOptions::solveVoxelMm, mm
};

/// The posed fetus in the amniotic cavity (RepositionReport::cavity).
struct CavityReport {
    double clearanceWantedMm = 0.0;        ///< RepositionOptions::clearanceMm, mm
    double clearanceAsSegmentedMm = 0.0;   ///< of the fetus at rest, mm
    double clearanceRequiredMm = 0.0;      ///< the smaller of the two, mm
    double leastClearanceMm = 0.0;         ///< of the posed fetus, mm (negative: outside)
    openvdb::Vec3d leastClearanceAt{0.0};  ///< the envelope vertex where it is reached, mm
    bool fits = false;                     ///< within half a voxel of the required clearance
    double fitRotationDeg = 0.0;           ///< the rigid correction's rotation, degrees
    double fitCentroidShiftMm = 0.0;       ///< and its shift of the armature's centroid, mm
    Eigen::Vector3d uterusAxis = Eigen::Vector3d::Zero();  ///< uterusAxis(), unit
    /// The amniotic fluid's own volume as segmented (the cavity less the fetus and the cord), ml
    double fluidBeforeMl = 0.0;
    double fluidAfterMl = 0.0;  ///< and around the posed fetus in the (yielded) cavity, ml
};

/// The checks of the posed envelope (RepositionReport::envelope): vertices to skinning are of
/// the skinned mesh (before its self-contact is resolved), the level-set volumes of the envelope
/// the model holds, selfContact of the resolved envelope (its mesh is fetal_body.ply).
struct PosedEnvelopeReport {
    std::size_t vertices = 0;
    std::size_t faces = 0;
    bool closed = false;
    double volumeRestMl = 0.0;                 ///< of the mesh, ml
    double volumePosedMl = 0.0;                ///< ml
    double volumeChangePercent = 0.0;          ///< %
    std::size_t invertedFaces = 0;             ///< faces turned against their bone's rotation
    SelfIntersectionReport selfIntersections;  ///< of the faces whose shape changed (area mm^2)
    SkinningMethod skinning = SkinningMethod::DualQuaternion;
    double levelSetVolumeRestMl = 0.0;         ///< of the level set (a self-overlap once), ml
    double levelSetVolumePosedMl = 0.0;        ///< ml
    double levelSetVolumeChangePercent = 0.0;  ///< %
    SelfContactReport selfContact;             ///< the resolution (resolveSelfContact())
};

/// One posed organ (RepositionReport::organs).
struct PosedOrganReport {
    int tissueId = 0;
    std::string name;
    bool rigid = false;          ///< moved with one bone; false: skinned (it spans three or more)
    std::string bone;            ///< the bone it moves with, when rigid
    double dominantShare = 0.0;  ///< the share of its vertices nearest to that bone
    double volumeRestMl = 0.0;   ///< ml
    double volumePosedMl = 0.0;  ///< ml
    std::int64_t voxelsCrossingEnvelope = 0;  ///< before the clipping
    double mlClippedToEnvelope = 0.0;         ///< ml
    std::int64_t voxelsOutsideEnvelope = 0;   ///< after the clipping
    double levelSetVolumeRestMl = 0.0;        ///< of the organ's level set as segmented, ml
    double levelSetVolumePosedMl = 0.0;       ///< of its posed level set after the clipping, ml
};

/// The umbilical cord (RepositionReport::cord).
struct CordReport {
    bool rerouted = false;
    std::string why;        ///< why not, when not rerouted; the other members are set when it was
    double radiusMm = 0.0;  ///< of the tube, from the segmented cord's volume and area, mm
    double lengthMm = 0.0;  ///< mm
    Eigen::Vector3d placentalInsertion = Eigen::Vector3d::Zero();  ///< mm
    Eigen::Vector3d umbilicusRest = Eigen::Vector3d::Zero();       ///< mm
    Eigen::Vector3d umbilicusPosed = Eigen::Vector3d::Zero();      ///< mm
    double leastClearanceToFetusMm = 0.0;                          ///< away from the umbilicus, mm
    double volumeBeforeMl = 0.0;                                   ///< ml
    double volumeAfterMl = 0.0;                                    ///< ml
};

/// Wall time of each step of repositionFetus(), s.
struct RepositionTiming {
    double mesh = 0.0;         ///< the envelope's mesh and the armature
    double weights = 0.0;      ///< the bone-heat weights
    double cavityUnion = 0.0;  ///< the cavity at the UFU's voxel
    double cavityWide = 0.0;   ///< and its wide-band copy (since the cavity's start)
    double cavity = 0.0;       ///< and the uterus axis (likewise)
    double skinFit = 0.0;
    double uterus = 0.0;  ///< the yielding uterus (with the posed fetus's level set it needs)
    double checks = 0.0;  ///< the envelope checks
    double organs = 0.0;
    double selfContact = 0.0;  ///< resolveSelfContact() (not in organs)
    double ufu = 0.0;          ///< the cord and the fluid
    double total = 0.0;
};

/// What repositionFetus() found (femo pose's report.json, through toJson()).
struct RepositionReport {
    std::vector<BoneWeightsReport> bones;  ///< in kBones order
    WeightsReport weights;
    std::vector<ClampedJoint> jointLimitsClamped;
    std::vector<IkResult> ik;
    CavityReport cavity;
    PosedEnvelopeReport envelope;
    std::vector<PosedOrganReport> organs;
    CordReport cord;
    UterusYieldReport uterus;  ///< deformed = false when the fetus fitted the cavity as it was
    RepositionTiming timing;
    Pose pose;  ///< as RepositionResult::pose
};

/// @brief @a report as femo pose's report.json holds it: {"bones" [{name, parent, length_mm,
/// dominant_vertices, max_weight}], "weights", "joint_limits_clamped" [{bone, requested_deg,
/// applied_deg}], "ik" [{effector, target_mm, reached_mm, residual_mm, iterations}], "cavity",
/// "envelope", "organs" [{tissue_id, name, follows ("rigid:<bone>" or "skinned"), ...}],
/// "cord", "timing" {<step>_seconds}, "pose" (poseToJson)}, the members' names in snake case.
nlohmann::json toJson(const RepositionReport& report);

/// The posed UFU.
struct RepositionResult {
    Armature armature;
    SkinWeights weights;
    Pose pose;                                        ///< final (limits, presentation, IK, fit)
    std::array<Eigen::Isometry3d, kBoneCount> bones;  ///< rest -> posed per bone
    TriangleMesh restEnvelope, posedEnvelope;
    std::map<int, TriangleMesh> posedOrgans;  ///< by tissue id (21-28)
    openvdb::GridPtrVec grids;                ///< the whole UFU, posed, same names/metadata
    RepositionReport report;
};

/// @brief Pose the fetus of the UFU @a ufu (level sets as `femo mesh` writes them, with
/// femo:tissue_id) by @a request, using the fetal landmarks @a landmarks. A posed fetus that
/// the rigid correction cannot bring to options.clearanceMm inside the cavity makes the uterus
/// yield (yieldUterus) unless options.rigidUterus; the requested identity pose leaves the UFU as
/// it is.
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
