// femo sweep SPEC.json --out DIR
// -> DIR/models/<name>/pipeline.json (one per model), DIR/shared/<name>/pipeline.json (the
//    steps several models share), DIR/sweep.json, DIR/summary.py, DIR/Snakefile
//    (libfemo/pipeline/sweep.h); then `snakemake --cores 2 -d DIR`, or with profiles/slurm
#include "libfemo/pipeline/sweep.h"

#include <cstdio>
#include <filesystem>

#include "tools/command.h"

namespace femo::tools {
namespace {

struct SweepArgs {
    std::string spec, out;
};

void sweep(const SweepArgs& a) {
    const pipeline::Sweep s = pipeline::readSweep(a.spec, activeTissueTable());
    std::error_code ec;
    std::string exe = std::filesystem::canonical("/proc/self/exe", ec).string();
    if (ec) exe = "femo";
    const pipeline::SweepWritten w = pipeline::writeSweep(s, a.out, exe);
    if (!globalOptions().quiet) {
        std::size_t shared = 0;
        for (const auto& g : s.groups) shared += g.steps.size();
        std::printf(
            "femo sweep: %zu models, %zu shared steps in %zu jobs, %zu files written (%zu "
            "unchanged) -> %s\n  run: snakemake --cores 2 -s %s/Snakefile -d %s   (Slurm: "
            "--profile profiles/slurm)\n",
            s.models.size(), shared, s.groups.size(), w.written, w.unchanged, a.out.c_str(),
            a.out.c_str(), a.out.c_str());
    }
}

void setupSweep(CLI::App& parent) {
    auto a = std::make_shared<SweepArgs>();
    auto* cmd = parent.add_subcommand(
        "sweep",
        "Expand a sweep spec into one pipeline per model and a Snakefile (shared steps "
        "computed once)");
    cmd->add_option("spec", a->spec, "The sweep spec (JSON; see docs/design.md, Sweeps)")
        ->required();
    cmd->add_option("--out", a->out, "Output folder")->required();
    nameFlags(cmd, {{"out", "--out"}});
    cmd->callback([a] { sweep(*a); });
}

CommandRegistrar sweepCommand("sweep", 125, &setupSweep);

}  // namespace
}  // namespace femo::tools
