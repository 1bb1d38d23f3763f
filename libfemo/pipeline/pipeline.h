/// @file pipeline.h
/// @brief Pipeline files and the runner of `femo run`: a whole model, step by step, each step's
/// outputs kept under DIR/steps/NN-name/ with a record that lets a re-run skip what has not
/// changed and resume after a failure.
///
/// A pipeline file (JSON; docs/design.md, Pipelines):
/// @code
/// { "femo_pipeline": 1, "name": "...", "description": "...",
///   "inputs": { "phantom": { "ga": 30, "seed": 1 } }          // or
///   "inputs": { "labels": "seg.nii.gz", "landmarks": "seg.mrk.json" },
///   "body": { "height": 167 },                                // or { "from": ..., ... }
///   "steps": [ { "step": "mesh", "labels": "10-28" }, { "step": "insert" },
///              { "step": "rasterize", "voxel": 2 },
///              { "step": "export", "format": "gprmax", "frequency": 9e8 } ] }
/// @endcode
/// A step's keys are its command's flags without the dashes; the runner wires each step's
/// inputs to what the steps before it wrote. Paths are relative to the pipeline file.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/pipeline/step.h"

namespace femo::pipeline {

/// One step of a pipeline as the file gives it.
struct StepSpec {
    std::string name;        ///< the step ("insert")
    nlohmann::json options;  ///< its keys, paths already resolved against the file's folder
    /// Where the file gives it, as messages name it: "steps[0] (mesh)" for the first entry of
    /// the file's steps array, "inputs.phantom" and "body" for the implicit first steps.
    std::string origin;
};

/// A pipeline file, read and checked.
struct Pipeline {
    std::string path;  ///< the file
    std::string name, description;
    std::vector<StepSpec> steps;    ///< in order, the implicit first steps (phantom, body) included
    std::string labels, landmarks;  ///< a user segmentation and its landmarks (no phantom step)
};

/// @brief Read and check a pipeline file: every step is known and its keys are its parameters'
/// with the right types, every input file exists.
/// @throw femo::InvalidInput naming the file and the key (an unknown key, a wrong type, a
///        missing input file, an unknown step); femo::IoError if it cannot be read or parsed
Pipeline readPipeline(const std::string& path);

/// How to run.
struct RunOptions {
    std::string out;     ///< the output folder
    std::string only;    ///< run only this step (its name, or NN-name); earlier ones must be done
    bool force = false;  ///< re-run the steps run even if their records match
};

/// One step of a run.
struct StepRecord {
    std::string name, dir;  ///< "insert", DIR/steps/04-insert
    bool cached = false;    ///< its record matched: not re-run
    double seconds = 0.0;   ///< its time when it ran (a cached step: the recorded time)
    double peakMemoryMb = 0.0;
    nlohmann::json report;  ///< its report
};

/// A finished run.
struct RunResult {
    std::vector<StepRecord> steps;
    nlohmann::json report;  ///< DIR/report.json
};

/// @brief Run @a pipeline into @a options.out: each step whose inputs, options and femo version
/// hash to its record is skipped, the others run in order, then the finished model is assembled
/// in the output folder (model.vdb, labels.nii.gz, the exports, report.json).
/// @param context the tissue table, progress and notes; each step's bar is nested in "run"
/// @throw what a step throws, prefixed with the step (the completed steps stay valid)
RunResult runPipeline(const Pipeline& pipeline, const RunOptions& options,
                      const StepContext& context);

}  // namespace femo::pipeline
