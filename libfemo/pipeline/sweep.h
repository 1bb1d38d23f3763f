/// @file sweep.h
/// @brief Populations of models (`femo sweep SPEC.json --out DIR`): a base pipeline and axes of
/// its parameters, expanded into one pipeline file per model and a Snakefile whose rules call
/// `femo run`, with every step that several models share (same content key) computed once, in
/// a rule of its own, and kept in DIR/store (docs/design.md, Sweeps).
///
/// A sweep spec (JSON; paths relative to it):
/// @code
/// { "femo_sweep": 1, "name": "GA x presentation at 4 mm",
///   "base": "../pipelines/mri-30wg-vertex.json",        // or the pipeline itself, inline
///   "set": { "rasterize.voxel": 4 },                      // fixed changes to the base
///   "axes": [ { "name": "ga", "key": "phantom.ga", "range": { "from": 24, "to": 33, "step": 3 } },
///             { "name": "presentation", "key": "phantom.presentation",
///               "values": ["cephalic", "breech", "transverse"] },
///             { "name": "seed", "key": "phantom.seed", "values": [1, 2, 3] } ],
///   "sweep": [ "ga", { "zip": ["presentation", "seed"] } ],   // default: the product of all
///   "threads": 2 }
/// @endcode
/// A key is STEP.KEY: STEP is `phantom` (the inputs' phantom), `body`, the name of the one step
/// of that kind in the base, or `steps[N]` (the base file's N-th step); KEY is one of that
/// step's keys (its command's flag without dashes).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/core/tissue.h"
#include "libfemo/pipeline/pipeline.h"

namespace femo::pipeline {

/// What a job asks of the scheduler (Snakemake's resources, sbatch's --mem and --time).
struct JobResources {
    double estimateSeconds = 0.0;  ///< expected time on one 2-core machine, idle
    double estimateMb = 0.0;       ///< expected peak resident memory
    std::int64_t memMb = 0;        ///< requested memory: the estimate with a margin
    std::int64_t runtimeMin = 0;   ///< requested time limit, minutes
};

/// One model of a sweep.
struct SweepModel {
    std::string name;         ///< its folder under DIR/models/, from its parameters
    nlohmann::json params;    ///< axis name -> value
    nlohmann::json pipeline;  ///< its pipeline file's content (input paths absolute)
    std::vector<PlannedStep> steps;
    std::vector<std::string> groups;  ///< the shared groups whose steps it takes (their names)
    JobResources resources;  ///< of its own job (the steps it does not share, the assembly)
};

/// Steps shared by the same models, computed once in one job.
struct SweepGroup {
    std::string name;                 ///< its folder under DIR/shared/
    std::vector<std::size_t> models;  ///< the models that take them (indices)
    std::size_t representative = 0;   ///< the model whose pipeline the job runs (truncated)
    std::vector<std::size_t> steps;   ///< their indices in the representative's pipeline
    std::vector<std::string> needs;   ///< the groups whose steps these read
    nlohmann::json pipeline;          ///< the representative's pipeline up to the last of them
    JobResources resources;
};

/// A sweep spec, expanded and planned.
struct Sweep {
    std::string spec;  ///< the spec file
    std::string name;
    nlohmann::json axes;  ///< [{name, key, values}] as expanded
    int threads = 2;      ///< each job's threads (femo --threads, Snakemake's threads)
    std::vector<SweepModel> models;
    std::vector<SweepGroup> groups;
};

/// @brief Read a sweep spec, expand it into its models, check each model's pipeline as `femo
/// run` would, and plan the shared steps by their content keys.
/// @throw femo::InvalidInput naming the spec (an unknown axis or step key, a value the step
///        refuses, an empty product, zipped axes of different lengths, two models with the same
///        folder name); femo::IoError if a file cannot be read or parsed
Sweep readSweep(const std::string& specPath, const TissueTable& tissues);

/// What writeSweep wrote.
struct SweepWritten {
    std::size_t written = 0;    ///< files written (new or changed)
    std::size_t unchanged = 0;  ///< files already as they would be written (left untouched)
};

/// @brief Write @a sweep into @a out: models/<name>/pipeline.json, shared/<name>/pipeline.json,
/// sweep.json (the models, their parameters and steps, the groups), summary.py and the
/// Snakefile. A file whose content is unchanged is left as it is (its time too), so that
/// Snakemake re-runs only what a changed spec changed.
/// @param femoExe the `femo` the rules call (an absolute path)
/// @throw femo::IoError if @a out cannot be written
SweepWritten writeSweep(const Sweep& sweep, const std::string& out, const std::string& femoExe);

/// @brief The estimated time and peak memory of one step, from the figures of
/// docs/performance.md scaled with gestational age, voxel and lattice sizes (see sweep.cpp).
/// @param step its name; @param values its options (valuesJson); @param gaWeeks the model's
/// gestational age (0: unknown, taken as 30); @param rasterVoxelMm the model's label voxel
JobResources estimateStep(const std::string& step, const nlohmann::json& values, double gaWeeks,
                          double rasterVoxelMm);

}  // namespace femo::pipeline
