// MEEP epsilon grid (HDF5; see export.h for the layout and its source).
#include <filesystem>

#include "libfemo/io/export.h"
#include "libfemo/io/export_support.h"
#include "libfemo/io/hdf5_writer.h"

namespace femo::io {

ExportResult writeMeep(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                       const std::string& h5Path, const ExportOptions& options,
                       openvdb::util::NullInterrupter* interrupter) {
    const auto ids = detail::solverLabels(labels, g, h5Path, "meep", options.frequencyHz);
    const TissueTable& table = detail::tissueTableOf(options);
    const auto materials = materialsFor(ids, options.frequencyHz, table);
    double outsideEps = 1.0, outsideSigma = 0.0;
    if (const Tissue* outside = table.byId(0)) {
        const auto p = tissueProperties(*outside, options.frequencyHz);
        outsideEps = p.epsR;
        outsideSigma = p.sigma;
    }
    // eps and sigma by label id; the outside and labels beyond the table take the outside's.
    const int maxId = ids.empty() ? 0 : ids.back();
    std::vector<double> eps(std::size_t(maxId) + 1, outsideEps), sig(eps.size(), outsideSigma);
    for (const auto& m : materials) {
        eps[m.id] = m.epsR;
        sig[m.id] = m.sigma;
    }
    AtomicFile out(h5Path);
    {
        const hdf5::Id file = hdf5::createFile(out.path(), h5Path);
        const auto dims = hdf5::imageDims<openvdb::tools::LayoutZYX>(g);
        const hdf5::Id epsData =
            hdf5::createDataset(file, "/eps", H5T_IEEE_F64LE, dims, options.compress, h5Path);
        const hdf5::Id sigmaData =
            hdf5::createDataset(file, "/sigma", H5T_IEEE_F64LE, dims, options.compress, h5Path);
        auto byLabel = [](const std::vector<double>& table, double outside) {
            return [&table, outside](const std::int32_t* v, std::size_t n, double* out) {
                for (std::size_t i = 0; i < n; ++i)
                    out[i] = v[i] > 0 && v[i] < std::int32_t(table.size()) ? table[v[i]] : outside;
            };
        };
        hdf5::writeLabelRows<openvdb::tools::LayoutZYX, double>(
            {{epsData, H5T_NATIVE_DOUBLE, byLabel(eps, outsideEps)},
             {sigmaData, H5T_NATIVE_DOUBLE, byLabel(sig, outsideSigma)}},
            labels, g, interrupter, h5Path);
        const hdf5::Id root = hdf5::openRoot(file, h5Path);
        hdf5::writeAttribute(root, "frequency_hz", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                             std::vector<double>{options.frequencyHz}, h5Path, /*scalar=*/true);
        const std::vector<double> d{g.spacing.x(), g.spacing.y(), g.spacing.z()};
        hdf5::writeAttribute(root, "spacing_mm", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, d, h5Path);
        hdf5::flush(file, h5Path);
    }
    out.commit();
    ExportResult r;
    r.files = {h5Path};
    const std::string name = std::filesystem::path(h5Path).filename().string();
    r.report = {
        {"format", "meep"},
        {"dataset", "/eps double [x][y][z] (and /sigma, S/m, not read by MEEP)"},
        {"frequency_hz", options.frequencyHz},
        {"materials", detail::materialsJson(materials, options.frequencyHz)},
        {"meep_cell_mm",
         {g.size.x() * g.spacing.x(), g.size.y() * g.spacing.y(), g.size.z() * g.spacing.z()}},
        {"meep_usage", "mp.Simulation(..., epsilon_input_file='" + name +
                           ":eps'): the grid is stretched over the whole cell "
                           "(including PML), so the cell must be meep_cell_mm"}};
    return r;
}

}  // namespace femo::io
