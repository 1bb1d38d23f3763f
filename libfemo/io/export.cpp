// Label-map exports for solvers and viewers (see export.h for the layouts and their sources).
#include "libfemo/io/export.h"

#include <hdf5.h>
#include <openvdb/tools/Dense.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <set>
#include <sstream>

#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"

namespace femo::io {

namespace fs = std::filesystem;
using openvdb::Coord;
using openvdb::CoordBBox;

namespace {

// ------------------------------------------------------------------------------ small helpers

std::string stemOf(const std::string& path) {
    const std::string ext = extensionOf(path);
    return path.substr(0, path.size() - ext.size());
}

void refuseExisting(const std::string& path, bool force) {
    std::error_code ec;
    if (!force && fs::exists(path, ec)) {
        throw InvalidInput(path, "exists (use --force to overwrite)");
    }
}

bool axisAligned(const ImageGeometry& g) {
    const openvdb::Mat3d d = g.direction;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            if (std::abs(d(r, c) - (r == c ? 1.0 : 0.0)) > 1e-9) return false;
    return true;
}

void requireAxisAligned(const ImageGeometry& g, const std::string& path, const std::string& fmt) {
    if (!axisAligned(g)) {
        throw InvalidInput(path, fmt +
                                     " needs an axis-aligned LPS grid (identity direction); "
                                     "this label map is oblique: rasterize the model first");
    }
}

/// Index of the grid voxel that is image voxel (0,0,0).
Coord imageBase(const openvdb::Int32Grid& labels, const ImageGeometry& g) {
    const openvdb::Vec3d p = labels.transform().worldToIndex(g.origin);
    return Coord(int(std::lround(p.x())), int(std::lround(p.y())), int(std::lround(p.z())));
}

/// Stream the image in slabs along @a axis (0 = x, 2 = z). Layout ZYX = z fastest (C-order
/// [x][y][z]), Layout XYZ = x fastest (C-order [z][y][x]). @a fn(first, count, data) gets
/// slab indices along the axis and the dense values, contiguous in file order.
template <openvdb::tools::MemoryLayout Layout, typename Fn>
void forEachSlab(const openvdb::Int32Grid& labels, const ImageGeometry& g, int axis,
                 openvdb::util::NullInterrupter* interrupter, Fn&& fn) {
    const Coord base = imageBase(labels, g);
    const Coord size = g.size;
    const std::int64_t plane = std::int64_t(size.x()) * size.y() * size.z() / size[axis];
    // Slabs of at most ~32 M voxels (128 MB of int32).
    const int thick = int(std::clamp<std::int64_t>(
        (std::int64_t(1) << 25) / std::max<std::int64_t>(plane, 1), 1, size[axis]));
    for (int first = 0; first < size[axis]; first += thick) {
        checkInterrupt(interrupter, int(100.0 * first / size[axis]));
        const int count = std::min(thick, size[axis] - first);
        Coord lo = base, hi = base + size - Coord(1);
        lo[axis] = base[axis] + first;
        hi[axis] = base[axis] + first + count - 1;
        openvdb::tools::Dense<std::int32_t, Layout> dense(CoordBBox(lo, hi), 0);
        openvdb::tools::copyToDense(labels, dense, /*serial=*/false);
        fn(first, count, dense.data());
    }
}

/// RAII for HDF5 identifiers.
struct H5Id {
    hid_t id = -1;
    herr_t (*close)(hid_t) = nullptr;
    H5Id(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
    ~H5Id() {
        if (id >= 0 && close) close(id);
    }
    H5Id(const H5Id&) = delete;
    H5Id& operator=(const H5Id&) = delete;
    operator hid_t() const { return id; }
};

hid_t check(hid_t id, const std::string& path, const char* what) {
    if (id < 0) throw IoError(path, std::string("HDF5: cannot ") + what);
    return id;
}
void check(herr_t status, const std::string& path, const char* what, int) {
    if (status < 0) throw IoError(path, std::string("HDF5: cannot ") + what);
}

void silenceHdf5() {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

/// A chunked (optionally deflated) dataset of @a dims, created in @a file.
hid_t createDataset(hid_t file, const std::string& name, hid_t type,
                    const std::vector<hsize_t>& dims, bool compress, const std::string& path) {
    H5Id space(
        check(H5Screate_simple(int(dims.size()), dims.data(), nullptr), path, "create dataspace"),
        H5Sclose);
    H5Id plist(check(H5Pcreate(H5P_DATASET_CREATE), path, "create property list"), H5Pclose);
    if (compress && H5Zfilter_avail(H5Z_FILTER_DEFLATE) > 0) {
        std::vector<hsize_t> chunk = dims;
        chunk[0] = 1;  // one slice per chunk (slabs stream along the first axis)
        check(H5Pset_chunk(plist, int(chunk.size()), chunk.data()), path, "set chunking", 0);
        check(H5Pset_deflate(plist, 1), path, "set deflate", 0);
    }
    return check(H5Dcreate2(file, name.c_str(), type, space, H5P_DEFAULT, plist, H5P_DEFAULT), path,
                 ("create dataset " + name).c_str());
}

/// Write rows [first, first+count) along the first axis of a dataset.
void writeRows(hid_t dataset, hid_t memType, const std::vector<hsize_t>& dims, int first, int count,
               const void* data, const std::string& path) {
    H5Id fileSpace(check(H5Dget_space(dataset), path, "get dataspace"), H5Sclose);
    std::vector<hsize_t> start(dims.size(), 0), extent = dims;
    start[0] = hsize_t(first);
    extent[0] = hsize_t(count);
    check(H5Sselect_hyperslab(fileSpace, H5S_SELECT_SET, start.data(), nullptr, extent.data(),
                              nullptr),
          path, "select hyperslab", 0);
    H5Id memSpace(check(H5Screate_simple(int(extent.size()), extent.data(), nullptr), path,
                        "create memory space"),
                  H5Sclose);
    check(H5Dwrite(dataset, memType, memSpace, fileSpace, H5P_DEFAULT, data), path, "write data",
          0);
}

template <typename T>
void writeAttribute(hid_t object, const std::string& name, hid_t fileType, hid_t memType,
                    const std::vector<T>& values, const std::string& path, bool scalar = false) {
    const hsize_t n = values.size();
    H5Id space(check(scalar ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr), path,
                     "create attribute space"),
               H5Sclose);
    H5Id attr(check(H5Acreate2(object, name.c_str(), fileType, space, H5P_DEFAULT, H5P_DEFAULT),
                    path, ("create attribute " + name).c_str()),
              H5Aclose);
    check(H5Awrite(attr, memType, values.data()), path, ("write attribute " + name).c_str(), 0);
}

void writeStringAttribute(hid_t object, const std::string& name, const std::string& value,
                          const std::string& path) {
    H5Id type(check(H5Tcopy(H5T_C_S1), path, "copy string type"), H5Tclose);
    check(H5Tset_size(type, std::max<std::size_t>(1, value.size())), path, "size string type", 0);
    check(H5Tset_strpad(type, H5T_STR_NULLPAD), path, "pad string type", 0);
    H5Id space(check(H5Screate(H5S_SCALAR), path, "create attribute space"), H5Sclose);
    H5Id attr(check(H5Acreate2(object, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), path,
                    ("create attribute " + name).c_str()),
              H5Aclose);
    check(H5Awrite(attr, type, value.data()), path, ("write attribute " + name).c_str(), 0);
}

/// Lookup from label id to an output value (ids are small non-negative ints in practice).
struct Remap {
    std::vector<std::int32_t> table;  // index = label
    std::int32_t missing = 0;
    std::int32_t operator()(std::int32_t label) const {
        return label >= 0 && label < std::int32_t(table.size()) ? table[label] : missing;
    }
};

Remap makeRemap(const std::vector<int>& ids, std::int32_t outside, std::int32_t firstIndex) {
    Remap r;
    r.missing = outside;
    const int maxId = ids.empty() ? 0 : *std::max_element(ids.begin(), ids.end());
    r.table.assign(std::size_t(maxId) + 1, outside);
    for (std::size_t i = 0; i < ids.size(); ++i) r.table[ids[i]] = firstIndex + std::int32_t(i);
    return r;
}

nlohmann::json geometryJson(const ImageGeometry& g) {
    nlohmann::json dir = nlohmann::json::array();
    for (int c = 0; c < 3; ++c)
        dir.push_back({g.direction(0, c), g.direction(1, c), g.direction(2, c)});
    return {{"dimensions", {g.size.x(), g.size.y(), g.size.z()}},
            {"spacing_mm", {g.spacing.x(), g.spacing.y(), g.spacing.z()}},
            {"origin_mm", {g.origin.x(), g.origin.y(), g.origin.z()}},
            {"origin_is", "centre of voxel (0,0,0), world LPS mm"},
            {"direction_columns", dir},
            {"frame", "LPS"}};
}

nlohmann::json materialsJson(const std::vector<TissueProperties>& m, double frequencyHz) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& p : m) {
        nlohmann::json e = {{"id", p.id}, {"tissue", p.name}, {"density_kg_m3", p.densityKgM3}};
        if (frequencyHz > 0.0) {
            e["eps_r"] = p.epsR;
            e["sigma_S_m"] = p.sigma;
            e["model"] = p.model;
        }
        if (!p.standIn.empty()) e["stand_in"] = p.standIn;
        out.push_back(e);
    }
    return out;
}

const TissueTable& tableOf(const ExportOptions& o) {
    return o.tissues ? *o.tissues : TissueTable::builtin();
}

std::string fmt(double v) {
    std::ostringstream s;
    s << std::setprecision(7) << v;
    return s.str();
}

}  // namespace

// ------------------------------------------------------------------------------ public helpers

ExportFormat parseExportFormat(const std::string& name) {
    static const std::pair<const char*, ExportFormat> names[] = {
        {"nifti", ExportFormat::Nifti},   {"mha", ExportFormat::Mha},
        {"nrrd", ExportFormat::Nrrd},     {"raw", ExportFormat::Raw},
        {"gprmax", ExportFormat::Gprmax}, {"openems", ExportFormat::Openems},
        {"meep", ExportFormat::Meep},     {"vti", ExportFormat::Vti}};
    for (const auto& [n, f] : names)
        if (name == n) return f;
    throw UsageError("", "unknown export format '" + name +
                             "' (nifti, mha, nrrd, raw, gprmax, openems, meep, vti)");
}

std::string formatName(ExportFormat format) {
    switch (format) {
        case ExportFormat::Nifti:
            return "nifti";
        case ExportFormat::Mha:
            return "mha";
        case ExportFormat::Nrrd:
            return "nrrd";
        case ExportFormat::Raw:
            return "raw";
        case ExportFormat::Gprmax:
            return "gprmax";
        case ExportFormat::Openems:
            return "openems";
        case ExportFormat::Meep:
            return "meep";
        case ExportFormat::Vti:
            return "vti";
    }
    return "?";
}

bool formatNeedsFrequency(ExportFormat format) {
    return format == ExportFormat::Gprmax || format == ExportFormat::Openems ||
           format == ExportFormat::Meep;
}

std::vector<int> presentLabels(const openvdb::Int32Grid& labels, const ImageGeometry& g) {
    const Coord base = imageBase(labels, g);
    const CoordBBox box(base, base + g.size - Coord(1));
    std::set<int> ids;
    for (auto it = labels.cbeginValueOn(); it; ++it) {
        if (*it == 0) continue;
        CoordBBox b;
        it.getBoundingBox(b);
        if (!b.hasOverlap(box)) continue;
        ids.insert(*it);
    }
    return {ids.begin(), ids.end()};
}

// ------------------------------------------------------------------------------ gprMax

ExportResult writeGprMax(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                         const std::string& h5Path, const std::string& materialsPath,
                         const ExportOptions& options,
                         openvdb::util::NullInterrupter* interrupter) {
    requireAxisAligned(g, h5Path, "gprmax");
    checkFrequency(options.frequencyHz);
    const auto ids = presentLabels(labels, g);
    if (ids.size() > 32767) throw InvalidInput(h5Path, "too many materials for int16");
    for (int id : ids)
        if (id < 0) throw InvalidInput(h5Path, "negative label " + std::to_string(id));
    const auto materials = materialsFor(ids, options.frequencyHz, tableOf(options));
    const Remap remap = makeRemap(ids, -1, 0);  // outside: -1 = build nothing

    // Materials file first (small), then the geometry.
    std::ostringstream mat;
    mat << "## femo " << version() << " materials for " << fs::path(h5Path).filename().string()
        << " at " << fmt(options.frequencyHz) << " Hz (Gabriel 1996 4-Cole-Cole)\n";
    mat << "## line i (0-based) is value i of /data; #material: eps_r sigma mu_r sigma* name\n";
    nlohmann::json debyeJson = nlohmann::json::array();
    for (const auto& p : materials) {
        const Tissue* t = tableOf(options).byId(p.id);
        const ColeCole* row =
            t && !t->gabriel.empty() ? ColeColeTable::builtin().find(t->gabriel) : nullptr;
        if (options.debye && row) {
            const DebyeFit fit = fitDebye(*row, options.debyeBand);
            // gprMax: the #material eps_r is eps_inf of a dispersive material.
            mat << "#material: " << fmt(fit.epsInf) << " " << fmt(fit.sigma) << " 1 0 " << p.name
                << "\n";
            mat << "#add_dispersion_debye: 3";
            for (int k = 0; k < 3; ++k)
                mat << " " << fmt(fit.deltaEps[k]) << " " << fmt(fit.tau[k]);
            mat << " " << p.name << "\n";
            debyeJson.push_back({{"tissue", p.name},
                                 {"eps_inf", fit.epsInf},
                                 {"sigma_S_m", fit.sigma},
                                 {"delta_eps", fit.deltaEps},
                                 {"tau_s", fit.tau},
                                 {"max_eps_rel_error", fit.maxEpsRelError},
                                 {"max_sigma_rel_error", fit.maxSigmaRelError}});
        } else {
            mat << "#material: " << fmt(p.epsR) << " " << fmt(p.sigma) << " 1 0 " << p.name << "\n";
        }
    }

    silenceHdf5();
    AtomicFile out(h5Path);
    {
        H5Id file(check(H5Fcreate(out.path().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT),
                        h5Path, "create file"),
                  H5Fclose);
        const std::vector<hsize_t> dims{hsize_t(g.size.x()), hsize_t(g.size.y()),
                                        hsize_t(g.size.z())};
        H5Id data(createDataset(file, "/data", H5T_STD_I16LE, dims, options.compress, h5Path),
                  H5Dclose);
        std::vector<std::int16_t> buf;
        forEachSlab<openvdb::tools::LayoutZYX>(
            labels, g, 0, interrupter, [&](int first, int count, const std::int32_t* v) {
                const std::size_t n = std::size_t(count) * g.size.y() * g.size.z();
                buf.resize(n);
                for (std::size_t i = 0; i < n; ++i) buf[i] = std::int16_t(remap(v[i]));
                writeRows(data, H5T_NATIVE_INT16, dims, first, count, buf.data(), h5Path);
            });
        const std::vector<double> d{g.spacing.x() * 1e-3, g.spacing.y() * 1e-3,
                                    g.spacing.z() * 1e-3};
        H5Id root(check(H5Gopen2(file, "/", H5P_DEFAULT), h5Path, "open root group"), H5Gclose);
        writeAttribute(root, "dx_dy_dz", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, d, h5Path);
        writeStringAttribute(root, "femo_version", version(), h5Path);
        check(H5Fflush(file, H5F_SCOPE_GLOBAL), h5Path, "flush", 0);
    }
    writeFileAtomic(materialsPath, mat.str());
    out.commit();

    ExportResult r;
    r.files = {h5Path, materialsPath};
    std::ostringstream dx, read;
    dx << "#dx_dy_dz: " << fmt(g.spacing.x() * 1e-3) << " " << fmt(g.spacing.y() * 1e-3) << " "
       << fmt(g.spacing.z() * 1e-3);
    read << "#geometry_objects_read: 0 0 0 " << fs::path(h5Path).filename().string() << " "
         << fs::path(materialsPath).filename().string();
    r.report = {{"format", "gprmax"},
                {"dataset", "/data int16 [x][y][z], -1 = outside (build nothing)"},
                {"frequency_hz", options.frequencyHz},
                {"materials", materialsJson(materials, options.frequencyHz)},
                {"gprmax_input_lines", {dx.str(), read.str()}},
                {"index_of_first_material", 0}};
    if (options.debye) {
        r.report["debye"] = {{"band_hz", {options.debyeBand.minHz, options.debyeBand.maxHz}},
                             {"fits", debyeJson}};
    }
    return r;
}

// ------------------------------------------------------------------------------ openEMS

ExportResult writeOpenEms(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                          const std::string& h5Path, const std::string& xmlPath,
                          const ExportOptions& options,
                          openvdb::util::NullInterrupter* interrupter) {
    requireAxisAligned(g, h5Path, "openems");
    checkFrequency(options.frequencyHz);
    const auto ids = presentLabels(labels, g);
    if (ids.size() + 1 > 255) {
        throw InvalidInput(h5Path, "openEMS discrete material holds at most 254 tissues (uint8)");
    }
    const TissueTable& table = tableOf(options);
    std::vector<int> all{0};
    all.insert(all.end(), ids.begin(), ids.end());
    std::vector<TissueProperties> materials;
    if (const Tissue* outside = table.byId(0)) {
        materials.push_back(tissueProperties(*outside, options.frequencyHz));
    } else {
        TissueProperties air;
        air.name = "outside";
        air.densityKgM3 = 1.2;
        air.model = "constant";
        materials.push_back(air);
    }
    const auto tissues = materialsFor(ids, options.frequencyHz, table);
    materials.insert(materials.end(), tissues.begin(), tissues.end());
    const Remap remap = makeRemap(ids, 0, 1);
    const int dbSize = int(materials.size());

    silenceHdf5();
    AtomicFile out(h5Path);
    {
        H5Id file(check(H5Fcreate(out.path().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT),
                        h5Path, "create file"),
                  H5Fclose);
        H5Id root(check(H5Gopen2(file, "/", H5P_DEFAULT), h5Path, "open root group"), H5Gclose);
        writeAttribute(root, "Version", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, std::vector<double>{2.0},
                       h5Path, /*scalar=*/true);
        const std::vector<hsize_t> dims{hsize_t(g.size.z()), hsize_t(g.size.y()),
                                        hsize_t(g.size.x())};
        H5Id data(createDataset(file, "/DiscData", H5T_STD_U8LE, dims, options.compress, h5Path),
                  H5Dclose);
        std::vector<std::uint8_t> buf;
        forEachSlab<openvdb::tools::LayoutXYZ>(
            labels, g, 2, interrupter, [&](int first, int count, const std::int32_t* v) {
                const std::size_t n = std::size_t(count) * g.size.y() * g.size.x();
                buf.resize(n);
                for (std::size_t i = 0; i < n; ++i) buf[i] = std::uint8_t(remap(v[i]));
                writeRows(data, H5T_NATIVE_UINT8, dims, first, count, buf.data(), h5Path);
            });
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
        writeAttribute(data, "DB_Size", H5T_STD_I32LE, H5T_NATIVE_INT32,
                       std::vector<std::int32_t>{dbSize}, h5Path, /*scalar=*/true);
        writeAttribute(data, "epsR", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, epsR, h5Path);
        writeAttribute(data, "kappa", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, kappa, h5Path);
        writeAttribute(data, "mueR", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, mueR, h5Path);
        writeAttribute(data, "sigma", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, sigma, h5Path);
        writeAttribute(data, "density", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, density, h5Path);
        writeStringAttribute(data, "Name", names, h5Path);

        H5Id mesh(check(H5Gcreate2(file, "/mesh", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), h5Path,
                        "create /mesh"),
                  H5Gclose);
        const char* axes[] = {"/mesh/x", "/mesh/y", "/mesh/z"};
        for (int a = 0; a < 3; ++a) {
            std::vector<float> edges(std::size_t(g.size[a]) + 1);
            for (std::size_t i = 0; i < edges.size(); ++i) {
                edges[i] = float((g.origin[a] + g.spacing[a] * (double(i) - 0.5)) * 1e-3);
            }
            const hsize_t n = edges.size();
            H5Id space(check(H5Screate_simple(1, &n, nullptr), h5Path, "create mesh space"),
                       H5Sclose);
            H5Id ds(check(H5Dcreate2(file, axes[a], H5T_IEEE_F32LE, space, H5P_DEFAULT, H5P_DEFAULT,
                                     H5P_DEFAULT),
                          h5Path, "create mesh dataset"),
                    H5Dclose);
            check(H5Dwrite(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, edges.data()),
                  h5Path, "write mesh", 0);
        }
        check(H5Fflush(file, H5F_SCOPE_GLOBAL), h5Path, "flush", 0);
    }

    // The XML that loads it (drawing unit mm: Scale = 1000 maps mm to the file's metres).
    const std::string absolute = fs::absolute(h5Path).lexically_normal().string();
    std::ostringstream xml;
    const openvdb::Vec3d lo = g.origin - 0.5 * g.spacing;
    const openvdb::Vec3d hi =
        g.origin +
        (openvdb::Vec3d(g.size.x(), g.size.y(), g.size.z()) - openvdb::Vec3d(0.5)) * g.spacing;
    xml << "<!-- femo " << version() << ": openEMS/CSXCAD discrete material for "
        << fs::path(h5Path).filename().string() << " at " << fmt(options.frequencyHz) << " Hz.\n"
        << "     Paste inside <ContinuousStructure><Properties>; drawing unit mm\n"
        << "     (<RectilinearGrid DeltaUnit=\"0.001\">). Debian's libCSXCAD 0.6.2 cannot read\n"
        << "     DiscMaterial files (hid_t truncated in ReadDataSet); use an upstream build. -->\n"
        << "<DiscMaterial Name=\"femo_model\" File=\"" << absolute
        << "\" Type=\"0\" Scale=\"1000\" UseDBBackground=\"1\">\n"
        << "  <Primitives>\n"
        << "    <Box Priority=\"1\">\n"
        << "      <P1 X=\"" << fmt(lo.x()) << "\" Y=\"" << fmt(lo.y()) << "\" Z=\"" << fmt(lo.z())
        << "\"/>\n"
        << "      <P2 X=\"" << fmt(hi.x()) << "\" Y=\"" << fmt(hi.y()) << "\" Z=\"" << fmt(hi.z())
        << "\"/>\n"
        << "    </Box>\n"
        << "  </Primitives>\n"
        << "</DiscMaterial>\n";
    writeFileAtomic(xmlPath, xml.str());
    out.commit();

    ExportResult r;
    r.files = {h5Path, xmlPath};
    r.report = {{"format", "openems"},
                {"dataset", "/DiscData uint8 [z][y][x] (x fastest), 0 = outside"},
                {"frequency_hz", options.frequencyHz},
                {"db_size", dbSize},
                {"materials", materialsJson(materials, options.frequencyHz)},
                {"xml", xmlPath}};
    return r;
}

// ------------------------------------------------------------------------------ MEEP

ExportResult writeMeep(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                       const std::string& h5Path, const ExportOptions& options,
                       openvdb::util::NullInterrupter* interrupter) {
    requireAxisAligned(g, h5Path, "meep");
    checkFrequency(options.frequencyHz);
    const TissueTable& table = tableOf(options);
    const auto ids = presentLabels(labels, g);
    const auto materials = materialsFor(ids, options.frequencyHz, table);
    double outsideEps = 1.0, outsideSigma = 0.0;
    if (const Tissue* outside = table.byId(0)) {
        const auto p = tissueProperties(*outside, options.frequencyHz);
        outsideEps = p.epsR;
        outsideSigma = p.sigma;
    }
    const int maxId = ids.empty() ? 0 : ids.back();
    std::vector<double> eps(std::size_t(maxId) + 1, outsideEps), sig(eps.size(), outsideSigma);
    for (const auto& m : materials) {
        eps[m.id] = m.epsR;
        sig[m.id] = m.sigma;
    }
    auto lookup = [&](const std::vector<double>& t, std::int32_t v, double fallback) {
        return v > 0 && v < std::int32_t(t.size()) ? t[v] : fallback;
    };
    silenceHdf5();
    AtomicFile out(h5Path);
    {
        H5Id file(check(H5Fcreate(out.path().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT),
                        h5Path, "create file"),
                  H5Fclose);
        const std::vector<hsize_t> dims{hsize_t(g.size.x()), hsize_t(g.size.y()),
                                        hsize_t(g.size.z())};
        H5Id dEps(createDataset(file, "/eps", H5T_IEEE_F64LE, dims, options.compress, h5Path),
                  H5Dclose);
        H5Id dSig(createDataset(file, "/sigma", H5T_IEEE_F64LE, dims, options.compress, h5Path),
                  H5Dclose);
        std::vector<double> be, bs;
        forEachSlab<openvdb::tools::LayoutZYX>(
            labels, g, 0, interrupter, [&](int first, int count, const std::int32_t* v) {
                const std::size_t n = std::size_t(count) * g.size.y() * g.size.z();
                be.resize(n);
                bs.resize(n);
                for (std::size_t i = 0; i < n; ++i) {
                    be[i] = lookup(eps, v[i], outsideEps);
                    bs[i] = lookup(sig, v[i], outsideSigma);
                }
                writeRows(dEps, H5T_NATIVE_DOUBLE, dims, first, count, be.data(), h5Path);
                writeRows(dSig, H5T_NATIVE_DOUBLE, dims, first, count, bs.data(), h5Path);
            });
        H5Id root(check(H5Gopen2(file, "/", H5P_DEFAULT), h5Path, "open root group"), H5Gclose);
        writeAttribute(root, "frequency_hz", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                       std::vector<double>{options.frequencyHz}, h5Path, true);
        const std::vector<double> d{g.spacing.x(), g.spacing.y(), g.spacing.z()};
        writeAttribute(root, "spacing_mm", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, d, h5Path);
        check(H5Fflush(file, H5F_SCOPE_GLOBAL), h5Path, "flush", 0);
    }
    out.commit();
    ExportResult r;
    r.files = {h5Path};
    const std::string name = fs::path(h5Path).filename().string();
    r.report = {
        {"format", "meep"},
        {"dataset", "/eps double [x][y][z] (and /sigma, S/m, not read by MEEP)"},
        {"frequency_hz", options.frequencyHz},
        {"materials", materialsJson(materials, options.frequencyHz)},
        {"meep_cell_mm",
         {g.size.x() * g.spacing.x(), g.size.y() * g.spacing.y(), g.size.z() * g.spacing.z()}},
        {"meep_usage", "mp.Simulation(..., epsilon_input_file='" + name +
                           ":eps'): the grid is stretched over the whole cell "
                           "(including PML), so the cell must be meep_cell_mm"}};
    return r;
}

// ------------------------------------------------------------------------------ raw

ExportResult writeRaw(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                      const std::string& rawPath, const std::string& headerPath,
                      const ExportOptions& options, openvdb::util::NullInterrupter* interrupter) {
    const auto ids = presentLabels(labels, g);
    const int maxId = ids.empty() ? 0 : ids.back();
    for (int id : ids)
        if (id < 0) throw InvalidInput(rawPath, "negative label " + std::to_string(id));
    RawType type = options.rawType;
    if (type == RawType::Auto) type = maxId <= 255 ? RawType::UInt8 : RawType::UInt16;
    if (type == RawType::UInt8 && maxId > 255) {
        throw InvalidInput(rawPath, "label " + std::to_string(maxId) + " does not fit uint8");
    }
    if (maxId > 65535)
        throw InvalidInput(rawPath, "label " + std::to_string(maxId) + " does not fit uint16");
    const int bytes = type == RawType::UInt8 ? 1 : 2;
    if (options.frequencyHz > 0.0) checkFrequency(options.frequencyHz);
    const auto materials = materialsFor(ids, options.frequencyHz, tableOf(options));

    AtomicFile out(rawPath);
    {
        std::ofstream f(out.path(), std::ios::binary | std::ios::trunc);
        if (!f) throw IoError(rawPath, "cannot write");
        std::vector<unsigned char> buf;
        forEachSlab<openvdb::tools::LayoutXYZ>(
            labels, g, 2, interrupter, [&](int, int count, const std::int32_t* v) {
                const std::size_t n = std::size_t(count) * g.size.y() * g.size.x();
                buf.resize(n * bytes);
                for (std::size_t i = 0; i < n; ++i) {
                    const std::uint32_t x = std::uint32_t(std::max(0, v[i]));
                    buf[i * bytes] = static_cast<unsigned char>(x & 0xff);  // little endian
                    if (bytes == 2)
                        buf[i * bytes + 1] = static_cast<unsigned char>((x >> 8) & 0xff);
                }
                f.write(reinterpret_cast<const char*>(buf.data()), std::streamsize(buf.size()));
            });
        f.flush();
        if (!f) throw IoError(rawPath, "write failed");
    }
    nlohmann::json header = {
        {"format", "femo raw labels 1"},
        {"data_file", fs::path(rawPath).filename().string()},
        {"dtype", bytes == 1 ? "uint8" : "uint16"},
        {"byte_order", "little"},
        {"axis_order", "x fastest, then y, then z (C-order shape [nz][ny][nx])"},
        {"header_bytes", 0},
        {"geometry", geometryJson(g)},
        {"tissue_table", tableOf(options).source()},
        {"labels", materialsJson(materials, options.frequencyHz)},
        {"femo_version", version()}};
    if (options.frequencyHz > 0.0) header["frequency_hz"] = options.frequencyHz;
    writeJson(headerPath, header);
    out.commit();
    ExportResult r;
    r.files = {rawPath, headerPath};
    r.report = {{"format", "raw"}, {"dtype", header["dtype"]}, {"header", headerPath}};
    return r;
}

// ------------------------------------------------------------------------------ VTI

ExportResult writeVti(const openvdb::Int32Grid& labels, const ImageGeometry& g,
                      const std::string& path, const ExportOptions& options,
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
    AtomicFile out(path);
    {
        std::ofstream f(out.path(), std::ios::binary | std::ios::trunc);
        if (!f) throw IoError(path, "cannot write");
        const std::string h = head.str();
        f.write(h.data(), std::streamsize(h.size()));
        unsigned char len[8];
        for (int i = 0; i < 8; ++i) len[i] = static_cast<unsigned char>((total >> (8 * i)) & 0xff);
        f.write(reinterpret_cast<const char*>(len), 8);
        std::vector<unsigned char> buf;
        forEachSlab<openvdb::tools::LayoutXYZ>(
            labels, g, 2, interrupter, [&](int, int count, const std::int32_t* v) {
                const std::size_t n = std::size_t(count) * g.size.y() * g.size.x();
                buf.resize(n * bytes);
                for (std::size_t i = 0; i < n; ++i) {
                    const std::uint32_t x = static_cast<std::uint32_t>(v[i]);
                    for (int b = 0; b < bytes; ++b)
                        buf[i * bytes + b] = static_cast<unsigned char>((x >> (8 * b)) & 0xff);
                }
                f.write(reinterpret_cast<const char*>(buf.data()), std::streamsize(buf.size()));
            });
        const std::string tail = "\n  </AppendedData>\n</VTKFile>\n";
        f.write(tail.data(), std::streamsize(tail.size()));
        f.flush();
        if (!f) throw IoError(path, "write failed");
    }
    out.commit();
    (void)options;
    ExportResult r;
    r.files = {path};
    r.report = {{"format", "vti"}, {"type", vtkType}, {"data", "CellData labels"}};
    return r;
}

// ------------------------------------------------------------------------------ dispatch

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
    const std::string ext = extensionOf(path);
    auto requireExt = [&](std::initializer_list<const char*> allowed) {
        for (const char* a : allowed)
            if (ext == a) return;
        std::string list;
        for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
        throw UsageError(path, "--format " + formatName(options.format) + " needs " + list);
    };
    ExportResult r;
    switch (options.format) {
        case ExportFormat::Nifti:
        case ExportFormat::Mha:
        case ExportFormat::Nrrd: {
            if (options.format == ExportFormat::Nifti) requireExt({".nii", ".nii.gz"});
            if (options.format == ExportFormat::Mha) requireExt({".mha", ".mhd"});
            if (options.format == ExportFormat::Nrrd) requireExt({".nrrd", ".nhdr", ".seg.nrrd"});
            refuseExisting(path, options.force);
            writeLabelImage(path, labels, g);
            r.files = {path};
            r.report = {{"format", formatName(options.format)}};
            break;
        }
        case ExportFormat::Raw: {
            const std::string header = stemOf(path) + ".json";
            if (header == path) throw UsageError(path, "a raw export cannot be named .json");
            refuseExisting(path, options.force);
            refuseExisting(header, options.force);
            r = writeRaw(labels, g, path, header, options, interrupter);
            break;
        }
        case ExportFormat::Gprmax: {
            requireExt({".h5", ".hdf5"});
            const std::string mat = stemOf(path) + "_materials.txt";
            refuseExisting(path, options.force);
            refuseExisting(mat, options.force);
            r = writeGprMax(labels, g, path, mat, options, interrupter);
            break;
        }
        case ExportFormat::Openems: {
            requireExt({".h5", ".hdf5"});
            const std::string xml = stemOf(path) + ".xml";
            refuseExisting(path, options.force);
            refuseExisting(xml, options.force);
            r = writeOpenEms(labels, g, path, xml, options, interrupter);
            break;
        }
        case ExportFormat::Meep: {
            requireExt({".h5", ".hdf5"});
            refuseExisting(path, options.force);
            r = writeMeep(labels, g, path, options, interrupter);
            break;
        }
        case ExportFormat::Vti: {
            requireExt({".vti"});
            refuseExisting(path, options.force);
            r = writeVti(labels, g, path, options, interrupter);
            break;
        }
    }
    r.report["geometry"] = geometryJson(g);
    r.report["files"] = r.files;
    if (options.frequencyHz > 0.0 && !r.report.contains("materials")) {
        r.report["materials"] = materialsJson(
            materialsFor(presentLabels(labels, g), options.frequencyHz, tableOf(options)),
            options.frequencyHz);
        r.report["frequency_hz"] = options.frequencyHz;
    }
    return r;
}

}  // namespace femo::io
