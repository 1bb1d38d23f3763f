// femo export LABELS.vdb --format nifti|mha|nrrd|raw|gprmax|openems|meep|vti
//             [--frequency HZ] [--debye MIN:MAX] [--dtype uint8|uint16] [--force] --out PATH
#include <filesystem>

#include "libfemo/io/atomic_file.h"
#include "libfemo/io/export.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "steps.h"

namespace femo::pipeline {
namespace {

/// @brief @a check's result; an InvalidInput it throws (a format name, an output name that does
/// not fit the format) is a ParameterError.
template <typename Check>
auto asParameter(Check&& check) {
    try {
        return check();
    } catch (const ParameterError&) {
        throw;
    } catch (const InvalidInput& e) {
        throw ParameterError(e.subject(), e.reason());
    }
}

class ExportStep final : public Step {
  public:
    ExportStep() {
        param("labels", &labels_, "labels.vdb (from femo rasterize)").need().asPositional().input();
        param("format", &format_, "nifti, mha, nrrd, raw, gprmax, openems, meep or vti").need();
        param("frequency", &frequency_,
              "Frequency of the dielectric properties, Hz (gprmax, openems, meep; 10 Hz - "
              "100 GHz)")
            .field("frequencyHz");
        param("debye", &debye_, "gprmax: add 3-pole Debye dispersion fitted over MIN:MAX Hz")
            .field("debyeBand");
        param("dtype", &dtype_, "raw: auto (default), uint8 or uint16").field("rawType");
        param("no-compress", &noCompress_, "HDF5: no deflate");
        param("report", &report_, "Also write the export report (JSON) here");
        param("force", &force_, "Overwrite existing outputs");
        param("out", &out_, "Output file").need().outputFile();
    }
    std::string name() const override { return "export"; }
    std::string description() const override {
        return "Write a label grid for a solver or a viewer";
    }

    StepOutcome run(const StepContext& ctx) override {
        io::ExportOptions options;
        options.format = asParameter([&] { return io::parseExportFormat(format_); });
        options.frequencyHz = frequency_;
        options.force = force_;
        options.compress = !noCompress_;
        options.tissues = ctx.tissues;
        if (dtype_ == "uint8")
            options.rawType = io::RawType::UInt8;
        else if (dtype_ == "uint16")
            options.rawType = io::RawType::UInt16;
        else if (dtype_ != "auto")
            throw ParameterError(Subject::parameter("dtype"), "must be auto, uint8 or uint16");
        if (!debye_.empty()) {
            const auto colon = debye_.find(':');
            try {
                if (colon == std::string::npos) throw std::invalid_argument("");
                options.debyeBand.minHz = std::stod(debye_.substr(0, colon));
                options.debyeBand.maxHz = std::stod(debye_.substr(colon + 1));
            } catch (const std::exception&) {
                throw ParameterError(Subject::parameter("debye"),
                                     "must be MIN:MAX in Hz, e.g. 100e6:6e9");
            }
            options.debye = true;
        }
        if (io::formatNeedsFrequency(options.format) && !(frequency_ > 0.0))
            throw ParameterError(Subject::parameter("frequency"),
                                 "is required for the format " + format_);
        if (options.debye && options.format != io::ExportFormat::Gprmax)
            throw ParameterError(Subject::parameter("debye"),
                                 "Debye dispersion is only written for the gprmax format");
        std::vector<std::string> outputs =
            asParameter([&] { return io::exportPaths(out_, options.format); });
        if (!report_.empty()) outputs.push_back(report_);
        std::error_code ec;
        for (const auto& path : outputs) {
            if (!force_ && std::filesystem::exists(path, ec))
                throw InvalidInput(Subject::file(path), "exists (use --force to overwrite)");
        }
        io::requireFile(labels_);
        const auto grids = io::readVdb(labels_);
        auto labels = io::findGrid<openvdb::Int32Grid>(grids, "labels");
        if (!labels)
            throw InvalidInput(Subject::file(labels_), "no Int32Grid named 'labels' in the file");

        const io::ExportResult r = io::exportLabels(*labels, out_, options, ctx.progress);
        nlohmann::json report = r.report;
        report["command"] = "export";
        report["input"] = labels_;
        report["files"] = r.files;
        if (!report_.empty()) io::writeJson(report_, report);
        if (!ctx.quiet) {
            for (const auto& f : r.files) ctx.tell("femo: wrote " + f);
            if (report.contains("gprmax_input_lines")) {
                for (const auto& l : report["gprmax_input_lines"])
                    ctx.tell("femo: gprMax input: " + l.get<std::string>());
            }
        }
        return {report, ""};
    }

  private:
    std::string labels_, format_, out_, debye_, dtype_ = "auto", report_;
    double frequency_ = 0.0;
    bool force_ = false, noCompress_ = false;
};

}  // namespace

std::unique_ptr<Step> makeExportStep() {
    return std::make_unique<ExportStep>();
}

}  // namespace femo::pipeline
