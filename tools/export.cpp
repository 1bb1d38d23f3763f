// femo export LABELS.vdb --format nifti|mha|nrrd|raw|gprmax|openems|meep|vti
//             [--frequency HZ] [--debye MIN:MAX] [--dtype uint8|uint16] [--force] --out PATH
#include "libfemo/io/export.h"

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct ExportArgs {
    std::string labels, format, out, debye, dtype = "auto", report;
    double frequency = 0.0;
    bool force = false, noCompress = false;
};

/// @brief @a check's result; an InvalidInput it throws is bad usage (exit status 2), reported
/// under the flag of the parameter it names.
template <typename Check>
auto asUsage(const CLI::App* command, Check&& check) {
    try {
        return check();
    } catch (const InvalidInput& e) {
        throw UsageError(flagName(command, e.file()), e.reason());
    }
}

void runExport(const CLI::App* command, const ExportArgs& a) {
    io::ExportOptions options;
    options.format = asUsage(command, [&] { return io::parseExportFormat(a.format); });
    options.frequencyHz = a.frequency;
    options.force = a.force;
    options.compress = !a.noCompress;
    options.tissues = &activeTissueTable();
    if (a.dtype == "uint8")
        options.rawType = io::RawType::UInt8;
    else if (a.dtype == "uint16")
        options.rawType = io::RawType::UInt16;
    else if (a.dtype != "auto")
        throw UsageError("", "--dtype must be auto, uint8 or uint16");
    if (!a.debye.empty()) {
        const auto colon = a.debye.find(':');
        try {
            if (colon == std::string::npos) throw std::invalid_argument("");
            options.debyeBand.minHz = std::stod(a.debye.substr(0, colon));
            options.debyeBand.maxHz = std::stod(a.debye.substr(colon + 1));
        } catch (const std::exception&) {
            throw UsageError("", "--debye must be MIN:MAX in Hz, e.g. 100e6:6e9");
        }
        options.debye = true;
    }
    if (io::formatNeedsFrequency(options.format) && !(a.frequency > 0.0)) {
        throw UsageError("", "--frequency is required for --format " + a.format);
    }
    if (options.debye && options.format != io::ExportFormat::Gprmax) {
        throw UsageError("", "Debye dispersion is only written for --format gprmax");
    }
    std::vector<std::string> outputs =
        asUsage(command, [&] { return io::exportPaths(a.out, options.format); });
    if (!a.report.empty()) outputs.push_back(a.report);
    std::error_code ec;
    for (const auto& path : outputs) {
        if (!a.force && std::filesystem::exists(path, ec)) {
            throw InvalidInput(path, "exists (use --force to overwrite)");
        }
    }
    io::requireFile(a.labels);
    const auto grids = io::readVdb(a.labels);
    auto labels = io::findGrid<openvdb::Int32Grid>(grids, "labels");
    if (!labels) throw InvalidInput(a.labels, "no Int32Grid named 'labels' in the file");

    femo::Progress progress = makeProgress();
    const io::ExportResult r = io::exportLabels(*labels, a.out, options, &progress);
    nlohmann::json report = r.report;
    report["command"] = "export";
    report["input"] = a.labels;
    if (!a.report.empty()) io::writeJson(a.report, report);
    if (!globalOptions().quiet) {
        for (const auto& f : r.files) std::fprintf(stderr, "femo: wrote %s\n", f.c_str());
        if (report.contains("gprmax_input_lines")) {
            for (const auto& l : report["gprmax_input_lines"])
                std::fprintf(stderr, "femo: gprMax input: %s\n", l.get<std::string>().c_str());
        }
    }
}

void setupExport(CLI::App& parent) {
    auto args = std::make_shared<ExportArgs>();
    auto* cmd = parent.add_subcommand("export", "Write a label grid for a solver or a viewer");
    cmd->add_option("LABELS", args->labels, "labels.vdb (from femo rasterize)")->required();
    cmd->add_option("--format", args->format, "nifti, mha, nrrd, raw, gprmax, openems, meep or vti")
        ->required();
    cmd->add_option("--frequency", args->frequency,
                    "Frequency of the dielectric properties, Hz (gprmax, openems, meep; 10 Hz - "
                    "100 GHz)");
    cmd->add_option("--debye", args->debye,
                    "gprmax: add 3-pole Debye dispersion fitted over MIN:MAX Hz");
    cmd->add_option("--dtype", args->dtype, "raw: auto (default), uint8 or uint16");
    cmd->add_flag("--no-compress", args->noCompress, "HDF5: no deflate");
    cmd->add_option("--report", args->report, "Also write the export report (JSON) here");
    cmd->add_flag("--force", args->force, "Overwrite existing outputs");
    cmd->add_option("--out", args->out, "Output file")->required();
    nameFlags(cmd, {{"format", "--format"},
                    {"frequencyHz", "--frequency"},
                    {"debye", "--debye"},
                    {"debyeBand", "--debye"},
                    {"rawType", "--dtype"}});
    cmd->callback([cmd, args] { runExport(cmd, *args); });
}

CommandRegistrar reg("export", 110, &setupExport);

}  // namespace
}  // namespace femo::tools
