// Tests of the growth charts, the implicit primitives and the UFU phantoms.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/phantom/fetus_shape.h"
#include "libfemo/phantom/growth.h"
#include "libfemo/phantom/phantom.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/shape/measure.h"
#include "tests/phantom_test_support.h"
#include "tests/test_support.h"

using namespace femo;
using namespace femo::phantom;
using namespace femo::shape;
using namespace femo::phantom_test;

TEST(Growth, PublishedAnchorValues) {
    // Hadlock 1991: 1559 g at 30 weeks, 3619 g at 40 weeks
    EXPECT_NEAR(growth::fetalWeight(30).median, 1559.0, 2.0);
    EXPECT_NEAR(growth::fetalWeight(40).median, 3619.0, 3.0);
    // Robinson: CRL(10 w) ~ 33 mm, and the inverse formula
    EXPECT_NEAR(growth::crownRumpLength(10).median, 33.0, 1.0);
    EXPECT_NEAR(growth::gaFromCrownRump(growth::crownRumpLength(9.0).median), 9.0, 1e-9);
    // Hadlock 1984 medians at 30 weeks (cm -> mm)
    EXPECT_NEAR(growth::biparietalDiameter(30).median, 75.7, 0.2);
    EXPECT_NEAR(growth::femurLength(30).median, 58.4, 0.2);
    // Hadlock 1985 EFW of the chart medians at 30 weeks is close to the 1991 standard
    const double efw = growth::hadlockEfw(growth::headCircumference(30).median,
                                          growth::abdominalCircumference(30).median,
                                          growth::femurLength(30).median);
    EXPECT_TRUE(growth::fetalWeight(30).contains(efw)) << efw;
    // bands bracket the median and widen with age
    for (double ga : {16.0, 24.0, 32.0, 40.0}) {
        for (auto c : {growth::headCircumference(ga), growth::abdominalCircumference(ga),
                       growth::femurLength(ga), growth::biparietalDiameter(ga)}) {
            EXPECT_LT(c.p5, c.median);
            EXPECT_GT(c.p95, c.median);
        }
    }
    // circle perimeter
    EXPECT_NEAR(ellipsePerimeter(10, 10), 20 * M_PI, 1e-9);
}

TEST(Implicit, EllipsoidDistanceIsExact) {
    const Vec3d semi(30, 18, 9);
    const Mat3d rot = rotationAbout(Vec3d(1, 2, 3), 0.7);
    const Vec3d c(5, -3, 2);
    auto e = ellipsoid(c, rot, semi);
    std::vector<Vec3d> surf;
    for (int i = 0; i <= 400; ++i) {
        const double th = M_PI * i / 400;
        for (int j = 0; j < 800; ++j) {
            const double ph = 2 * M_PI * j / 800;
            const Vec3d l(semi[0] * std::sin(th) * std::cos(ph),
                          semi[1] * std::sin(th) * std::sin(ph), semi[2] * std::cos(th));
            surf.push_back(c + rot * l);
        }
    }
    std::mt19937 gen(3);
    std::uniform_real_distribution<double> u(-40, 40);
    double worst = 0.0;
    for (int k = 0; k < 60; ++k) {
        const Vec3d p = c + Vec3d(u(gen), u(gen), u(gen)) * 0.8;
        const double d = e->distance(p);
        worst = std::max(worst, std::abs(std::abs(d) - bruteDistance(surf, p)));
    }
    EXPECT_LT(worst, 0.08);  // sampling resolution of the brute force (~0.12 mm spacing)
    EXPECT_LT(e->distance(c), 0.0);
    EXPECT_NEAR(e->distance(c + rot * Vec3d(0, 0, 9)), 0.0, 1e-9);
    // exact values on the axes and continuity across the symmetry planes, where the root
    // finder starts next to its pole (the Newton iteration must not stall there)
    EXPECT_NEAR(e->distance(c + rot * Vec3d(0, 0, 10)), 1.0, 1e-9);
    EXPECT_NEAR(e->distance(c + rot * Vec3d(41, 0, 0)), 11.0, 1e-9);
    EXPECT_NEAR(e->distance(c + rot * Vec3d(0, 0, -2)), -7.0, 1e-9);
    for (const Vec3d& q : {Vec3d(20, 14, 0), Vec3d(50, 3, 0), Vec3d(2, 30, 0), Vec3d(10, 5, 0)}) {
        const double d0 = e->distance(c + rot * q);
        const double d1 = e->distance(c + rot * (q + Vec3d(0, 0, 1e-7)));
        EXPECT_NEAR(d0, d1, 1e-6) << q;
        EXPECT_TRUE(std::isfinite(d0));
    }
}

TEST(Implicit, RoundConeAndCsg) {
    auto rc = roundCone(Vec3d(0, 0, 0), Vec3d(0, 0, 40), 10, 4);
    EXPECT_NEAR(rc->distance(Vec3d(0, 0, -15)), 5.0, 1e-9);  // below the big sphere
    EXPECT_NEAR(rc->distance(Vec3d(0, 0, 50)), 6.0, 1e-9);   // above the small sphere
    EXPECT_LT(rc->distance(Vec3d(0, 0, 20)), 0.0);
    // the flank: distance to the tangent cone line
    const double sinA = 6.0 / 40.0;
    const Vec3d p(30, 0, 20);
    const double ref = [&] {
        // point-to-line in the (r, z) half-plane along the tangent
        const double cosA = std::sqrt(1 - sinA * sinA);
        const openvdb::Vec2d n(cosA, sinA);  // outward normal of the flank
        return (openvdb::Vec2d(30, 20) - openvdb::Vec2d(10 * cosA, 10 * sinA)).dot(n);
    }();
    EXPECT_NEAR(rc->distance(p), ref, 1e-9);
    auto s1 = sphere(Vec3d(0), 10), s2 = sphere(Vec3d(15, 0, 0), 10);
    EXPECT_NEAR(unite({s1, s2})->distance(Vec3d(-12, 0, 0)), 2.0, 1e-12);
    EXPECT_NEAR(intersect({s1, s2})->distance(Vec3d(7.5, 0, 0)), -2.5, 1e-12);
    EXPECT_NEAR(subtract(s1, {s2})->distance(Vec3d(4, 0, 0)), -1.0, 1e-12);  // 1 mm from the hole
    // the smooth union only ever lowers the value, by at most k/4
    auto su = smoothUnion({s1, s2}, 8.0);
    for (double x = -12; x < 27; x += 0.7) {
        const Vec3d q(x, 3, 1);
        const double m = std::min(s1->distance(q), s2->distance(q));
        EXPECT_LE(su->distance(q), m + 1e-12);
        EXPECT_GE(su->distance(q), m - 2.0 - 1e-12);
    }
    EXPECT_NEAR(offset(s1, 3.0)->distance(Vec3d(20, 0, 0)), 7.0, 1e-12);
}

TEST(Implicit, SuperquadricNearExact) {
    const Vec3d semi(40, 25, 60);
    auto sq = superquadric(Vec3d(0), Mat3d::identity(), semi, 0.5, 0.8);
    // zero set: points (on rays) where the inside-outside function is 1 have distance 0
    for (int i = 0; i < 50; ++i) {
        const double a = 0.3 + 0.1 * i;
        const Vec3d dir = Vec3d(std::cos(a), std::sin(a) * 0.7, std::sin(2 * a)).unitSafe();
        const double r = rayToSurface(*sq, Vec3d(0), dir, 200);
        EXPECT_NEAR(sq->distance(dir * r), 0.0, 1e-3);
        // near the surface the value tracks the distance along the normal
        const Vec3d p = dir * r;
        Vec3d g;
        for (int k = 0; k < 3; ++k) {
            Vec3d a1 = p, b1 = p;
            a1[k] += 1e-3;
            b1[k] -= 1e-3;
            g[k] = sq->distance(a1) - sq->distance(b1);
        }
        g.normalize();
        EXPECT_NEAR(sq->distance(p + g * 2.0), 2.0, 0.05);
    }
}

TEST(Phantom, BadOptionsAreRejected) {
    // the library names the PhantomOptions field and says why
    auto build = [](const PhantomOptions& o) { return [o] { (void)buildPhantom(o, table()); }; };
    PhantomOptions o;
    o.gaWeeks = 45;
    expectInvalidInput(build(o), "gaWeeks", "45 weeks is outside the MRI range 24-40 weeks");
    o.gaWeeks = 20.5;
    expectInvalidInput(build(o), "gaWeeks", "20.5 weeks is outside the MRI range 24-40 weeks");
    o.modality = Modality::Us;
    expectInvalidInput(build(o), "gaWeeks", "outside the ultrasound range 6-13 weeks");
    o = PhantomOptions();
    o.gaWeeks = std::nan("");
    expectInvalidInput(build(o), "gaWeeks", "gestational age is not a number");
    o = PhantomOptions();
    o.obliqueYDeg = 70.0;
    expectInvalidInput(build(o), "obliqueYDeg", "within +/-60 degrees");
    o = PhantomOptions();
    o.spacingMm = openvdb::Vec3d(1.0, 0.01, 1.0);
    expectInvalidInput(build(o), "spacingMm", "between 0.05 and 20 mm");
    o = PhantomOptions();
    o.truthHalfWidthVoxels = 2.0f;
    expectInvalidInput(build(o), "truthHalfWidthVoxels", ">= 3 voxels");
    o = PhantomOptions();
    o.realism.boundaryNoise = 1.5;
    expectInvalidInput(build(o), "realism.boundaryNoise", "probability (0-1)");
    o = PhantomOptions();
    o.realism.holes = -1;
    expectInvalidInput(build(o), "realism.holes", "the count must be 0-10000");
    o = PhantomOptions();
    o.realism.missingSlab = 1001;
    expectInvalidInput(build(o), "realism.missingSlab", "the slab must be 0-1000 slices");
    expectInvalidInput([] { parseModality("ct"); }, "modality", "unknown modality 'ct'");
    expectInvalidInput([] { parsePresentation("sideways"); }, "presentation",
                       "unknown presentation 'sideways'");
    expectInvalidInput([] { parsePlacentaSite("inside"); }, "placenta",
                       "unknown placenta site 'inside'");
    expectInvalidInput([] { parseBladderState("half"); }, "maternalBladder",
                       "unknown bladder state 'half'");
}

TEST(Phantom, UltrasoundBiometryAndLabels) {
    for (double ga : {7.0, 10.0}) {
        PhantomOptions o;
        o.modality = Modality::Us;
        o.gaWeeks = ga;
        o.seed = 5;
        const Phantom ph = buildPhantom(o, table());
        // each measurement against the chart's 5th-95th percentiles at this age
        const auto& b = ph.report["biometry"]["fetus1"];
        const auto& sac = ph.report["gestational_sac"];
        EXPECT_TRUE(withinP5P95(b["crl_mm"]["value"].get<double>(), growth::crownRumpLength(ga)))
            << "CRL at " << ga << " weeks";
        // mean sac diameter: the mean of the sac's three diameters
        const auto& semi = sac["semi_axes_mm"];
        const double msd =
            2.0 * (semi[0].get<double>() + semi[1].get<double>() + semi[2].get<double>()) / 3.0;
        EXPECT_TRUE(withinP5P95(msd, growth::meanSacDiameter(ga))) << "MSD at " << ga << " weeks";
        // yolk sac: the diameter of the yolk-sac tissue (a sphere) from its bounds
        const TissueShape* yolk = ph.tissue(tissue::kYolkSac);
        ASSERT_TRUE(yolk);
        const double ys = yolk->shape->bounds().extents()[0];
        EXPECT_NEAR(ys, sac["yolk_sac_diameter_mm"]["value"].get<double>(), 1e-6);
        EXPECT_TRUE(withinP5P95(ys, growth::yolkSacDiameter(ga)))
            << "yolk sac at " << ga << " weeks";
        EXPECT_NEAR(ph.geometry.spacing[0], 0.6, 1e-12);
        auto labels = sampleLabels(ph);
        const auto counts = labelVoxelCounts(*labels);
        for (int id : {tissue::kUterineWall, tissue::kPlacenta, tissue::kAmnioticFluid,
                       tissue::kUmbilicalCord, tissue::kEndometrium, tissue::kTrophoblast,
                       tissue::kYolkSac, tissue::kGestationalSac, tissue::kFetalBody})
            EXPECT_GT(counts.count(id) ? counts.at(id) : 0, 0) << id;
        // no MRI-only labels
        for (int id : {tissue::kMaternalBody, tissue::kFetalBrain, tissue::kFetalLungs})
            EXPECT_EQ(counts.count(id), 0u) << id;
    }
}

TEST(PhantomCli, SameSeedSameBytesAndBadInputWritesNothing) {
    test::ScratchDir dir("phantom_cli");
    const std::string a = dir.file("a"), b = dir.file("b");
    const std::string args =
        " phantom --ga 9 --modality us --seed 4 --truth-voxel 1 --truth-max-voxel 1 --out ";
    auto r1 = test::runFemo(args + a);
    ASSERT_EQ(r1.status, 0) << r1.err;
    auto r2 = test::runFemo(args + b);
    ASSERT_EQ(r2.status, 0) << r2.err;
    for (const char* f : {"labels.nii.gz", "landmarks.json", "phantom.json", "truth.vdb"}) {
        EXPECT_EQ(io::readFile(a + "/" + f), io::readFile(b + "/" + f)) << f;
    }
    // and the truth grids are the same grids
    const auto ga = io::readVdb(a + "/truth.vdb"), gb = io::readVdb(b + "/truth.vdb");
    ASSERT_EQ(ga.size(), gb.size());
    ASSERT_GT(ga.size(), 5u);
    for (std::size_t i = 0; i < ga.size(); ++i) {
        EXPECT_EQ(ga[i]->getName(), gb[i]->getName());
        EXPECT_EQ(ga[i]->activeVoxelCount(), gb[i]->activeVoxelCount());
    }
    const auto rep = io::readJson(a + "/phantom.json");
    EXPECT_EQ(rep["parameters"]["seed"].get<int>(), 4);
    EXPECT_TRUE(rep["biometry"]["fetus1"].contains("crl_mm"));
    // bad input: one line naming the flag and why, exit 1, nothing written
    struct Bad {
        const char* args;
        const char* line;
    };
    const Bad bads[] = {
        {" phantom --ga 45 --out ",
         "femo: error: --ga: gestational age 45 weeks is outside the MRI range 24-40 "
         "weeks\n"},
        {" phantom --ga 20 --modality us --out ",
         "femo: error: --ga: gestational age 20 weeks is outside the ultrasound range 6-13 "
         "weeks\n"},
        {" phantom --ga 30 --presentation sideways --out ",
         "femo: error: --presentation: unknown presentation 'sideways' (expected cephalic, breech "
         "or transverse)\n"},
        {" phantom --ga 30 --oblique 0,70 --out ",
         "femo: error: --oblique: oblique angles must be within +/-60 degrees\n"},
        {" phantom --ga 30 --spacing 0.01 --out ",
         "femo: error: --spacing: spacing must be 0 (default) or between 0.05 and 20 mm\n"},
        {" phantom --ga 30 --noise 2 --out ",
         "femo: error: --noise: boundary noise is a probability (0-1)\n"},
        {" phantom --ga 30 --holes 20000 --out ",
         "femo: error: --holes: the count must be 0-10000\n"},
    };
    for (const Bad& bad : bads) {
        const std::string out = dir.file("bad");
        auto r = test::runFemo(std::string(bad.args) + out);
        EXPECT_EQ(r.status, 1) << bad.args << r.err;
        EXPECT_EQ(r.err, bad.line) << bad.args;
        EXPECT_FALSE(std::filesystem::exists(out)) << bad.args;
    }
}
