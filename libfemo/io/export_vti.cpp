// VTK XML image data with the labels as appended raw cell data (see export.h).
#include <cstdint>
#include <iomanip>
#include <sstream>

#include "libfemo/io/export.h"
#include "libfemo/io/export_support.h"

namespace femo::io {

namespace {

/// The XML before the appended data of a .vti of cell data "labels" of @a vtkType, up to and
/// including the '_' that starts the data.
std::string vtiHead(const ImageGeometry& g, const char* vtkType) {
    // Cell data: voxel (i,j,k) is the cell between points i and i+1, so the point origin is
    // the corner of voxel 0: origin - D (spacing / 2).
    const openvdb::Vec3d half = 0.5 * g.spacing;
    const openvdb::Vec3d corner = g.origin - g.direction * half;
    std::ostringstream head;
    head << std::setprecision(10);
    head << "<?xml version=\"1.0\"?>\n"
         << "<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" "
            "header_type=\"UInt64\">\n"
         << "  <ImageData WholeExtent=\"0 " << g.size.x() << " 0 " << g.size.y() << " 0 "
         << g.size.z() << "\" Origin=\"" << corner.x() << " " << corner.y() << " " << corner.z()
         << "\" Spacing=\"" << g.spacing.x() << " " << g.spacing.y() << " " << g.spacing.z()
         << "\" Direction=\"";
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) head << g.direction(r, c) << (r == 2 && c == 2 ? "" : " ");
    head << "\">\n"
         << "    <Piece Extent=\"0 " << g.size.x() << " 0 " << g.size.y() << " 0 " << g.size.z()
         << "\">\n"
         << "      <CellData Scalars=\"labels\">\n"
         << "        <DataArray type=\"" << vtkType
         << "\" Name=\"labels\" NumberOfComponents=\"1\" format=\"appended\" offset=\"0\"/>\n"
         << "      </CellData>\n"
         << "    </Piece>\n"
         << "  </ImageData>\n"
         << "  <AppendedData encoding=\"raw\">\n   _";
    return head.str();
}

}  // namespace

ExportResult writeVti(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                      const std::string& path, const ExportOptions& /*options*/,
                      openvdb::util::NullInterrupter* interrupter) {
    const auto ids = presentLabels(labels, g);
    int lo = 0, hi = 0;
    for (int id : ids) {
        lo = std::min(lo, id);
        hi = std::max(hi, id);
    }
    const char* vtkType = (lo >= 0 && hi <= 255)          ? "UInt8"
                          : (lo >= -32768 && hi <= 32767) ? "Int16"
                                                          : "Int32";
    const int bytes = vtkType[0] == 'U' ? 1 : vtkType[3] == '1' ? 2 : 4;
    const std::uint64_t total = std::uint64_t(g.size.x()) * g.size.y() * g.size.z() * bytes;
    AtomicFile out(path);
    detail::writeBinary(out, [&](std::ostream& f) {
        const std::string head = vtiHead(g, vtkType);
        f.write(head.data(), std::streamsize(head.size()));
        unsigned char length[8];  // UInt64 byte count of the data, little endian
        for (int i = 0; i < 8; ++i)
            length[i] = static_cast<unsigned char>((total >> (8 * i)) & 0xff);
        f.write(reinterpret_cast<const char*>(length), 8);
        detail::writeLabelsLittleEndian(f, labels, g, bytes, /*negativeAsZero=*/false, interrupter);
        const std::string tail = "\n  </AppendedData>\n</VTKFile>\n";
        f.write(tail.data(), std::streamsize(tail.size()));
    });
    out.commit();
    ExportResult r;
    r.files = {path};
    r.report = {{"format", "vti"}, {"type", vtkType}, {"data", "CellData labels"}};
    return r;
}

}  // namespace femo::io
