// The `femo` command: parses the subcommand, runs it, and turns every femo::Error into one
// line `femo: error: <file>: <reason>` with exit status 1 (2 for bad usage). No stack traces.
#include <malloc.h>
#include <openvdb/openvdb.h>
#include <tbb/global_control.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <iostream>
#include <map>
#include <memory>
#include <new>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "tools/command.h"

namespace femo::tools {
GlobalOptions& globalOptions() {
    static GlobalOptions options;
    return options;
}
const femo::TissueTable& activeTissueTable() {
    static const femo::TissueTable table =
        globalOptions().tissueTable.empty() ? femo::TissueTable::builtin()
                                            : femo::TissueTable::load(globalOptions().tissueTable);
    return table;
}

femo::Progress makeProgress() {
    return femo::Progress(globalOptions().quiet ? femo::Progress::Mode::Quiet
                                                : femo::Progress::Mode::Auto);
}
femo::pipeline::StepContext stepContext(femo::Progress& progress) {
    femo::pipeline::StepContext ctx;
    ctx.tissues = &activeTissueTable();
    ctx.progress = &progress;
    ctx.quiet = globalOptions().quiet;
    ctx.note = [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); };
    return ctx;
}
namespace {
std::map<const CLI::App*, std::map<std::string, std::string>>& flagNames() {
    static std::map<const CLI::App*, std::map<std::string, std::string>> names;
    return names;
}
}  // namespace
void nameFlags(const CLI::App* command, std::map<std::string, std::string> names) {
    flagNames()[command] = std::move(names);
}
std::string flagName(const CLI::App* command, const std::string& parameter) {
    const auto c = flagNames().find(command);
    if (c == flagNames().end()) return parameter;
    const auto f = c->second.find(parameter);
    return f == c->second.end() ? parameter : f->second;
}
std::vector<CommandEntry>& commandRegistry() {
    static std::vector<CommandEntry> registry;
    return registry;
}
}  // namespace femo::tools

namespace {
/// @brief With FEMO_HUGEPAGES=1, re-executes the program once with glibc's malloc on
/// transparent huge pages (GLIBC_TUNABLES=glibc.malloc.hugetlb=1, glibc >= 2.35), unless the
/// environment already sets that tunable. Off by default: with the heap kept in the process
/// (the mallopt calls in main), 2 MB pages only add the kernel's zeroing of whole pages (femo
/// insert and femo mesh run 5-15 % slower with them; docs/performance.md). A tunable is read only
/// at process start, hence the exec; if it fails, femo goes on with 4 kB pages.
void useHugePages(char** argv) {
    const char* wanted = std::getenv("FEMO_HUGEPAGES");
    if (!wanted || std::strcmp(wanted, "1") != 0) return;
    const char* current = std::getenv("GLIBC_TUNABLES");
    if (current && std::strstr(current, "glibc.malloc.hugetlb")) return;
    const bool had = current != nullptr;
    const std::string before = had ? current : "";  // setenv may invalidate the pointer
    const std::string value =
        (before.empty() ? "" : before + ":") + std::string("glibc.malloc.hugetlb=1");
    if (setenv("GLIBC_TUNABLES", value.c_str(), 1) != 0) return;
    execv("/proc/self/exe", argv);
    // Still here: the exec failed; run in this process, and do not pass the tunable on.
    if (had)
        setenv("GLIBC_TUNABLES", before.c_str(), 1);
    else
        unsetenv("GLIBC_TUNABLES");
}

/// @brief At most @a n worker threads for every parallel loop of femo (TBB). The BLAS under the
/// FEM's Cholesky runs on one thread whatever @a n is (sim::useSerialBlas: results independent
/// of the thread count).
void limitThreads(int n) {
    static std::unique_ptr<tbb::global_control> control;
    control = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    static_cast<std::size_t>(n));
}

/// @brief When no command was recognised: the first word of @a argv that is neither a global
/// flag nor a global flag's value (a mistyped command), or empty.
std::string unknownCommand(const CLI::App& app, int argc, char** argv) {
    if (!app.get_subcommands().empty()) return {};
    for (int i = 1; i < argc; ++i) {
        const std::string arg = argv[i];
        if (arg == "--tissues" || arg == "--threads") {
            ++i;
            continue;
        }
        if (arg.empty() || arg[0] == '-') continue;
        return arg;
    }
    return {};
}

/// @brief Say that @a name is not a command and list the commands; @return the exit status, 2.
int reportUnknownCommand(const std::string& name) {
    std::string names;
    for (const auto& entry : femo::tools::commandRegistry())
        names += (names.empty() ? "" : ", ") + entry.name;
    std::fprintf(stderr, "femo: error: %s: unknown command (commands: %s)\n", name.c_str(),
                 names.c_str());
    return 2;
}
}  // namespace

int main(int argc, char** argv) {
    using namespace femo::tools;
    useHugePages(argv);
    // A file-size limit (ulimit -f) must fail the write, which femo reports, not kill femo.
    std::signal(SIGXFSZ, SIG_IGN);
    // Sparse grids and neighbour lists are built and freed by the million: keep freed memory in
    // the process instead of returning it to the kernel and faulting it in again.
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
    mallopt(M_TOP_PAD, 64 << 20);
    openvdb::initialize();
    femo::Progress::installSignalHandler();

    CLI::App app{"femo: whole-body pregnant-woman models for numerical dosimetry", "femo"};
    app.set_version_flag("--version", "femo " + femo::version());
    app.add_flag("-q,--quiet", globalOptions().quiet, "No progress output");
    app.add_option("--tissues", globalOptions().tissueTable,
                   "Tissue table (JSON) to use instead of the built-in one");
    app.add_option_function<int>(
           "--threads", [](const int& n) { limitThreads(n); },
           "Worker threads (default: every core); the outputs are the same for any count")
        ->check(CLI::Range(1, 1024));
    app.require_subcommand(1);
    auto& registry = commandRegistry();
    std::sort(registry.begin(), registry.end(),
              [](const CommandEntry& a, const CommandEntry& b) { return a.order < b.order; });
    for (auto& entry : registry) entry.setup(app);

    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        // `femo nosuch --help`: CLI11 answers the help before it objects to the word.
        const std::string unknown = unknownCommand(app, argc, argv);
        if (!unknown.empty()) return reportUnknownCommand(unknown);
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        const std::string unknown = unknownCommand(app, argc, argv);
        if (!unknown.empty()) return reportUnknownCommand(unknown);
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        // A mistyped command: say so and list the commands (CLI11 says "A subcommand is
        // required" or "The following arguments were not expected").
        const std::string unknown = unknownCommand(app, argc, argv);
        if (!unknown.empty()) return reportUnknownCommand(unknown);
        // Bad usage: one line and the usage of the (sub)command, exit 2.
        std::fprintf(stderr, "femo: error: %s\n", e.what());
        const CLI::App* failing = &app;
        for (auto* sub : app.get_subcommands()) failing = sub;
        std::string usage = failing->get_name();
        if (auto f = std::dynamic_pointer_cast<CLI::Formatter>(failing->get_formatter())) {
            usage = f->make_usage(failing, failing->get_name());
        }
        const auto colon = usage.find(": ");
        if (colon != std::string::npos) usage = usage.substr(colon + 2);
        while (!usage.empty() && (usage.back() == '\n' || usage.back() == ' ')) usage.pop_back();
        if (failing != &app) usage = "femo " + usage;
        std::fprintf(stderr, "usage: %s (see femo %s--help)\n", usage.c_str(),
                     failing != &app ? (failing->get_name() + " ").c_str() : "");
        return 2;
    } catch (const femo::InvalidInput& e) {
        // A parameter is named by the flag the user typed; a file or an object as it is. A
        // parameter given wrongly in form (ParameterError) is bad usage, exit status 2.
        const CLI::App* ran = &app;
        for (auto* sub : app.get_subcommands()) ran = sub;
        const femo::Subject& subject = e.subject();
        const std::string name = subject.isParameter() ? flagName(ran, subject.name) : subject.name;
        std::fprintf(stderr, "femo: error: %s\n",
                     name.empty() ? e.reason().c_str() : (name + ": " + e.reason()).c_str());
        return dynamic_cast<const femo::ParameterError*>(&e) ? 2 : 1;
    } catch (const femo::Interrupted& e) {
        // The shell's status of a command stopped by SIGINT: 128 + 2.
        std::fprintf(stderr, "femo: %s\n", e.what());
        return 130;
    } catch (const femo::Error& e) {
        std::fprintf(stderr, "femo: error: %s\n", e.what());
        return 1;
    } catch (const std::bad_alloc&) {
        std::fprintf(stderr, "femo: error: out of memory\n");
        return 1;
    } catch (const openvdb::Exception& e) {
        std::fprintf(stderr, "femo: error: %s\n", e.what());
        return 1;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "femo: error: %s\n", e.what());
        return 1;
    }
    return 0;
}
