/// @file model_report.h
/// @brief The finished model of a pipeline run and its report: what a dosimetry study needs to
/// judge it (tissue volumes and masses, fetal biometry against the charts, the least distance
/// from the maternal skin to the fetus and to its brain, the least wall margin).
#pragma once

#include <openvdb/util/NullInterrupter.h>

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "libfemo/core/tissue.h"

namespace femo::pipeline {

/// What the steps made that goes into the finished model (empty: the step was not run).
struct ModelInputs {
    std::string model;          ///< level sets: the whole-body model.vdb, or the UFU's surfaces
    std::string raster;         ///< labels.vdb of rasterize (labels and fractions)
    std::string envelope;       ///< the outer surface of the body (for the skin distances)
    std::string phantomReport;  ///< phantom.json (the biometry of a phantom input)
    /// The least wall margin of the last insert or posture step, mm.
    std::optional<double> leastWallMarginMm;
    std::vector<std::string> exports;  ///< the solver files, copied next to the model
};

/// @brief Write the finished model into @a dir (model.vdb with every level set and the label
/// grid, labels.nii.gz, the exports) and return its report (tissues, biometry, distances, the
/// margin; "files" lists what was written, relative to @a dir).
/// @throw femo::IoError, femo::InvalidInput for unreadable inputs
nlohmann::json assembleModel(const ModelInputs& inputs, const std::string& dir,
                             const TissueTable& tissues,
                             openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief The percentile of @a value on a chart given by its 5th, 50th and 95th percentiles,
/// the chart taken as normal with SD = (p95 - p5) / (2 x 1.645) (the charts' own assumption,
/// Hadlock et al. 1984), clamped to [0.1, 99.9].
double chartPercentile(double value, double p5, double median, double p95);

}  // namespace femo::pipeline
