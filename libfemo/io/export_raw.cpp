// Raw little-endian labels and their JSON header (see export.h).
#include <filesystem>

#include "libfemo/core/metadata.h"
#include "libfemo/io/export.h"
#include "libfemo/io/export_support.h"
#include "libfemo/io/json_io.h"

namespace femo::io {

ExportResult writeRaw(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                      const std::string& rawPath, const std::string& headerPath,
                      const ExportOptions& options, openvdb::util::NullInterrupter* interrupter) {
    const auto ids = presentLabels(labels, g);
    const int maxId = ids.empty() ? 0 : ids.back();
    for (int id : ids)
        if (id < 0)
            throw InvalidInput(Subject::file(rawPath), "negative label " + std::to_string(id));
    RawType type = options.rawType;
    if (type == RawType::Auto) type = maxId <= 255 ? RawType::UInt8 : RawType::UInt16;
    if (type == RawType::UInt8 && maxId > 255) {
        throw InvalidInput(Subject::parameter("rawType"),
                           "label " + std::to_string(maxId) + " does not fit uint8");
    }
    if (maxId > 65535)
        throw InvalidInput(Subject::file(rawPath),
                           "label " + std::to_string(maxId) + " does not fit uint16");
    const int bytes = type == RawType::UInt8 ? 1 : 2;
    if (options.frequencyHz > 0.0) checkFrequency(options.frequencyHz, "frequencyHz");
    const TissueTable& table = detail::tissueTableOf(options);
    const auto materials = materialsFor(ids, options.frequencyHz, table);

    AtomicFile out(rawPath);
    detail::writeBinary(out, [&](std::ostream& f) {
        detail::writeLabelsLittleEndian(f, labels, g, bytes, /*negativeAsZero=*/true, interrupter);
    });
    nlohmann::json header = {
        {"format", "femo raw labels 1"},
        {"data_file", std::filesystem::path(rawPath).filename().string()},
        {"dtype", bytes == 1 ? "uint8" : "uint16"},
        {"byte_order", "little"},
        {"axis_order", "x fastest, then y, then z (C-order shape [nz][ny][nx])"},
        {"header_bytes", 0},
        {"geometry", detail::geometryJson(g)},
        {"tissue_table", table.source()},
        {"labels", detail::materialsJson(materials, options.frequencyHz)},
        {"femo_version", version()}};
    if (options.frequencyHz > 0.0) header["frequency_hz"] = options.frequencyHz;
    writeJson(headerPath, header);
    out.commit();
    ExportResult r;
    r.files = {rawPath, headerPath};
    r.report = {{"format", "raw"}, {"dtype", header["dtype"]}, {"header", headerPath}};
    return r;
}

}  // namespace femo::io
