/// @file posture.h
/// @brief The standing posture of a supine model (section V.B of Bibin et al., IEEE TBME 2010):
/// images are taken supine while exposure happens standing, when the uterus tilts forward
/// about the pelvis.
///
/// standingPosture():
///  1. The pendulum rotation of the UFU about the axis through the two femoral-head centres
///     by angleDeg (the method's obstetricians chose about 20 degrees; range 0-50). Sign: a
///     positive angle turns right-handedly about the axis from the right to the left femoral
///     head (LPS +x for a symmetric body), which carries the fundus (superior) anteriorly (-y)
///     and inferiorly (-z): the standing uterus falls forward onto the abdominal wall.
///  2. The rotation is applied in steps while the abdominal wall is pushed by the lattice and
///     contact model of femo insert (body::insertUfu with InsertOptions::rotationDeg, the
///     registration the identity): the outer envelope (the skin if the model has a fat layer,
///     else the body) is the deformed surface; the muscle and the other body layers follow the
///     same FFD (sim::pullBackLevelSet). The trunk region's fixed bottom face is lowered where
///     the turned UFU plus the margin would come within insert.bottomClearanceMm of it.
///  3. With a fat layer, the fat settles again under gravity along the standing axis: the load
///     change from the model's posture (femo:posture, supine by default) to standing,
///     rho (g_standing - g_supine), on the deformed layer (linear superposition of the two
///     gravity loads on the corotational layer: fat_layer.h, settleLayer), and the skin and fat
///     regions are rebuilt (skinAndFat) at the model's skin thickness (femo:skin_mm, else 1.5).
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "libfemo/body/insertion.h"
#include "libfemo/core/mesh.h"
#include "libfemo/fat/fat_layer.h"
#include "libfemo/io/landmarks.h"

namespace femo::fat {

/// femo insert's options with the posture's stop (see PostureOptions::insert).
inline body::InsertOptions postureInsertDefaults() {
    body::InsertOptions o;
    o.motionToleranceMm = 0.25;
    o.cellMm = 15.0;
    o.bottomClearanceMm = 30.0;
    return o;
}
/// femo fat's options with the posture's lattice (see PostureOptions::fat).
inline FatOptions postureFatDefaults() {
    FatOptions o;
    o.stuffing.latticeMm = 10.0;
    return o;
}

/// Options of standingPosture().
struct PostureOptions {
    /// The UFU's rotation, degrees, in [0, 50] (the method's default, 20).
    double angleDeg = 20.0;
    /// Lattice, contact and margin (femo insert's defaults: 10 mm margin), except
    ///  - the stop on node motion: 0.25 mm (a tenth of the envelope's 2.5 mm voxel) instead of
    ///    0.05 mm, as the tail of a turn's equilibrium creeps at a few hundredths of a mm per step;
    ///  - the trunk region's bottom (a fixed face) lowered, where needed, so that the turned UFU
    ///    plus the margin stays 30 mm (two cells) above it (bottomClearanceMm; 0 = the region as
    ///    trunkBelowMm gives it). The turn carries what lies anterior to the femoral heads
    ///    inferiorly: a maternal bladder meshed with the UFU (`femo mesh --labels 4,10-28`)
    ///    goes from about 35 to 63 mm below them at 30 WG, so with the margin beyond the 60 mm
    ///    of the default region, and the wall's lowest elements, pressed against the fixed
    ///    face, were crushed (docs/performance.md, "The standing posture over the phantom set");
    ///  - 15 mm cells instead of 10: the turn moves a wall the insertion has already shaped, in
    ///    one smooth bulge, with a third of the nodes. On the 30 WG model the
    ///    two give the same margin (10.10 against 10.02 mm), fetus-to-skin change (-10.4 against
    ///    -10.8 mm) and body volume (89.18 against 89.13 L); on 10 mm cells the standing twins
    ///    crush an element beside the turning fundus (docs/performance.md, "The whole model in one
    ///    command").
    body::InsertOptions insert = postureInsertDefaults();
    /// The standing settling of the fat layer (adipose material as femo fat). Its lattice is
    /// 10 mm: the settling is a load change on an already settled layer, and on the 30 WG model
    /// its largest envelope displacement differs by 1 % from the 8 mm lattice's (3.56 against
    /// 3.59 mm; the mean 0.727 against 0.730 mm) and settles faster.
    FatOptions fat = postureFatDefaults();
    /// The posture the model is in (the fat's rest load), from its femo:posture.
    Posture from = Posture::Supine;
    /// The model's skin thickness, mm (its femo:skin_mm).
    double skinMm = 1.5;
    std::string modelName = "model";  ///< for errors
};

/// The UFU's turn as measured on its grids (PostureReport::ufuRotation).
struct PostureUfuRotation {
    double angleDeg = 0.0;          ///< of the rotation that carried the UFU, degrees
    double aboutAxisDeg = 0.0;      ///< signed about the femoral-head axis, degrees
    double axisDeviationDeg = 0.0;  ///< between its axis and the femoral-head axis, degrees
};

/// The least distance from the fetal body to the skin (PostureReport::fetusToSkinMm).
struct PostureFetusToSkin {
    double beforeMm = 0.0;  ///< supine, mm
    double afterMm = 0.0;   ///< standing, mm
};

/// The standing settling of the fat layer (PostureReport::fatSettling).
struct PostureFatSettling {
    LayerSettlingReport layer;           ///< stuffing and settling under the load change
    openvdb::Vec3d loadChangeMmS2{0.0};  ///< g_standing - g_from, mm/s^2
};

/// Wall time of each phase of standingPosture(), s.
struct PostureTiming {
    double envelope = 0.0;              ///< the outer envelope and its mesh
    double insertion = 0.0;             ///< the turn (body::insertUfu)
    double musclePullBack = 0.0;        ///< the muscle through the FFD
    std::optional<double> fatSettling;  ///< with a fat layer
    double layers = 0.0;                ///< the skin and fat regions, the output grids
    double measurements = 0.0;
};

/// What standingPosture() found (femo posture's report.json, through toJson()).
struct PostureReport {
    double angleDeg = 0.0;      ///< PostureOptions::angleDeg, degrees
    openvdb::Vec3d axis{0.0};   ///< the turn's unit axis: right to left femoral head
    openvdb::Vec3d pivot{0.0};  ///< its pivot: the femoral-head midpoint, mm
    PostureUfuRotation ufuRotation;
    double leastWallMarginMm = 0.0;                   ///< the insertion's, mm
    std::optional<PostureFetusToSkin> fetusToSkinMm;  ///< with a fetal body (tissue 20)
    double bodyVolumeBeforeMl = 0.0;                  ///< inside the envelope, ml
    double bodyVolumeAfterMl = 0.0;                   ///< ml
    bool envelopeClosed = false;                      ///< the standing envelope's mesh
    bool layered = false;                             ///< the model has a fat layer and a skin
    std::optional<PostureFatSettling> fatSettling;    ///< when layered
    body::InsertReport insertion;  ///< the turn's (as PostureResult::insertion's)
    PostureTiming timingSeconds;
    double seconds = 0.0;  ///< the whole of standingPosture(), s
};

/// @brief @a report as femo posture's report.json holds it: {"angle_deg", "axis", "pivot",
/// "sign_convention", "ufu_rotation" {angle_deg, about_axis_deg, axis_deviation_deg},
/// "least_wall_margin_mm", "fetus_to_skin_mm" {before, after, change} or null,
/// "body_volume_ml" {before, after}, "envelope_closed", "layered", "fat_settling" {stuffing,
/// settling, load_change_mm_s2} or null, "insertion" (femo insert's report), "timing_seconds"
/// {envelope, insertion, muscle_pull_back, fat_settling (when layered), layers, measurements},
/// "seconds"}.
nlohmann::json toJson(const PostureReport& report);

/// What standingPosture() returns.
struct PostureResult {
    openvdb::GridPtrVec grids;  ///< every level set of the model, moved (body layers first)
    TriangleMesh envelopeMesh;  ///< the standing envelope (body.ply)
    body::InsertResult insertion;
    PostureReport report;
};

/// @brief Check @a options before any work (standingPosture() calls it too).
/// @throw femo::InvalidInput (parameter "angleDeg") for an angle outside [0, 50]
void validate(const PostureOptions& options);

/// @brief The standing posture of a model (see the file comment).
/// @param grids the model's level sets (model.vdb of femo insert or femo fat)
/// @param landmarks its maternal landmarks (the femoral heads are required)
/// @throw femo::InvalidInput (parameter "angleDeg") for an angle outside [0, 50]; (the file
/// options.modelName) for a missing femoral-head landmark, no body level set or no UFU;
/// femo::SolverError if the wall does not reach equilibrium; as body::insertUfu (its "the UFU
/// cannot fit: turned A of B degrees, ..." names how far the turn got) and settleLayer
PostureResult standingPosture(const openvdb::GridPtrVec& grids, const io::Landmarks& landmarks,
                              const PostureOptions& options = {},
                              openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::fat
