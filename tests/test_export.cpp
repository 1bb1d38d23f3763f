// Exports read back by independent readers: ITK for images, the HDF5 C library for gprMax,
// openEMS and MEEP layouts, a byte-level reader for raw and VTI, and h5py/nibabel if present.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "libfemo/core/dielectric.h"
#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/export.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "tests/test_support.h"

using namespace femo;
using openvdb::Coord;

namespace {

// A small, asymmetric label map (so any axis swap shows): ids 1, 2, 21 and outside.
constexpr int NX = 7, NY = 5, NZ = 4;

int labelAt(int i, int j, int k) {
    static const int ids[] = {0, 1, 2, 21};
    return ids[(i + 2 * j * j + 3 * k + i * k) % 4];
}

ImageGeometry geometry() {
    ImageGeometry g;
    g.origin = openvdb::Vec3d(10.5, -20.25, 3.0);
    g.spacing = openvdb::Vec3d(2.0, 1.5, 2.5);
    g.size = Coord(NX, NY, NZ);
    return g;
}

openvdb::Int32Grid::Ptr labels(const ImageGeometry& g = geometry()) {
    auto grid = openvdb::Int32Grid::create(0);
    grid->setName("labels");
    grid->setTransform(makeTransform(g));
    auto acc = grid->getAccessor();
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NY; ++j)
            for (int k = 0; k < NZ; ++k)
                if (labelAt(i, j, k)) acc.setValue(Coord(i, j, k), labelAt(i, j, k));
    grid->insertMeta(meta::kImageSize, openvdb::Vec3IMetadata(openvdb::Vec3i(NX, NY, NZ)));
    return grid;
}

// The Gabriel 1996 tissue of each id, as the built-in table assigns them (tissues.json): the
// expected properties are computed from these in test_support.cpp, not by femo's exporters.
const std::map<int, std::string> kGabrielOf{
    {1, "Muscle"}, {2, "Fat (Not Infiltrated)"}, {21, "Brain (Grey Matter)"}};

// Index of a label in ascending present ids [1, 2, 21].
int rank(int id) {
    return id == 1 ? 0 : id == 2 ? 1 : id == 21 ? 2 : -1;
}

struct H5 {
    hid_t id;
    herr_t (*close)(hid_t);
    ~H5() {
        if (id >= 0) close(id);
    }
};

std::vector<hsize_t> dims(hid_t ds) {
    H5 space{H5Dget_space(ds), H5Sclose};
    std::vector<hsize_t> d(H5Sget_simple_extent_ndims(space.id));
    H5Sget_simple_extent_dims(space.id, d.data(), nullptr);
    return d;
}

template <typename T>
std::vector<T> readAttr(hid_t obj, const char* name, hid_t memType, H5T_class_t expectClass,
                        std::size_t expectSize) {
    EXPECT_GT(H5Aexists(obj, name), 0) << name;
    H5 a{H5Aopen(obj, name, H5P_DEFAULT), H5Aclose};
    H5 t{H5Aget_type(a.id), H5Tclose};
    EXPECT_EQ(H5Tget_class(t.id), expectClass) << name;
    EXPECT_EQ(H5Tget_size(t.id), expectSize) << name;
    H5 s{H5Aget_space(a.id), H5Sclose};
    const hssize_t n = H5Sget_simple_extent_npoints(s.id);
    std::vector<T> v(static_cast<std::size_t>(n));
    EXPECT_GE(H5Aread(a.id, memType, v.data()), 0);
    return v;
}

/// Matches a call that throws an @a E about @a file whose reason contains @a text.
template <typename E = InvalidInput>
auto throwsAbout(const std::string& file, const std::string& text) {
    return testing::Throws<E>(
        testing::AllOf(testing::Property(&Error::subject, testing::Field(&Subject::name, file)),
                       testing::Property(&Error::reason, testing::HasSubstr(text))));
}

std::vector<std::string> lines(const std::string& path) {
    std::ifstream f(path);
    std::vector<std::string> out;
    for (std::string l; std::getline(f, l);) out.push_back(l);
    return out;
}

}  // namespace

TEST(Export, ImagesRoundTripThroughItk) {
    femo::test::ScratchDir dir("export_images");
    const auto g = geometry();
    for (auto [fmt, name] :
         {std::pair{io::ExportFormat::Nifti, "l.nii.gz"}, std::pair{io::ExportFormat::Mha, "l.mha"},
          std::pair{io::ExportFormat::Nrrd, "l.nrrd"}}) {
        io::ExportOptions o;
        o.format = fmt;
        io::exportLabels(*labels(), dir.file(name), o);
        const auto back = io::readLabelImage(dir.file(name));
        const auto bg = geometryOfGrid(*back);
        EXPECT_EQ(bg.size, g.size) << name;
        EXPECT_NEAR((bg.origin - g.origin).length(), 0.0, 1e-4) << name;
        EXPECT_NEAR((bg.spacing - g.spacing).length(), 0.0, 1e-6) << name;
        auto acc = back->getConstAccessor();
        for (int i = 0; i < NX; ++i)
            for (int j = 0; j < NY; ++j)
                for (int k = 0; k < NZ; ++k)
                    ASSERT_EQ(acc.getValue(Coord(i, j, k)), labelAt(i, j, k)) << name;
        // An existing output is refused unless forced.
        const std::string path = dir.file(name);  // clang 14 cannot capture a binding
        EXPECT_THAT([&] { io::exportLabels(*labels(), path, o); },
                    throwsAbout(path, "exists (set force to overwrite)"));
        o.force = true;
        EXPECT_NO_THROW(io::exportLabels(*labels(), dir.file(name), o));
    }
    io::ExportOptions wrong;
    wrong.format = io::ExportFormat::Nifti;
    EXPECT_THAT([&] { io::exportLabels(*labels(), dir.file("l.mha2"), wrong); },
                throwsAbout(dir.file("l.mha2"), "the nifti format needs .nii, .nii.gz"));
}

TEST(Export, FormatNamesAndPaths) {
    for (const char* name : {"nifti", "mha", "nrrd", "raw", "gprmax", "openems", "meep", "vti"})
        EXPECT_EQ(io::formatName(io::parseExportFormat(name)), name);
    EXPECT_THAT([] { io::parseExportFormat("stl"); },
                throwsAbout("format",
                            "unknown export format 'stl' (nifti, mha, nrrd, raw, "
                            "gprmax, openems, meep, vti)"));
    EXPECT_EQ(io::exportPaths("d/m.h5", io::ExportFormat::Gprmax),
              (std::vector<std::string>{"d/m.h5", "d/m_materials.txt"}));
    EXPECT_EQ(io::exportPaths("d/m.hdf5", io::ExportFormat::Openems),
              (std::vector<std::string>{"d/m.hdf5", "d/m.xml"}));
    EXPECT_EQ(io::exportPaths("d/m.raw", io::ExportFormat::Raw),
              (std::vector<std::string>{"d/m.raw", "d/m.json"}));
    EXPECT_EQ(io::exportPaths("d/m.seg.nrrd", io::ExportFormat::Nrrd),
              (std::vector<std::string>{"d/m.seg.nrrd"}));
    EXPECT_THAT([] { io::exportPaths("d/m.json", io::ExportFormat::Raw); },
                throwsAbout("d/m.json", "a raw export cannot be named .json"));
    EXPECT_THAT([] { io::exportPaths("d/m.vtk", io::ExportFormat::Vti); },
                throwsAbout("d/m.vtk", "the vti format needs .vti"));
    EXPECT_THAT([] { io::exportPaths("d/m.nii", io::ExportFormat::Meep); },
                throwsAbout("d/m.nii", "the meep format needs .h5, .hdf5"));
}

TEST(Export, GprMaxLayoutAndMaterials) {
    femo::test::ScratchDir dir("export_gprmax");
    io::ExportOptions o;
    o.format = io::ExportFormat::Gprmax;
    o.frequencyHz = 900e6;
    const auto r = io::exportLabels(*labels(), dir.file("model.h5"), o);
    ASSERT_EQ(r.files.size(), 2u);

    H5 f{H5Fopen(dir.file("model.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose};
    ASSERT_GE(f.id, 0);
    H5 ds{H5Dopen2(f.id, "/data", H5P_DEFAULT), H5Dclose};
    ASSERT_GE(ds.id, 0);
    H5 type{H5Dget_type(ds.id), H5Tclose};
    EXPECT_EQ(H5Tget_class(type.id), H5T_INTEGER);
    EXPECT_EQ(H5Tget_size(type.id), 2u);
    EXPECT_EQ(H5Tget_sign(type.id), H5T_SGN_2);
    EXPECT_EQ(dims(ds.id), (std::vector<hsize_t>{NX, NY, NZ}));  // [x][y][z]
    std::vector<std::int16_t> data(NX * NY * NZ);
    ASSERT_GE(H5Dread(ds.id, H5T_NATIVE_INT16, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()), 0);
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NY; ++j)
            for (int k = 0; k < NZ; ++k)
                ASSERT_EQ(data[(i * NY + j) * NZ + k], rank(labelAt(i, j, k))) << i << j << k;
    H5 root{H5Gopen2(f.id, "/", H5P_DEFAULT), H5Gclose};
    const auto d = readAttr<double>(root.id, "dx_dy_dz", H5T_NATIVE_DOUBLE, H5T_FLOAT, 8);
    ASSERT_EQ(d.size(), 3u);
    EXPECT_DOUBLE_EQ(d[0], 0.002);
    EXPECT_DOUBLE_EQ(d[1], 0.0015);
    EXPECT_DOUBLE_EQ(d[2], 0.0025);

    // Materials: line i (of #material lines) is value i, at 900 MHz.
    std::vector<std::string> mats;
    for (const auto& l : lines(dir.file("model_materials.txt")))
        if (l.rfind("#material:", 0) == 0) mats.push_back(l);
    ASSERT_EQ(mats.size(), 3u);
    const auto& table = TissueTable::builtin();
    const int ids[] = {1, 2, 21};
    for (int i = 0; i < 3; ++i) {
        std::istringstream in(mats[i].substr(10));
        double eps, sigma, mu, sigmaStar;
        std::string name;
        in >> eps >> sigma >> mu >> sigmaStar >> name;
        const femo::test::Gabriel p = femo::test::gabriel1996(kGabrielOf.at(ids[i]), 900e6);
        EXPECT_EQ(name, table.byId(ids[i])->name);
        EXPECT_NEAR(eps, p.epsR, 1e-4 * p.epsR);
        EXPECT_NEAR(sigma, p.sigma, 1e-4 * p.sigma);
        EXPECT_EQ(mu, 1.0);
        EXPECT_EQ(sigmaStar, 0.0);
    }
    EXPECT_NEAR(std::stod(mats[0].substr(10)), 55.03, 0.02);  // maternal body = muscle

    // With Debye dispersion: one #add_dispersion_debye per material after its #material.
    o.debye = true;
    o.force = true;
    io::exportLabels(*labels(), dir.file("model.h5"), o);
    const auto ls = lines(dir.file("model_materials.txt"));
    int debye = 0;
    for (std::size_t i = 0; i < ls.size(); ++i) {
        if (ls[i].rfind("#add_dispersion_debye: 3 ", 0) == 0) {
            ++debye;
            ASSERT_GT(i, 0u);
            EXPECT_EQ(ls[i - 1].rfind("#material:", 0), 0u);
            // The pole line ends with the same material name.
            EXPECT_EQ(ls[i].substr(ls[i].rfind(' ')), ls[i - 1].substr(ls[i - 1].rfind(' ')));
        }
    }
    EXPECT_EQ(debye, 3);

    // Frequency: required, and within 10 Hz - 100 GHz.
    io::ExportOptions none;
    none.format = io::ExportFormat::Gprmax;
    EXPECT_THAT([&] { io::exportLabels(*labels(), dir.file("b.h5"), none); },
                throwsAbout("frequencyHz", "a frequency is required for the gprmax format"));
    none.frequencyHz = 2e11;
    EXPECT_THAT([&] { io::exportLabels(*labels(), dir.file("b.h5"), none); },
                throwsAbout("frequencyHz",
                            "outside the validity range of the Gabriel 1996 "
                            "model (10 Hz - 100 GHz)"));
    EXPECT_FALSE(std::filesystem::exists(dir.file("b.h5")));
    // Debye dispersion: gprMax only, over a band within the model's range.
    io::ExportOptions dispersive = o;
    dispersive.format = io::ExportFormat::Meep;
    EXPECT_THAT([&] { io::exportLabels(*labels(), dir.file("d.h5"), dispersive); },
                throwsAbout("debye", "Debye dispersion is only written for the gprmax format"));
    dispersive.format = io::ExportFormat::Gprmax;
    dispersive.debyeBand = {3e9, 1e9};
    EXPECT_THAT([&] { io::exportLabels(*labels(), dir.file("d.h5"), dispersive); },
                throwsAbout("debyeBand", "Debye band is empty (min >= max)"));
    dispersive.debyeBand = {1.0, 1e9};
    EXPECT_THAT([&] { io::exportLabels(*labels(), dir.file("d.h5"), dispersive); },
                throwsAbout("debyeBand", "frequency 1 Hz is outside the validity range"));
    EXPECT_FALSE(std::filesystem::exists(dir.file("d.h5")));
}

TEST(Export, OpenEmsDiscreteMaterialLayout) {
    femo::test::ScratchDir dir("export_openems");
    io::ExportOptions o;
    o.format = io::ExportFormat::Openems;
    o.frequencyHz = 900e6;
    io::exportLabels(*labels(), dir.file("model.h5"), o);
    H5 f{H5Fopen(dir.file("model.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose};
    ASSERT_GE(f.id, 0);
    H5 root{H5Gopen2(f.id, "/", H5P_DEFAULT), H5Gclose};
    const auto version = readAttr<double>(root.id, "Version", H5T_NATIVE_DOUBLE, H5T_FLOAT, 8);
    ASSERT_EQ(version.size(), 1u);
    EXPECT_GE(version[0], 2.0);

    H5 ds{H5Dopen2(f.id, "/DiscData", H5P_DEFAULT), H5Dclose};
    ASSERT_GE(ds.id, 0);
    H5 type{H5Dget_type(ds.id), H5Tclose};
    EXPECT_EQ(H5Tget_class(type.id), H5T_INTEGER);
    EXPECT_EQ(H5Tget_size(type.id), 1u);
    EXPECT_EQ(H5Tget_sign(type.id), H5T_SGN_NONE);
    EXPECT_EQ(dims(ds.id), (std::vector<hsize_t>{NZ, NY, NX}));  // C-order (Nz, Ny, Nx)
    std::vector<std::uint8_t> data(NX * NY * NZ);
    ASSERT_GE(H5Dread(ds.id, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()), 0);
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NY; ++j)
            for (int k = 0; k < NZ; ++k)
                ASSERT_EQ(int(data[(k * NY + j) * NX + i]),
                          rank(labelAt(i, j, k)) + 1);  // x fastest

    const auto dbSize = readAttr<int>(ds.id, "DB_Size", H5T_NATIVE_INT, H5T_INTEGER, 4);
    ASSERT_EQ(dbSize.size(), 1u);
    EXPECT_EQ(dbSize[0], 4);  // outside + 3 tissues
    const auto epsR = readAttr<float>(ds.id, "epsR", H5T_NATIVE_FLOAT, H5T_FLOAT, 4);
    const auto kappa = readAttr<float>(ds.id, "kappa", H5T_NATIVE_FLOAT, H5T_FLOAT, 4);
    const auto mueR = readAttr<float>(ds.id, "mueR", H5T_NATIVE_FLOAT, H5T_FLOAT, 4);
    const auto sigma = readAttr<float>(ds.id, "sigma", H5T_NATIVE_FLOAT, H5T_FLOAT, 4);
    const auto density = readAttr<float>(ds.id, "density", H5T_NATIVE_FLOAT, H5T_FLOAT, 4);
    for (const auto* v : {&epsR, &kappa, &mueR, &sigma, &density}) ASSERT_EQ(v->size(), 4u);
    EXPECT_FLOAT_EQ(epsR[0], 1.f);  // air background
    EXPECT_FLOAT_EQ(kappa[0], 0.f);
    const int ids[] = {1, 2, 21};
    const char* itis[] = {"Muscle", "Fat", "Brain (Grey Matter)"};  // the densities' rows
    for (int i = 0; i < 3; ++i) {
        const femo::test::Gabriel p = femo::test::gabriel1996(kGabrielOf.at(ids[i]), 900e6);
        EXPECT_NEAR(epsR[i + 1], p.epsR, 1e-4 * p.epsR);
        EXPECT_NEAR(kappa[i + 1], p.sigma, 1e-4 * p.sigma);
        EXPECT_FLOAT_EQ(mueR[i + 1], 1.f);
        EXPECT_FLOAT_EQ(sigma[i + 1], 0.f);
        EXPECT_NEAR(density[i + 1], femo::test::itisDensityKgM3(itis[i]), 1e-3);
    }
    // Cell edges in metres: Nx+1 values, voxel centres halfway.
    const auto g = geometry();
    const char* axes[] = {"/mesh/x", "/mesh/y", "/mesh/z"};
    for (int a = 0; a < 3; ++a) {
        H5 m{H5Dopen2(f.id, axes[a], H5P_DEFAULT), H5Dclose};
        ASSERT_GE(m.id, 0);
        H5 mt{H5Dget_type(m.id), H5Tclose};
        EXPECT_EQ(H5Tget_class(mt.id), H5T_FLOAT);
        const auto n = dims(m.id);
        ASSERT_EQ(n.size(), 1u);
        EXPECT_EQ(n[0], hsize_t(g.size[a] + 1));
        std::vector<float> e(n[0]);
        H5Dread(m.id, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, e.data());
        EXPECT_NEAR(e[0], (g.origin[a] - 0.5 * g.spacing[a]) * 1e-3, 1e-7);
        EXPECT_NEAR(e[1] - e[0], g.spacing[a] * 1e-3, 1e-7);
    }
    // The XML snippet points at the absolute file and maps mm to metres.
    const std::string xml = io::readFile(dir.file("model.xml"));
    EXPECT_NE(xml.find("<DiscMaterial"), std::string::npos);
    EXPECT_NE(xml.find("File=\"" +
                       std::filesystem::absolute(dir.file("model.h5")).lexically_normal().string() +
                       "\""),
              std::string::npos);
    EXPECT_NE(xml.find("Scale=\"1000\""), std::string::npos);
    EXPECT_NE(xml.find("UseDBBackground=\"1\""), std::string::npos);
    EXPECT_NE(xml.find("<P1 X=\"9.5\" Y=\"-21\" Z=\"1.75\"/>"), std::string::npos) << xml;
}

TEST(Export, MeepEpsilonGrid) {
    femo::test::ScratchDir dir("export_meep");
    io::ExportOptions o;
    o.format = io::ExportFormat::Meep;
    o.frequencyHz = 2.45e9;
    io::exportLabels(*labels(), dir.file("eps.h5"), o);
    H5 f{H5Fopen(dir.file("eps.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose};
    H5 ds{H5Dopen2(f.id, "/eps", H5P_DEFAULT), H5Dclose};
    ASSERT_GE(ds.id, 0);
    H5 type{H5Dget_type(ds.id), H5Tclose};
    EXPECT_EQ(H5Tget_class(type.id), H5T_FLOAT);
    EXPECT_EQ(H5Tget_size(type.id), 8u);
    EXPECT_EQ(dims(ds.id), (std::vector<hsize_t>{NX, NY, NZ}));
    std::vector<double> eps(NX * NY * NZ);
    H5Dread(ds.id, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, eps.data());
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NY; ++j)
            for (int k = 0; k < NZ; ++k) {
                const int id = labelAt(i, j, k);
                const double expect =
                    id == 0 ? 1.0 : femo::test::gabriel1996(kGabrielOf.at(id), 2.45e9).epsR;
                ASSERT_NEAR(eps[(i * NY + j) * NZ + k], expect, 1e-9 * expect) << id;
            }
}

TEST(Export, RawWithJsonHeader) {
    femo::test::ScratchDir dir("export_raw");
    io::ExportOptions o;
    o.format = io::ExportFormat::Raw;
    io::exportLabels(*labels(), dir.file("model.raw"), o);
    const std::string bytes = io::readFile(dir.file("model.raw"));
    ASSERT_EQ(bytes.size(), std::size_t(NX * NY * NZ));
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NY; ++j)
            for (int k = 0; k < NZ; ++k)
                ASSERT_EQ(int(std::uint8_t(bytes[(k * NY + j) * NX + i])), labelAt(i, j, k));
    const auto h = io::readJson(dir.file("model.json"));
    EXPECT_EQ(h["dtype"], "uint8");
    EXPECT_EQ(h["byte_order"], "little");
    EXPECT_EQ(h["geometry"]["dimensions"], nlohmann::json({NX, NY, NZ}));
    EXPECT_EQ(h["geometry"]["spacing_mm"], nlohmann::json({2.0, 1.5, 2.5}));
    EXPECT_EQ(h["geometry"]["origin_mm"], nlohmann::json({10.5, -20.25, 3.0}));
    EXPECT_EQ(h["labels"].size(), 3u);
    EXPECT_EQ(h["labels"][2]["tissue"], "fetal_brain");

    o.rawType = io::RawType::UInt16;
    o.force = true;
    io::exportLabels(*labels(), dir.file("model.raw"), o);
    const std::string wide = io::readFile(dir.file("model.raw"));
    ASSERT_EQ(wide.size(), std::size_t(2 * NX * NY * NZ));
    const std::size_t at = 2 * ((3 * NY + 2) * NX + 5);  // voxel (5, 2, 3), little endian
    EXPECT_EQ(int(std::uint8_t(wide[at])) + 256 * int(std::uint8_t(wide[at + 1])),
              labelAt(5, 2, 3));

    // Labels above 255 do not fit uint8; the refused export leaves nothing behind.
    auto big = labels();
    big->tree().setValue(Coord(1, 1, 1), 300);
    o.rawType = io::RawType::UInt8;
    EXPECT_THAT([&] { io::exportLabels(*big, dir.file("big.raw"), o); },
                throwsAbout("rawType", "label 300 does not fit uint8"));
    EXPECT_FALSE(std::filesystem::exists(dir.file("big.raw")));
    EXPECT_FALSE(std::filesystem::exists(dir.file("big.json")));
}

TEST(Export, VtiCellData) {
    femo::test::ScratchDir dir("export_vti");
    io::ExportOptions o;
    o.format = io::ExportFormat::Vti;
    io::exportLabels(*labels(), dir.file("model.vti"), o);
    const std::string s = io::readFile(dir.file("model.vti"));
    EXPECT_NE(s.find("WholeExtent=\"0 7 0 5 0 4\""), std::string::npos);
    EXPECT_NE(s.find("Origin=\"9.5 -21 1.75\""), std::string::npos);  // corner of voxel 0
    EXPECT_NE(s.find("Spacing=\"2 1.5 2.5\""), std::string::npos);
    EXPECT_NE(s.find("<CellData Scalars=\"labels\">"), std::string::npos);
    const std::size_t us = s.find('_', s.find("<AppendedData"));
    ASSERT_NE(us, std::string::npos);
    std::uint64_t n = 0;
    for (int b = 0; b < 8; ++b) n |= std::uint64_t(std::uint8_t(s[us + 1 + b])) << (8 * b);
    ASSERT_EQ(n, std::uint64_t(NX * NY * NZ));
    const char* data = s.data() + us + 9;
    for (int i = 0; i < NX; ++i)
        for (int j = 0; j < NY; ++j)
            for (int k = 0; k < NZ; ++k)
                ASSERT_EQ(int(std::uint8_t(data[(k * NY + j) * NX + i])), labelAt(i, j, k));
    EXPECT_NE(s.find("</VTKFile>", us + 9 + n), std::string::npos);
}

TEST(Export, ObliqueGridIsRefusedBySolverFormats) {
    femo::test::ScratchDir dir("export_oblique");
    auto g = geometry();
    const double c = std::cos(0.3), s = std::sin(0.3);
    g.direction = openvdb::Mat3d(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c);
    io::ExportOptions o;
    o.format = io::ExportFormat::Gprmax;
    o.frequencyHz = 1e9;
    const std::string oblique = "needs an axis-aligned LPS grid (identity direction)";
    EXPECT_THAT([&] { io::exportLabels(*labels(g), dir.file("m.h5"), o); },
                throwsAbout(dir.file("m.h5"), "gprmax " + oblique));
    o.format = io::ExportFormat::Openems;
    EXPECT_THAT([&] { io::exportLabels(*labels(g), dir.file("m.h5"), o); },
                throwsAbout(dir.file("m.h5"), "openems " + oblique));
    o.format = io::ExportFormat::Meep;
    EXPECT_THAT([&] { io::exportLabels(*labels(g), dir.file("m.h5"), o); },
                throwsAbout(dir.file("m.h5"), "meep " + oblique));
    // Images keep the direction.
    o.format = io::ExportFormat::Nifti;
    io::exportLabels(*labels(g), dir.file("m.nii.gz"), o);
    const auto back = geometryOfGrid(*io::readLabelImage(dir.file("m.nii.gz")));
    for (int r = 0; r < 3; ++r)
        for (int q = 0; q < 3; ++q) EXPECT_NEAR(back.direction(r, q), g.direction(r, q), 1e-5);
}

TEST(ExportCli, CommandAndIndependentPythonReaders) {
    femo::test::ScratchDir dir("export_cli");
    io::writeVdb(dir.file("labels.vdb"), {labels()});
    auto run = femo::test::runFemo("export " + dir.file("labels.vdb") +
                                   " --format gprmax --frequency 9e8 --out " + dir.file("g.h5"));
    ASSERT_EQ(run.status, 0) << run.err;
    run = femo::test::runFemo("export " + dir.file("labels.vdb") +
                              " --format openems --frequency 9e8 --out " + dir.file("o.h5"));
    ASSERT_EQ(run.status, 0) << run.err;
    run = femo::test::runFemo("export " + dir.file("labels.vdb") + " --format nifti --out " +
                              dir.file("l.nii.gz"));
    ASSERT_EQ(run.status, 0) << run.err;
    // Bad values: exit status 1, one line naming the flag (or the file).
    auto failsWith = [&](const std::string& args, int status, const std::string& line) {
        const auto r = femo::test::runFemo("export " + dir.file("labels.vdb") + " " + args);
        EXPECT_EQ(r.status, status) << args;
        EXPECT_EQ(r.err, "femo: error: " + line + "\n") << args;
    };
    failsWith("--format gprmax --frequency 5 --out " + dir.file("x.h5"), 1,
              "--frequency: frequency 5 Hz is outside the validity range of the Gabriel 1996 "
              "model (10 Hz - 100 GHz)");
    failsWith("--format gprmax --frequency 9e8 --debye 3e9:1e9 --out " + dir.file("x.h5"), 1,
              "--debye: Debye band is empty (min >= max)");
    failsWith("--format nifti --out " + dir.file("l.nii.gz"), 1,
              dir.file("l.nii.gz") + ": exists (use --force to overwrite)");
    failsWith("--format gprmax --frequency 9e8 --out " + dir.file("g.h5"), 1,
              dir.file("g.h5") + ": exists (use --force to overwrite)");
    failsWith("--format raw --dtype uint16 --report " + dir.file("l.nii.gz") + " --out " +
                  dir.file("r.raw"),
              1, dir.file("l.nii.gz") + ": exists (use --force to overwrite)");
    // Bad usage: exit status 2.
    failsWith("--format gprmax --out " + dir.file("x.h5"), 2,
              "--frequency: is required for the format gprmax");
    failsWith("--format stl --out " + dir.file("x.stl"), 2,
              "--format: unknown export format 'stl' (nifti, mha, nrrd, raw, gprmax, openems, "
              "meep, vti)");
    failsWith("--format nifti --out " + dir.file("x.mha"), 2,
              dir.file("x.mha") + ": the nifti format needs .nii, .nii.gz");
    failsWith("--format raw --out " + dir.file("x.json"), 2,
              dir.file("x.json") + ": a raw export cannot be named .json");
    failsWith("--format meep --frequency 9e8 --debye 1e8:3e9 --out " + dir.file("x.h5"), 2,
              "--debye: Debye dispersion is only written for the gprmax format");
    failsWith("--format raw --dtype int8 --out " + dir.file("x.raw"), 2,
              "--dtype: must be auto, uint8 or uint16");
    failsWith("--format gprmax --frequency 9e8 --debye 3e9 --out " + dir.file("x.h5"), 2,
              "--debye: must be MIN:MAX in Hz, e.g. 100e6:6e9");
    EXPECT_FALSE(std::filesystem::exists(dir.file("x.h5")));
    EXPECT_FALSE(std::filesystem::exists(dir.file("r.raw")));

    const std::string py = femo::test::systemPython();
    if (py.empty()) GTEST_SKIP() << "no /usr/bin/python3 with h5py and nibabel";
    const std::string script = dir.file("check.py");
    {
        std::ofstream f(script);
        f << "import sys, h5py, nibabel, numpy as np\n"
             "g = h5py.File(sys.argv[1], 'r')\n"
             "d = g['data']\n"
             "assert d.dtype == np.int16 and d.shape == (7, 5, 4), (d.dtype, d.shape)\n"
             "assert np.allclose(g.attrs['dx_dy_dz'], [0.002, 0.0015, 0.0025])\n"
             "o = h5py.File(sys.argv[2], 'r')\n"
             "assert o.attrs['Version'] >= 2\n"
             "dd = o['DiscData']\n"
             "assert dd.dtype == np.uint8 and dd.shape == (4, 5, 7), dd.shape\n"
             "assert int(dd.attrs['DB_Size']) == 4 and len(dd.attrs['epsR']) == 4\n"
             "assert dd[...].max() < int(dd.attrs['DB_Size'])\n"
             "assert len(o['mesh/x']) == 8 and len(o['mesh/z']) == 5\n"
             "n = nibabel.load(sys.argv[3])\n"
             "a = np.asarray(n.dataobj)\n"
             "assert a.shape == (7, 5, 4), a.shape\n"
             "# gprMax [x][y][z] equals the NIfTI array (i, j, k) through the material ranks\n"
             "rank = {0: -1, 1: 0, 2: 1, 21: 2}\n"
             "m = np.vectorize(rank.get)(a)\n"
             "assert (m == d[...]).all()\n"
             "assert ((m + 1).transpose(2, 1, 0) == dd[...]).all()\n"
             "print('ok')\n";
    }
    const std::string cmd = py + " " + script + " " + dir.file("g.h5") + " " + dir.file("o.h5") +
                            " " + dir.file("l.nii.gz") + " 2>&1";
    FILE* p = popen(cmd.c_str(), "r");
    ASSERT_TRUE(p);
    std::string out;
    char buf[256];
    while (fgets(buf, sizeof buf, p)) out += buf;
    const int status = pclose(p);
    EXPECT_EQ(status, 0) << out;
    EXPECT_NE(out.find("ok"), std::string::npos) << out;
}
