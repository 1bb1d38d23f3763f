// The export dispatcher: format names, output paths, option checks, and the writer of each
// format (export_<format>.cpp; see export.h for the layouts and their sources).
#include "libfemo/io/export.h"

#include <filesystem>
#include <initializer_list>
#include <utility>

#include "libfemo/core/error.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/export_support.h"
#include "libfemo/io/image_io.h"

namespace femo::io {

namespace {

constexpr std::pair<ExportFormat, const char*> kFormatNames[] = {
    {ExportFormat::Nifti, "nifti"},   {ExportFormat::Mha, "mha"},
    {ExportFormat::Nrrd, "nrrd"},     {ExportFormat::Raw, "raw"},
    {ExportFormat::Gprmax, "gprmax"}, {ExportFormat::Openems, "openems"},
    {ExportFormat::Meep, "meep"},     {ExportFormat::Vti, "vti"}};

/// @a path without its extension (extensionOf's: ".nii.gz" whole).
std::string stemOf(const std::string& path) {
    const std::string ext = extensionOf(path);
    return path.substr(0, path.size() - ext.size());
}

/// @brief Refuse @a path if it names a file of @a format's that @a path's extension is not.
/// @throw femo::InvalidInput (@a path) unless extensionOf(path) is one of @a allowed
void requireExtension(const std::string& path, ExportFormat format,
                      std::initializer_list<const char*> allowed) {
    const std::string ext = extensionOf(path);
    for (const char* a : allowed)
        if (ext == a) return;
    std::string list;
    for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
    throw InvalidInput(Subject::file(path), "the " + formatName(format) + " format needs " + list);
}

void refuseExisting(const std::string& path, bool force) {
    std::error_code ec;
    if (!force && std::filesystem::exists(path, ec)) {
        throw InvalidInput(Subject::file(path), "exists (set force to overwrite)");
    }
}

}  // namespace

ExportFormat parseExportFormat(const std::string& name) {
    std::string list;
    for (const auto& [format, n] : kFormatNames) {
        if (name == n) return format;
        list += std::string(list.empty() ? "" : ", ") + n;
    }
    throw InvalidInput(Subject::parameter("format"),
                       "unknown export format '" + name + "' (" + list + ")");
}

std::string formatName(ExportFormat format) {
    for (const auto& [f, name] : kFormatNames)
        if (f == format) return name;
    return "?";
}

bool formatNeedsFrequency(ExportFormat format) {
    return format == ExportFormat::Gprmax || format == ExportFormat::Openems ||
           format == ExportFormat::Meep;
}

std::vector<std::string> exportPaths(const std::string& path, ExportFormat format) {
    switch (format) {
        case ExportFormat::Nifti:
            requireExtension(path, format, {".nii", ".nii.gz"});
            return {path};
        case ExportFormat::Mha:
            requireExtension(path, format, {".mha", ".mhd"});
            return {path};
        case ExportFormat::Nrrd:
            requireExtension(path, format, {".nrrd", ".nhdr", ".seg.nrrd"});
            return {path};
        case ExportFormat::Raw: {
            const std::string header = stemOf(path) + ".json";
            if (header == path)
                throw InvalidInput(Subject::file(path), "a raw export cannot be named .json");
            return {path, header};
        }
        case ExportFormat::Gprmax:
            requireExtension(path, format, {".h5", ".hdf5"});
            return {path, stemOf(path) + "_materials.txt"};
        case ExportFormat::Openems:
            requireExtension(path, format, {".h5", ".hdf5"});
            return {path, stemOf(path) + ".xml"};
        case ExportFormat::Meep:
            requireExtension(path, format, {".h5", ".hdf5"});
            return {path};
        case ExportFormat::Vti:
            requireExtension(path, format, {".vti"});
            return {path};
    }
    return {path};
}

ExportResult exportLabels(const openvdb::Int32Grid& labels, const std::string& path,
                          const ExportOptions& options,
                          openvdb::util::NullInterrupter* interrupter) {
    if (formatNeedsFrequency(options.format) && !(options.frequencyHz > 0.0)) {
        throw InvalidInput(
            Subject::parameter("frequencyHz"),
            "a frequency is required for the " + formatName(options.format) + " format");
    }
    if (options.frequencyHz != 0.0) checkFrequency(options.frequencyHz, "frequencyHz");
    if (options.debye) {
        if (options.format != ExportFormat::Gprmax) {
            throw InvalidInput(Subject::parameter("debye"),
                               "Debye dispersion is only written for the gprmax format");
        }
        checkFrequency(options.debyeBand.minHz, "debyeBand");
        checkFrequency(options.debyeBand.maxHz, "debyeBand");
        if (!(options.debyeBand.maxHz > options.debyeBand.minHz)) {
            throw InvalidInput(Subject::parameter("debyeBand"), "Debye band is empty (min >= max)");
        }
    }
    const ImageGeometry g = geometryOfGrid(labels);
    if (g.size.x() <= 0 || g.size.y() <= 0 || g.size.z() <= 0) {
        throw InvalidInput(Subject::file(path),
                           "the label map is empty (no femo:image_size, no active voxel)");
    }
    const std::vector<std::string> files = exportPaths(path, options.format);
    for (const auto& f : files) refuseExisting(f, options.force);
    ExportResult r;
    switch (options.format) {
        case ExportFormat::Nifti:
        case ExportFormat::Mha:
        case ExportFormat::Nrrd:
            writeLabelImage(path, labels, g);
            r.files = {path};
            r.report = {{"format", formatName(options.format)}};
            break;
        case ExportFormat::Raw:
            r = writeRaw(labels, g, path, files[1], options, interrupter);
            break;
        case ExportFormat::Gprmax:
            r = writeGprMax(labels, g, path, files[1], options, interrupter);
            break;
        case ExportFormat::Openems:
            r = writeOpenEms(labels, g, path, files[1], options, interrupter);
            break;
        case ExportFormat::Meep:
            r = writeMeep(labels, g, path, options, interrupter);
            break;
        case ExportFormat::Vti:
            r = writeVti(labels, g, path, options, interrupter);
            break;
    }
    r.report["geometry"] = detail::geometryJson(g);
    r.report["files"] = r.files;
    if (options.frequencyHz > 0.0 && !r.report.contains("materials")) {
        r.report["materials"] =
            detail::materialsJson(materialsFor(presentLabels(labels, g), options.frequencyHz,
                                               detail::tissueTableOf(options)),
                                  options.frequencyHz);
        r.report["frequency_hz"] = options.frequencyHz;
    }
    return r;
}

}  // namespace femo::io
