/// @file steps.h
/// @brief The constructors of the steps (one file each, step_<name>.cpp), for makeStep().
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "libfemo/core/progress.h"  // secondsSince
#include "libfemo/pipeline/step.h"

namespace femo::pipeline {

std::unique_ptr<Step> makePhantomStep();
std::unique_ptr<Step> makeBodyStep();
std::unique_ptr<Step> makeMeshStep();
std::unique_ptr<Step> makePoseStep();
std::unique_ptr<Step> makeInsertStep();
std::unique_ptr<Step> makeFatStep();
std::unique_ptr<Step> makePostureStep();
std::unique_ptr<Step> makeRasterizeStep();
std::unique_ptr<Step> makeExportStep();

/// printf into a string (the steps' one-line summaries).
std::string formatted(const char* format, ...) __attribute__((format(printf, 1, 2)));

}  // namespace femo::pipeline
