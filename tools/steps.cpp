// The commands that are modelling steps (femo phantom, body, mesh, pose, insert, fat, posture,
// rasterize, export): each binds its step's parameters (libfemo/pipeline/step.h) to flags, so a
// command and a pipeline file take the same options under the same names.
#include <cstdio>
#include <memory>
#include <type_traits>
#include <variant>

#include "libfemo/io/atomic_file.h"
#include "libfemo/pipeline/step.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

CLI::Option* bind(CLI::App* cmd, const pipeline::Param& p) {
    const std::string flag = pipeline::flagOf(p);
    return std::visit(
        [&](auto* t) -> CLI::Option* {
            using T = std::remove_pointer_t<decltype(t)>;
            if constexpr (std::is_same_v<T, bool>) {
                return cmd->add_flag(flag, *t, p.help);
            } else if constexpr (std::is_same_v<T, std::vector<double>>) {
                return cmd->add_option(flag, *t, p.help)->delimiter(',');
            } else if constexpr (std::is_same_v<T, std::optional<double>>) {
                return cmd->add_option_function<double>(
                    flag, [t](const double& v) { *t = v; }, p.help);
            } else {
                return cmd->add_option(flag, *t, p.help);
            }
        },
        p.target);
}

/// Add the command of step @a name.
void addStepCommand(CLI::App& parent, const std::string& name) {
    std::shared_ptr<pipeline::Step> step = pipeline::makeStep(name);
    auto* cmd = parent.add_subcommand(name, step->description());
    std::map<std::string, std::string> flags;
    for (const auto& p : step->params()) {
        CLI::Option* o = bind(cmd, p);
        if (p.required) o->required();
        flags[p.key] = pipeline::flagOf(p);
        for (const auto& f : p.fields) flags[f] = pipeline::flagOf(p);
    }
    nameFlags(cmd, flags);
    cmd->callback([step] {
        // Before any work: a long run must not fail at its end for want of a writable folder.
        for (const auto& p : step->params()) {
            if (!p.isOutput) continue;
            if (const auto* path = std::get_if<std::string*>(&p.target); path && !(*path)->empty())
                io::requireWritableOutput(**path, p.outputIsFolder);
        }
        femo::Progress progress = makeProgress();
        const pipeline::StepContext ctx = stepContext(progress);
        const pipeline::StepOutcome out = step->run(ctx);
        if (!ctx.quiet && !out.summary.empty()) std::printf("%s\n", out.summary.c_str());
    });
}

// The help order of docs/design.md, The femo command.
CommandRegistrar phantom("phantom", 30, [](CLI::App& p) { addStepCommand(p, "phantom"); });
CommandRegistrar body("body", 31, [](CLI::App& p) { addStepCommand(p, "body"); });
CommandRegistrar mesh("mesh", 50, [](CLI::App& p) { addStepCommand(p, "mesh"); });
CommandRegistrar insert("insert", 55, [](CLI::App& p) { addStepCommand(p, "insert"); });
CommandRegistrar pose("pose", 57, [](CLI::App& p) { addStepCommand(p, "pose"); });
CommandRegistrar fat("fat", 58, [](CLI::App& p) { addStepCommand(p, "fat"); });
CommandRegistrar posture("posture", 59, [](CLI::App& p) { addStepCommand(p, "posture"); });
CommandRegistrar rasterize("rasterize", 100, [](CLI::App& p) { addStepCommand(p, "rasterize"); });
CommandRegistrar exporter("export", 110, [](CLI::App& p) { addStepCommand(p, "export"); });

}  // namespace
}  // namespace femo::tools
