/// @file report.h
/// @brief The report.json of `femo mesh` (a stable interface) from reconstructLabels()'s result:
/// the parameters in force, the nesting rule, one entry per surface and the labels skipped.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/core/tissue.h"
#include "libfemo/surface/reconstruct.h"

namespace femo::surface {

/// A label left without a surface, and why (an entry of report.json's "skipped").
struct SkippedLabel {
    int label = 0;
    std::string reason;
};

/// @brief The file name report.json gives the mesh of @a label: "<tissue name>.ply".
std::string meshFileName(int label, const TissueTable& table);

/// @brief report.json's "parameters": lambda (null unless the method is the PSS), voxel, k,
/// support and its rule, parent clamp, normal cosine, outlier removal, smoothing, face merging.
/// The method is not among them: the command records it as the user spelled it.
nlohmann::json toJson(const ReconstructOptions& options);

/// @brief report.json's entry of one reconstructed surface: label, tissue, mesh (file name),
/// vertices, faces, watertight, components, genus, volume_ml, label_volume_ml, seconds, method
/// and the counts and stage times of its SurfaceReport.
/// @param surface a surface without error
nlohmann::json toJson(const LabelSurface& surface, const TissueTable& table);

/// @brief The report of one reconstructLabels() run: {"parameters", "nesting_rule", "surfaces",
/// "skipped"}. The labels whose surface failed are skipped with their error, after
/// @a skippedBefore (labels left out before the run, e.g. absent ones of a requested range).
nlohmann::json toJson(const std::vector<LabelSurface>& surfaces, const ReconstructOptions& options,
                      const TissueTable& table,
                      const std::vector<SkippedLabel>& skippedBefore = {});

}  // namespace femo::surface
