// `femo mesh` end to end on a small analytic label map written as NIfTI: the report of
// docs/design.md, closed meshes, named and stamped level sets, label ranges, and bad input.
#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>

#include "libfemo/core/mesh.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "tests/test_support.h"
#include "tests/test_surface_shapes.h"

using namespace femo;
using openvdb::Vec3d;
namespace fs = std::filesystem;

namespace {
/// Fetal body (20, a ball of 14 mm) holding a brain (21, 6 mm), and a 2-voxel label 27 apart,
/// on a 1 x 1 x 3 mm oblique grid.
std::string writeMap(const test::ScratchDir& dir) {
    const auto body = test::sphere(Vec3d(0), 14.0);
    ImageGeometry g;
    auto labels =
        test::labelMapOf(body, Vec3d(1, 1, 3), test::rotation(Vec3d(1, 2, 0), 20.0), 20, 8.0, &g);
    const auto brain = test::sphere(Vec3d(3, 0, 2), 6.0);
    for (auto it = labels->beginValueOn(); it; ++it)
        if (brain.sdf(labels->transform().indexToWorld(it.getCoord())) < 0) it.setValue(21);
    labels->tree().setValue(openvdb::Coord(1, 1, 1), 27);
    labels->tree().setValue(openvdb::Coord(2, 1, 1), 27);
    const std::string path = dir.file("labels.nii.gz");
    io::writeLabelImage(path, *labels, g);
    return path;
}

int errorLines(const std::string& err) {
    std::istringstream ss(err);
    std::string line;
    int n = 0;
    while (std::getline(ss, line)) n += line.rfind("femo: error:", 0) == 0 ? 1 : 0;
    return n;
}
}  // namespace

TEST(MeshCli, ReportMeshesAndLevelSets) {
    test::ScratchDir dir("mesh_cli");
    const std::string in = writeMap(dir), out = dir.file("m");
    // 20-26: 22-26 are absent and skipped with a note; 27 is not asked for.
    const auto run = test::runFemo("mesh " + in + " --labels 20-26 -k 50 --out " + out);
    ASSERT_EQ(run.status, 0) << run.err;
    const auto report = io::readJson(out + "/report.json");
    ASSERT_EQ(report["surfaces"].size(), 2u);
    for (const auto& s : report["surfaces"]) {
        for (const char* key :
             {"label", "tissue", "mesh", "vertices", "faces", "watertight", "volume_ml", "seconds"})
            EXPECT_TRUE(s.contains(key)) << key;
        EXPECT_TRUE(s["watertight"].get<bool>());
        EXPECT_EQ(s["components"].get<int>(), 1);
        const TriangleMesh mesh = io::readMesh(out + "/" + s["mesh"].get<std::string>());
        const MeshReport mr = analyzeMesh(mesh);
        EXPECT_TRUE(mr.closed);
        EXPECT_EQ(mr.faces, s["faces"].get<std::size_t>());
        EXPECT_NEAR(mr.volumeMm3 / 1000.0, s["volume_ml"].get<double>(), 1e-6);
        EXPECT_NEAR(s["volume_ml"].get<double>(), s["label_volume_ml"].get<double>(),
                    0.05 * s["label_volume_ml"].get<double>());
    }
    // The body's surface encloses the brain (nesting rule): the whole ball's volume.
    EXPECT_EQ(report["surfaces"][0]["tissue"], "fetal_body");
    EXPECT_NEAR(report["surfaces"][0]["volume_ml"].get<double>(),
                4.0 / 3.0 * M_PI * 14.0 * 14.0 * 14.0 / 1000.0, 0.04 * 11.5);
    EXPECT_EQ(report["surfaces"][1]["nested_in"].get<int>(), 20);
    EXPECT_TRUE(report["surfaces"][1]["clamped_by_parent"].get<bool>());  // on by default
    std::size_t rangeSkips = 0;
    for (const auto& s : report["skipped"])
        rangeSkips += s["reason"].get<std::string>().find("range") != std::string::npos;
    EXPECT_EQ(rangeSkips, 5u);
    const auto grids = io::readVdb(out + "/surfaces.vdb");
    ASSERT_EQ(grids.size(), 2u);
    for (const char* name : {"fetal_body", "fetal_brain"}) {
        auto g = io::findGrid<openvdb::FloatGrid>(grids, name);
        ASSERT_TRUE(g) << name;
        EXPECT_EQ(g->getGridClass(), openvdb::GRID_LEVEL_SET);
        EXPECT_EQ(tissueIdOf(*g), std::string(name) == "fetal_body" ? 20 : 21);
        EXPECT_NEAR(g->voxelSize()[0], 0.5, 1e-9);
    }
}

TEST(MeshCli, BadInputIsOneErrorLineAndNoOutput) {
    test::ScratchDir dir("mesh_cli_bad");
    const std::string in = writeMap(dir);
    struct Case {
        std::string args;
        int status;          // 1: unusable input or option value, 2: bad usage
        std::string reason;  // expected in the error line
    };
    const Case cases[] = {
        {"--labels 33", 1, "label 33 is absent"},                 // explicitly listed absent label
        {"--labels 20,33", 1, "label 33 is absent"},              // one of several
        {"--labels 27", 1, "fewer than k + 1 = 81"},              // 2 voxels: fewer than k + 1
        {"--labels 21 -k 900", 1, "fewer than k + 1 = 901"},      // k larger than the samples
        {"--labels 40-48", 1, "no label of '40-48' is present"},  // a range with nothing present
        {"--labels 20,x", 2, "--labels: bad label list '20,x' (e.g. 20,21 or 20-28)"},
        {"--method bogus", 2, "--method: unknown method 'bogus' (pss, hermite, poisson, naive)"},
    };
    int n = 0;
    for (const auto& c : cases) {
        const std::string out = dir.file("out" + std::to_string(n++));
        const auto run = test::runFemo("mesh " + in + " " + c.args + " --out " + out);
        EXPECT_EQ(run.status, c.status) << c.args << ": " << run.err;
        EXPECT_EQ(errorLines(run.err), 1) << c.args << ": " << run.err;
        EXPECT_NE(run.err.find(c.reason), std::string::npos) << c.args << ": " << run.err;
        EXPECT_FALSE(fs::exists(out)) << c.args;
    }
}

TEST(MeshCli, BadOptionValueIsReportedUnderItsFlag) {
    // The library names the ReconstructOptions field; the error line names the flag typed.
    test::ScratchDir dir("mesh_cli_flags");
    const std::string in = writeMap(dir);
    const std::pair<std::string, std::string> cases[] = {
        {"--voxel 0", "femo: error: --voxel: must be positive\n"},
        {"-k 2", "femo: error: -k: must lie in 3-1000 (the method uses 50-120)\n"},
        {"-k 1001", "femo: error: -k: must lie in 3-1000 (the method uses 50-120)\n"},
        {"--support=-1", "femo: error: --support: must not be negative\n"},
        {"--hermite 2", "femo: error: --hermite: must lie in [0, 1]\n"},
        {"--method poisson --hermite=-0.5", "femo: error: --hermite: must lie in [0, 1]\n"},
    };
    int n = 0;
    for (const auto& [args, line] : cases) {
        const std::string out = dir.file("out" + std::to_string(n++));
        const auto run = test::runFemo("mesh " + in + " " + args + " --out " + out);
        EXPECT_EQ(run.status, 1) << args << ": " << run.err;
        EXPECT_EQ(run.err, line) << args;
        EXPECT_FALSE(fs::exists(out)) << args;
    }
}
