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
#include "libfemo/io/vdb_io.h"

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

/// @brief Refuse @a path if its extension is not one of @a format's.
/// @throw femo::UsageError (@a path) unless extensionOf(path) is one of @a allowed
void requireExtension(const std::string& path, ExportFormat format,
                      std::initializer_list<const char*> allowed) {
    const std::string ext = extensionOf(path);
    for (const char* a : allowed)
        if (ext == a) return;
    std::string list;
    for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
    throw UsageError(path, "--format " + formatName(format) + " needs " + list);
}

void refuseExisting(const std::string& path, bool force) {
    std::error_code ec;
    if (!force && std::filesystem::exists(path, ec)) {
        throw InvalidInput(path, "exists (use --force to overwrite)");
    }
}

/// The files an export of @a format to @a path writes: @a path first, then the file beside it
/// that the format adds (raw: header, gprmax: materials, openems: XML).
std::vector<std::string> outputPaths(const std::string& path, ExportFormat format) {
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
            if (header == path) throw UsageError(path, "a raw export cannot be named .json");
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

}  // namespace

ExportFormat parseExportFormat(const std::string& name) {
    std::string list;
    for (const auto& [format, n] : kFormatNames) {
        if (name == n) return format;
        list += std::string(list.empty() ? "" : ", ") + n;
    }
    throw UsageError("", "unknown export format '" + name + "' (" + list + ")");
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

ExportResult exportLabels(const openvdb::Int32Grid& labels, const std::string& path,
                          const ExportOptions& options,
                          openvdb::util::NullInterrupter* interrupter) {
    if (formatNeedsFrequency(options.format) && !(options.frequencyHz > 0.0)) {
        throw UsageError("", "--frequency is required for --format " + formatName(options.format));
    }
    if (options.frequencyHz != 0.0) checkFrequency(options.frequencyHz);
    if (options.debye) {
        if (options.format != ExportFormat::Gprmax) {
            throw UsageError("", "Debye dispersion is only written for --format gprmax");
        }
        checkFrequency(options.debyeBand.minHz);
        checkFrequency(options.debyeBand.maxHz);
        if (!(options.debyeBand.maxHz > options.debyeBand.minHz)) {
            throw InvalidInput("", "Debye band is empty (min >= max)");
        }
    }
    const ImageGeometry g = geometryOfGrid(labels);
    if (g.size.x() <= 0 || g.size.y() <= 0 || g.size.z() <= 0) {
        throw InvalidInput(path, "the label map is empty (no femo:image_size, no active voxel)");
    }
    const std::vector<std::string> files = outputPaths(path, options.format);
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
