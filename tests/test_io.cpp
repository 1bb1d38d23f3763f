// Foundation tests: transforms, label images, meshes, landmarks, .vdb files,
// level sets of labels, inspect/slice and the one-line errors.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <openvdb/io/Stream.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/export_support.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/inspect.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/picture.h"
#include "libfemo/io/slice.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/phantom/phantom_build.h"
#include "test_support.h"

namespace fs = std::filesystem;
using femo::test::runFemo;
using femo::test::ScratchDir;

namespace {

/// Matches a call that throws an @a E about @a file whose reason contains @a text.
template <typename E = femo::InvalidInput>
auto throwsAbout(const std::string& file, const std::string& text) {
    return testing::Throws<E>(testing::AllOf(
        testing::Property(&femo::Error::subject, testing::Field(&femo::Subject::name, file)),
        testing::Property(&femo::Error::reason, testing::HasSubstr(text))));
}

/// A 1 x 1 x 4 mm geometry, oblique (rotated 20 degrees about an axis that is not a basis axis).
femo::ImageGeometry obliqueGeometry() {
    femo::ImageGeometry g;
    g.size = openvdb::Coord(37, 29, 11);
    g.spacing = openvdb::Vec3d(1.0, 1.0, 4.0);
    g.origin = openvdb::Vec3d(-12.25, 30.5, -101.75);
    const openvdb::Mat3d r = openvdb::math::rotation<openvdb::Mat3d>(openvdb::Vec3d(1, 2, 3).unit(),
                                                                     20.0 * M_PI / 180.0);
    g.direction = r;
    return g;
}

/// Label map with two nested boxes and a third label, over @a g.
openvdb::Int32Grid::Ptr boxLabels(const femo::ImageGeometry& g) {
    auto grid = openvdb::Int32Grid::create(0);
    grid->setTransform(femo::makeTransform(g));
    grid->setName("labels");
    grid->insertMeta(femo::meta::kImageSize,
                     openvdb::Vec3IMetadata(openvdb::Vec3i(g.size[0], g.size[1], g.size[2])));
    auto acc = grid->getAccessor();
    for (int i = 0; i < g.size[0]; ++i)
        for (int j = 0; j < g.size[1]; ++j)
            for (int k = 0; k < g.size[2]; ++k) {
                int v = 0;
                if (i >= 5 && i < 30 && j >= 4 && j < 25 && k >= 2 && k < 9) v = 12;
                if (i >= 10 && i < 20 && j >= 8 && j < 18 && k >= 3 && k < 7) v = 20;
                if (i == 33 && j == 3 && k == 1) v = 300;  // a label the tissue table lacks, > 255
                if (v) acc.setValue(openvdb::Coord(i, j, k), v);
            }
    return grid;
}

void expectSameLabels(const openvdb::Int32Grid& a, const openvdb::Int32Grid& b,
                      const femo::ImageGeometry& g) {
    auto aa = a.getConstAccessor();
    auto bb = b.getConstAccessor();
    int mismatches = 0;
    for (int i = 0; i < g.size[0]; ++i)
        for (int j = 0; j < g.size[1]; ++j)
            for (int k = 0; k < g.size[2]; ++k) {
                const openvdb::Coord c(i, j, k);
                if (aa.getValue(c) != bb.getValue(c)) ++mismatches;
            }
    EXPECT_EQ(mismatches, 0);
}

void expectGeometryNear(const femo::ImageGeometry& a, const femo::ImageGeometry& b, double tol) {
    EXPECT_EQ(a.size, b.size);
    for (int r = 0; r < 3; ++r) {
        EXPECT_NEAR(a.origin[r], b.origin[r], tol);
        EXPECT_NEAR(a.spacing[r], b.spacing[r], tol);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(a.direction(r, c), b.direction(r, c), tol);
    }
    // World coordinates of a far corner agree.
    const openvdb::Vec3d corner(a.size[0] - 1, a.size[1] - 1, a.size[2] - 1);
    EXPECT_LT((a.indexToWorld(corner) - b.indexToWorld(corner)).length(), 10 * tol);
}

femo::TriangleMesh unitCubeQuadsAsTriangles(double s) {
    femo::TriangleMesh m;
    for (int c = 0; c < 8; ++c)
        m.points.emplace_back((c & 1) * s, ((c >> 1) & 1) * s, ((c >> 2) & 1) * s);
    // Outward-wound cube.
    const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                          {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
    for (auto& t : f) m.triangles.emplace_back(t[0], t[1], t[2]);
    return m;
}

void writeText(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary) << text;
}

}  // namespace

TEST(Transform, AnisotropicAxisAlignedRoundTripIsExact) {
    femo::ImageGeometry g;
    g.size = openvdb::Coord(10, 20, 30);
    g.spacing = openvdb::Vec3d(1.0, 1.0, 4.0);
    g.origin = openvdb::Vec3d(-120.5, 33.25, 7.0);
    auto xf = femo::makeTransform(g);
    const femo::ImageGeometry back = femo::geometryFromTransform(*xf, g.size);
    EXPECT_EQ(back, g);  // bit for bit
    const openvdb::Vec3d w = xf->indexToWorld(openvdb::Vec3d(3, 4, 5));
    EXPECT_EQ(w, openvdb::Vec3d(-117.5, 37.25, 27.0));
}

TEST(Transform, ObliqueRoundTripAndItkFormula) {
    const femo::ImageGeometry g = obliqueGeometry();
    auto xf = femo::makeTransform(g);
    const femo::ImageGeometry back = femo::geometryFromTransform(*xf, g.size);
    expectGeometryNear(back, g, 1e-12);
    // x = origin + D * diag(spacing) * i, written out by hand.
    const openvdb::Vec3d ijk(7, -3, 5);
    openvdb::Vec3d expected = g.origin;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) expected[r] += g.direction(r, c) * g.spacing[c] * ijk[c];
    EXPECT_LT((xf->indexToWorld(ijk) - expected).length(), 1e-12);
    EXPECT_LT((g.worldToIndex(expected) - ijk).length(), 1e-12);
    EXPECT_NEAR(femo::voxelVolume(*xf), 4.0, 1e-12);
}

TEST(Transform, RejectsBadSpacing) {
    femo::ImageGeometry g;
    g.spacing = openvdb::Vec3d(1, 0, 1);
    EXPECT_THAT([&] { femo::makeTransform(g); },
                throwsAbout("", "voxel spacing must be positive and finite"));
    EXPECT_THAT([] { femo::makeIsotropicTransform(-1.0); },
                throwsAbout("", "voxel size must be positive, got -1"));
}

TEST(TissueTable, BuiltinHasDesignIds) {
    const auto& t = femo::TissueTable::builtin();
    ASSERT_NE(t.byId(12), nullptr);
    EXPECT_EQ(t.byId(12)->name, "amniotic_fluid");
    EXPECT_EQ(t.byId(20)->name, "fetal_body");
    EXPECT_EQ(t.byId(1)->name, "maternal_body");
    EXPECT_EQ(t.byId(45)->name, "fetus2_lungs");
    EXPECT_FALSE(t.byId(12)->standIn.empty());  // amniotic fluid has a documented stand-in
    // The priority rule: organs > fetal body > fluid/cord > placenta > wall > fat > body.
    EXPECT_GT(t.priorityOf(21), t.priorityOf(20));
    EXPECT_GT(t.priorityOf(20), t.priorityOf(12));
    EXPECT_GT(t.priorityOf(13), t.priorityOf(11));
    EXPECT_GT(t.priorityOf(11), t.priorityOf(10));
    EXPECT_GT(t.priorityOf(10), t.priorityOf(2));
    EXPECT_GT(t.priorityOf(2), t.priorityOf(1));
    EXPECT_EQ(t.nameOf(999), "label_999");
}

TEST(TissueTable, UserTableAndErrors) {
    ScratchDir dir("tissues");
    writeText(dir.file("t.json"),
              R"({"tissues": [{"id": 5, "name": "gel", "priority": 3, "color": [1, 2, 3]}]})");
    const auto t = femo::TissueTable::load(dir.file("t.json"));
    ASSERT_NE(t.byName("gel"), nullptr);
    EXPECT_EQ(t.byName("gel")->color[2], 3);
    writeText(dir.file("bad.json"), R"({"tissues": [ {"id": 5, )");
    EXPECT_THAT([&] { femo::TissueTable::load(dir.file("bad.json")); },
                throwsAbout<femo::IoError>(dir.file("bad.json"), "bad JSON: "));
    const auto r = runFemo("--tissues " + dir.file("bad.json") + " inspect " + dir.file("t.json"));
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(r.err.rfind("femo: error: " + dir.file("bad.json") + ": bad JSON", 0), 0u) << r.err;
}

class LabelImageRoundTrip : public ::testing::TestWithParam<std::string> {};

TEST_P(LabelImageRoundTrip, LabelsAndGeometrySurvive) {
    ScratchDir dir("labels");
    const femo::ImageGeometry g = obliqueGeometry();
    auto labels = boxLabels(g);
    const std::string path = dir.file("labels" + GetParam());
    femo::io::writeLabelImage(path, *labels, g);
    auto back = femo::io::readLabelImage(path);
    const femo::ImageGeometry bg = femo::geometryOfGrid(*back);
    // NIfTI stores its affine in float32; NRRD and MetaImage keep (nearly) double precision.
    const bool nifti = GetParam().find(".nii") != std::string::npos;
    expectGeometryNear(bg, g, nifti ? 2e-5 : 1e-9);
    expectSameLabels(*labels, *back, g);
    EXPECT_EQ(femo::labelVoxelCounts(*back), femo::labelVoxelCounts(*labels));
    // No temporary files are left beside the output.
    for (const auto& e : fs::directory_iterator(dir.path())) {
        EXPECT_EQ(e.path().filename().string().find(".femo-tmp"), std::string::npos);
    }
}

INSTANTIATE_TEST_SUITE_P(Formats, LabelImageRoundTrip,
                         ::testing::Values(".nii", ".nii.gz", ".nrrd", ".mha", ".mhd"),
                         [](const auto& info) {
                             std::string s = info.param.substr(1);
                             for (auto& c : s)
                                 if (c == '.') c = '_';
                             return s;
                         });

TEST(LabelImage, ReadsSlicerSegNrrdWrittenByHand) {
    // A 3D Slicer-style .seg.nrrd label map (single layer), written without ITK: RAS space
    // directions, so femo must flip x and y into LPS.
    ScratchDir dir("seg");
    const std::string path = dir.file("Segmentation.seg.nrrd");
    std::string header =
        "NRRD0004\n# Complete NRRD file format specification at:\n# "
        "http://teem.sourceforge.net/nrrd/format.html\n"
        "type: unsigned char\ndimension: 3\nspace: right-anterior-superior\nsizes: 4 3 2\n"
        "space directions: (0.5,0,0) (0,0.5,0) (0,0,4)\nkinds: domain domain domain\nencoding: "
        "raw\n"
        "space origin: "
        "(10,20,-30)\nSegment0_ID:=Segment_1\nSegment0_LabelValue:=1\nSegment0_Layer:=0\n"
        "Segment0_Name:=uterus\n\n";
    std::string data(24, '\0');
    data[0] = 1;   // (0,0,0)
    data[5] = 1;   // (1,1,0): index = i + 4 * (j + 3 * k)
    data[15] = 1;  // (3,0,1)
    writeText(path, header + data);
    auto labels = femo::io::readLabelImage(path);
    const auto g = femo::geometryOfGrid(*labels);
    EXPECT_NEAR(g.origin[0], -10.0, 1e-12);  // RAS -> LPS
    EXPECT_NEAR(g.origin[1], -20.0, 1e-12);
    EXPECT_NEAR(g.origin[2], -30.0, 1e-12);
    EXPECT_NEAR(g.spacing[2], 4.0, 1e-12);
    EXPECT_NEAR(g.direction(0, 0), -1.0, 1e-12);
    EXPECT_EQ(labels->tree().getValue(openvdb::Coord(3, 0, 1)), 1);
    EXPECT_EQ(femo::labelVoxelCounts(*labels).at(1), 3);
    const auto r = runFemo("inspect " + path + " --json");
    ASSERT_EQ(r.status, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_NEAR(j["labels"][0]["volume_ml"].get<double>(), 3 * 0.5 * 0.5 * 4 / 1000.0, 1e-12);
}

TEST(LabelImage, NibabelWritesFemoReadsAndBack) {
    const std::string python = femo::test::systemPython();
    if (python.empty()) GTEST_SKIP() << "no /usr/bin/python3 with nibabel";
    ScratchDir dir("nibabel");
    // nibabel writes a RAS affine with 1 x 1 x 4 mm voxels; femo (ITK) sees it in LPS.
    const std::string script = dir.file("w.py");
    writeText(
        script,
        "import nibabel as nib, numpy as np, sys\n"
        "a = np.zeros((8, 6, 5), np.int16); a[2:5, 1:4, 1:3] = 11; a[7, 5, 4] = 28\n"
        "aff = np.array([[1.0, 0, 0, -40], [0, 1.0, 0, 25], [0, 0, 4.0, -60], [0, 0, 0, 1]])\n"
        "nib.save(nib.Nifti1Image(a, aff), sys.argv[1])\n");
    ASSERT_EQ(std::system((python + " " + script + " " + dir.file("nb.nii.gz")).c_str()), 0);
    auto labels = femo::io::readLabelImage(dir.file("nb.nii.gz"));
    const auto g = femo::geometryOfGrid(*labels);
    EXPECT_NEAR(g.origin[0], 40.0, 1e-5);
    EXPECT_NEAR(g.origin[1], -25.0, 1e-5);
    EXPECT_NEAR(g.origin[2], -60.0, 1e-5);
    EXPECT_EQ(femo::labelVoxelCounts(*labels).at(11), 18);
    EXPECT_EQ(labels->tree().getValue(openvdb::Coord(7, 5, 4)), 28);
    // femo writes, nibabel reads: same voxel values and affine.
    femo::io::writeLabelImage(dir.file("femo.nii.gz"), *labels, g);
    const std::string check = dir.file("r.py");
    writeText(check,
              "import nibabel as nib, numpy as np, sys\n"
              "a = nib.load(sys.argv[1]); b = nib.load(sys.argv[2])\n"
              "assert np.array_equal(np.asanyarray(a.dataobj), np.asanyarray(b.dataobj)), 'voxels "
              "differ'\n"
              "assert np.allclose(a.affine, b.affine, atol=1e-5), (a.affine, b.affine)\n");
    EXPECT_EQ(std::system((python + " " + check + " " + dir.file("nb.nii.gz") + " " +
                           dir.file("femo.nii.gz"))
                              .c_str()),
              0);
}

TEST(LabelImage, BadInputsGiveOneLineErrors) {
    ScratchDir dir("badimg");
    const femo::ImageGeometry g = obliqueGeometry();
    femo::io::writeLabelImage(dir.file("ok.nii.gz"), *boxLabels(g), g);
    // Truncated gzip stream.
    const std::string full = femo::io::readFile(dir.file("ok.nii.gz"));
    writeText(dir.file("trunc.nii.gz"), full.substr(0, full.size() / 2));
    // No labels at all.
    auto empty = openvdb::Int32Grid::create(0);
    empty->setTransform(femo::makeTransform(g));
    femo::io::writeLabelImage(dir.file("empty.nrrd"), *empty, g);
    writeText(dir.file("garbage.mha"), "this is not an image\n");
    // MetaIO reads NDims values per dimension field: a negative NDims made it loop for ever.
    const std::string metaTail =
        "\nDimSize = 6 5 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n";
    writeText(dir.file("negdims.mha"), "ObjectType = Image\nNDims = -3" + metaTail);
    writeText(dir.file("elevendims.mhd"), "ObjectType = Image\nNDims = 11" + metaTail);
    // Compressed data without its size: ITK's MetaIO inflated it for minutes (a fuzz finding).
    writeText(dir.file("nosize.mha"),
              "ObjectType = Image\nNDims = 3\nBinaryData = True\nCompressedData = True\n"
              "DimSize = 6 5 4\nElementType = MET_SHORT\nElementDataFile = LOCAL\n"
              "not a deflate stream");
    const std::pair<std::string, std::string> cases[] = {
        {"missing.nii", "no such file"},
        {"trunc.nii.gz", "not an image femo can read (NIfTI, NRRD, MetaImage)"},
        {"empty.nrrd", "label map has no labels (every voxel is 0)"},
        {"garbage.mha", "not an image femo can read (NIfTI, NRRD, MetaImage)"},
        {"negdims.mha", "the MetaImage header's NDims '-3' is not 1 to 10"},
        {"elevendims.mhd", "the MetaImage header's NDims '11' is not 1 to 10"},
        {"nosize.mha",
         "the MetaImage data is compressed (CompressedData = True) but the header gives no "
         "CompressedDataSize"}};
    for (const auto& [name, reason] : cases) {
        const std::string path = dir.file(name);
        const auto r = runFemo("slice " + path + " --axis axial --out " + dir.file("v.png"));
        EXPECT_EQ(r.status, 1) << name;
        EXPECT_EQ(r.err.rfind("femo: error: " + path + ": " + reason, 0), 0u) << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_FALSE(fs::exists(dir.file("v.png")));
    }
    EXPECT_THAT([&] { femo::io::readLabelImage(dir.file("empty.nrrd")); },
                throwsAbout(dir.file("empty.nrrd"), "label map has no labels (every voxel is 0)"));
}

// MetaImage: a data file's name may hold spaces (MetaIO takes it whole), but a list or a
// numbered pattern of slice files is refused (MetaIO divides by the pattern's step unchecked).
TEST(LabelImage, MetaImageDataFileWithSpacesReadsAndPatternsAreRefused) {
    ScratchDir dir("mhd");
    const femo::ImageGeometry g = obliqueGeometry();
    auto labels = boxLabels(g);
    const std::string path = dir.file("my scan.mhd");
    femo::io::writeLabelImage(path, *labels, g);
    const std::string header = femo::io::readFile(path);
    ASSERT_NE(header.find("ElementDataFile = my scan."), std::string::npos) << header;
    expectSameLabels(*labels, *femo::io::readLabelImage(path), g);
    const std::size_t at = header.find("ElementDataFile");
    // The named file is checked for completeness as any other: cut short, it is refused.
    const std::size_t name = at + std::string("ElementDataFile = ").size();
    const std::string dataFile = dir.file(header.substr(name, header.find('\n', name) - name));
    const std::string data = femo::io::readFile(dataFile);
    writeText(dataFile, data.substr(0, data.size() / 2));
    EXPECT_THAT([&] { femo::io::readLabelImage(path); },
                throwsAbout<femo::IoError>(dataFile, "truncated"));
    for (const std::string data : {"slice%03d.raw 1 4 0", "LIST", "LIST 2D"}) {
        writeText(path, header.substr(0, at) + "ElementDataFile = " + data + "\n");
        EXPECT_THAT(
            [&] { femo::io::readLabelImage(path); },
            throwsAbout<femo::IoError>(path, "the MetaImage data is a list or pattern of files"))
            << data;
    }
}

TEST(Mesh, RoundTripsEveryFormat) {
    ScratchDir dir("mesh");
    auto sphere = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        20.f, openvdb::Vec3f(1, 2, 3), 0.5f);
    const femo::TriangleMesh mesh = femo::meshFromLevelSet(*sphere);
    const femo::MeshReport m = femo::analyzeMesh(mesh);
    ASSERT_TRUE(m.closed);
    EXPECT_EQ(m.genus(), 0);
    EXPECT_NEAR(m.volumeMm3, 4.0 / 3.0 * M_PI * 8000.0,
                0.01 * 4.0 / 3.0 * M_PI * 8000.0);  // outward, 1%
    for (const auto& [name, enc] : std::vector<std::pair<std::string, femo::io::MeshEncoding>>{
             {"b.ply", femo::io::MeshEncoding::Binary},
             {"a.ply", femo::io::MeshEncoding::Ascii},
             {"m.obj", femo::io::MeshEncoding::Ascii},
             {"m.stl", femo::io::MeshEncoding::Binary}}) {
        femo::io::writeMesh(dir.file(name), mesh, enc);
        const femo::TriangleMesh back = femo::io::readMesh(dir.file(name));
        const femo::MeshReport b = femo::analyzeMesh(back);
        EXPECT_EQ(back.triangles.size(), mesh.triangles.size()) << name;
        EXPECT_TRUE(b.closed) << name;
        EXPECT_NEAR(b.volumeMm3, m.volumeMm3, 1e-4 * m.volumeMm3) << name;
        if (name != "m.stl") {  // STL re-welds vertices in its own order
            ASSERT_EQ(back.points.size(), mesh.points.size());
            EXPECT_EQ(back.triangles, mesh.triangles) << name;
            for (std::size_t i = 0; i < mesh.points.size(); ++i) {
                if (name == "b.ply")
                    ASSERT_EQ(back.points[i], mesh.points[i]);  // bit-exact
                else
                    ASSERT_LT((back.points[i] - mesh.points[i]).length(), 1e-5f);
            }
        } else {
            EXPECT_EQ(back.points.size(), mesh.points.size());
        }
    }
}

TEST(Mesh, ObjPolygonsAreTriangulatedAndNegativeIndicesWork) {
    ScratchDir dir("obj");
    writeText(dir.file("q.obj"),
              "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
              "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf -7/1/1 -6 -2 -3\nf 3 4 8 7\nf 4 1 5 8\n");
    const auto mesh = femo::io::readMesh(dir.file("q.obj"));
    EXPECT_EQ(mesh.triangles.size(), 12u);
    const auto m = femo::analyzeMesh(mesh);
    EXPECT_TRUE(m.closed);
    EXPECT_NEAR(m.volumeMm3, 1.0, 1e-12);
}

TEST(Mesh, FrameConversionToLps) {
    // A cube in decimetres, +y up, +z anterior: 1 dm = 100 mm, up becomes +z, anterior -y.
    ScratchDir dir("frame");
    femo::io::writeMesh(dir.file("c.ply"), unitCubeQuadsAsTriangles(1.0));
    const auto frame = femo::io::Frame::parse("units=dm,left=+x,up=+y,anterior=+z");
    EXPECT_FALSE(frame.mirrors());
    const auto mesh = femo::io::readMesh(dir.file("c.ply"), frame);
    const auto m = femo::analyzeMesh(mesh);
    EXPECT_NEAR(m.volumeMm3, 1e6, 1e-3);
    EXPECT_NEAR(m.bounds.min()[1], -100.0, 1e-4);  // +z anterior -> -y
    EXPECT_NEAR(m.bounds.max()[2], 100.0, 1e-4);   // +y up -> +z
    // A mirroring frame keeps faces winding outward.
    const auto mirror = femo::io::Frame::parse("units=mm,left=+x,up=+z,anterior=+y");
    EXPECT_TRUE(mirror.mirrors());
    EXPECT_GT(femo::analyzeMesh(femo::io::readMesh(dir.file("c.ply"), mirror)).volumeMm3, 0.0);
    EXPECT_THAT([] { femo::io::Frame::parse("units=furlong"); },
                throwsAbout("frame", "unknown units 'furlong' (mm, cm, dm, m, in)"));
    EXPECT_THAT([] { femo::io::Frame::parse("left=+x,up=+x,anterior=+z"); },
                throwsAbout("frame", "left, anterior and up must be three different axes"));
}

TEST(Mesh, MakeHumanBodyInItsDeclaredFrame) {
    const std::string obj = femo::test::sharedData("body/makehuman-female.obj");
    const std::string lmPath = femo::test::sharedData("body/makehuman-female.landmarks.json");
    if (obj.empty() || lmPath.empty()) GTEST_SKIP() << "../shared/data/body is absent";
    const auto lmDoc = femo::io::readJson(lmPath);
    const auto frame = femo::io::Frame::fromJson(lmDoc["frame"]);
    const auto mesh = femo::io::readMesh(obj, frame);
    const auto m = femo::analyzeMesh(mesh);
    EXPECT_TRUE(m.closed);
    EXPECT_EQ(m.components, 1);
    EXPECT_EQ(m.genus(), 0);
    EXPECT_NEAR(m.bounds.extents()[2], 1590.0, 10.0);  // standing height along +z (superior)
    EXPECT_NEAR(m.volumeMm3 / 1e6, 47.96, 0.05);       // litres, positive: faces wind outward
    const auto lm = femo::io::readLandmarks(lmPath);
    // Femoral heads: left one on +x (LPS), both at the same height, below the L3/L4 disc.
    EXPECT_NEAR(lm.at("femoral_head_left")[0], 94.26, 1e-6);
    EXPECT_NEAR(lm.at("femoral_head_right")[0], -94.26, 1e-6);
    EXPECT_NEAR(lm.at("femoral_head_left")[1], -17.49,
                1e-6);  // +z anterior 0.1749 dm -> y = -17.49 mm
    EXPECT_GT(lm.at("l3_l4_disc")[2], lm.at("femoral_head_left")[2]);
    // Every landmark lies inside the body's bounds.
    for (const auto& [name, p] : lm.points) EXPECT_TRUE(m.bounds.isInside(p)) << name;
    const auto r = runFemo("inspect " + obj + " --frame makehuman --json");
    ASSERT_EQ(r.status, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_TRUE(j["closed"].get<bool>());
    EXPECT_NEAR(j["enclosed_volume_ml"].get<double>(), 47960.0, 50.0);
}

TEST(Mesh, BadMeshesGiveOneLineErrors) {
    ScratchDir dir("badmesh");
    writeText(dir.file("range.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
    writeText(dir.file("nan.obj"), "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
    writeText(dir.file("trunc.ply"),
              "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty "
              "float y\n"
              "property float z\nelement face 1\nproperty list uchar int "
              "vertex_indices\nend_header\n\x01\x02");
    writeText(dir.file("short.stl"),
              "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\n");
    const std::pair<std::string, std::string> cases[] = {
        {"range.obj", "face 0 refers to vertex 3 but there are only 3 vertices"},
        {"nan.obj", "vertex 1 has a NaN or infinite coordinate"},
        {"trunc.ply",
         "PLY: file is truncated (the header promises at least 37 bytes of data, 2 follow it)"},
        {"short.stl", "STL: facet without 3 vertices"},
        {"missing.ply", "no such file"}};
    for (const auto& [name, reason] : cases) {
        const std::string path = dir.file(name);
        const auto r = runFemo("inspect " + path);
        EXPECT_EQ(r.status, 1) << name << r.out;
        EXPECT_EQ(r.err, "femo: error: " + path + ": " + reason + "\n") << r.err;
    }
    EXPECT_THAT([&] { femo::io::readMesh(dir.file("range.obj")); },
                throwsAbout(dir.file("range.obj"), cases[0].second));
    EXPECT_THAT([&] { femo::io::readMesh(dir.file("nan.obj")); },
                throwsAbout(dir.file("nan.obj"), cases[1].second));
    // An open mesh is reported as open, with its boundary edges.
    femo::TriangleMesh open = unitCubeQuadsAsTriangles(1.0);
    open.triangles.pop_back();
    femo::io::writeMesh(dir.file("open.ply"), open);
    const auto r = runFemo("inspect " + dir.file("open.ply") + " --json");
    ASSERT_EQ(r.status, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_FALSE(j["closed"].get<bool>());
    EXPECT_EQ(j["boundary_edges"].get<int>(), 3);
}

TEST(Landmarks, FemoJsonAndSlicerMarkups) {
    ScratchDir dir("lm");
    femo::io::Landmarks lm;
    lm.points["femoral_head_left"] = {80.5, 10.0, -900.0};
    lm.points["cortex_center"] = {1.0, 2.0, 3.0};
    femo::io::writeLandmarks(dir.file("lm.json"), lm);
    const auto back = femo::io::readLandmarks(dir.file("lm.json"));
    EXPECT_EQ(back.points, lm.points);
    writeText(
        dir.file("f.mrk.json"),
        R"({"@schema": "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.0.json#",
                  "markups": [{"type": "Fiducial", "coordinateSystem": "RAS", "coordinateUnits": "mm",
                   "controlPoints": [{"id": "1", "label": "l3_l4_disc", "position": [10.0, -20.0, 30.0]}]}]})");
    const auto slicer = femo::io::readLandmarks(dir.file("f.mrk.json"));
    EXPECT_EQ(slicer.at("l3_l4_disc"), openvdb::Vec3d(-10.0, 20.0, 30.0));  // RAS -> LPS
    EXPECT_THAT([&] { slicer.at("c7"); }, throwsAbout("", "landmark 'c7' is missing"));
    writeText(dir.file("bad.json"), "{\"landmarks\": {\"a\": [1, 2");
    try {
        femo::io::readLandmarks(dir.file("bad.json"));
        FAIL() << "bad JSON accepted";
    } catch (const femo::IoError& e) {
        EXPECT_EQ(e.subject(), Subject::file(dir.file("bad.json")));
        EXPECT_EQ(e.reason().rfind("bad JSON", 0), 0u) << e.reason();
    }
    writeText(dir.file("nonnum.json"), R"({"landmarks": {"a": [1, "x", 3]}})");
    EXPECT_THAT([&] { femo::io::readLandmarks(dir.file("nonnum.json")); },
                throwsAbout<femo::IoError>(dir.file("nonnum.json"),
                                           "landmark 'a': must be an array of 3 finite numbers"));
}

namespace {
/// The label map of obliqueGeometry() and its level set of label 20, "fetal_body".
openvdb::GridPtrVec labelsAndLevelSet() {
    auto labels = boxLabels(obliqueGeometry());
    auto ls = femo::labelLevelSet(*labels, 20, 0.5);
    ls->setName("fetal_body");
    femo::stampTissueMetadata(*ls, 20, femo::TissueTable::builtin().priorityOf(20));
    return {labels, ls};
}
}  // namespace

// OpenVDB's own tool lists what femo wrote (the only part that needs vdb_print).
TEST(Vdb, SeveralGridsWithMetadataListedByVdbPrint) {
    if (std::system("command -v vdb_print >/dev/null 2>&1") != 0)
        GTEST_SKIP() << "vdb_print (OpenVDB's command-line tools) is not on PATH: the listing "
                        "by OpenVDB's own reader is not checked";
    ScratchDir dir("vdb_print");
    femo::io::writeVdb(dir.file("m.vdb"), labelsAndLevelSet());
    const std::string out = dir.file("list.txt");
    ASSERT_EQ(std::system(("vdb_print -l " + dir.file("m.vdb") + " > " + out + " 2>&1").c_str()),
              0);
    const std::string listing = femo::io::readFile(out);
    EXPECT_NE(listing.find("labels"), std::string::npos) << listing;
    EXPECT_NE(listing.find("fetal_body"), std::string::npos) << listing;
    EXPECT_NE(listing.find("femo:tissue_id"), std::string::npos) << listing;
}

// Several grids with their metadata round-trip, the same grids give the same bytes, and a
// truncated or lying .vdb is an error, not a crash (none of it needs vdb_print).
TEST(Vdb, SeveralGridsWithMetadataRoundTripAndBadFilesFail) {
    ScratchDir dir("vdb");
    const femo::ImageGeometry g = obliqueGeometry();
    const openvdb::GridPtrVec written = labelsAndLevelSet();
    const auto labels = openvdb::gridPtrCast<openvdb::Int32Grid>(written[0]);
    const auto ls = written[1];
    femo::io::writeVdb(dir.file("m.vdb"), {labels, ls});
    femo::io::writeVdb(dir.file("m2.vdb"), {labels, ls});
    EXPECT_EQ(femo::io::readFile(dir.file("m.vdb")),
              femo::io::readFile(dir.file("m2.vdb")));  // same bytes
    femo::io::writeVdb(dir.file("m3.vdb"), {labels});
    EXPECT_NE(femo::io::readFile(dir.file("m.vdb")).substr(21, 36),
              femo::io::readFile(dir.file("m3.vdb")).substr(21, 36));
    const auto grids = femo::io::readVdb(dir.file("m.vdb"));
    ASSERT_EQ(grids.size(), 2u);
    auto backLs = femo::io::findGrid<openvdb::FloatGrid>(grids, "fetal_body");
    ASSERT_TRUE(backLs);
    EXPECT_EQ(femo::tissueIdOf(*backLs), 20);
    EXPECT_EQ(backLs->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_EQ(backLs->metaValue<std::string>("units"), "mm");
    auto backLabels = femo::io::findGrid<openvdb::Int32Grid>(grids, "labels");
    ASSERT_TRUE(backLabels);
    expectSameLabels(*labels, *backLabels, g);
    // Truncated .vdb is an error, not a crash.
    const std::string bytes = femo::io::readFile(dir.file("m.vdb"));
    writeText(dir.file("t.vdb"), bytes.substr(0, bytes.size() / 3));
    const auto r = runFemo("inspect " + dir.file("t.vdb"));
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(
        r.err.rfind("femo: error: " + dir.file("t.vdb") + ": unreadable VDB (truncated?): ", 0), 0u)
        << r.err;
    // Lengths OpenVDB would allocate before reading are checked against the file first: a
    // metadata string claiming 2 GB, a fixed-size value stating the wrong size, an old format.
    const auto patched = [&](std::size_t at, std::uint32_t value, const std::string& name) {
        std::string b = bytes;
        std::memcpy(b.data() + at, &value, 4);
        writeText(dir.file(name), b);
        return dir.file(name);
    };
    const std::size_t creator = bytes.find("creator");  // the file's metadata: its first entry
    ASSERT_NE(creator, std::string::npos);
    const std::size_t creatorLength = creator + 7 + 4 + 6;  // name, type length, "string"
    const std::string huge = patched(creatorLength, 0x7fffffffu, "huge.vdb");
    EXPECT_THAT([&] { femo::io::readVdb(huge); },
                throwsAbout<femo::IoError>(huge,
                                           "unreadable VDB: the file's metadata 'creator' claims "
                                           "2147483647, more than the file's remaining"));
    const std::size_t bboxType = bytes.find("vec3i");
    ASSERT_NE(bboxType, std::string::npos);
    const std::string wrongSize = patched(bboxType + 5, 16, "size.vdb");
    EXPECT_THAT(
        [&] { femo::io::readVdb(wrongSize); },
        throwsAbout<femo::IoError>(wrongSize, "of type vec3i states 16 bytes, its type holds 12"));
    const std::string old = patched(8, 213, "old.vdb");
    EXPECT_THAT([&] { femo::io::readVdb(old); },
                throwsAbout<femo::IoError>(old, "VDB file format version 213 (femo reads 222-224"));
}

/// Grids of every value type femo's .vdb walk knows, with voxels, leaf-level and upper-level
/// tiles, written by OpenVDB itself under each compression (femo's writer uses one).
static openvdb::GridPtrVec everyTreeType() {
    const openvdb::CoordBBox box(openvdb::Coord(-5, 0, 3), openvdb::Coord(40, 9, 200));
    const openvdb::CoordBBox tile(openvdb::Coord(256), openvdb::Coord(511));  // a 16^3 node
    openvdb::GridPtrVec grids;
    const auto filled = [&](auto grid, auto value, auto other, const std::string& name) {
        grid->tree().fill(box, value, true);
        grid->tree().fill(tile, other, true);
        grid->tree().setValueOff(openvdb::Coord(1, 2, 3), other);  // a leaf with an inactive voxel
        grid->setName(name);
        grids.push_back(grid);
    };
    filled(openvdb::FloatGrid::create(-3.0f), 1.5f, -2.25f, "float");
    filled(openvdb::DoubleGrid::create(), 2.5, 7.0, "double");
    filled(openvdb::Int32Grid::create(), 7, -9, "int32");
    filled(openvdb::Int64Grid::create(), std::int64_t(1) << 40, std::int64_t(-3), "int64");
    filled(openvdb::Vec3SGrid::create(), openvdb::Vec3s(1, 2, 3), openvdb::Vec3s(-1), "vec3s");
    filled(openvdb::Vec3DGrid::create(), openvdb::Vec3d(4, 5, 6), openvdb::Vec3d(0.5), "vec3d");
    filled(openvdb::Vec3IGrid::create(), openvdb::Vec3i(1, -2, 3), openvdb::Vec3i(9), "vec3i");
    filled(openvdb::BoolGrid::create(), true, false, "bool");
    filled(openvdb::MaskGrid::create(), true, true, "mask");
    auto half = openvdb::FloatGrid::create(1.0f);
    half->tree().fill(box, 0.5f, true);
    half->setSaveFloatAsHalf(true);
    half->setName("half");
    grids.push_back(half);
    auto frustum = openvdb::FloatGrid::create();
    frustum->setTransform(openvdb::math::Transform::createFrustumTransform(
        openvdb::BBoxd(openvdb::Vec3d(0), openvdb::Vec3d(10)), 0.5, 2.0, 1.0));
    frustum->tree().setValue(openvdb::Coord(1, 1, 1), 3.0f);
    frustum->setName("frustum");
    grids.push_back(frustum);
    return grids;
}

TEST(Vdb, EveryValueTypeAndCompressionPassesTheLayoutWalk) {
    // The walk before OpenVDB reads follows the tree node by node: a valid file of any layout
    // must pass it and read back as written.
    ScratchDir dir("vdbtypes");
    const openvdb::GridPtrVec grids = everyTreeType();
    const std::pair<std::uint32_t, const char*> compressions[] = {
        {openvdb::io::COMPRESS_NONE, "none"},
        {openvdb::io::COMPRESS_ACTIVE_MASK, "mask"},
        {openvdb::io::COMPRESS_ZIP | openvdb::io::COMPRESS_ACTIVE_MASK, "zip"},
        {openvdb::io::COMPRESS_BLOSC | openvdb::io::COMPRESS_ACTIVE_MASK, "blosc"},
        {openvdb::io::COMPRESS_BLOSC, "blosc-all"}};
    for (const auto& [flags, name] : compressions) {
        // A file with grid offsets (io::File) and a streamed one (io::Stream: each grid after
        // its descriptor, no offsets), which OpenVDB reads in sequence.
        const std::string path = dir.file(std::string(name) + ".vdb");
        const std::string streamed = dir.file(std::string(name) + "-streamed.vdb");
        openvdb::io::File file(path);
        file.setCompression(flags);
        file.write(grids);
        file.close();
        {
            std::ofstream out(streamed, std::ios::binary);
            openvdb::io::Stream stream(out);
            stream.setCompression(flags);
            stream.write(grids);
        }
        EXPECT_EQ(femo::io::readVdb(streamed).size(), grids.size()) << name;
        const openvdb::GridPtrVec back = femo::io::readVdb(path);
        ASSERT_EQ(back.size(), grids.size()) << name;
        for (const auto& grid : grids) {  // OpenVDB returns them in its own order
            const auto it = std::find_if(back.begin(), back.end(), [&](const auto& b) {
                return b->getName() == grid->getName();
            });
            ASSERT_NE(it, back.end()) << name << " " << grid->getName();
            EXPECT_EQ((*it)->activeVoxelCount(), grid->activeVoxelCount())
                << name << " " << grid->getName();
        }
        const auto f = femo::io::findGrid<openvdb::FloatGrid>(back, "float");
        ASSERT_TRUE(f);
        EXPECT_EQ(f->tree().getValue(openvdb::Coord(40, 9, 200)), 1.5f) << name;
        EXPECT_EQ(f->tree().getValue(openvdb::Coord(300)), -2.25f) << name;
        EXPECT_EQ(femo::io::findGrid<openvdb::FloatGrid>(back, "half")
                      ->tree()
                      .getValue(openvdb::Coord(0, 0, 3)),
                  0.5f)
            << name;
    }
}

TEST(Vdb, CorruptChunkLengthIsRefusedBeforeOpenVdbReadsIt) {
    // OpenVDB 10's bloscFromStream and unzipFromStream read an uncompressed chunk's stated
    // length into the node's buffer before they compare it with the buffer's size: a heap
    // overflow (found by fuzz_vdb). The walk checks every chunk's length first.
    ScratchDir dir("vdbchunk");
    auto grid = openvdb::FloatGrid::create(-3.0f);
    grid->tree().fill(openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(20)), 1.0f, true);
    grid->setName("g");
    for (const std::uint32_t flags : {openvdb::io::COMPRESS_BLOSC, openvdb::io::COMPRESS_ZIP}) {
        const std::string path = dir.file("g.vdb");
        openvdb::io::File file(path);
        file.setCompression(flags);
        file.write({grid});
        file.close();
        std::string bytes = femo::io::readFile(path);
        // The first chunk: the root child's node-5 values, after the transform (the default
        // UniformScaleMap, 120 bytes), the tree's buffer count, background, tile and child
        // counts, the child's origin, its two 4096-byte masks and the metadata byte.
        const std::size_t map = bytes.find("UniformScaleMap");
        ASSERT_NE(map, std::string::npos);
        const std::size_t at = map + 15 + 120 + 16 + 12 + 2 * 4096 + 1;
        ASSERT_LT(at + 8, bytes.size());
        const std::int64_t tooMany = -std::int64_t(4 * 32768 + 4096);
        std::memcpy(bytes.data() + at, &tooMany, 8);
        const std::string bad = dir.file("bad.vdb");
        writeText(bad, bytes);
        EXPECT_THAT([&] { femo::io::readVdb(bad); },
                    throwsAbout<femo::IoError>(bad, "an uncompressed chunk of 135168 bytes"))
            << flags;
    }
}

TEST(LevelSet, LabelLevelSetMatchesVoxelBoxes) {
    // The level set of a label is the signed distance to the union of its voxel boxes: its
    // volume is the voxel count times the voxel volume, its zero crossing at the box faces.
    const femo::ImageGeometry g = obliqueGeometry();
    auto labels = boxLabels(g);
    auto ls = femo::labelLevelSet(*labels, 20, 0.25);
    EXPECT_EQ(ls->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_NEAR(ls->voxelSize()[0], 0.25, 1e-12);
    const double truth = 10 * 10 * 4 * 4.0;  // voxels x 4 mm^3
    EXPECT_NEAR(femo::levelSetVolume(*ls), truth, 0.02 * truth);
    // Centre of the box is 5 mm from the nearest (x or y) face: inside, distance ~ -5 mm (band
    // is 3 voxels wide, so the centre just reads -background).
    const openvdb::FloatGrid::ConstAccessor acc = ls->getConstAccessor();  // outlives s
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> s(
        acc, ls->transform());
    const openvdb::Vec3d faceCentre =
        g.indexToWorld(openvdb::Vec3d(9.5, 12.5, 4.5));  // on the i = 9.5 face
    EXPECT_NEAR(s.wsSample(faceCentre), 0.0, 0.2);
    EXPECT_LT(s.wsSample(g.indexToWorld(openvdb::Vec3d(15, 12.5, 4.5))), 0.0);
    EXPECT_GT(s.wsSample(g.indexToWorld(openvdb::Vec3d(8, 12.5, 4.5))), 0.0);
    EXPECT_THAT([&] { femo::labelLevelSet(*labels, 77); }, throwsAbout("", "label 77 is absent"));
    // All labels at once: named after their tissues, stamped with id and priority.
    const auto all = femo::tissueLevelSets(*labels, femo::TissueTable::builtin(), 1.0);
    ASSERT_EQ(all.size(), 3u);
    EXPECT_EQ(all[0]->getName(), "amniotic_fluid");
    EXPECT_EQ(femo::tissueIdOf(*all[1]), 20);
    EXPECT_EQ(all[1]->metaValue<openvdb::Int32>(femo::meta::kPriority),
              femo::TissueTable::builtin().priorityOf(20));
    EXPECT_EQ(all[2]->getName(), "label_300");
    // Its mesh is closed and has the box's volume.
    const auto m = femo::analyzeMesh(femo::meshFromLevelSet(*ls));
    EXPECT_TRUE(m.closed);
    EXPECT_NEAR(m.volumeMm3, truth, 0.02 * truth);
}

TEST(Slice, LabelPngColoursAndLevelSetExrValues) {
    ScratchDir dir("slice");
    femo::ImageGeometry g;
    g.size = openvdb::Coord(40, 30, 10);
    g.spacing = openvdb::Vec3d(1, 1, 4);
    auto labels = boxLabels(g);
    femo::io::writeLabelImage(dir.file("l.nrrd"), *labels, g);
    // Axial plane through slice k = 5 (z = 20 mm): pixel (col i, row j) is voxel (i, j).
    auto r =
        runFemo("slice " + dir.file("l.nrrd") + " --axis axial --at 20 --out " + dir.file("a.png"));
    ASSERT_EQ(r.status, 0) << r.err;
    int w = 0, h = 0;
    const auto rgb = femo::io::readPng(dir.file("a.png"), w, h);
    EXPECT_EQ(w, 40);
    EXPECT_EQ(h, 30);
    const auto& t = femo::TissueTable::builtin();
    auto pixel = [&](int x, int y) {
        return std::array<std::uint8_t, 3>{rgb[3 * (y * w + x)], rgb[3 * (y * w + x) + 1],
                                           rgb[3 * (y * w + x) + 2]};
    };
    EXPECT_EQ(pixel(15, 12), t.colorOf(20));
    EXPECT_EQ(pixel(7, 6), t.colorOf(12));
    EXPECT_EQ(pixel(1, 1), (std::array<std::uint8_t, 3>{0, 0, 0}));
    // A level set as EXR keeps signed distances: an off-centre sphere, radius 8 about (2, 0, 3),
    // read back against the analytic distance |p - c| - 8 at each pixel's centre. The picture
    // spans the active voxels (0.5 mm pixels): columns run along +x (the patient's left) from
    // the minimum, rows down from the top (+z).
    const openvdb::Vec3d centre(2.0, 0.0, 3.0);
    auto ball = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        8.f, openvdb::Vec3f(centre), 0.5f, 4.f);
    ball->setName("ball");
    femo::io::writeVdb(dir.file("b.vdb"), {ball});
    r = runFemo("slice " + dir.file("b.vdb") + " --axis coronal --at 0 --out " + dir.file("b.exr"));
    ASSERT_EQ(r.status, 0) << r.err;
    const auto values = femo::io::readExr(dir.file("b.exr"), w, h);
    const openvdb::CoordBBox active = ball->evalActiveVoxelBoundingBox();
    const double xMin = (active.min().x() - 0.5) * 0.5, zMax = (active.max().z() + 0.5) * 0.5;
    ASSERT_EQ(w, active.dim().x());
    ASSERT_EQ(h, active.dim().z());
    int checked = 0;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const openvdb::Vec3d p(xMin + (x + 0.5) * 0.5, 0.0, zMax - (y + 0.5) * 0.5);
            const double d = (p - centre).length() - 8.0;
            if (std::abs(d) > 1.5) continue;  // well inside the 2 mm band
            ++checked;
            ASSERT_NEAR(values[y * w + x], d, 0.02) << "pixel " << x << ", " << y;
        }
    EXPECT_GT(checked, 100);
    auto sphere = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        10.f, openvdb::Vec3f(0.f), 0.5f, 4.f);
    sphere->setName("ball");
    femo::io::writeVdb(dir.file("s.vdb"), {sphere});
    const auto s = femo::io::sliceGrid(*sphere, femo::io::SliceAxis::Coronal, 0.0, t);
    // The plane outside the grid: an error, no output.
    r = runFemo("slice " + dir.file("s.vdb") + " --axis axial --at 500 --out " + dir.file("x.png"));
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(r.err, "femo: error: " + dir.file("s.vdb") +
                         ": plane z (superior) = 500 mm misses the grid (-11.75 to 11.75 mm)\n");
    EXPECT_FALSE(fs::exists(dir.file("x.png")));
    // A picture of another type is bad usage, refused before the slice is made.
    r = runFemo("slice " + dir.file("s.vdb") + " --out " + dir.file("x.jpg"));
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.err, "femo: error: " + dir.file("x.jpg") + ": must end in .png or .exr\n");
    EXPECT_THAT([&] { femo::io::writeSlice(dir.file("x.jpg"), s); },
                throwsAbout(dir.file("x.jpg"), "must end in .png or .exr"));
    EXPECT_THAT([] { femo::io::parseSliceAxis("oblique"); },
                throwsAbout("axis", "must be coronal, sagittal or axial, not 'oblique'"));
    EXPECT_FALSE(fs::exists(dir.file("x.jpg")));
}

TEST(Cli, BadUsageExitsTwoWithUsageLine) {
    auto r = runFemo("slice");
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.err.rfind("femo: error: FILE is required\nusage: femo slice", 0), 0u) << r.err;
    r = runFemo("inspect");
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.err.rfind("femo: error: FILE is required\nusage: femo inspect", 0), 0u) << r.err;
    r = runFemo("nosuchcommand");
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.err.rfind("femo: error: nosuchcommand: unknown command (commands: inspect, ", 0),
              0u)
        << r.err;
    // With --help too, and after a global flag's value: the word is named, not the help shown.
    for (const char* args :
         {"nosuchcommand --help", "--threads 2 nosuchcommand", "-q nosuchcommand -h"}) {
        r = runFemo(args);
        EXPECT_EQ(r.status, 2) << args;
        EXPECT_EQ(r.out, "") << args;
        EXPECT_EQ(
            r.err.rfind("femo: error: nosuchcommand: unknown command (commands: inspect, ", 0), 0u)
            << args << ": " << r.err;
    }
    r = runFemo("inspect --help");  // a known command's help is still help
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("inspect"), std::string::npos) << r.out;
    r = runFemo("");
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.err.rfind("femo: error: A subcommand is required\nusage: femo ", 0), 0u) << r.err;
    r = runFemo("slice x.nii --axis diagonal --out v.png");
    EXPECT_EQ(r.status, 2);
    EXPECT_EQ(r.err.rfind("femo: error: --axis: diagonal not in {coronal,sagittal,axial}\n", 0), 0u)
        << r.err;
}

// Every "direction" femo writes lists the image axes: entry k is the world (LPS) direction of
// index axis k, the step from voxel 0 to voxel e_k over its spacing (docs/design.md, File
// conventions). The oblique geometry's matrix is not symmetric, so rows would differ.
TEST(FileConventions, DirectionListsTheImageAxes) {
    ScratchDir dir("direction");
    const femo::ImageGeometry g = obliqueGeometry();
    ASSERT_GT(std::abs(g.direction(0, 1) - g.direction(1, 0)), 0.1);
    const auto xform = femo::makeTransform(g);
    std::vector<openvdb::Vec3d> axes;
    for (int k = 0; k < 3; ++k) {
        openvdb::Vec3d step(0.0);
        step[k] = 1.0;
        axes.push_back((xform->indexToWorld(step) - xform->indexToWorld(openvdb::Vec3d(0.0))) /
                       g.spacing[k]);
    }
    auto expectAxes = [&](const nlohmann::json& d, const std::string& what) {
        ASSERT_EQ(d.size(), 3u) << what;
        for (int k = 0; k < 3; ++k)
            for (int c = 0; c < 3; ++c)
                EXPECT_NEAR(d[k][c].get<double>(), axes[k][c], 1e-6) << what << " axis " << k;
    };
    femo::io::writeLabelImage(dir.file("l.nii.gz"), *boxLabels(g), g);
    femo::io::writeVdb(dir.file("l.vdb"), {boxLabels(g)});
    const auto image = runFemo("inspect " + dir.file("l.nii.gz") + " --json");
    ASSERT_EQ(image.status, 0) << image.err;
    expectAxes(nlohmann::json::parse(image.out)["direction"], "inspect image");
    const auto vdb = runFemo("inspect " + dir.file("l.vdb") + " --json");
    ASSERT_EQ(vdb.status, 0) << vdb.err;
    expectAxes(nlohmann::json::parse(vdb.out)["grids"][0]["transform"]["direction"], "inspect vdb");
    expectAxes(femo::phantom::detail::geometryJson(g)["direction"], "phantom.json");
    expectAxes(femo::io::detail::geometryJson(g)["direction_columns"], "export report");
}

TEST(Cli, InspectVdbJsonHasGridsAndLabelVolumes) {
    ScratchDir dir("inspect");
    const femo::ImageGeometry g = obliqueGeometry();
    femo::io::writeVdb(dir.file("l.vdb"), {boxLabels(g)});
    const auto r = runFemo("inspect " + dir.file("l.vdb") + " --json");
    ASSERT_EQ(r.status, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    ASSERT_EQ(j["grids"].size(), 1u);
    const auto& grid = j["grids"][0];
    EXPECT_EQ(grid["name"], "labels");
    EXPECT_EQ(grid["type"], "int32");
    EXPECT_NEAR(grid["voxel_size"][2].get<double>(), 4.0, 1e-9);
    double fetal = 0;
    for (const auto& l : grid["labels"])
        if (l["label"] == 20) fetal = l["volume_ml"];
    EXPECT_NEAR(fetal, 400 * 4.0 / 1000.0, 1e-9);
    EXPECT_EQ(grid["metadata"]["units"], "mm");
    const auto text = runFemo("inspect " + dir.file("l.vdb"));
    EXPECT_NE(text.out.find("fetal_body"), std::string::npos);
}
