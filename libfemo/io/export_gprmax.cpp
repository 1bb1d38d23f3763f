// gprMax geometry (HDF5) and materials file (see export.h for the layout and its source).
#include <filesystem>
#include <sstream>

#include "libfemo/core/metadata.h"
#include "libfemo/io/export.h"
#include "libfemo/io/export_support.h"
#include "libfemo/io/hdf5_writer.h"

namespace femo::io {

namespace {

/// The #material lines of @a materials (one per material, line i = value i of /data), with
/// the 3-pole Debye fit of each Gabriel tissue on #add_dispersion_debye if options.debye.
/// @a debyeFits receives the fits for the report.
std::string materialLines(const std::vector<TissueProperties>& materials,
                          const ExportOptions& options, nlohmann::json& debyeFits) {
    using detail::formatNumber;
    std::ostringstream mat;
    for (const auto& p : materials) {
        const Tissue* t = detail::tissueTableOf(options).byId(p.id);
        const ColeCole* row =
            t && !t->gabriel.empty() ? ColeColeTable::builtin().find(t->gabriel) : nullptr;
        if (options.debye && row) {
            const DebyeFit fit = fitDebye(*row, options.debyeBand);
            // gprMax: the #material eps_r is eps_inf of a dispersive material.
            mat << "#material: " << formatNumber(fit.epsInf) << " " << formatNumber(fit.sigma)
                << " 1 0 " << p.name << "\n";
            mat << "#add_dispersion_debye: 3";
            for (int k = 0; k < 3; ++k)
                mat << " " << formatNumber(fit.deltaEps[k]) << " " << formatNumber(fit.tau[k]);
            mat << " " << p.name << "\n";
            debyeFits.push_back({{"tissue", p.name},
                                 {"eps_inf", fit.epsInf},
                                 {"sigma_S_m", fit.sigma},
                                 {"delta_eps", fit.deltaEps},
                                 {"tau_s", fit.tau},
                                 {"max_eps_rel_error", fit.maxEpsRelError},
                                 {"max_sigma_rel_error", fit.maxSigmaRelError}});
        } else {
            mat << "#material: " << formatNumber(p.epsR) << " " << formatNumber(p.sigma) << " 1 0 "
                << p.name << "\n";
        }
    }
    return mat.str();
}

}  // namespace

ExportResult writeGprMax(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                         const std::string& h5Path, const std::string& materialsPath,
                         const ExportOptions& options,
                         openvdb::util::NullInterrupter* interrupter) {
    namespace fs = std::filesystem;
    using detail::formatNumber;
    const auto ids = detail::solverLabels(labels, g, h5Path, "gprmax", options.frequencyHz);
    if (ids.size() > 32767)
        throw InvalidInput(Subject::file(h5Path), "too many materials for int16");
    for (int id : ids)
        if (id < 0)
            throw InvalidInput(Subject::file(h5Path), "negative label " + std::to_string(id));
    const auto materials = materialsFor(ids, options.frequencyHz, detail::tissueTableOf(options));
    const detail::LabelRemap remap = detail::makeRemap(ids, -1, 0);  // outside: build nothing

    nlohmann::json debyeFits = nlohmann::json::array();
    const std::string materialsText =
        "## femo " + version() + " materials for " + fs::path(h5Path).filename().string() + " at " +
        formatNumber(options.frequencyHz) + " Hz (Gabriel 1996 4-Cole-Cole)\n" +
        "## line i (0-based) is value i of /data; #material: eps_r sigma mu_r sigma* name\n" +
        materialLines(materials, options, debyeFits);

    // The geometry in a temporary, then the materials file; the geometry is committed last.
    AtomicFile out(h5Path);
    {
        const hdf5::Id file = hdf5::createFile(out.path(), h5Path);
        const auto dims = hdf5::imageDims<openvdb::tools::LayoutZYX>(g);
        const hdf5::Id data =
            hdf5::createDataset(file, "/data", H5T_STD_I16LE, dims, options.compress, h5Path);
        hdf5::writeLabelRows<openvdb::tools::LayoutZYX, std::int16_t>(
            {{data, H5T_NATIVE_INT16, remap.converter<std::int16_t>()}}, labels, g, interrupter,
            h5Path);
        const std::vector<double> d{g.spacing.x() * 1e-3, g.spacing.y() * 1e-3,
                                    g.spacing.z() * 1e-3};
        const hdf5::Id root = hdf5::openRoot(file, h5Path);
        hdf5::writeAttribute(root, "dx_dy_dz", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, d, h5Path);
        hdf5::writeStringAttribute(root, "femo_version", version(), h5Path);
        hdf5::flush(file, h5Path);
    }
    writeFileAtomic(materialsPath, materialsText);
    out.commit();

    ExportResult r;
    r.files = {h5Path, materialsPath};
    const std::string dx = "#dx_dy_dz: " + formatNumber(g.spacing.x() * 1e-3) + " " +
                           formatNumber(g.spacing.y() * 1e-3) + " " +
                           formatNumber(g.spacing.z() * 1e-3);
    const std::string read = "#geometry_objects_read: 0 0 0 " +
                             fs::path(h5Path).filename().string() + " " +
                             fs::path(materialsPath).filename().string();
    r.report = {{"format", "gprmax"},
                {"dataset", "/data int16 [x][y][z], -1 = outside (build nothing)"},
                {"frequency_hz", options.frequencyHz},
                {"materials", detail::materialsJson(materials, options.frequencyHz)},
                {"gprmax_input_lines", {dx, read}},
                {"index_of_first_material", 0}};
    if (options.debye) {
        r.report["debye"] = {{"band_hz", {options.debyeBand.minHz, options.debyeBand.maxHz}},
                             {"fits", debyeFits}};
    }
    return r;
}

}  // namespace femo::io
