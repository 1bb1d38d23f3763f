// Rasterization of analytic level sets: volumes, fractions, priorities, overlaps, thin
// structures, grid alignment, sparsity, model loading and the `femo rasterize` command.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>

#include "libfemo/core/error.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/raster/model.h"
#include "libfemo/raster/rasterize.h"
#include "tests/test_support.h"

using namespace femo;
using openvdb::Coord;
using openvdb::Vec3d;
using openvdb::Vec3f;

namespace {

/// Matches a call that throws an @a E about @a file whose reason contains @a text.
template <typename E = InvalidInput>
auto throwsAbout(const std::string& file, const std::string& text) {
    return testing::Throws<E>(
        testing::AllOf(testing::Property(&Error::subject, testing::Field(&Subject::name, file)),
                       testing::Property(&Error::reason, testing::HasSubstr(text))));
}

constexpr double kPi = std::numbers::pi;

openvdb::FloatGrid::Ptr sphere(double radius, const Vec3f& centre, double voxel, int id) {
    auto g = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(float(radius), centre,
                                                                      float(voxel), 3.0f);
    const auto& table = TissueTable::builtin();
    g->setName(table.nameOf(id));
    stampTissueMetadata(*g, id, table.priorityOf(id));
    return g;
}

raster::ModelTissue entry(const openvdb::FloatGrid::Ptr& g, int id, int priority) {
    raster::ModelTissue t;
    t.id = id;
    t.name = TissueTable::builtin().nameOf(id);
    t.priority = priority;
    t.levelSet = g;
    return t;
}

raster::ModelTissue entry(const openvdb::FloatGrid::Ptr& g, int id) {
    return entry(g, id, TissueTable::builtin().priorityOf(id));
}

const raster::TissueStats& stats(const raster::RasterResult& r, int id) {
    for (const auto& s : r.tissues)
        if (s.id == id) return s;
    throw std::runtime_error("no stats for " + std::to_string(id));
}

Vec3d centreOf(const raster::RasterResult& r, const Coord& c) {
    return r.geometry.indexToWorld(Vec3d(c.x(), c.y(), c.z()));
}

}  // namespace

TEST(Raster, SphereVolumeWithinTheVoxelBound) {
    const double R = 20.0;
    raster::Model model;
    model.add(entry(sphere(R, Vec3f(1.3f, -2.1f, 0.7f), 0.5, 1), 1));
    const double exact = 4.0 / 3.0 * kPi * R * R * R / 1000.0;  // ml
    const double area = 4.0 * kPi * R * R;
    for (double v : {1.0, 2.0, 4.0}) {
        raster::RasterOptions o;
        o.voxelMm = v;
        o.fractions = true;
        const auto r = raster::rasterize(model, o);
        const auto& s = stats(r, 1);
        // Hard bound: only voxels the surface crosses can be wrong (area x half diagonal).
        EXPECT_LT(std::abs(s.labelVolumeMl - exact), area * 0.5 * std::sqrt(3.0) * v / 1000.0);
        // Centre sampling errors cancel: well within 2 % even at 4 mm.
        EXPECT_LT(std::abs(s.labelVolumeMl / exact - 1.0), 0.02) << v;
        // Fractions resolve the partial volume: within 0.5 %.
        EXPECT_LT(std::abs(s.fractionVolumeMl / exact - 1.0), 0.005) << v;
        EXPECT_NEAR(s.levelSetVolumeMl, exact, 0.01 * exact);
    }
    for (double v : {1.0, 4.0}) {
        raster::RasterOptions o;
        o.voxelMm = v;  // without fractions the label is the centre's (with them, the dominant)
        const auto r = raster::rasterize(model, o);
        // Every voxel centre is labelled exactly by the sign of the analytic distance, except
        // within the trilinear error of the surface.
        const auto& labels = *r.labels;
        auto acc = labels.getConstAccessor();
        int wrong = 0, checked = 0;
        const Coord n = r.geometry.size;
        for (int i = 0; i < n.x(); ++i)
            for (int j = 0; j < n.y(); ++j)
                for (int k = 0; k < n.z(); ++k) {
                    const Vec3d p = centreOf(r, Coord(i, j, k));
                    const double d = (p - Vec3d(1.3, -2.1, 0.7)).length() - R;
                    if (std::abs(d) < 0.05) continue;
                    ++checked;
                    if ((acc.getValue(Coord(i, j, k)) == 1) != (d < 0)) ++wrong;
                }
        EXPECT_EQ(wrong, 0) << v;
        EXPECT_GT(checked, 1000);
    }
}

TEST(Raster, FractionsSumToOneAndLabelIsDominant) {
    raster::Model model;
    model.add(entry(sphere(14.0, Vec3f(0.f), 0.5, 1), 1));             // maternal body
    model.add(entry(sphere(8.0, Vec3f(5.f, 0.f, 0.f), 0.5, 12), 12));  // amniotic fluid, sticks out
    model.add(entry(sphere(3.0, Vec3f(6.f, 1.f, 0.f), 0.5, 21), 21));  // fetal brain
    raster::RasterOptions o;
    o.voxelMm = 2.0;
    o.fractions = true;
    const auto r = raster::rasterize(model, o);
    ASSERT_EQ(r.fractions.size(), 4u);  // outside + 3 tissues
    std::vector<openvdb::FloatGrid::ConstAccessor> acc;
    std::vector<int> ids;
    for (const auto& f : r.fractions) {
        acc.push_back(f->getConstAccessor());
        ids.push_back(tissueIdOf(*f));
        EXPECT_EQ(f->getName().rfind("fraction/", 0), 0u);
    }
    EXPECT_EQ(r.fractions[0]->getName(), "fraction/outside");
    auto lacc = r.labels->getConstAccessor();
    int partial = 0;
    const Coord n = r.geometry.size;
    for (int i = 0; i < n.x(); ++i)
        for (int j = 0; j < n.y(); ++j)
            for (int k = 0; k < n.z(); ++k) {
                const Coord c(i, j, k);
                double sum = 0.0, best = -1.0;
                int bestId = -1;
                for (std::size_t t = 0; t < acc.size(); ++t) {
                    const double f = acc[t].getValue(c);
                    EXPECT_GE(f, 0.0);
                    EXPECT_LE(f, 1.0);
                    sum += f;
                    if (f > best) best = f, bestId = ids[t];
                    if (f > 0.0 && f < 1.0) ++partial;
                }
                ASSERT_NEAR(sum, 1.0, 1e-5) << c;
                const int label = lacc.getValue(c);
                double labelFraction = 0.0;
                for (std::size_t t = 0; t < acc.size(); ++t)
                    if (ids[t] == label) labelFraction = acc[t].getValue(c);
                EXPECT_NEAR(labelFraction, best, 1e-6)
                    << c << " label " << label << " vs " << bestId;
            }
    EXPECT_GT(partial, 100);
    // Fraction volumes add up to the union of the shapes, each to its visible part.
    const double brain = 4.0 / 3.0 * kPi * 27.0 / 1000.0;
    EXPECT_NEAR(stats(r, 21).fractionVolumeMl, brain, 0.03 * brain);
}

TEST(Raster, PrioritiesAreHonoured) {
    // A fetal brain (priority 82) inside amniotic fluid (60): the brain wins where both are.
    const Vec3f cb(4.f, 0.f, 0.f);
    raster::Model model;
    model.add(entry(sphere(12.0, Vec3f(0.f), 0.5, 12), 12));
    model.add(entry(sphere(6.0, cb, 0.5, 21), 21));
    raster::RasterOptions o;
    o.voxelMm = 1.0;
    o.thinStructures = false;
    auto check = [&](const raster::RasterResult& r, int innerWins) {
        auto acc = r.labels->getConstAccessor();
        int inBoth = 0;
        const Coord n = r.geometry.size;
        for (int i = 0; i < n.x(); ++i)
            for (int j = 0; j < n.y(); ++j)
                for (int k = 0; k < n.z(); ++k) {
                    const Vec3d p = centreOf(r, Coord(i, j, k));
                    const double dA = p.length() - 12.0;
                    const double dB = (p - Vec3d(cb)).length() - 6.0;
                    if (std::abs(dA) < 0.05 || std::abs(dB) < 0.05) continue;
                    const int l = acc.getValue(Coord(i, j, k));
                    if (dB < 0 && dA < 0) {
                        ++inBoth;
                        EXPECT_EQ(l, innerWins);
                    } else if (dB < 0) {
                        EXPECT_EQ(l, 21);
                    } else if (dA < 0) {
                        EXPECT_EQ(l, 12);
                    } else {
                        EXPECT_EQ(l, 0);
                    }
                }
        EXPECT_GT(inBoth, 500);
    };
    check(raster::rasterize(model, o), 21);
    // Reverse the priorities: the fluid hides the brain where both are.
    raster::Model reversed;
    reversed.add(entry(sphere(12.0, Vec3f(0.f), 0.5, 12), 12, 90));
    reversed.add(entry(sphere(6.0, cb, 0.5, 21), 21, 10));
    check(raster::rasterize(reversed, o), 12);
}

TEST(Raster, EqualPriorityOverlapIsWarnedAndGoesToTheDeeperTissue) {
    // Fetal body (20) and second fetal body (40) share priority 70.
    raster::Model model;
    model.add(entry(sphere(10.0, Vec3f(-6.f, 0.f, 0.f), 0.5, 20), 20));
    model.add(entry(sphere(10.0, Vec3f(6.f, 0.f, 0.f), 0.5, 40), 40));
    raster::RasterOptions o;
    o.voxelMm = 1.0;
    const auto r = raster::rasterize(model, o);
    ASSERT_EQ(r.overlaps.size(), 1u);
    EXPECT_EQ(r.overlaps[0].idA, 20);
    EXPECT_EQ(r.overlaps[0].idB, 40);
    EXPECT_GT(r.overlaps[0].voxels, 200);
    bool warned = false;
    for (const auto& w : r.warnings)
        warned = warned || w.find("equal priority") != std::string::npos;
    EXPECT_TRUE(warned);
    // Near the lens's rims, where one surface is within its narrow band, the voxel goes to
    // the tissue it is deeper inside; in the middle both are beyond their bands: lower id.
    auto acc = r.labels->getConstAccessor();
    const auto toIndex = [&](const Vec3d& w) {
        const Vec3d i = r.geometry.worldToIndex(w);
        return Coord(int(std::lround(i.x())), int(std::lround(i.y())), int(std::lround(i.z())));
    };
    EXPECT_EQ(acc.getValue(toIndex(Vec3d(-3.5, 0.0, 0.0))), 20);
    EXPECT_EQ(acc.getValue(toIndex(Vec3d(3.5, 0.0, 0.0))), 40);
    EXPECT_EQ(acc.getValue(toIndex(Vec3d(0.0, 0.0, 0.0))), 20);
}

TEST(Raster, ThinShellIsReportedAndKeptByFractions) {
    // Uterine wall 0.6 mm thick (outer r 30, amniotic fluid r 29.4) at 2 mm voxels.
    raster::Model thin;
    thin.add(entry(sphere(30.0, Vec3f(0.f), 0.3, 10), 10));
    thin.add(entry(sphere(29.4, Vec3f(0.f), 0.3, 12), 12));
    raster::RasterOptions o;
    o.voxelMm = 2.0;
    o.fractions = true;
    const auto r = raster::rasterize(thin, o);
    const raster::ThinTissue* wall = nullptr;
    for (const auto& t : r.thin)
        if (t.id == 10) wall = &t;
    ASSERT_NE(wall, nullptr);
    EXPECT_GT(wall->voxels, 1000);
    EXPECT_GT(wall->lostVoxels, 0);
    EXPECT_NEAR(wall->minThicknessMm, 0.6, 0.5);
    ASSERT_FALSE(wall->regions.empty());
    // One closed shell: its largest region is centred on the sphere and spans it.
    EXPECT_LT(wall->regions[0].centroidMm.length(), 3.0);
    EXPECT_GT(wall->regions[0].boundsMm.extents().x(), 50.0);
    for (const auto& t : r.thin) EXPECT_NE(t.id, 12);  // the fluid sphere is not thin
    const double shell = 4.0 / 3.0 * kPi * (30.0 * 30.0 * 30.0 - 29.4 * 29.4 * 29.4) / 1000.0;
    EXPECT_NEAR(stats(r, 10).fractionVolumeMl, shell, 0.1 * shell);

    // The report does not depend on how the threads split the work: same regions in the same
    // order, same fraction volumes to the bit, run after run.
    for (int run = 0; run < 3; ++run) {
        const auto again = raster::rasterize(thin, o);
        const raster::ThinTissue* w2 = nullptr;
        for (const auto& t : again.thin)
            if (t.id == 10) w2 = &t;
        ASSERT_NE(w2, nullptr);
        ASSERT_EQ(w2->regions.size(), wall->regions.size());
        for (std::size_t i = 0; i < wall->regions.size(); ++i) {
            EXPECT_EQ(w2->regions[i].voxels, wall->regions[i].voxels);
            EXPECT_EQ(w2->regions[i].centroidMm, wall->regions[i].centroidMm);
            EXPECT_EQ(w2->regions[i].minThicknessMm, wall->regions[i].minThicknessMm);
        }
        EXPECT_EQ(stats(again, 10).fractionVolumeMl, stats(r, 10).fractionVolumeMl);
        EXPECT_EQ(stats(again, 12).fractionVolumeMl, stats(r, 12).fractionVolumeMl);
    }

    // A 6 mm wall at 2 mm is not thin.
    raster::Model thick;
    thick.add(entry(sphere(30.0, Vec3f(0.f), 0.5, 10), 10));
    thick.add(entry(sphere(24.0, Vec3f(0.f), 0.5, 12), 12));
    const auto r2 = raster::rasterize(thick, o);
    for (const auto& t : r2.thin) EXPECT_NE(t.id, 10) << t.voxels << " thin voxels";
}

TEST(Raster, GridOriginAndSizeAreHonoured) {
    raster::Model model;
    model.add(entry(sphere(10.0, Vec3f(0.f), 0.5, 1), 1));
    raster::RasterOptions o;
    o.voxelMm = 1.5;
    o.origin = Vec3d(-20.3, -19.7, -21.1);
    const auto r = raster::rasterize(model, o);
    EXPECT_EQ(r.geometry.origin, *o.origin);
    EXPECT_EQ(r.geometry.spacing, Vec3d(1.5));
    const Vec3d w = r.labels->transform().indexToWorld(Coord(0, 0, 0));
    EXPECT_NEAR((w - *o.origin).length(), 0.0, 1e-9);
    auto size = r.labels->getMetadata<openvdb::Vec3IMetadata>(meta::kImageSize);
    ASSERT_TRUE(size);
    EXPECT_EQ(size->value(),
              openvdb::Vec3i(r.geometry.size.x(), r.geometry.size.y(), r.geometry.size.z()));
    // Covering the model (sphere, its outer narrow band of 1.5 mm, one voxel of padding).
    const double last = o.origin->x() + 1.5 * (r.geometry.size.x() - 1);
    EXPECT_GE(last, 10.0 + 1.5);
    EXPECT_LE(last, 10.0 + 1.5 + 1.5 + 1.5);
    EXPECT_EQ(r.labels->evalActiveVoxelBoundingBox().min().x(), 7);  // (-10 + 20.3) / 1.5 = 6.9
    // The label at a voxel centre is the sign of the distance there.
    auto acc = r.labels->getConstAccessor();
    const Coord c(13, 13, 14);
    const double d = r.labels->transform().indexToWorld(c).length() - 10.0;
    EXPECT_EQ(acc.getValue(c) == 1, d < 0.0);

    o.size = Coord(8, 30, 30);  // crops the sphere
    const auto cropped = raster::rasterize(model, o);
    EXPECT_EQ(cropped.geometry.size, Coord(8, 30, 30));
    bool warned = false;
    for (const auto& wng : cropped.warnings)
        warned = warned || wng.find("cropped") != std::string::npos;
    EXPECT_TRUE(warned);
    EXPECT_EQ(cropped.labels->evalActiveVoxelBoundingBox().max().x(), 7);
    // Default lattice: voxel centres on multiples of the voxel size.
    raster::RasterOptions d2;
    d2.voxelMm = 2.0;
    const auto r2 = raster::rasterize(model, d2);
    for (int a = 0; a < 3; ++a) {
        EXPECT_NEAR(std::remainder(r2.geometry.origin[a], 2.0), 0.0, 1e-9);
    }
}

TEST(Raster, MemoryGrowsWithSurfaceNotVolume) {
    // Leaves (voxel storage) scale with the surface: doubling the radius quadruples them
    // (8x would mean the interior is stored voxel by voxel).
    auto leaves = [](double R) {
        raster::Model model;
        model.add(entry(sphere(R, Vec3f(0.f), 1.0, 1), 1));
        raster::RasterOptions o;
        o.voxelMm = 1.0;
        o.thinStructures = false;
        const auto r = raster::rasterize(model, o);
        EXPECT_EQ(r.labels->tree().activeVoxelCount(), std::uint64_t(stats(r, 1).voxels));
        return double(r.labels->tree().leafCount());
    };
    const double a = leaves(30.0), b = leaves(60.0);
    EXPECT_GT(b / a, 3.0);
    EXPECT_LT(b / a, 5.0);
    // And they are few against the dense interior: 60 mm sphere = 905k voxels.
    EXPECT_LT(b * 512, 0.9 * 905000);
}

TEST(Raster, BadInputIsRefused) {
    raster::Model empty;
    EXPECT_THAT([&] { raster::rasterize(empty, {}); },
                throwsAbout("", "empty model: no tissue to rasterize"));
    raster::Model model;
    model.add(entry(sphere(5.0, Vec3f(0.f), 0.5, 1), 1));
    raster::RasterOptions o;
    o.voxelMm = 0.0;
    EXPECT_THAT([&] { raster::rasterize(model, o); },
                throwsAbout("", "voxel size must be positive (got 0 mm)"));
    o.voxelMm = -1.0;
    EXPECT_THAT([&] { raster::rasterize(model, o); },
                throwsAbout("", "voxel size must be positive (got -1 mm)"));
    o.voxelMm = 1.0;
    o.supersampling = 0;
    EXPECT_THAT([&] { raster::rasterize(model, o); },
                throwsAbout("", "supersampling must be 1-8 (got 0)"));
    // A fog volume is not a level set.
    auto fog = openvdb::FloatGrid::create(0.f);
    fog->setName("fog");
    raster::ModelTissue t;
    t.id = 1;
    t.name = "maternal_body";
    t.levelSet = fog;
    EXPECT_THAT([&] { model.add(t); },
                throwsAbout("maternal_body", "grid 'fog' is not a level set"));
    // Outside the validated range: a warning, not an error.
    raster::RasterOptions coarse;
    coarse.voxelMm = 10.0;
    const auto r = raster::rasterize(model, coarse);
    ASSERT_FALSE(r.warnings.empty());
    EXPECT_EQ(r.warnings[0], "voxel size 10 mm is outside the validated range 0.5-8 mm");
}

TEST(Raster, ModelFromGridsAndMeshFolder) {
    femo::test::ScratchDir dir("raster_model");
    // Grids: level sets with tissue ids; a non-level-set grid and an unknown one are skipped.
    auto a = sphere(8.0, Vec3f(0.f), 0.5, 1);
    auto b = sphere(3.0, Vec3f(0.f), 0.5, 21);
    auto anon = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(2.f, Vec3f(0.f), 0.5f);
    anon->setName("mystery");
    auto labels = openvdb::Int32Grid::create(0);
    labels->setName("labels");
    std::vector<std::string> warnings;
    const auto model =
        raster::modelFromGrids({a, b, anon, labels}, TissueTable::builtin(), "x.vdb", &warnings);
    ASSERT_EQ(model.tissues().size(), 2u);
    EXPECT_EQ(model.tissues()[1].priority, TissueTable::builtin().priorityOf(21));
    EXPECT_EQ(warnings.size(), 1u);

    // A folder of meshes named after tissues.
    const std::string folder = dir.file("meshes");
    std::filesystem::create_directories(folder);
    io::writeMesh(folder + "/maternal_body.ply", meshFromLevelSet(*a));
    io::writeMesh(folder + "/fetal_brain.ply", meshFromLevelSet(*b));
    io::writeMesh(folder + "/not_a_tissue.ply", meshFromLevelSet(*b));
    warnings.clear();
    raster::ModelLoadOptions lo;
    lo.meshVoxelMm = 0.5;
    const auto meshes = raster::loadModel(folder, TissueTable::builtin(), lo, &warnings);
    ASSERT_EQ(meshes.tissues().size(), 2u);
    EXPECT_EQ(warnings.size(), 1u);
    raster::RasterOptions o;
    o.voxelMm = 1.0;
    o.fractions = true;
    const auto r = raster::rasterize(meshes, o);
    const double body = 4.0 / 3.0 * kPi * (512.0 - 27.0) / 1000.0;
    EXPECT_NEAR(stats(r, 1).fractionVolumeMl, body, 0.03 * body);
    for (const auto& t : meshes.tissues()) EXPECT_TRUE(t.mesh);

    // An open mesh is refused.
    TriangleMesh open = meshFromLevelSet(*b);
    open.triangles.pop_back();
    const std::string bad = dir.file("bad");
    std::filesystem::create_directories(bad);
    io::writeMesh(bad + "/placenta.ply", open);
    EXPECT_THAT(
        [&] { raster::loadModel(bad, TissueTable::builtin(), lo); },
        throwsAbout<TopologyError>(bad + "/placenta.ply", "mesh is not closed (3 boundary edges"));
    EXPECT_THAT([&] { raster::loadModel(dir.file("meshes/none.vdb"), TissueTable::builtin(), lo); },
                throwsAbout<IoError>(dir.file("meshes/none.vdb"), "no such file"));
}

TEST(RasterCli, RasterizeWritesLabelsFractionsAndReport) {
    femo::test::ScratchDir dir("raster_cli");
    auto a = sphere(12.0, Vec3f(0.f), 0.5, 1);
    auto b = sphere(5.0, Vec3f(2.f, 0.f, 0.f), 0.5, 12);
    io::writeVdb(dir.file("surfaces.vdb"), {a, b});
    const std::string out = dir.file("labels.vdb");
    auto run = femo::test::runFemo("rasterize " + dir.file("surfaces.vdb") +
                                   " --voxel 2 --fractions --frequency 9e8 --out " + out);
    ASSERT_EQ(run.status, 0) << run.err;
    const auto grids = io::readVdb(out);
    auto labels = io::findGrid<openvdb::Int32Grid>(grids, "labels");
    ASSERT_TRUE(labels);
    EXPECT_TRUE(labels->getMetadata<openvdb::Vec3IMetadata>(meta::kImageSize));
    EXPECT_TRUE(io::findGrid<openvdb::FloatGrid>(grids, "fraction/amniotic_fluid"));
    EXPECT_TRUE(io::findGrid<openvdb::FloatGrid>(grids, "fraction/outside"));
    const auto report = io::readJson(dir.file("labels.json"));
    ASSERT_EQ(report["result"]["tissues"].size(), 2u);
    const double fluid = 4.0 / 3.0 * kPi * 125.0 / 1000.0;
    EXPECT_NEAR(report["result"]["tissues"][1]["fraction_volume_ml"].get<double>(), fluid,
                0.02 * fluid);
    EXPECT_NEAR(report["properties"][0]["eps_r"].get<double>(), 55.03, 0.02);

    // Existing output: refused without --force.
    run = femo::test::runFemo("rasterize " + dir.file("surfaces.vdb") + " --voxel 2 --out " + out);
    EXPECT_EQ(run.status, 1);
    EXPECT_EQ(run.err, "femo: error: " + out + ": exists (use --force to overwrite)\n");
    run = femo::test::runFemo("rasterize " + dir.file("surfaces.vdb") +
                              " --voxel 2 --force --out " + out);
    EXPECT_EQ(run.status, 0) << run.err;
    // Bad voxel: one line.
    run = femo::test::runFemo("rasterize " + dir.file("surfaces.vdb") + " --voxel 0 --out " +
                              dir.file("z.vdb"));
    EXPECT_EQ(run.status, 1);
    EXPECT_EQ(run.err, "femo: error: " + dir.file("surfaces.vdb") +
                           ": --voxel must be positive (got 0 mm)\n");
    // Frequency outside the model's range.
    run = femo::test::runFemo("rasterize " + dir.file("surfaces.vdb") +
                              " --voxel 2 --frequency 1e12 --out " + dir.file("z.vdb"));
    EXPECT_EQ(run.status, 1);
    EXPECT_EQ(run.err,
              "femo: error: frequency 1e+12 Hz is outside the validity range of the Gabriel 1996 "
              "model (10 Hz - 100 GHz)\n");
    // Empty model: a file without level sets.
    auto lonely = openvdb::Int32Grid::create(0);
    lonely->setName("labels");
    io::writeVdb(dir.file("nothing.vdb"), {lonely});
    run = femo::test::runFemo("rasterize " + dir.file("nothing.vdb") + " --voxel 2 --out " +
                              dir.file("z.vdb"));
    EXPECT_EQ(run.status, 1);
    EXPECT_EQ(run.err, "femo: error: " + dir.file("nothing.vdb") +
                           ": empty model: no level set with a tissue in the file\n");
}
