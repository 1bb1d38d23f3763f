// openEMS / CSXCAD discrete material (HDF5) and the XML that loads it (see export.h for the
// layout and its source).
#include <filesystem>
#include <sstream>

#include "libfemo/core/metadata.h"
#include "libfemo/io/export.h"
#include "libfemo/io/export_support.h"
#include "libfemo/io/hdf5_writer.h"

namespace femo::io {

namespace {

/// Material 0, the outside: the table's id 0 at the frequency, else air.
TissueProperties outsideMaterial(const TissueTable& table, double frequencyHz) {
    if (const Tissue* outside = table.byId(0)) return tissueProperties(*outside, frequencyHz);
    TissueProperties air;
    air.name = "outside";
    air.densityKgM3 = 1.2;
    air.model = "constant";
    return air;
}

/// The DiscData attributes: the material database (DB_Size entries, index 0 the outside).
void writeMaterialDatabase(hid_t data, const std::vector<TissueProperties>& materials,
                           const std::string& h5Path) {
    std::vector<float> epsR, kappa, mueR, sigma, density;
    std::string names;
    for (const auto& m : materials) {
        epsR.push_back(float(m.epsR));
        kappa.push_back(float(m.sigma));
        mueR.push_back(1.f);
        sigma.push_back(0.f);
        density.push_back(float(m.densityKgM3));
        names += (names.empty() ? "" : ",") + m.name;
    }
    hdf5::writeAttribute(data, "DB_Size", H5T_STD_I32LE, H5T_NATIVE_INT32,
                         std::vector<std::int32_t>{std::int32_t(materials.size())}, h5Path,
                         /*scalar=*/true);
    hdf5::writeAttribute(data, "epsR", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, epsR, h5Path);
    hdf5::writeAttribute(data, "kappa", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, kappa, h5Path);
    hdf5::writeAttribute(data, "mueR", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, mueR, h5Path);
    hdf5::writeAttribute(data, "sigma", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, sigma, h5Path);
    hdf5::writeAttribute(data, "density", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, density, h5Path);
    hdf5::writeStringAttribute(data, "Name", names, h5Path);
}

/// The XML snippet that loads @a h5Path (drawing unit mm: Scale = 1000 maps mm to the file's
/// metres), its box covering the image.
std::string discMaterialXml(const ImageGeometry& g, const std::string& h5Path, double frequencyHz) {
    namespace fs = std::filesystem;
    using detail::formatNumber;
    const std::string absolute = fs::absolute(h5Path).lexically_normal().string();
    const openvdb::Vec3d lo = g.origin - 0.5 * g.spacing;
    const openvdb::Vec3d hi =
        g.origin +
        (openvdb::Vec3d(g.size.x(), g.size.y(), g.size.z()) - openvdb::Vec3d(0.5)) * g.spacing;
    std::ostringstream xml;
    xml << "<!-- femo " << version() << ": openEMS/CSXCAD discrete material for "
        << fs::path(h5Path).filename().string() << " at " << formatNumber(frequencyHz) << " Hz.\n"
        << "     Paste inside <ContinuousStructure><Properties>; drawing unit mm\n"
        << "     (<RectilinearGrid DeltaUnit=\"0.001\">). Debian's libCSXCAD 0.6.2 cannot read\n"
        << "     DiscMaterial files (hid_t truncated in ReadDataSet); use an upstream build. -->\n"
        << "<DiscMaterial Name=\"femo_model\" File=\"" << absolute
        << "\" Type=\"0\" Scale=\"1000\" UseDBBackground=\"1\">\n"
        << "  <Primitives>\n"
        << "    <Box Priority=\"1\">\n"
        << "      <P1 X=\"" << formatNumber(lo.x()) << "\" Y=\"" << formatNumber(lo.y())
        << "\" Z=\"" << formatNumber(lo.z()) << "\"/>\n"
        << "      <P2 X=\"" << formatNumber(hi.x()) << "\" Y=\"" << formatNumber(hi.y())
        << "\" Z=\"" << formatNumber(hi.z()) << "\"/>\n"
        << "    </Box>\n"
        << "  </Primitives>\n"
        << "</DiscMaterial>\n";
    return xml.str();
}

}  // namespace

ExportResult writeOpenEms(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                          const std::string& h5Path, const std::string& xmlPath,
                          const ExportOptions& options,
                          openvdb::util::NullInterrupter* interrupter) {
    const auto ids = detail::solverLabels(labels, g, h5Path, "openems", options.frequencyHz);
    if (ids.size() + 1 > 255) {
        throw InvalidInput(Subject::file(h5Path),
                           "openEMS discrete material holds at most 254 tissues (uint8)");
    }
    const TissueTable& table = detail::tissueTableOf(options);
    std::vector<TissueProperties> materials{outsideMaterial(table, options.frequencyHz)};
    const auto tissues = materialsFor(ids, options.frequencyHz, table);
    materials.insert(materials.end(), tissues.begin(), tissues.end());
    const detail::LabelRemap remap = detail::makeRemap(ids, 0, 1);

    AtomicFile out(h5Path);
    {
        const hdf5::Id file = hdf5::createFile(out.path(), h5Path);
        const hdf5::Id root = hdf5::openRoot(file, h5Path);
        hdf5::writeAttribute(root, "Version", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                             std::vector<double>{2.0}, h5Path, /*scalar=*/true);
        const auto dims = hdf5::imageDims<openvdb::tools::LayoutXYZ>(g);
        const hdf5::Id data =
            hdf5::createDataset(file, "/DiscData", H5T_STD_U8LE, dims, options.compress, h5Path);
        hdf5::writeLabelRows<openvdb::tools::LayoutXYZ, std::uint8_t>(
            {{data, H5T_NATIVE_UINT8, remap.converter<std::uint8_t>()}}, labels, g, interrupter,
            h5Path);
        writeMaterialDatabase(data, materials, h5Path);

        const hdf5::Id mesh = hdf5::createGroup(file, "/mesh", h5Path);
        const char* axes[] = {"/mesh/x", "/mesh/y", "/mesh/z"};
        for (int a = 0; a < 3; ++a) {
            std::vector<float> edges(std::size_t(g.size[a]) + 1);
            for (std::size_t i = 0; i < edges.size(); ++i) {
                edges[i] = float((g.origin[a] + g.spacing[a] * (double(i) - 0.5)) * 1e-3);
            }
            hdf5::writeVector(file, axes[a], H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, edges, h5Path);
        }
        hdf5::flush(file, h5Path);
    }
    writeFileAtomic(xmlPath, discMaterialXml(g, h5Path, options.frequencyHz));
    out.commit();

    ExportResult r;
    r.files = {h5Path, xmlPath};
    r.report = {{"format", "openems"},
                {"dataset", "/DiscData uint8 [z][y][x] (x fastest), 0 = outside"},
                {"frequency_hz", options.frequencyHz},
                {"db_size", int(materials.size())},
                {"materials", detail::materialsJson(materials, options.frequencyHz)},
                {"xml", xmlPath}};
    return r;
}

}  // namespace femo::io
