// Tests of the UFU insertion and abdomen enlargement (body/insertion.h) and of `femo insert`.
#include <gtest/gtest.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "libfemo/body/insertion.h"
#include "libfemo/core/error.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "tests/test_support.h"

using namespace femo;
using openvdb::Vec3d;

namespace {

/// Closed, outward box [lo, hi] triangulated on a grid of @a step mm.
TriangleMesh boxMesh(const Vec3d& lo, const Vec3d& hi, double step) {
    int n[3];
    for (int a = 0; a < 3; ++a) n[a] = int(std::lround((hi[a] - lo[a]) / step));
    TriangleMesh m;
    std::map<std::array<int, 3>, unsigned> index;
    auto vertex = [&](std::array<int, 3> ijk) {
        auto it = index.find(ijk);
        if (it != index.end()) return it->second;
        Vec3d p;
        for (int a = 0; a < 3; ++a) p[a] = lo[a] + (hi[a] - lo[a]) * ijk[a] / n[a];
        m.points.emplace_back(p);
        index[ijk] = unsigned(m.points.size() - 1);
        return unsigned(m.points.size() - 1);
    };
    for (int a = 0; a < 3; ++a) {
        const int b = (a + 1) % 3, c = (a + 2) % 3;
        for (int side = 0; side < 2; ++side) {
            for (int u = 0; u < n[b]; ++u) {
                for (int v = 0; v < n[c]; ++v) {
                    std::array<unsigned, 4> q;
                    const int uv[4][2] = {{u, v}, {u + 1, v}, {u + 1, v + 1}, {u, v + 1}};
                    for (int k = 0; k < 4; ++k) {
                        std::array<int, 3> ijk;
                        ijk[a] = side ? n[a] : 0;
                        ijk[b] = uv[k][0];
                        ijk[c] = uv[k][1];
                        q[k] = vertex(ijk);
                    }
                    if (side) {  // b x c = a: counter-clockwise seen from +a
                        m.triangles.emplace_back(q[0], q[1], q[2]);
                        m.triangles.emplace_back(q[0], q[2], q[3]);
                    } else {
                        m.triangles.emplace_back(q[0], q[2], q[1]);
                        m.triangles.emplace_back(q[0], q[3], q[2]);
                    }
                }
            }
        }
    }
    return m;
}

struct SmallCase {
    TriangleMesh body;
    io::Landmarks bodyLm, ufuLm;
    openvdb::GridPtrVec ufu;
    Vec3d shift{20.0, -10.0, 30.0};   ///< the UFU images' frame = body frame + shift
    Vec3d centre{0.0, -40.0, 180.0};  ///< sphere centre in the body frame
};

/// A 300 x 200 x 400 mm box body; a sphere of radius @a radius whose front pokes out of the
/// box's front (y = -100) by radius - 60 mm, given in a frame shifted by SmallCase::shift.
SmallCase smallCase(double radius = 75.0) {
    openvdb::initialize();
    SmallCase c;
    c.body = boxMesh(Vec3d(-150, -100, 0), Vec3d(150, 100, 400), 10.0);
    c.bodyLm.points["femoral_head_left"] = Vec3d(60, 0, 100);
    c.bodyLm.points["femoral_head_right"] = Vec3d(-60, 0, 100);
    c.bodyLm.points["l3_l4_disc"] = Vec3d(0, 30, 220);
    for (const auto& [n, p] : c.bodyLm.points) c.ufuLm.points[n] = p + c.shift;
    auto s = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(radius), openvdb::Vec3f(c.centre + c.shift), 1.0f, 3.0f);
    s->setName("uterine_wall");
    stampTissueMetadata(*s, 10, 40);
    c.ufu.push_back(s);
    return c;
}

void writeCase(const SmallCase& c, const test::ScratchDir& dir) {
    io::writeMesh(dir.file("body.ply"), c.body);
    io::writeLandmarks(dir.file("body_landmarks.json"), c.bodyLm);
    io::writeLandmarks(dir.file("ufu_landmarks.json"), c.ufuLm);
    io::writeVdb(dir.file("surfaces.vdb"), c.ufu);
}

/// `femo insert` on the case written by writeCase() into @a dir, before the extra flags.
std::string insertCommand(const test::ScratchDir& dir, bool withUfuLandmarks = true) {
    std::string cmd = "-q insert --body " + dir.file("body.ply") + " --landmarks " +
                      dir.file("body_landmarks.json") + " --ufu " + dir.file("surfaces.vdb");
    if (withUfuLandmarks) cmd += " --ufu-landmarks " + dir.file("ufu_landmarks.json");
    return cmd;
}

}  // namespace

// The typed report as report.json writes it: every key a reader looks for, the values of the
// fields, the optional "maternal" only when set, and the text the file holds parsing back to the
// same JSON.
TEST(Insert, ReportRoundTripsThroughJson) {
    body::InsertReport r;
    r.registration.method = "method";
    r.registration.residualMm = {{"femoral_head_left", 0.25}};
    r.droppedGrids = {"maternal_body"};
    r.outerSurface = {"uterine_wall", "bladder"};
    r.trunkRegion = openvdb::BBoxd(Vec3d(-150, -200, 700), Vec3d(150, 100, 1300));
    r.lattice.nodes = 1200;
    r.lattice.verticesInNoElement = 3;
    r.startScale = 0.6;
    r.deformed = true;
    r.iterations.resize(2);
    r.iterations[1].yMm3 = 12.5;
    r.converged = true;
    r.leastWallMarginMm = 10.25;
    r.leastWallMarginAt = Vec3d(1, -180, 1000);
    r.deformedMesh.selfIntersections.examples = {{4, 9}};
    r.deformedMesh.largestBend.at = {1.0f, 2.0f, 3.0f};
    r.timingSeconds.iterations = 7.5;

    const nlohmann::json j = nlohmann::json::parse(body::toJson(r).dump());
    for (const char* key : {"registration",
                            "dropped_grids",
                            "outer_surface",
                            "body_level_set",
                            "body_mesh",
                            "parameters",
                            "trunk_region",
                            "lattice",
                            "ufu_centre",
                            "initial_y_mm3",
                            "start_scale",
                            "deformed",
                            "note",
                            "iterations",
                            "converged",
                            "final_y_mm3",
                            "final_y_exact_mm3",
                            "least_wall_margin_mm",
                            "least_wall_margin_at",
                            "body_volume_ml",
                            "outside_region_max_displacement_mm",
                            "max_node_displacement_mm",
                            "ufu_pose",
                            "deformed_mesh",
                            "timing_seconds",
                            "seconds"})
        EXPECT_TRUE(j.contains(key)) << key;
    EXPECT_FALSE(j.contains("maternal"));
    EXPECT_EQ(j["registration"]["residual_mm"]["femoral_head_left"].get<double>(), 0.25);
    EXPECT_EQ(j["dropped_grids"], nlohmann::json({"maternal_body"}));
    EXPECT_EQ(j["body_level_set"], "built from the mesh");
    EXPECT_EQ(j["parameters"]["posterior"], "fixed");
    EXPECT_EQ(j["parameters"]["linear_solver"], "multigrid");
    EXPECT_EQ(j["trunk_region"]["max"][2].get<double>(), 1300.0);
    EXPECT_EQ(j["lattice"]["nodes"].get<std::size_t>(), 1200u);
    EXPECT_EQ(j["lattice"]["vertices_in_no_element"].get<std::size_t>(), 3u);
    EXPECT_EQ(j["start_scale"].get<double>(), 0.6);
    ASSERT_EQ(j["iterations"].size(), 2u);
    EXPECT_EQ(j["iterations"][1]["y_mm3"].get<double>(), 12.5);
    EXPECT_TRUE(j["iterations"][1].contains("lambda_kpa_per_mm3"));
    EXPECT_TRUE(j["converged"].get<bool>());
    EXPECT_EQ(j["least_wall_margin_mm"].get<double>(), 10.25);
    EXPECT_EQ(j["least_wall_margin_at"][1].get<double>(), -180.0);
    EXPECT_EQ(j["ufu_pose"]["rotation"][1][1].get<double>(), 1.0);  // identity
    EXPECT_EQ(j["deformed_mesh"]["self_intersection_examples"][0][1].get<int>(), 9);
    EXPECT_EQ(j["deformed_mesh"]["largest_bend_at"][2].get<double>(), 3.0);
    EXPECT_EQ(j["timing_seconds"]["iterations"].get<double>(), 7.5);
    EXPECT_EQ(j["timing_seconds"].size(), 8u);

    r.maternal = body::InsertMaternal{"maternal.nii.gz", {{4, {2.0, 2.0, 0.5, 1.5, 3.0, 6.0}}}};
    const nlohmann::json m = body::toJson(r)["maternal"];
    EXPECT_EQ(m["source"], "maternal.nii.gz");
    EXPECT_EQ(m["tissues"]["4"]["overwritten_by_ufu_ml"].get<double>(), 0.5);
    EXPECT_EQ(m["tissues"]["4"]["max_displacement_mm"].get<double>(), 6.0);
}

TEST(Insert, BoxMeshIsClosed) {
    const SmallCase c = smallCase();
    const MeshReport r = analyzeMesh(c.body);
    EXPECT_TRUE(r.closed);
    EXPECT_EQ(r.components, 1);
    EXPECT_NEAR(r.volumeMm3, 300.0 * 200.0 * 400.0, 1.0);
}

TEST(Insert, SmallInsertionHoldsTheUfu) {
    const SmallCase c = smallCase();
    body::InsertOptions o;
    if (const char* e = std::getenv("FEMO_INSERT_STEPS")) o.maxSteps = std::atoi(e);
    o.cellMm = 20.0;       // a small lattice (~2k nodes) keeps the test short
    o.refineEdgeMm = 0.0;  // keep the box's topology, which the test compares
    const auto t0 = std::chrono::steady_clock::now();
    const body::InsertResult r = body::insertUfu(c.body, c.bodyLm, c.ufu, &c.ufuLm, o);
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("small insertion: %.2f s, %zu iterations, least wall margin %.2f mm\n", secs,
                r.report.iterations.size(), r.report.leastWallMarginMm);
    ASSERT_TRUE(r.report.converged);
    EXPECT_TRUE(r.report.deformed);
    // (a) the analytic truth: every body vertex at least the margin from the sphere (vertices
    // only: a flat triangle between two of them may sag inside by its chord height).
    double least = 1e9;
    for (const auto& p : r.mesh.points) least = std::min(least, (Vec3d(p) - c.centre).length());
    EXPECT_GE(least, 75.0 + o.marginMm - 0.05);
    EXPECT_NEAR(r.report.leastWallMarginMm, least - 75.0, 0.1);
    EXPECT_LE(r.report.iterations.back().maxPenetrationMm, o.marginSafetyMm);
    // (b) the registration undoes the shift; the report carries its residuals.
    EXPECT_LT(r.report.registration.maxResidualMm, 1e-6);
    const nlohmann::json written = body::toJson(r.report);
    for (const auto& [name, mm] : r.report.registration.residualMm)
        EXPECT_DOUBLE_EQ(written["registration"]["residual_mm"][name].get<double>(), mm);
    const auto moved = openvdb::gridPtrCast<openvdb::FloatGrid>(r.ufuGrids.at(0));
    ASSERT_TRUE(moved);
    // Moved by its transform: the surface point c + (75, 0, 0) of the body frame is on it.
    openvdb::tools::GridSampler<openvdb::FloatGrid::TreeType, openvdb::tools::BoxSampler> at(
        moved->tree(), moved->transform());
    EXPECT_NEAR(at.wsSample(c.centre + Vec3d(75.0, 0.0, 0.0)), 0.0, 0.05);
    EXPECT_LT(at.wsSample(c.centre), 0.0);
    EXPECT_EQ(tissueIdOf(*moved), 10);
    // The deformed mesh: closed, the same topology, the front pushed out.
    const MeshReport mr = analyzeMesh(r.mesh);
    EXPECT_TRUE(mr.closed);
    EXPECT_EQ(mr.components, 1);
    EXPECT_EQ(r.mesh.triangles, c.body.triangles);
    EXPECT_LT(mr.bounds.min()[1], -100.0 - 20.0);
    EXPECT_GT(mr.volumeMm3, analyzeMesh(c.body).volumeMm3);
    // Vertices outside the trunk region are bit-identical.
    const openvdb::BBoxd& reg = r.report.trunkRegion;
    const double x0 = reg.min()[0], x1 = reg.max()[0], z0 = reg.min()[2], z1 = reg.max()[2];
    std::size_t outside = 0;
    for (std::size_t i = 0; i < c.body.points.size(); ++i) {
        const auto& p = c.body.points[i];
        if (p[0] > x0 && p[0] < x1 && p[2] > z0 && p[2] < z1) continue;
        ++outside;
        ASSERT_EQ(r.mesh.points[i], p) << "vertex " << i;
    }
    EXPECT_GT(outside, 1000u);
    EXPECT_EQ(r.report.outsideRegionMaxDisplacementMm, 0.0);
    EXPECT_EQ(r.nodePositions.size(), r.lattice.nodeCount());
    EXPECT_EQ(r.levelSet->getName(), "body");
    EXPECT_EQ(tissueIdOf(*r.levelSet), 1);
    EXPECT_LT(secs, 40.0);
}

TEST(Insert, FitsWithoutDeformation) {
    SmallCase c = smallCase(40.0);  // well inside the box, margin included
    const body::InsertResult r = body::insertUfu(c.body, c.bodyLm, c.ufu, &c.ufuLm);
    EXPECT_TRUE(r.report.converged);
    EXPECT_FALSE(r.report.deformed);
    EXPECT_TRUE(r.report.iterations.empty());
    EXPECT_EQ(r.mesh.points, c.body.points);
    EXPECT_NE(r.report.note.find("no deformation"), std::string::npos);
    EXPECT_GE(r.report.leastWallMarginMm, 10.0);
}

TEST(Insert, TooLargeUfuIsAClearError) {
    const SmallCase c = smallCase(200.0);
    body::InsertOptions o;
    o.ufuName = "big.vdb";
    try {
        body::insertUfu(c.body, c.bodyLm, c.ufu, &c.ufuLm, o);
        FAIL() << "no error";
    } catch (const InvalidInput& e) {
        EXPECT_EQ(e.subject(), Subject::file("big.vdb"));
        EXPECT_NE(e.reason().find("the UFU cannot fit"), std::string::npos) << e.reason();
    }
}

TEST(Insert, BadOptionsNameTheParameter) {
    const SmallCase c = smallCase();
    body::InsertOptions o;
    o.cellMm = -1;
    try {
        body::insertUfu(c.body, c.bodyLm, c.ufu, &c.ufuLm, o);
        FAIL() << "no error";
    } catch (const InvalidInput& e) {
        EXPECT_EQ(e.subject(), Subject::parameter("cellMm"));
    }
}

TEST(Insert, CommandEndToEnd) {
    const SmallCase c = smallCase();
    test::ScratchDir dir("insert_cli");
    writeCase(c, dir);
    const std::string out = dir.file("out");
    const auto run = test::runFemo(insertCommand(dir) + " --out " + out);
    ASSERT_EQ(run.status, 0) << run.err;
    for (const char* f : {"landmarks.json", "body.ply", "model.vdb", "lattice.vtu", "report.json"})
        EXPECT_TRUE(std::filesystem::exists(out + "/" + f)) << f;
    const auto report = io::readJson(out + "/report.json");
    EXPECT_TRUE(report["converged"].get<bool>());
    EXPECT_EQ(report["command"], "insert");
    const auto grids = io::readVdb(out + "/model.vdb");
    ASSERT_EQ(grids.size(), 2u);
    EXPECT_EQ(grids[0]->getName(), "body");
    EXPECT_EQ(tissueIdOf(*grids[1]), 10);
    const auto lm = io::readLandmarks(out + "/landmarks.json");
    EXPECT_EQ(lm.at("l3_l4_disc"), c.bodyLm.at("l3_l4_disc"));
    const auto ras = test::runFemo("-q rasterize " + out + "/model.vdb --voxel 2 --out " +
                                   dir.file("labels.vdb"));
    EXPECT_EQ(ras.status, 0) << ras.err;
    EXPECT_TRUE(std::filesystem::exists(dir.file("labels.vdb")));
}

TEST(Insert, CommandBadInputWritesNothing) {
    const SmallCase c = smallCase(200.0);
    test::ScratchDir dir("insert_cli_bad");
    writeCase(c, dir);
    const std::string base = insertCommand(dir, false) + " --ufu-landmarks ";
    struct Case {
        std::string args, file, what;
    } cases[] = {
        {dir.file("ufu_landmarks.json"), dir.file("surfaces.vdb"), "the UFU cannot fit"},
        {dir.file("missing.json"), dir.file("missing.json"), ""},
        {dir.file("ufu_landmarks.json") + " --cell 0", "--cell", ""},
    };
    for (const auto& k : cases) {
        const std::string out = dir.file("out");
        const auto run = test::runFemo(base + k.args + " --out " + out);
        EXPECT_EQ(run.status, 1) << k.args << ": " << run.err;
        EXPECT_EQ(run.err.rfind("femo: error: " + k.file + ": ", 0), 0u) << run.err;
        EXPECT_NE(run.err.find(k.what), std::string::npos) << run.err;
        EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
        EXPECT_FALSE(std::filesystem::exists(out)) << k.args;
    }
    // Without -q too: a bad flag is refused before any progress line, and before the inputs are
    // read (a missing body is not what is reported).
    for (const std::string& bodyPath : {dir.file("body.ply"), dir.file("missing.ply")}) {
        const auto run = test::runFemo(
            "insert --body " + bodyPath + " --landmarks " + dir.file("body_landmarks.json") +
            " --ufu " + dir.file("surfaces.vdb") + " --margin -3 --out " + dir.file("out"));
        EXPECT_EQ(run.status, 1);
        EXPECT_EQ(run.err, "femo: error: --margin: must be >= 0 mm\n");
        EXPECT_EQ(run.out, "");
    }
}

// --maternal: a tissue in the anterior wall that the abdomen carries out is displaced, one in
// the fixed posterior region is left exactly as it was, and no maternal voxel stays inside the
// UFU (those the UFU takes are counted as overwritten).
TEST(Insert, MaternalTissuesAreWarpedAndPushedAside) {
    const SmallCase c = smallCase();
    auto labels = openvdb::Int32Grid::create(0);
    labels->setTransform(openvdb::math::Transform::createLinearTransform(2.0));
    labels->setName("labels");
    auto acc = labels->getAccessor();
    const auto fillBox = [&](const Vec3d& lo, const Vec3d& hi, int label) {
        for (int i = int(lo[0] / 2); i <= int(hi[0] / 2); ++i)
            for (int j = int(lo[1] / 2); j <= int(hi[1] / 2); ++j)
                for (int k = int(lo[2] / 2); k <= int(hi[2] / 2); ++k)
                    acc.setValueOn(openvdb::Coord(i, j, k), label);
    };
    fillBox(Vec3d(-30, -98, 160), Vec3d(30, -80, 200), 4);  // anterior wall over the sphere
    fillBox(Vec3d(-20, 60, 150), Vec3d(20, 90, 210), 5);    // behind the spine: held fixed
    body::MaternalTissues m;
    m.labels = labels;
    m.name = "maternal.nii.gz";
    body::InsertOptions o;
    o.cellMm = 20.0;
    o.refineEdgeMm = 0.0;
    const body::InsertResult r = body::insertUfu(c.body, c.bodyLm, c.ufu, &c.ufuLm, o, &m);
    ASSERT_TRUE(r.report.converged);
    ASSERT_TRUE(r.maternalLabels);
    ASSERT_TRUE(r.report.maternal);
    const auto& t = r.report.maternal->tissues;
    EXPECT_GT(t.at(4).meanDisplacementMm, 1.0);
    EXPECT_LT(t.at(5).maxDisplacementMm, 1e-9);  // rounding of the FFD only
    EXPECT_EQ(t.at(5).volumeAfterMl, t.at(5).volumeBeforeMl);
    EXPECT_EQ(t.at(5).overwrittenByUfuMl, 0.0);
    std::size_t inUfu = 0, five = 0, four = 0;
    for (auto v = r.maternalLabels->cbeginValueOn(); v; ++v) {
        ASSERT_TRUE(v.isVoxelValue());
        const Vec3d x = r.maternalLabels->indexToWorld(v.getCoord());
        if ((x - c.centre).length() < 75.0 - 1.5) ++inUfu;
        (*v == 5 ? five : four) += 1;
    }
    EXPECT_EQ(inUfu, 0u);
    for (auto v = labels->cbeginValueOn(); v; ++v)
        if (*v == 5 && r.maternalLabels->tree().getValue(v.getCoord()) != 5)
            ADD_FAILURE() << "tissue 5 voxel lost at " << labels->indexToWorld(v.getCoord());
    EXPECT_DOUBLE_EQ(double(five) * 8.0 / 1000.0, t.at(5).volumeAfterMl);
    // The reported volumes against the voxels counted in the map itself (the report's
    // after = warped - overwritten is its definition, not a check).
    EXPECT_DOUBLE_EQ(double(four) * 8.0 / 1000.0, t.at(4).volumeAfterMl);
}

// Not converged within --max-steps: the best state under DIR/unconverged/ with its report, exit
// 1, one line, nothing at DIR's top level.
TEST(Insert, CommandUnconvergedWritesTheStateAside) {
    const SmallCase c = smallCase();
    test::ScratchDir dir("insert_cli_unconverged");
    writeCase(c, dir);
    const std::string out = dir.file("out");
    const auto run = test::runFemo(insertCommand(dir) + " --cell 20 --max-steps 2 --out " + out);
    EXPECT_EQ(run.status, 1) << run.err;
    EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
    EXPECT_NE(run.err.find("did not converge in 2 iterations"), std::string::npos) << run.err;
    EXPECT_FALSE(std::filesystem::exists(out + "/report.json"));
    const auto report = io::readJson(out + "/unconverged/report.json");
    EXPECT_FALSE(report["converged"].get<bool>());
    EXPECT_EQ(report["iterations"].size(), 2u);
    EXPECT_TRUE(std::filesystem::exists(out + "/unconverged/model.vdb"));
}

// Without UFU landmarks: the first-trimester default placement in the pelvis, no deformation;
// a UFU that does not fit there is refused with a line that says what to give.
TEST(Insert, CommandWithoutUfuLandmarksPlacesInThePelvis) {
    test::ScratchDir dir("insert_cli_default");
    SmallCase small = smallCase(30.0);
    writeCase(small, dir);
    const auto ok = test::runFemo(insertCommand(dir, false) + " --out " + dir.file("out"));
    ASSERT_EQ(ok.status, 0) << ok.err;
    const auto report = io::readJson(dir.file("out") + "/report.json");
    EXPECT_FALSE(report["deformed"].get<bool>());
    EXPECT_NE(report["registration"]["method"].get<std::string>().find("default"),
              std::string::npos);
    EXPECT_GE(report["least_wall_margin_mm"].get<double>(), 10.0);

    test::ScratchDir big("insert_cli_default_big");
    writeCase(smallCase(120.0), big);
    const auto bad = test::runFemo(insertCommand(big, false) + " --out " + big.file("out"));
    EXPECT_EQ(bad.status, 1);
    EXPECT_NE(bad.err.find("give --ufu-landmarks"), std::string::npos) << bad.err;
    EXPECT_FALSE(std::filesystem::exists(big.file("out")));
}

// A registration residual above --max-residual (landmarks that no rigid motion maps) is one line.
TEST(Insert, CommandRefusesALargeRegistrationResidual) {
    SmallCase c = smallCase();
    c.ufuLm.points["femoral_head_left"] += Vec3d(25.0, 0.0, 0.0);  // a wider pelvis in the images
    test::ScratchDir dir("insert_cli_residual");
    writeCase(c, dir);
    const auto run =
        test::runFemo(insertCommand(dir) + " --max-residual 5 --out " + dir.file("out"));
    EXPECT_EQ(run.status, 1);
    EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
    EXPECT_NE(run.err.find("residual"), std::string::npos) << run.err;
    EXPECT_FALSE(std::filesystem::exists(dir.file("out")));
}

// --maternal through the command: a NIfTI in the body frame comes back warped as
// maternal.nii.gz, with the per-tissue figures in the report.
TEST(Insert, CommandMaternalLabels) {
    const SmallCase c = smallCase();
    test::ScratchDir dir("insert_cli_maternal");
    writeCase(c, dir);
    ImageGeometry geo;
    geo.origin = Vec3d(-150.0, -100.0, 0.0);
    geo.spacing = Vec3d(2.0, 2.0, 2.0);
    geo.size = openvdb::Coord(151, 101, 201);
    auto labels = openvdb::Int32Grid::create(0);
    labels->setTransform(makeTransform(geo));
    // Beside the sphere (x 80-100 mm: outside it), in the anterior wall the abdomen moves.
    for (int i = 115; i < 125; ++i)
        for (int j = 5; j < 15; ++j)
            for (int k = 85; k < 95; ++k) labels->tree().setValueOn(openvdb::Coord(i, j, k), 4);
    io::writeLabelImage(dir.file("maternal.nii.gz"), *labels, geo);
    const std::string out = dir.file("out");
    const auto run = test::runFemo(insertCommand(dir) + " --cell 20 --maternal " +
                                   dir.file("maternal.nii.gz") + " --out " + out);
    ASSERT_EQ(run.status, 0) << run.err;
    const auto warped = io::readLabelImage(out + "/maternal.nii.gz");
    const auto report = io::readJson(out + "/report.json");
    const auto& t = report["maternal"]["tissues"]["4"];
    EXPECT_DOUBLE_EQ(t["volume_before_ml"].get<double>(), 10 * 10 * 10 * 8.0 / 1000.0);
    EXPECT_GT(t["mean_displacement_mm"].get<double>(), 0.1);
    EXPECT_EQ(t["overwritten_by_ufu_ml"].get<double>(), 0.0);
    std::size_t n = 0;
    for (auto v = warped->cbeginValueOn(); v; ++v) n += *v == 4 ? v.getVoxelCount() : 0;
    EXPECT_DOUBLE_EQ(double(n) * 8.0 / 1000.0, t["volume_after_ml"].get<double>());
}

// The free UFU (6 DOF, tethered at the landmarks): the abdominal wall's reaction pushes it
// posteriorly (+y) and it still ends inside with the margin, measured from where it moved; a
// stiffer tether lets it move less.
TEST(Insert, FreeUfuMovesBackUnderTheWallAndStaysInside) {
    const SmallCase c = smallCase();
    body::InsertOptions o;
    o.cellMm = 20.0;
    o.refineEdgeMm = 0.0;
    o.freeUfu = true;
    o.tetherNPerMm = 0.5;
    const body::InsertResult soft = body::insertUfu(c.body, c.bodyLm, c.ufu, &c.ufuLm, o);
    ASSERT_TRUE(soft.report.converged);
    const Vec3d motion = soft.report.ufuPose.centreMotionMm;
    EXPECT_GT(motion[1], 0.5) << motion;
    const Vec3d moved = c.centre + motion;
    double least = 1e9;
    for (const auto& p : soft.mesh.points) least = std::min(least, (Vec3d(p) - moved).length());
    EXPECT_GE(least, 75.0 + o.marginMm - 0.1);
    // The output UFU grid moved with it: its surface point along +x from the moved centre.
    const auto g = openvdb::gridPtrCast<openvdb::FloatGrid>(soft.ufuGrids.at(0));
    openvdb::tools::GridSampler<openvdb::FloatGrid::TreeType, openvdb::tools::BoxSampler> at(
        g->tree(), g->transform());
    EXPECT_NEAR(at.wsSample(moved + Vec3d(75.0, 0.0, 0.0)), 0.0, 0.3);

    o.tetherNPerMm = 5.0;
    const body::InsertResult stiff = body::insertUfu(c.body, c.bodyLm, c.ufu, &c.ufuLm, o);
    ASSERT_TRUE(stiff.report.converged);
    EXPECT_LT(std::abs(stiff.report.ufuPose.centreMotionMm[1]), 0.5 * motion[1]);
}
