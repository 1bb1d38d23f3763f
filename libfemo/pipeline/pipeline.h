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

/// @brief Check a pipeline given as JSON, as readPipeline checks a file: @a path names it in
/// messages and its folder is the base of relative paths (the file need not exist; femo sweep
/// checks each model's pipeline this way before it writes anything).
/// @throw femo::InvalidInput naming @a path and the key
Pipeline parsePipeline(const nlohmann::json& pipeline, const std::string& path);

/// One step of a pipeline as a run into a given folder would see it, before anything runs.
struct PlannedStep {
    std::string name;                ///< "insert"
    std::string folder;              ///< "04-insert" (under DIR/steps/)
    std::string key;                 ///< its content key (step.json's "key")
    std::vector<std::size_t> reads;  ///< the earlier steps whose outputs it reads (indices)
    nlohmann::json values;           ///< its options as the run would set them (valuesJson)
};

/// @brief The steps of @a pipeline with their content keys: femo's version, the step, its
/// options, the tissue table and its inputs (an earlier step's output by that step's key, any
/// other file by its bytes). The keys do not depend on the output folder, so two pipelines
/// whose steps agree get the same keys (femo sweep computes a shared step once by them).
/// @throw femo::IoError if an input file cannot be read
std::vector<PlannedStep> planPipeline(const Pipeline& pipeline, const TissueTable& tissues);

/// How to run.
struct RunOptions {
    std::string out;  ///< the output folder
    /// Run only these steps (each a name, or NN-name), not the model's assembly; the steps they
    /// read, directly or through others, must be done (in the folder or in the store). Empty:
    /// every step, then the model.
    std::vector<std::string> only;
    bool force = false;  ///< re-run the steps run even if their records match
    /// A store of finished steps shared between runs (femo sweep's DIR/store), or empty: a step
    /// whose key is in it is linked from it (hard links, copies across file systems) instead of
    /// run, and a step that ran, or was found done, is added to it (STORE/<key>/, the step's
    /// folder with its record; added under a temporary name and renamed, so concurrent runs
    /// never see half a step).
    std::string store;
};

/// One step of a run.
struct StepRecord {
    std::string name, dir;   ///< "insert", DIR/steps/04-insert
    bool cached = false;     ///< its record matched: not re-run
    bool fromStore = false;  ///< linked from the store (then cached too)
    double seconds = 0.0;    ///< its time when it ran (a cached step: the recorded time)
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
