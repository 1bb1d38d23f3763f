// Tests of the parametric body and of user body meshes.
#include <gtest/gtest.h>

#include <filesystem>

#include "libfemo/body/body_mesh.h"
#include "libfemo/body/parametric_body.h"
#include "libfemo/core/error.h"
#include "libfemo/core/mesh.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "tests/test_support.h"

using namespace femo;

namespace {

TriangleMesh cube(double h) {
    TriangleMesh m;
    for (int i = 0; i < 8; ++i) {
        m.points.emplace_back((i & 1) ? h : -h, (i & 2) ? h : -h, (i & 4) ? h : -h);
    }
    const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                          {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
    for (auto& t : f) m.triangles.emplace_back(t[0], t[1], t[2]);
    return m;
}

}  // namespace

TEST(BodyMesh, WindingNumberAndChecks) {
    TriangleMesh c = cube(10);
    ASSERT_GT(enclosedVolume(c), 0.0);
    EXPECT_NEAR(body::windingNumber(c, openvdb::Vec3d(1, 2, 3)), 1.0, 1e-9);
    EXPECT_NEAR(body::windingNumber(c, openvdb::Vec3d(30, 2, 3)), 0.0, 1e-9);
    io::Landmarks lm;
    lm.points["femoral_head_left"] = openvdb::Vec3d(1, 0, 0);
    lm.points["femoral_head_right"] = openvdb::Vec3d(-1, 0, 0);
    lm.points["l3_l4_disc"] = openvdb::Vec3d(0, 0, 5);
    EXPECT_NO_THROW(body::checkBody(c, lm, Subject::object("cube")));
    lm.points["l3_l4_disc"] = openvdb::Vec3d(0, 0, 15);
    EXPECT_THROW(body::checkBody(c, lm, Subject::object("cube")), InvalidInput);
    lm.points["l3_l4_disc"] = openvdb::Vec3d(0, 0, 5);
    TriangleMesh flipped = c;
    flipOrientation(flipped);
    EXPECT_THROW(body::checkBody(flipped, lm, Subject::object("cube")), TopologyError);
    TriangleMesh open = c;
    open.triangles.pop_back();
    EXPECT_THROW(body::checkBody(open, lm, Subject::object("cube")), TopologyError);
}

TEST(ParametricBody, ClosedRequestedHeightSeparatedLimbs) {
    for (double h : {1670.0, 1550.0}) {
        body::BodyOptions o;
        o.heightMm = h;
        o.voxelMm = 4.0;
        o.legGapMm = 20.0;
        const auto b = body::buildParametricBody(o);
        const MeshReport r = analyzeMesh(b.mesh);
        EXPECT_TRUE(r.closed);
        EXPECT_EQ(r.components, 1);
        EXPECT_EQ(r.genus(), 0);
        const double height = r.bounds.max()[2] - r.bounds.min()[2];
        EXPECT_NEAR(height, h, 0.01 * h);
        EXPECT_NEAR(r.bounds.min()[2], 0.0, 1e-3);
        EXPECT_NO_THROW(body::checkBody(b.mesh, b.landmarks, Subject::object("body")));
        // plausible adult volume (50-90 L) and girths near the requested ones
        EXPECT_GT(r.volumeMm3 / 1e6, 40.0);
        EXPECT_LT(r.volumeMm3 / 1e6, 95.0);
        const auto m = body::measureBody(b.mesh, r);
        // the girths tape-measured on the mesh match the request within 2%
        EXPECT_NEAR(m["girths"]["chest_mm"].get<double>(), o.chestGirthMm, 0.02 * o.chestGirthMm);
        EXPECT_NEAR(m["girths"]["waist_mm"].get<double>(), o.waistGirthMm, 0.02 * o.waistGirthMm);
        EXPECT_NEAR(m["girths"]["hip_mm"].get<double>(), o.hipGirthMm, 0.02 * o.hipGirthMm);
        EXPECT_NEAR(m["girths"]["thigh_left_mm"].get<double>(), o.thighGirthMm,
                    0.02 * o.thighGirthMm);
        // axilla at ~0.75 H (below it the arm's section is its own component); the chest
        // girth at 0.72 H within 2% also shows the arms are not in the chest section
        EXPECT_GT(b.axillaHeightMm, 0.74 * h);
        EXPECT_LT(b.axillaHeightMm, 0.80 * h);
        // legs separated: the point between the knees is outside, and so are the gaps
        // between the arms and the trunk at waist height
        const double zk = 0.30 * h;
        EXPECT_LT(body::windingNumber(b.mesh, openvdb::Vec3d(0, 10, zk)), 0.5);
        EXPECT_GT(body::windingNumber(b.mesh, openvdb::Vec3d(95, 10, zk)), 0.5);
        const double zw = 0.62 * h;
        const double waistHalf = 0.5 * o.waistGirthMm / M_PI;
        EXPECT_LT(body::windingNumber(b.mesh, openvdb::Vec3d(waistHalf + 25, 0, zw)), 0.5);
        // landmarks: femoral heads below the L3/L4 disc, symmetric
        const auto& fl = b.landmarks.at("femoral_head_left");
        const auto& fr = b.landmarks.at("femoral_head_right");
        EXPECT_NEAR(fl[0], -fr[0], 1e-9);
        EXPECT_LT(fl[2], b.landmarks.at("l3_l4_disc")[2]);
    }
}

TEST(BodyCli, ParametricAndMakeHuman) {
    test::ScratchDir dir("body_cli");
    auto r = test::runFemo(" body --height 160 --voxel 4 --out " + dir.file("p"));
    ASSERT_EQ(r.status, 0) << r.err;
    for (const char* f : {"body.ply", "landmarks.json", "body.vdb", "body.json"}) {
        EXPECT_TRUE(std::filesystem::exists(dir.file("p") + "/" + f)) << f;
    }
    const auto rep = io::readJson(dir.file("p") + "/body.json");
    EXPECT_NEAR(rep["height_mm"].get<double>(), 1600.0, 16.0);
    EXPECT_TRUE(rep["mesh"]["closed"].get<bool>());
    const TriangleMesh back = io::readMesh(dir.file("p") + "/body.ply");
    EXPECT_TRUE(analyzeMesh(back).closed);

    const std::string obj = test::sharedData("body/makehuman-female.obj");
    const std::string lm = test::sharedData("body/makehuman-female.landmarks.json");
    if (obj.empty() || lm.empty())
        GTEST_SKIP() << "../shared/data/body/makehuman-female.{obj,landmarks.json} absent: the "
                        "--from part is not run";
    auto m = test::runFemo(" body --from " + obj + " --frame makehuman --landmarks " + lm +
                           " --out " + dir.file("mh"));
    ASSERT_EQ(m.status, 0) << m.err;
    const auto mr = io::readJson(dir.file("mh") + "/body.json");
    EXPECT_NEAR(mr["height_mm"].get<double>(), 1590.0, 5.0);
    EXPECT_NEAR(mr["volume_l"].get<double>(), 47.96, 0.1);
    const auto l = io::readLandmarks(dir.file("mh") + "/landmarks.json");
    EXPECT_NEAR(l.at("femoral_head_left")[0], 94.26, 0.01);  // dm -> mm, +x left kept
}

TEST(BodyCli, BadMeshesWriteNothing) {
    test::ScratchDir dir("body_bad");
    TriangleMesh c = cube(100);
    const std::string lmPath = dir.file("lm.json");
    io::Landmarks lm;
    lm.points["femoral_head_left"] = openvdb::Vec3d(10, 0, 0);
    lm.points["femoral_head_right"] = openvdb::Vec3d(-10, 0, 0);
    lm.points["l3_l4_disc"] = openvdb::Vec3d(0, 0, 50);
    io::writeLandmarks(lmPath, lm);
    TriangleMesh open = c;
    open.triangles.pop_back();
    io::writeMesh(dir.file("open.ply"), open);
    TriangleMesh inside = c;
    flipOrientation(inside);
    io::writeMesh(dir.file("inside.ply"), inside);
    io::writeMesh(dir.file("cube.ply"), c);
    io::Landmarks far = lm;
    far.points["l3_l4_disc"] = openvdb::Vec3d(0, 0, 500);
    io::writeLandmarks(dir.file("far.json"), far);
    struct Case {
        std::string mesh, lms, reason;
    };
    for (const Case& k :
         {Case{"open.ply", "lm.json", "mesh is open (3 boundary edges)"},
          Case{"inside.ply", "lm.json", "mesh is inside-out (faces wind inward)"},
          Case{"cube.ply", "far.json", "landmark l3_l4_disc lies outside the body"}}) {
        const std::string out = dir.file("out_" + k.mesh);
        auto r = test::runFemo(" body --from " + dir.file(k.mesh) + " --landmarks " +
                               dir.file(k.lms) + " --out " + out);
        EXPECT_EQ(r.status, 1) << k.mesh << " " << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        // the line names the mesh and says what is wrong with it
        EXPECT_NE(r.err.find(dir.file(k.mesh)), std::string::npos) << r.err;
        EXPECT_NE(r.err.find(k.reason), std::string::npos) << r.err;
        EXPECT_FALSE(std::filesystem::exists(out));
    }
    auto ok = test::runFemo(" body --from " + dir.file("cube.ply") + " --landmarks " + lmPath +
                            " --out " + dir.file("ok"));
    EXPECT_EQ(ok.status, 0) << ok.err;
}

TEST(BodyCli, OutOfRangeMeasuresNameTheFlag) {
    // the library names the BodyOptions field; the command reports it under the flag typed
    test::ScratchDir dir("body_range");
    struct Case {
        const char* args;
        const char* line;
    };
    const Case cases[] = {
        {" body --height 100 --out ", "femo: error: --height: must be between 1300 and 2100 mm\n"},
        {" body --chest 2000 --out ", "femo: error: --chest: must be between 650 and 1500 mm\n"},
        {" body --waist 1300 --hip 1000 --out ",
         "femo: error: --waist: waist girth far above the hip girth\n"},
        {" body --voxel 20 --out ", "femo: error: --voxel: must be 0.5-10 mm\n"},
        {" body --leg-gap 5 --out ",
         "femo: error: --leg-gap: the leg gap must be at least 3 voxels for the legs to stay "
         "separate\n"},
    };
    for (const Case& c : cases) {
        const std::string out = dir.file("out");
        auto r = test::runFemo(std::string(c.args) + out);
        EXPECT_EQ(r.status, 1) << c.args << r.err;
        EXPECT_EQ(r.err, c.line) << c.args;
        EXPECT_FALSE(std::filesystem::exists(out)) << c.args;
    }
}
