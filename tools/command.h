/// @file command.h
/// @brief Self-registering subcommands of the `femo` executable: each tools/<name>.cpp defines
/// a setup function that adds its CLI11 subcommand and registers it with a static
/// CommandRegistrar, so adding a command never edits main.cpp.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "libfemo/core/progress.h"
#include "libfemo/core/tissue.h"
#include "libfemo/pipeline/step.h"

namespace femo::tools {

/// Options every command shares.
struct GlobalOptions {
    bool quiet = false;       ///< --quiet: no progress output
    std::string tissueTable;  ///< --tissues FILE: a user tissue table (empty = built-in)
};
GlobalOptions& globalOptions();

/// The tissue table in force: --tissues FILE, or the built-in one.
const femo::TissueTable& activeTissueTable();

/// A progress bar on a terminal, plain lines in a log, silent with --quiet.
femo::Progress makeProgress();

/// @brief What a step runs with from the command line: the tissue table in force, @a progress,
/// --quiet, and notes printed to stderr.
femo::pipeline::StepContext stepContext(femo::Progress& progress);

/// A subcommand: @a order sorts the help listing (the order of docs/design.md, The femo command).
struct CommandEntry {
    std::string name;
    int order;
    std::function<void(CLI::App& parent)> setup;
};
std::vector<CommandEntry>& commandRegistry();

/// @brief The library names a bad option by its parameter (the options-struct field, e.g.
/// "gaWeeks"); a user typed a flag. @a names maps one command's parameters to its flags, so that
/// `femo: error: <file>: <reason>` names what the user typed.
void nameFlags(const CLI::App* command, std::map<std::string, std::string> names);
/// The flag of @a parameter for @a command, or @a parameter itself when it is not a flag's.
std::string flagName(const CLI::App* command, const std::string& parameter);

struct CommandRegistrar {
    CommandRegistrar(std::string name, int order, std::function<void(CLI::App&)> setup) {
        commandRegistry().push_back({std::move(name), order, std::move(setup)});
    }
};

}  // namespace femo::tools
