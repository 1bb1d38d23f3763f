#include "libfemo/surface/report.h"

#include <charconv>

namespace femo::surface {

namespace {
/// @a x in the shortest form that reads back as the same float ("1.75", "2.5").
std::string shortest(float x) {
    char buffer[32];
    const auto end = std::to_chars(buffer, buffer + sizeof buffer, x).ptr;
    return std::string(buffer, end);
}

nlohmann::json toJson(const SkippedLabel& skipped, const TissueTable& table) {
    return {{"label", skipped.label},
            {"tissue", table.nameOf(skipped.label)},
            {"reason", skipped.reason}};
}
}  // namespace

std::string meshFileName(int label, const TissueTable& table) {
    return table.nameOf(label) + ".ply";
}

nlohmann::json toJson(const ReconstructOptions& options) {
    return {{"hermite", options.method == Method::Pss ? nlohmann::json(options.pss.hermite)
                                                      : nlohmann::json(nullptr)},
            {"voxel_mm", options.voxelMm},
            {"k", options.neighbours},
            {"support_mm", options.supportMm},
            {"support_rule", "0 = " + shortest(options.supportFactor) +
                                 " x the largest label-map spacing, at least " +
                                 shortest(options.minSupportFactor) + " x the smallest"},
            {"clamp_to_parent", options.clampToParent},
            {"normal_cos", options.pss.normalCos},
            {"outlier_removal", options.removeOutliers},
            {"smoothing", options.smooth},
            {"merge_small_faces", options.mergeSmallFaces}};
}

nlohmann::json toJson(const LabelSurface& surface, const TissueTable& table) {
    const MeshReport& m = surface.meshReport;
    const SurfaceReport& r = surface.report;
    nlohmann::json stages = nlohmann::json::object();
    for (const auto& [name, seconds] : r.stageSeconds) stages[name] = seconds;
    return {{"label", surface.label},
            {"tissue", table.nameOf(surface.label)},
            {"mesh", meshFileName(surface.label, table)},
            {"vertices", m.vertices},
            {"faces", m.faces},
            {"watertight", m.closed},
            {"components", m.components},
            {"genus", m.genus()},
            {"volume_ml", m.volumeMm3 / 1000.0},
            {"label_volume_ml", r.maskVolumeMl},
            {"seconds", r.seconds},
            {"method", r.method},
            {"members", r.members},
            {"nested_in", r.parent},
            {"clamped_by_parent", r.clamped},
            {"boundary_faces", r.boundaryFaces},
            {"samples", r.samples},
            {"band_evaluations", r.evaluations},
            {"outliers_removed", r.outliersRemoved},
            {"outside_domain", r.outsideDomain},
            {"iterations", {{"mean", r.meanIterations}, {"max", r.maxIterations}}},
            {"support_mm", r.supportMm},
            {"touches_border", r.touchesBorder},
            {"components_removed", r.componentsRemoved},
            {"note", r.note},
            {"stage_seconds", stages}};
}

nlohmann::json toJson(const std::vector<LabelSurface>& surfaces, const ReconstructOptions& options,
                      const TissueTable& table, const std::vector<SkippedLabel>& skippedBefore) {
    nlohmann::json entries = nlohmann::json::array(), skipped = nlohmann::json::array();
    for (const auto& s : skippedBefore) skipped.push_back(toJson(s, table));
    for (const auto& s : surfaces) {
        if (s.error.empty())
            entries.push_back(toJson(s, table));
        else
            skipped.push_back(toJson(SkippedLabel{s.label, s.error}, table));
    }
    return {{"parameters", toJson(options)},
            {"nesting_rule",
             "a label is nested in a lower-priority label touching at least half of its "
             "boundary; a surface encloses its label and the labels nested in it, and a nested "
             "label's level set is clamped by CSG intersection with its parent's"},
            {"surfaces", entries},
            {"skipped", skipped}};
}

}  // namespace femo::surface
