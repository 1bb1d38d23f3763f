#include "libfemo/body/envelope.h"

#include "libfemo/body/body_mesh.h"
#include "libfemo/core/metadata.h"

namespace femo::body {

namespace {

// The measurements and metadata both kinds of envelope share.
void finish(Envelope& e, const nlohmann::json& source, double voxelMm) {
    e.meshReport = analyzeMesh(e.mesh);
    e.report = measureBody(e.mesh, e.meshReport);
    e.report["source"] = source;
    e.report["voxel_mm"] = voxelMm;
    e.report["landmarks"] = nlohmann::json::object();
    for (const auto& [n, p] : e.landmarks.points) e.report["landmarks"][n] = {p[0], p[1], p[2]};
    if (e.landmarksExtra.contains("trunk_region"))
        e.report["trunk_region"] = e.landmarksExtra["trunk_region"];
    e.report["frame"] = "LPS mm";
    e.levelSet->setName("body");
    stampCommonMetadata(*e.levelSet);
    e.levelSet->insertMeta(meta::kTissueId, openvdb::Int32Metadata(1));
    e.levelSet->insertMeta(meta::kSource, openvdb::StringMetadata("femo body"));
    e.landmarksExtra["source"] = "femo body";
}

}  // namespace

Envelope parametricEnvelope(const BodyOptions& o, openvdb::util::NullInterrupter* interrupter) {
    ParametricBody b = buildParametricBody(o, interrupter);
    checkBody(b.mesh, b.landmarks, Subject::object("parametric body"));
    Envelope e;
    e.mesh = std::move(b.mesh);
    e.landmarks = b.landmarks;
    e.levelSet = b.levelSet;
    e.landmarksExtra = nlohmann::json::object();
    const auto& t = b.trunkRegion;
    e.landmarksExtra["trunk_region"] = {{"min", {t.min()[0], t.min()[1], t.min()[2]}},
                                        {"max", {t.max()[0], t.max()[1], t.max()[2]}}};
    const nlohmann::json source = {
        {"kind", "parametric"},
        {"height_mm", o.heightMm},
        {"chest_girth_mm", o.chestGirthMm},
        {"waist_girth_mm", o.waistGirthMm},
        {"hip_girth_mm", o.hipGirthMm},
        {"thigh_girth_mm", o.thighGirthMm},
        {"neck_girth_mm", o.neckGirthMm},
        {"shoulder_breadth_mm", o.shoulderBreadthMm},
        {"arm_abduction_deg", o.armAbductionDeg},
        {"leg_gap_mm", o.legGapMm},
        {"stature_correction", b.scaleApplied},
        {"fitted_section_girths_mm",
         {{"chest", b.girthParams[0]},
          {"waist", b.girthParams[1]},
          {"hip", b.girthParams[2]},
          {"thigh", b.girthParams[3]}}},
        {"girth_fit_evaluations", b.fitIterations},
        {"axilla_height_mm", b.axillaHeightMm},
        {"axilla_height_fraction", b.axillaHeightMm / o.heightMm},
        {"defaults", "girths approximately ANSUR II female means (Gordon et al. 2014)"}};
    finish(e, source, o.voxelMm);
    return e;
}

Envelope meshEnvelope(const std::string& meshPath, const io::Frame& frame,
                      const std::string& landmarksPath, double voxelMm) {
    BodyMesh b = loadBodyMesh(meshPath, frame, landmarksPath);
    Envelope e;
    e.mesh = std::move(b.mesh);
    e.landmarks = b.landmarks;
    e.levelSet = levelSetFromMesh(e.mesh, voxelMm, 3.0f);
    e.landmarksExtra = nlohmann::json::object();
    const nlohmann::json source = {{"kind", "user mesh"},
                                   {"mesh", meshPath},
                                   {"frame", frame.toJson()},
                                   {"landmarks", landmarksPath}};
    finish(e, source, voxelMm);
    return e;
}

}  // namespace femo::body
