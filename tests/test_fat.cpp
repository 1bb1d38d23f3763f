// The fat layer (libfemo/fat), isosurface stuffing and the tetrahedral FEM (libfemo/sim), and
// `femo fat`.
#include <gtest/gtest.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <set>

#include "libfemo/core/error.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/wendland.h"
#include "libfemo/fat/body_regions.h"
#include "libfemo/fat/fat_layer.h"
#include "libfemo/fat/posture.h"
#include "libfemo/fat/strokes.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/sim/corotational_tet.h"
#include "libfemo/sim/isosurface_stuffing.h"
#include "libfemo/sim/tet_mesh.h"
#include "test_support.h"

using namespace femo;
using openvdb::Vec3d;

namespace {

constexpr double kR = 60.0;  // the sphere body's radius, mm

openvdb::FloatGrid::Ptr sphereBody(double voxel = 1.0) {
    auto g = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(kR), openvdb::Vec3f(0.f), float(voxel), 3.0f);
    g->setName("body");
    stampTissueMetadata(*g, 1, 10);
    return g;
}

io::Landmarks sphereLandmarks() {
    io::Landmarks lm;
    lm.points["femoral_head_left"] = Vec3d(30, 0, -30);
    lm.points["femoral_head_right"] = Vec3d(-30, 0, -30);
    lm.points["l3_l4_disc"] = Vec3d(0, 20, 0);
    return lm;
}

/// Radius of the zero crossing of @a g along the unit direction @a d from the origin.
double radiusAlong(const openvdb::FloatGrid& g, const Vec3d& d) {
    const auto acc = g.getConstAccessor();
    const auto phi = [&](double r) {
        return double(openvdb::tools::BoxSampler::sample(acc, g.transform().worldToIndex(r * d)));
    };
    double lo = 0.0, hi = 200.0;
    for (int i = 0; i < 60; ++i) {
        const double m = 0.5 * (lo + hi);
        (phi(m) > 0.0 ? hi : lo) = m;
    }
    return 0.5 * (lo + hi);
}

fat::StrokeSet strokeSet(double base, const nlohmann::json& strokes = nlohmann::json::array(),
                         const nlohmann::json& anchors = nlohmann::json::array()) {
    return fat::strokesFromJson(
        {{"name", "test"}, {"base_thickness_mm", base}, {"strokes", strokes}, {"anchors", anchors}},
        "test");
}

fat::FatOptions unsettled() {
    fat::FatOptions o;
    o.settle = false;
    o.stuffing.latticeMm = 4.0;
    return o;
}

}  // namespace

TEST(Fat, WendlandProfileIsExact) {
    EXPECT_DOUBLE_EQ(femo::wendlandC2(0.0), 1.0);
    EXPECT_DOUBLE_EQ(femo::wendlandC2(0.5), std::pow(0.5, 4) * 3.0);
    EXPECT_DOUBLE_EQ(femo::wendlandC2(1.0), 0.0);
    EXPECT_DOUBLE_EQ(femo::wendlandC2(1.7), 0.0);
    // Monotone decreasing on [0, 1].
    for (double t = 0.0; t < 1.0; t += 0.05)
        EXPECT_GT(femo::wendlandC2(t), femo::wendlandC2(t + 0.05));
}

TEST(Fat, StrokeDisplacesTheSurfaceByTheWendlandProfile) {
    const double base = 8.0, alpha = 6.0, r = 40.0, Ro = kR + base;
    const auto set =
        strokeSet(base, {{{"point", {0.0, 0.0, Ro}}, {"radius_mm", r}, {"alpha_mm", alpha}}});
    const fat::FatResult res =
        fat::buildFatLayer(*sphereBody(), sphereLandmarks(), set, unsettled());
    for (const double deg : {0.0, 8.0, 16.0, 25.0, 40.0, 90.0, 180.0}) {
        const double th = deg * M_PI / 180.0;
        const Vec3d d(std::sin(th), 0.0, std::cos(th));
        // The vertex at polar angle th of the offset sphere moves radially by alpha w(chord / r).
        const double chord = 2.0 * Ro * std::sin(th / 2.0);
        const double expected = Ro + alpha * femo::wendlandC2(chord / r);
        EXPECT_NEAR(radiusAlong(*res.envelope, d), expected, 0.25) << deg << " deg";
    }
}

TEST(Fat, SkinIsTheEnvelopesOuterShellWhetherShiftedOrRebuilt) {
    // A 1 mm voxel, 3 voxel band: a 0.5 mm skin is the envelope's values shifted (two voxels of
    // band stay inside), a 2 mm skin is rebuilt at its depth; both are the outer shell.
    const double R = 40.0;
    const auto envelope = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(R), openvdb::Vec3f(0.0f), 1.0f, 3.0f);
    const auto muscle = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(R - 8.0), openvdb::Vec3f(0.0f), 1.0f, 3.0f);
    const double layer = 4.0 / 3.0 * M_PI * (std::pow(R, 3) - std::pow(R - 8.0, 3));
    const double vEnvelope = enclosedVolume(meshFromLevelSet(*envelope));
    for (const double s : {0.5, 2.0}) {
        openvdb::FloatGrid::Ptr skin, fatGrid;
        const auto eroded = fat::skinAndFat(*envelope, *muscle, s, skin, fatGrid);
        // The volumes as femo fat's report takes them: those of the level sets' meshes.
        const double inner = enclosedVolume(meshFromLevelSet(*eroded));
        // Marching cubes on 1 mm voxels: within 0.03 mm of the radius R - s.
        EXPECT_NEAR(inner, 4.0 / 3.0 * M_PI * std::pow(R - s, 3), 4.0 * M_PI * R * R * 0.03) << s;
        const double shell = 4.0 / 3.0 * M_PI * (std::pow(R, 3) - std::pow(R - s, 3));
        EXPECT_NEAR(vEnvelope - inner, shell, 0.03 * shell) << s;
        EXPECT_NEAR(enclosedVolume(meshFromLevelSet(*fatGrid)),
                    inner - 4.0 / 3.0 * M_PI * std::pow(R - 8.0, 3), 0.01 * layer)
            << s;
        EXPECT_EQ(skin->getGridClass(), openvdb::GRID_LEVEL_SET);
    }
}

TEST(Fat, UniformOffsetVolumeIsTheOffsetVolume) {
    const double t = 8.0;
    const fat::FatResult res =
        fat::buildFatLayer(*sphereBody(), sphereLandmarks(), strokeSet(t), unsettled());
    const fat::FatVolumes& v = res.report.volumesMl;
    const double exact = 4.0 / 3.0 * M_PI * (std::pow(kR + t, 3) - std::pow(kR, 3)) * 1e-3;
    EXPECT_NEAR(v.layer, exact, 0.01 * exact);
    // Area times thickness to first order.
    const double firstOrder = 4.0 * M_PI * kR * kR * t * 1e-3;
    EXPECT_NEAR(v.firstOrderTarget, firstOrder, 0.01 * firstOrder);
    // The skin is the outer 1.5 mm, the fat the rest: each the volume of its spherical shell.
    const double skin = 4.0 / 3.0 * M_PI * (std::pow(kR + t, 3) - std::pow(kR + t - 1.5, 3)) * 1e-3;
    EXPECT_NEAR(v.skin, skin, 0.03 * skin);
    const double fatShell = 4.0 / 3.0 * M_PI * (std::pow(kR + t - 1.5, 3) - std::pow(kR, 3)) * 1e-3;
    EXPECT_NEAR(v.fat, fatShell, 0.02 * fatShell);
    // The thickness everywhere is t.
    EXPECT_NEAR(res.report.thicknessMm.at("all").min, t, 0.2);
    EXPECT_NEAR(res.report.thicknessMm.at("all").max, t, 0.2);
}

TEST(Fat, AnchorsHoldTheSurfaceAndTheirNodes) {
    const double base = 8.0, Ro = kR + base;
    const auto set =
        strokeSet(base, {{{"point", {0.0, 0.0, Ro}}, {"radius_mm", 60.0}, {"alpha_mm", 8.0}}},
                  {{{"point", {0.0, 0.0, Ro}}, {"radius_mm", 15.0}}});
    fat::FatOptions o;
    o.stuffing.latticeMm = 4.0;
    o.fem.youngKPa = 0.5;  // soft, so that the free layer visibly sags
    const fat::FatResult res = fat::buildFatLayer(*sphereBody(), sphereLandmarks(), set, o);
    // No growth inside the anchor (only the settling of the surrounding layer remains).
    EXPECT_NEAR(radiusAlong(*res.envelope, Vec3d(0, 0, 1)), Ro, 0.3);
    // Full growth away from it (at 40 degrees the Wendland weight at chord 46.5 is 0.04).
    const Vec3d anchor(0.0, 0.0, Ro);
    double anchoredMax = 0.0, freeMax = 0.0;
    for (std::size_t i = 0; i < res.tets.points.size(); ++i) {
        const double d = (res.settled[i] - res.tets.points[i]).length();
        if ((res.tets.points[i] - anchor).length() < 15.0)
            anchoredMax = std::max(anchoredMax, d);
        else
            freeMax = std::max(freeMax, d);
    }
    EXPECT_EQ(anchoredMax, 0.0);
    EXPECT_GT(freeMax, 0.05);
}

TEST(Fat, BadStrokesAndOptionsAreRefused) {
    const auto body = sphereBody(2.0);
    const auto lm = sphereLandmarks();
    const auto o = unsettled();
    const auto expectAbout = [&](const fat::StrokeSet& s, const fat::FatOptions& opt,
                                 const std::string& what) {
        try {
            fat::buildFatLayer(*body, lm, s, opt);
            ADD_FAILURE() << "no error for " << what;
        } catch (const InvalidInput& e) {
            EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
        }
    };
    // A centre further off the body than its radius.
    expectAbout(
        strokeSet(8, {{{"point", {0.0, 0.0, 200.0}}, {"radius_mm", 40.0}, {"alpha_mm", 4.0}}}), o,
        "off the body");
    // A landmark the model lacks, a ray that never leaves the body.
    expectAbout(strokeSet(8, {{{"landmark", "navel"}, {"radius_mm", 40.0}, {"alpha_mm", 4.0}}}), o,
                "no landmark 'navel'");
    expectAbout(strokeSet(8, {{{"landmark", "l3_l4_disc"},
                               {"offset_mm", {0, 0, 500}},
                               {"toward", {0, 0, 1}},
                               {"radius_mm", 40.0},
                               {"alpha_mm", 4.0}}}),
                o, "never leaves the body");
    // Anchors covering everything.
    expectAbout(strokeSet(8, nlohmann::json::array(),
                          {{{"point", {0.0, 0.0, kR + 8.0}}, {"radius_mm", 500.0}}}),
                o, "no free region");
    fat::FatOptions neg = o;
    neg.baseThicknessMm = -2.0;
    expectAbout(strokeSet(8), neg, "negative");
    // Stroke files: unknown keys and wrong types name the key.
    EXPECT_THROW(fat::strokesFromJson({{"base_thickness_mm", 8}, {"colour", 1}}, "f"),
                 InvalidInput);
    EXPECT_THROW(fat::strokesFromJson({{"base_thickness_mm", -1}}, "f"), InvalidInput);
    EXPECT_THROW(
        fat::strokesFromJson({{"strokes", {{{"point", {0, 0, 0}}, {"alpha_mm", 1}}}}}, "f"),
        InvalidInput);
    EXPECT_THROW(fat::readFatPreset("nosuch"), InvalidInput);
    for (const auto& name : fat::fatPresetNames())
        EXPECT_NO_THROW(fat::readFatPreset(name)) << name;
    EXPECT_GE(fat::fatPresetNames().size(), 9u);
}

TEST(TetMesh, RegularTetrahedronDihedralAngles) {
    const Vec3d a(1, 1, 1), b(1, -1, -1), c(-1, 1, -1), d(-1, -1, 1);
    for (const double x : sim::dihedralAngles(a, b, c, d))
        EXPECT_NEAR(x, std::acos(1.0 / 3.0) * 180.0 / M_PI, 1e-9);
    EXPECT_NEAR(std::abs(sim::tetVolume(a, b, c, d)), 8.0 / 3.0, 1e-12);
}

namespace {
/// An analytic field: f(x) (negative inside) with its own sampler factory.
template <typename F>
sim::FieldSamplerFactory analytic(F f) {
    return [f]() -> sim::FieldSampler { return [f](const Vec3d& p) { return f(p); }; };
}
/// The region mask covering [lo, hi] at 2 mm voxels.
openvdb::BoolGrid::Ptr boxRegion(const Vec3d& lo, const Vec3d& hi) {
    auto g = openvdb::BoolGrid::create(false);
    g->setTransform(openvdb::math::Transform::createLinearTransform(2.0));
    g->tree().fill(
        openvdb::CoordBBox(openvdb::Coord::floor(lo / 2.0), openvdb::Coord::floor(hi / 2.0)), true,
        true);
    return g;
}
}  // namespace

TEST(Stuffing, SphericalShellHasGoodElementsAndItsVolume) {
    const double r1 = 40.0, r2 = 55.0;
    const auto f = [&](const Vec3d& p) { return std::max(p.length() - r2, r1 - p.length()); };
    sim::StuffingOptions o;
    o.latticeMm = 4.0;
    const sim::StuffingResult s =
        sim::isosurfaceStuffing(analytic(f), *boxRegion(Vec3d(-60), Vec3d(60)), o);
    const sim::TetQuality q = sim::tetQuality(s.mesh, 10.7, 164.8);
    EXPECT_EQ(q.inverted, 0u);
    EXPECT_EQ(s.degenerate, 0u);
    EXPECT_GT(q.minVolumeMm3, 0.0);
    const double exact = 4.0 / 3.0 * M_PI * (r2 * r2 * r2 - r1 * r1 * r1);
    EXPECT_NEAR(q.volumeMm3, exact, 0.01 * exact);
    // The quality the diagonal rule reaches (the paper's own rule is proved at 10.7 degrees).
    EXPECT_GE(q.minDihedralDeg, 9.0);
    EXPECT_LE(q.maxDihedralDeg, 170.0);
    // The boundary lies on the two spheres.
    double worst = 0.0;
    for (const auto& t : sim::boundaryFaces(s.mesh))
        for (int k = 0; k < 3; ++k) {
            const double r = s.mesh.points[t[k]].length();
            worst = std::max(worst, std::min(std::abs(r - r1), std::abs(r - r2)));
        }
    EXPECT_LT(worst, 1e-3);
    // Deterministic: the same mesh again.
    const sim::StuffingResult again =
        sim::isosurfaceStuffing(analytic(f), *boxRegion(Vec3d(-60), Vec3d(60)), o);
    EXPECT_EQ(again.mesh.tets, s.mesh.tets);
    EXPECT_EQ(again.mesh.points, s.mesh.points);
}

TEST(Stuffing, LocatedPointsInterpolateExactly) {
    const auto f = [](const Vec3d& p) { return p.length() - 30.0; };
    sim::StuffingOptions o;
    o.latticeMm = 5.0;
    const sim::StuffingResult s =
        sim::isosurfaceStuffing(analytic(f), *boxRegion(Vec3d(-35), Vec3d(35)), o);
    std::vector<Vec3d> pts;
    for (int i = 0; i < 50; ++i)
        pts.push_back(Vec3d(std::sin(i) * 20.0, std::cos(3 * i) * 15.0, i * 0.5 - 12.0));
    const sim::TetLocation loc = sim::locatePoints(s.mesh, pts);
    EXPECT_EQ(loc.outside, 0u);
    // An affine motion of the nodes moves every located point by the same map.
    std::vector<Vec3d> moved(s.mesh.points.size());
    const auto affine = [](const Vec3d& p) {
        return Vec3d(2 * p[0] + p[1], p[1] - 3.0, 0.5 * p[2] + p[0]);
    };
    for (std::size_t i = 0; i < moved.size(); ++i) moved[i] = affine(s.mesh.points[i]);
    const auto out = sim::interpolate(s.mesh, loc, moved);
    for (std::size_t i = 0; i < pts.size(); ++i)
        EXPECT_LT((out[i] - affine(pts[i])).length(), 1e-9);
}

TEST(TetFem, HangingBarMatchesTheAnalyticDeflection) {
    // A 20 x 20 x 100 mm bar clamped at its top, hanging under its own weight, nu = 0: the
    // 1-D solution is exact in 3-D, u(bottom) = rho g L^2 / (2 E).
    const double a = 10.0, L = 100.0;
    const auto f = [&](const Vec3d& p) {
        return std::max({std::abs(p[0]) - a, std::abs(p[1]) - a, -p[2], p[2] - L});
    };
    sim::StuffingOptions so;
    so.latticeMm = 5.0;
    const sim::StuffingResult s = sim::isosurfaceStuffing(
        analytic(f), *boxRegion(Vec3d(-12, -12, -2), Vec3d(12, 12, 102)), so);
    EXPECT_NEAR(sim::tetQuality(s.mesh).volumeMm3, 4.0 * a * a * L, 0.01 * 4.0 * a * a * L);
    std::vector<std::uint8_t> fixed(s.mesh.points.size(), 0);
    for (std::size_t i = 0; i < fixed.size(); ++i) fixed[i] = s.mesh.points[i][2] > L - 1e-6;
    sim::TetFemOptions o;
    o.youngKPa = 100.0;  // u(bottom) = 0.49 mm
    o.poisson = 0.0;
    o.densityKgM3 = 1000.0;
    sim::TetFemReport rep;
    const auto x = sim::settleUnderLoad(s.mesh, fixed, Vec3d(0, 0, -9810.0), o, &rep);
    EXPECT_TRUE(rep.converged);
    const double expected = 1000.0e-9 * 9810.0 * L * L / (2.0 * o.youngKPa);
    double sum = 0.0;
    int n = 0;
    for (std::size_t i = 0; i < x.size(); ++i)
        if (s.mesh.points[i][2] < 1e-6) {
            sum += s.mesh.points[i][2] - x[i][2];
            ++n;
        }
    ASSERT_GT(n, 0);
    EXPECT_NEAR(sum / n, expected, 0.02 * expected);
    // Fixed nodes do not move; without any fixed node the system is refused.
    for (std::size_t i = 0; i < x.size(); ++i)
        if (fixed[i]) {
            EXPECT_EQ(x[i], s.mesh.points[i]);
        }
    EXPECT_THROW(sim::settleUnderLoad(s.mesh, std::vector<std::uint8_t>(fixed.size(), 1),
                                      Vec3d(0, 0, -9810.0), o),
                 InvalidInput);
}

TEST(FatRegions, LandmarksSplitTheBody) {
    io::Landmarks lm;
    lm.points["femoral_head_left"] = Vec3d(85, 0, 850);
    lm.points["femoral_head_right"] = Vec3d(-85, 0, 850);
    lm.points["l3_l4_disc"] = Vec3d(0, 40, 980);
    const fat::BodyFrame f = fat::bodyFrame(lm, 0.0, 1650.0, "b");
    EXPECT_EQ(fat::bodyRegion(Vec3d(0, -120, 1050), f), "abdomen");
    EXPECT_EQ(fat::bodyRegion(Vec3d(0, 150, 1050), f), "back");
    EXPECT_EQ(fat::bodyRegion(Vec3d(170, 0, 900), f), "hips");
    EXPECT_EQ(fat::bodyRegion(Vec3d(100, 0, 600), f), "thighs");
    EXPECT_EQ(fat::bodyRegion(Vec3d(230, 0, 1150), f), "arms");
    EXPECT_EQ(fat::bodyRegion(Vec3d(0, -120, 1250), f), "chest");
    EXPECT_EQ(fat::bodyRegion(Vec3d(0, 0, 1550), f), "other");
    const auto d = fat::distribution({4.0, 1.0, 3.0, 2.0, 5.0});
    EXPECT_EQ(d.count, 5u);
    EXPECT_DOUBLE_EQ(d.median, 3.0);
    EXPECT_DOUBLE_EQ(d.min, 1.0);
    EXPECT_DOUBLE_EQ(d.max, 5.0);
    EXPECT_EQ(fat::toJson(fat::distribution({})).dump(), R"({"count":0})");
    EXPECT_THROW(fat::bodyFrame(io::Landmarks{}, 0.0, 1.0, "b"), InvalidInput);
}

TEST(FatCli, LayersTheDefaultBodyAndRefusesBadInput) {
    test::ScratchDir dir("fat-cli");
    const std::string body = dir.file("body"), out = dir.file("fat");
    // A 4 mm body level set and a 10 mm stuffing lattice keep the command's run short; the
    // layer's accuracy is tested on the library above.
    ASSERT_EQ(test::runFemo("-q body --voxel 4 --out " + body).status, 0);
    auto r = test::runFemo("-q fat " + body + " --preset average --lattice 10 --out " + out);
    ASSERT_EQ(r.status, 0) << r.err;
    for (const char* f : {"model.vdb", "envelope.ply", "fat.vtu", "report.json"})
        EXPECT_TRUE(std::filesystem::exists(out + "/" + f)) << f;
    openvdb::MetaMap meta;
    const auto grids = io::readVdb(out + "/model.vdb", &meta);
    std::set<int> ids;
    for (const auto& g : grids) ids.insert(tissueIdOf(*g));
    EXPECT_TRUE(ids.count(1) && ids.count(2) && ids.count(3));
    EXPECT_TRUE(meta.getMetadata<openvdb::StringMetadata>("femo:maternal_landmarks"));
    const auto rep = io::readJson(out + "/report.json");
    // The average preset's abdomen sits at the pregnant figures (about 11-15 mm).
    const double abdomen = rep["thickness_mm"]["abdomen"]["median"].get<double>();
    EXPECT_GT(abdomen, 9.0);
    EXPECT_LT(abdomen, 18.0);
    EXPECT_GT(rep["thickness_mm"]["hips"]["median"].get<double>(), abdomen);
    EXPECT_EQ(rep["stuffing"]["inverted"].get<int>(), 0);
    EXPECT_TRUE(rep["envelope_mesh"]["closed"].get<bool>());
    EXPECT_TRUE(rep["settling"]["converged"].get<bool>());
    // The settled layer keeps the sculpted volume (fat is nearly incompressible).
    EXPECT_LT(std::abs(rep["volumes_ml"]["change_percent"].get<double>()), 2.0);

    // Bad input: one line, non-zero exit, nothing written.
    for (const auto& [args, lead] : std::vector<std::pair<std::string, std::string>>{
             {"--preset nosuch", "femo: error: nosuch: no such fat preset"},
             {"--preset average --thickness -3", "femo: error: --thickness:"},
             {"--preset average --skin 0", "femo: error: --skin:"},
             {"", "femo: error: --preset:"}}) {
        const std::string bad = dir.file("bad");
        r = test::runFemo("-q fat " + body + " " + args + " --out " + bad);
        EXPECT_NE(r.status, 0) << args;
        EXPECT_EQ(r.err.rfind(lead, 0), 0u) << args << ": " << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_FALSE(std::filesystem::exists(bad)) << args;
    }
    r = test::runFemo("-q fat " + dir.file("missing.vdb") + " --preset average --out " +
                      dir.file("bad"));
    EXPECT_NE(r.status, 0);
    EXPECT_EQ(r.err.rfind("femo: error: " + dir.file("missing.vdb") + ":", 0), 0u) << r.err;
}

namespace {

/// A tall ellipsoid body (radii 150 x 120 x 400 mm, 2 mm voxels) holding an ellipsoidal UFU
/// (tissue 10) with a spherical fetus (tissue 20) close to its anterior wall, and the maternal
/// landmarks: the posture's test model.
struct PostureModel {
    openvdb::GridPtrVec grids;
    io::Landmarks landmarks;
};

openvdb::FloatGrid::Ptr ellipsoid(const Vec3d& c, const Vec3d& r, double voxel, int id,
                                  const std::string& name) {
    // The exact distance is not needed: the ellipsoid's level set from its mesh.
    auto unit = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(1.0f, openvdb::Vec3f(0.f),
                                                                         0.02f, 3.0f);
    TriangleMesh m = meshFromLevelSet(*unit);
    for (auto& p : m.points)
        p = openvdb::Vec3s(float(c[0] + r[0] * p[0]), float(c[1] + r[1] * p[1]),
                           float(c[2] + r[2] * p[2]));
    auto g = levelSetFromMesh(m, voxel, 3.0f);
    g->setName(name);
    stampTissueMetadata(*g, id, 0);
    return g;
}

PostureModel postureModel() {
    PostureModel m;
    m.grids.push_back(ellipsoid(Vec3d(0, 0, 0), Vec3d(150, 120, 400), 2.0, 1, "body"));
    m.grids.push_back(ellipsoid(Vec3d(0, -62, 0), Vec3d(45, 45, 85), 1.0, 10, "uterine_wall"));
    m.grids.push_back(ellipsoid(Vec3d(0, -62, 10), Vec3d(25, 25, 40), 1.0, 20, "fetal_body"));
    m.landmarks.points["femoral_head_left"] = Vec3d(60, 0, -110);
    m.landmarks.points["femoral_head_right"] = Vec3d(-60, 0, -110);
    m.landmarks.points["l3_l4_disc"] = Vec3d(0, 60, 0);
    return m;
}

}  // namespace

// The posture's typed report as report.json writes it: the keys a reader looks for, null for
// the absent fetus and fat layer, the fat's timing only with a fat layer, the insertion nested.
TEST(Posture, ReportRoundTripsThroughJson) {
    fat::PostureReport r;
    r.angleDeg = 20.0;
    r.axis = Vec3d(1, 0, 0);
    r.ufuRotation.aboutAxisDeg = 19.5;
    r.leastWallMarginMm = 10.1;
    r.insertion.converged = true;
    nlohmann::json j = nlohmann::json::parse(fat::toJson(r).dump());
    for (const char* key :
         {"angle_deg", "axis", "pivot", "sign_convention", "ufu_rotation", "least_wall_margin_mm",
          "fetus_to_skin_mm", "body_volume_ml", "envelope_closed", "layered", "fat_settling",
          "insertion", "timing_seconds", "seconds"})
        EXPECT_TRUE(j.contains(key)) << key;
    EXPECT_EQ(j["ufu_rotation"]["about_axis_deg"].get<double>(), 19.5);
    EXPECT_EQ(j["axis"][0].get<double>(), 1.0);
    EXPECT_TRUE(j["fetus_to_skin_mm"].is_null());
    EXPECT_TRUE(j["fat_settling"].is_null());
    EXPECT_FALSE(j["timing_seconds"].contains("fat_settling"));
    EXPECT_TRUE(j["insertion"]["converged"].get<bool>());

    r.fetusToSkinMm = fat::PostureFetusToSkin{30.0, 26.0};
    r.layered = true;
    r.fatSettling = fat::PostureFatSettling{{}, Vec3d(0, -9810, -9810)};
    r.timingSeconds.fatSettling = 2.0;
    j = nlohmann::json::parse(fat::toJson(r).dump());
    EXPECT_EQ(j["fetus_to_skin_mm"]["change"].get<double>(), -4.0);
    EXPECT_EQ(j["fat_settling"]["load_change_mm_s2"][2].get<double>(), -9810.0);
    EXPECT_TRUE(j["fat_settling"].contains("stuffing"));
    EXPECT_EQ(j["fat_settling"]["settling"], nlohmann::json({{"settled", false}}));
    EXPECT_EQ(j["timing_seconds"]["fat_settling"].get<double>(), 2.0);
}

TEST(Posture, TurnsTheUfuByTheAngleAndKeepsTheMargin) {
    const PostureModel m = postureModel();
    fat::PostureOptions o;
    o.angleDeg = 20.0;
    const fat::PostureResult r = fat::standingPosture(m.grids, m.landmarks, o);
    // The UFU's rotation is the requested one about the femoral-head axis.
    EXPECT_NEAR(r.report.ufuRotation.aboutAxisDeg, 20.0, 1e-6);
    EXPECT_LT(r.report.ufuRotation.axisDeviationDeg, 1e-4);
    // The fundus went anteriorly and inferiorly: the UFU's top point (0, -62, 85) turned.
    const auto& wall = *openvdb::gridPtrCast<openvdb::FloatGrid>(r.grids[1]);
    const openvdb::math::Mat3d R = shape::rotationAbout(Vec3d(1, 0, 0), 20.0 * M_PI / 180.0);
    const Vec3d pivot(0, 0, -110), fundus(0, -62, 85);
    const Vec3d moved = pivot + R * (fundus - pivot);
    EXPECT_LT(moved[1], fundus[1]);
    EXPECT_LT(moved[2], fundus[2]);
    {
        const auto acc = wall.getConstAccessor();
        const double phi =
            openvdb::tools::BoxSampler::sample(acc, wall.transform().worldToIndex(moved));
        EXPECT_NEAR(phi, 0.0, 0.6);  // the turned fundus is on the turned wall
    }
    // The wall yielded and kept the margin; the envelope is closed.
    EXPECT_TRUE(r.insertion.report.deformed);
    EXPECT_GE(r.report.leastWallMarginMm, 9.5);
    EXPECT_TRUE(r.report.envelopeClosed);
    ASSERT_TRUE(r.report.fetusToSkinMm);
    EXPECT_LT(r.report.fetusToSkinMm->afterMm, r.report.fetusToSkinMm->beforeMm);  // came forward
}

TEST(Posture, RefusesBadAnglesAndModelsWithoutFemoralHeads) {
    const PostureModel m = postureModel();
    fat::PostureOptions o;
    o.angleDeg = 55.0;
    EXPECT_THROW(fat::standingPosture(m.grids, m.landmarks, o), InvalidInput);
    o.angleDeg = -1.0;
    EXPECT_THROW(fat::standingPosture(m.grids, m.landmarks, o), InvalidInput);
    o.angleDeg = 20.0;
    io::Landmarks lm = m.landmarks;
    lm.points.erase("femoral_head_left");
    EXPECT_THROW(fat::standingPosture(m.grids, lm, o), InvalidInput);
    // The command: one line, nothing written.
    test::ScratchDir dir("posture-cli");
    openvdb::MetaMap meta;
    io::storeModelLandmarks(meta, m.landmarks);
    io::writeVdb(dir.file("model.vdb"), m.grids, meta);
    io::writeVdb(dir.file("bare.vdb"), m.grids);
    for (const auto& [args, lead] : std::vector<std::pair<std::string, std::string>>{
             {dir.file("model.vdb") + " --angle 70", "femo: error: --angle:"},
             {dir.file("bare.vdb"), "femo: error: " + dir.file("bare.vdb") + ":"}}) {
        const auto run = test::runFemo("-q posture " + args + " --out " + dir.file("out"));
        EXPECT_NE(run.status, 0) << args;
        EXPECT_EQ(run.err.rfind(lead, 0), 0u) << run.err;
        EXPECT_EQ(std::count(run.err.begin(), run.err.end(), '\n'), 1) << run.err;
        EXPECT_FALSE(std::filesystem::exists(dir.file("out")));
    }
    // Without -q too: the flag is refused before any progress line (and before the model is
    // read: a missing model is not what is reported).
    for (const std::string& model : {dir.file("model.vdb"), dir.file("missing.vdb")}) {
        const auto run = test::runFemo("posture " + model + " --angle 80 --out " + dir.file("out"));
        EXPECT_EQ(run.status, 1);
        EXPECT_EQ(run.err,
                  "femo: error: --angle: the standing rotation must be in [0, 50] "
                  "degrees\n");
        EXPECT_EQ(run.out, "");
    }
}

namespace {
std::uint64_t gridHash(const openvdb::FloatGrid& g) {
    std::uint64_t h = 1469598103934665603ull;
    const auto mix = [&](std::uint64_t v) { h = (h ^ v) * 1099511628211ull; };
    for (auto it = g.cbeginValueOn(); it; ++it) {
        const openvdb::Coord c = it.getCoord();
        float v = *it;
        std::uint32_t bits;
        std::memcpy(&bits, &v, 4);
        mix(std::uint64_t(std::uint32_t(c[0])) << 32 | std::uint32_t(c[1]));
        mix(std::uint64_t(std::uint32_t(c[2])) << 32 | bits);
    }
    return h;
}
}  // namespace

TEST(Fat, SameLayerWithOneAndTwoThreads) {
    const auto set =
        strokeSet(6.0, {{{"point", {0.0, 0.0, kR + 6.0}}, {"radius_mm", 50.0}, {"alpha_mm", 5.0}}});
    fat::FatOptions o;
    o.stuffing.latticeMm = 5.0;
    o.fem.youngKPa = 1.0;
    const auto body = sphereBody(2.0);
    const auto run = [&](int threads) {
        tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
        return fat::buildFatLayer(*body, sphereLandmarks(), set, o);
    };
    const fat::FatResult a = run(1), b = run(2);
    EXPECT_EQ(a.tets.tets, b.tets.tets);
    EXPECT_EQ(a.tets.points, b.tets.points);
    EXPECT_EQ(a.settled, b.settled);
    EXPECT_EQ(a.envelopeMesh.points, b.envelopeMesh.points);
    EXPECT_EQ(gridHash(*a.fat), gridHash(*b.fat));
    EXPECT_EQ(gridHash(*a.skin), gridHash(*b.skin));
    const nlohmann::json ja = fat::toJson(a.report), jb = fat::toJson(b.report);
    EXPECT_EQ(ja["volumes_ml"].dump(), jb["volumes_ml"].dump());
    EXPECT_EQ(ja["thickness_mm"].dump(), jb["thickness_mm"].dump());
}
