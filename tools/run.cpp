// femo run PIPELINE.json --out DIR [--only STEP]... [--force] [--store STORE]
// -> DIR/steps/NN-name/ (each step's outputs and its record), DIR/model.vdb, DIR/labels.nii.gz,
//    the exports, DIR/report.json (libfemo/pipeline/pipeline.h)
#include <cstdio>

#include "libfemo/pipeline/pipeline.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct RunArgs {
    std::string pipeline, out, store;
    std::vector<std::string> only;
    bool force = false;
};

void run(const RunArgs& a) {
    const pipeline::Pipeline p = pipeline::readPipeline(a.pipeline);
    femo::Progress progress = makeProgress();
    const pipeline::StepContext ctx = stepContext(progress);
    const pipeline::RunResult r = pipeline::runPipeline(p, {a.out, a.only, a.force, a.store}, ctx);
    if (!ctx.quiet) {
        int ran = 0;
        for (const auto& s : r.steps) ran += s.cached ? 0 : 1;
        std::printf("femo run: %s, %zu steps (%d run, %zu up to date), %.1f s -> %s%s\n",
                    p.name.empty() ? a.pipeline.c_str() : p.name.c_str(), r.steps.size(), ran,
                    r.steps.size() - std::size_t(ran), r.report.value("seconds_this_run", 0.0),
                    a.out.c_str(), a.only.empty() ? " (see report.html there)" : "");
    }
}

void setupRun(CLI::App& parent) {
    auto a = std::make_shared<RunArgs>();
    auto* cmd = parent.add_subcommand(
        "run", "Make a whole model from a pipeline file, step by step, with its report");
    cmd->add_option("pipeline", a->pipeline, "The pipeline file (JSON; see docs/design.md)")
        ->required();
    cmd->add_option("--out", a->out, "Output folder")->required();
    cmd->add_option("--only", a->only,
                    "Run only this step (a name, or NN-name; repeatable), not the model: the "
                    "steps it reads must be done")
        ->allow_extra_args(false);
    cmd->add_flag("--force", a->force, "Re-run the steps even if they are up to date");
    cmd->add_option("--store", a->store,
                    "A store of finished steps shared between runs: a step found there by its "
                    "key is linked, not run; a finished step is added");
    nameFlags(cmd, {{"out", "--out"}, {"only", "--only"}, {"store", "--store"}});
    cmd->callback([a] { run(*a); });
}

CommandRegistrar runCommand("run", 120, &setupRun);

}  // namespace
}  // namespace femo::tools
