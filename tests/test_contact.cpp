// UFU/body penalty contact (libfemo/sim/contact.h): the intersection volume against the
// sphere-sphere lens formula, its gradient against finite differences, determinism, errors.
#include <gtest/gtest.h>
#include <openvdb/openvdb.h>
#include <tbb/task_arena.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <iostream>

#include "libfemo/core/error.h"
#include "libfemo/core/mesh.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/sim/contact.h"

using namespace femo;
using namespace femo::sim;
using openvdb::Vec3d;

namespace {

constexpr double kPi = 3.14159265358979323846;

openvdb::FloatGrid::Ptr sphereLs(const Vec3d& c, double r, double h) {
    openvdb::initialize();
    return shape::levelSetOfShape(*shape::sphere(c, r), h, 3.0f);
}

double ballVolume(double r) {
    return 4.0 / 3.0 * kPi * r * r * r;
}

/// Volume of the intersection of two balls of radii r1, r2 whose centres are d apart
/// (Weisstein, "Sphere-Sphere Intersection", MathWorld, eq. 16):
/// V = pi (r1 + r2 - d)^2 (d^2 + 2 d r2 - 3 r2^2 + 2 d r1 + 6 r1 r2 - 3 r1^2) / (12 d).
double lensVolume(double r1, double r2, double d) {
    if (d >= r1 + r2) return 0.0;
    if (d <= std::abs(r1 - r2)) return ballVolume(std::min(r1, r2));
    const double a = r1 + r2 - d;
    return kPi * a * a *
           (d * d + 2 * d * r2 - 3 * r2 * r2 + 2 * d * r1 + 6 * r1 * r2 - 3 * r1 * r1) / (12 * d);
}

/// Area of the part of sphere 2 (radius r2) inside ball 1 (radius r1, centres d apart): a cap
/// of height r2 - x, x = (d^2 + r2^2 - r1^2) / (2 d) the distance from centre 2 to the plane of
/// the intersection circle; area 2 pi r2 (r2 - x) (Archimedes' hat-box theorem).
double capArea(double r1, double r2, double d) {
    if (d >= r1 + r2) return 0.0;
    if (d + r2 <= r1) return 4 * kPi * r2 * r2;
    if (d + r1 <= r2) return 0.0;
    const double x = (d * d + r2 * r2 - r1 * r1) / (2 * d);
    return 2 * kPi * r2 * (r2 - x);
}

/// N equal-area samples of a sphere (Fibonacci lattice), outward normals, areas 4 pi r^2 / N.
struct Samples {
    std::vector<Vec3d> p, n;
    std::vector<double> a;
};
Samples fibonacciSphere(const Vec3d& c, double r, int count) {
    Samples s;
    const double golden = kPi * (3.0 - std::sqrt(5.0));
    for (int i = 0; i < count; ++i) {
        const double z = 1.0 - (2.0 * i + 1.0) / count;
        const double rho = std::sqrt(1.0 - z * z);
        const Vec3d u(rho * std::cos(golden * i), rho * std::sin(golden * i), z);
        s.p.push_back(c + r * u);
        s.n.push_back(u);
        s.a.push_back(4.0 * kPi * r * r / count);
    }
    return s;
}

double volumeOf(const openvdb::FloatGrid& ufu, const openvdb::FloatGrid& body, double margin,
                double sampleVoxel = 0.0) {
    ContactOptions o;
    o.marginMm = margin;
    o.sampleVoxelMm = sampleVoxel;
    return intersectionVolume(ufu, body, o).volumeMm3;
}

/// The UFU grid moved rigidly by @a t (only its transform changes).
openvdb::FloatGrid::Ptr moved(const openvdb::FloatGrid& g, const Vec3d& t) {
    auto c = g.deepCopy();
    c->transform().postTranslate(t);
    return c;
}

}  // namespace

// Y = vol(ball 1 of radius r1 + m) - lens, for disjoint, partial and contained placements.
TEST(Contact, TwoSpheresMatchLensFormula) {
    const double h = 0.5, r1 = 20.0, r2 = 30.0;
    const auto body = sphereLs(Vec3d(0.0), r2, h);
    const auto ufu = sphereLs(Vec3d(0.0), r1, h);
    for (double margin : {0.0, 4.0}) {
        const double r = r1 + margin;
        const auto wide = widenedForMargin(*ufu, ContactOptions{margin});
        for (double d : {0.0, 2.7, 17.3, 26.1, 33.9, 41.6, 58.4}) {
            const auto u = moved(*wide, Vec3d(d, 0.0, 0.0));
            const double y = volumeOf(*u, *body, margin);
            const double truth = ballVolume(r) - lensVolume(r, r2, d);
            const double err = std::abs(y - truth);
            std::cout << "  margin " << margin << " d " << d << ": Y " << y << " truth " << truth
                      << " err " << 100.0 * err / std::max(truth, 1e-12) << " % of Y, "
                      << 100.0 * err / ballVolume(r) << " % of the ball\n";
            if (truth == 0.0) {
                EXPECT_EQ(y, 0.0) << "contained, d = " << d;  // deeper than eps: exactly 0
            } else {
                EXPECT_LT(err, 0.015 * truth) << "margin " << margin << " d " << d;
            }
        }
    }
}

// A too-thin UFU band is widened inside the call, with the same result as a pre-widened grid.
TEST(Contact, ThinBandIsWidenedForTheMargin) {
    const double h = 0.5;
    const auto body = sphereLs(Vec3d(0.0), 30.0, h);
    const auto ufu = sphereLs(Vec3d(26.1, 0.0, 0.0), 20.0, h);
    ContactOptions o;
    o.marginMm = 6.0;
    ASSERT_LT(ufu->background(), 6.0f);
    const IntersectionVolume a = intersectionVolume(*ufu, *body, o);
    EXPECT_TRUE(a.bandWidened);
    const auto wide = widenedForMargin(*ufu, o);
    EXPECT_GE(wide->background(), 6.0f + 2 * h);
    const IntersectionVolume b = intersectionVolume(*wide, *body, o);
    EXPECT_FALSE(b.bandWidened);
    EXPECT_EQ(a.volumeMm3, b.volumeMm3);
    const double truth = ballVolume(26.0) - lensVolume(26.0, 30.0, 26.1);
    EXPECT_NEAR(a.volumeMm3, truth, 0.015 * truth);
}

// Integration lattices finer and coarser than the UFU voxel converge to the same volume.
TEST(Contact, SampleVoxelRefinesOrCoarsensTheLattice) {
    const double h = 0.5, d = 26.1;
    const auto body = sphereLs(Vec3d(0.0), 30.0, h);
    const auto ufu = sphereLs(Vec3d(d, 0.0, 0.0), 20.0, h);
    const double truth = ballVolume(20.0) - lensVolume(20.0, 30.0, d);
    for (double s : {0.25, 1.0 / 3.0, 1.0}) {
        ContactOptions o;
        o.marginMm = 0.0;
        o.sampleVoxelMm = s;
        const IntersectionVolume v = intersectionVolume(*ufu, *body, o);
        EXPECT_DOUBLE_EQ(v.sampleVoxelMm, s);
        std::cout << "  sample voxel " << s << ": err "
                  << 100.0 * std::abs(v.volumeMm3 - truth) / truth << " %\n";
        EXPECT_NEAR(v.volumeMm3, truth, (s > h ? 0.03 : 0.015) * truth) << "sample voxel " << s;
    }
}

// A rotated and translated UFU transform: the map from UFU to body index space is general.
TEST(Contact, RotatedUfuTransform) {
    const double h = 0.5, d = 26.1;
    const auto body = sphereLs(Vec3d(0.0), 30.0, h);
    auto ufu = sphereLs(Vec3d(0.0), 20.0, h);
    ufu->transform().postRotate(0.7, openvdb::math::Z_AXIS);
    ufu->transform().postRotate(0.4, openvdb::math::X_AXIS);
    ufu->transform().postTranslate(Vec3d(d * 0.6, d * 0.8, 0.0));
    const double truth = ballVolume(20.0) - lensVolume(20.0, 30.0, d);
    const double y = volumeOf(*ufu, *body, 0.0);
    EXPECT_NEAR(y, truth, 0.015 * truth);
}

// dY/dr2 by central differences of rebuilt body spheres against sum_i g_i . n_i (a uniform
// outward motion of the body surface), and against minus the analytic cap area; dY/dc2 (a
// translation of the body) against sum_i g_i . e_x.
TEST(Contact, GradientMatchesFiniteDifferences) {
    const double h = 0.5, r1 = 20.0, r2 = 30.0, d = 33.9, step = 1.0;
    const auto ufu0 = sphereLs(Vec3d(0.0), r1, h);
    for (double margin : {0.0, 5.0}) {
        ContactOptions o;
        o.marginMm = margin;
        const auto ufu = moved(*widenedForMargin(*ufu0, o), Vec3d(d, 0.0, 0.0));
        const auto body = sphereLs(Vec3d(0.0), r2, h);
        const Samples s = fibonacciSphere(Vec3d(0.0), r2, 40000);
        const ContactForces f = contactForces(*ufu, *body, s.p, s.n, s.a, o);
        ASSERT_EQ(f.gradient.size(), s.p.size());
        double radial = 0.0, alongX = 0.0;
        for (std::size_t i = 0; i < s.p.size(); ++i) {
            radial += f.gradient[i].dot(s.n[i]);
            alongX += f.gradient[i].x();
            // g_i points inward (moving the surface out reduces Y), zero away from the UFU
            EXPECT_LE(f.gradient[i].dot(s.n[i]), 0.0);
        }

        const double yp = volumeOf(*ufu, *sphereLs(Vec3d(0.0), r2 + step, h), margin);
        const double ym = volumeOf(*ufu, *sphereLs(Vec3d(0.0), r2 - step, h), margin);
        const double fdRadial = (yp - ym) / (2 * step);
        const double cap = capArea(r1 + margin, r2, d);
        const double xp = volumeOf(*ufu, *sphereLs(Vec3d(step, 0.0, 0.0), r2, h), margin);
        const double xm = volumeOf(*ufu, *sphereLs(Vec3d(-step, 0.0, 0.0), r2, h), margin);
        const double fdX = (xp - xm) / (2 * step);
        std::cout << "  margin " << margin << ": dY/dr FD " << fdRadial << " sum g.n " << radial
                  << " -cap " << -cap << " (" << 100.0 * std::abs(radial - fdRadial) / -fdRadial
                  << " %); dY/dx FD " << fdX << " sum g.x " << alongX << " ("
                  << 100.0 * std::abs(alongX - fdX) / -fdX << " %)\n";
        EXPECT_NEAR(radial, fdRadial, 0.03 * std::abs(fdRadial)) << "margin " << margin;
        EXPECT_NEAR(radial, -cap, 0.03 * cap) << "margin " << margin;
        // The overlap area against the analytic cap (not against sum g.n, which is how
        // contact.cpp builds g from it).
        EXPECT_NEAR(f.overlapAreaMm2, cap, 0.03 * cap) << "margin " << margin;
        EXPECT_NEAR(alongX, fdX, 0.03 * std::abs(fdX)) << "margin " << margin;
    }
}

// Moving the UFU out of the body increases Y, moving it in decreases it; the rigid move by the
// transform agrees with a UFU level set built at the new place.
TEST(Contact, TranslationOutwardIncreasesY) {
    const double h = 0.5;
    const auto body = sphereLs(Vec3d(0.0), 30.0, h);
    const auto ufu = sphereLs(Vec3d(0.0), 20.0, h);
    double last = -1.0;
    for (double d = 12.0; d <= 46.0; d += 3.7) {
        const double y = volumeOf(*moved(*ufu, Vec3d(0.0, -d, 0.0)), *body, 0.0);
        EXPECT_GT(y, last) << "d = " << d;
        last = y;
    }
    const Vec3d c(3.1, -25.4, 7.3);
    const double byTransform = volumeOf(*moved(*ufu, c), *body, 0.0);
    const double rebuilt = volumeOf(*sphereLs(c, 20.0, h), *body, 0.0);
    EXPECT_NEAR(byTransform, rebuilt, 0.005 * rebuilt);
}

// The same bits with one and two threads (per-node sums added in node order).
TEST(Contact, DeterministicAcrossThreadCounts) {
    const double h = 0.5;
    const auto body = sphereLs(Vec3d(0.0), 30.0, h);
    const auto ufu = sphereLs(Vec3d(24.3, -5.2, 3.3), 20.0, h);
    const Samples s = fibonacciSphere(Vec3d(0.0), 30.0, 5000);
    ContactOptions o;
    o.marginMm = 3.0;
    auto run = [&](int threads) {
        tbb::task_arena arena(threads);
        ContactForces f;
        arena.execute([&] { f = contactForces(*ufu, *body, s.p, s.n, s.a, o); });
        return f;
    };
    const ContactForces one = run(1), two = run(2);
    EXPECT_GT(one.volume.volumeMm3, 0.0);
    EXPECT_EQ(std::memcmp(&one.volume.volumeMm3, &two.volume.volumeMm3, sizeof(double)), 0)
        << one.volume.volumeMm3 << " vs " << two.volume.volumeMm3;
    EXPECT_EQ(one.volume.samples, two.volume.samples);
    EXPECT_EQ(one.overlapAreaMm2, two.overlapAreaMm2);
    ASSERT_EQ(one.gradient.size(), two.gradient.size());
    for (std::size_t i = 0; i < one.gradient.size(); ++i) {
        ASSERT_EQ(one.gradient[i], two.gradient[i]) << i;
    }
}

TEST(Contact, RejectsGridsThatAreNotIsotropicLevelSets) {
    const auto body = sphereLs(Vec3d(0.0), 30.0, 1.0);
    const auto ufu = sphereLs(Vec3d(20.0, 0.0, 0.0), 10.0, 1.0);
    auto expectReason = [](auto&& call, const std::string& who, const std::string& part) {
        try {
            call();
            ADD_FAILURE() << "no InvalidInput (" << part << ")";
        } catch (const InvalidInput& e) {
            EXPECT_EQ(e.subject().name, who) << e.what();
            EXPECT_NE(e.reason().find(part), std::string::npos) << e.what();
        }
    };
    auto fog = body->deepCopy();
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    expectReason([&] { intersectionVolume(*ufu, *fog); }, "body", "is not a level set");

    auto stretched = ufu->deepCopy();
    stretched->setTransform(openvdb::math::Transform::createLinearTransform(
        openvdb::Mat4d(1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 2., 0., 0., 0., 0., 1.)));
    expectReason([&] { intersectionVolume(*stretched, *body); }, "ufu", "non-isotropic");

    // equal voxel lengths, axes not orthogonal (a shear)
    auto sheared = body->deepCopy();
    sheared->setTransform(openvdb::math::Transform::createLinearTransform(
        openvdb::Mat4d(1., 0., 0., 0., 0.6, 0.8, 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.)));
    expectReason([&] { intersectionVolume(*ufu, *sheared); }, "body", "non-isotropic");

    auto inverted = body->deepCopy();
    inverted->tree().root().setBackground(-3.0f, true);
    expectReason([&] { intersectionVolume(*ufu, *inverted); }, "body", "non-positive background");

    ContactOptions negative;
    negative.marginMm = -1.0;
    expectReason([&] { intersectionVolume(*ufu, *body, negative); }, "marginMm", "must be >= 0");
    const Samples s = fibonacciSphere(Vec3d(0.0), 30.0, 10);
    std::vector<double> shortAreas(s.a.begin(), s.a.end() - 1);
    expectReason([&] { contactForces(*ufu, *body, s.p, s.n, shortAreas); }, "contact",
                 "sizes differ");
}

TEST(Contact, InterrupterStopsTheIntegral) {
    struct Always : openvdb::util::NullInterrupter {
        bool wasInterrupted(int) override { return true; }
    } stop;
    const auto body = sphereLs(Vec3d(0.0), 30.0, 1.0);
    const auto ufu = sphereLs(Vec3d(20.0, 0.0, 0.0), 10.0, 1.0);
    EXPECT_THROW(intersectionVolume(*ufu, *body, ContactOptions{0.0}, &stop), Interrupted);
}

TEST(Contact, SmoothedHeavisideIsC1AndOddAboutHalf) {
    const double eps = 0.7;
    EXPECT_EQ(smoothedHeaviside(-eps, eps), 0.0);
    EXPECT_EQ(smoothedHeaviside(eps, eps), 1.0);
    EXPECT_DOUBLE_EQ(smoothedHeaviside(0.0, eps), 0.5);
    for (double s : {0.1, 0.33, 0.69}) {
        EXPECT_NEAR(smoothedHeaviside(s, eps) + smoothedHeaviside(-s, eps), 1.0, 1e-15);
    }
    // derivative vanishes at +-eps (C1 join)
    const double dh = 1e-6;
    EXPECT_NEAR((smoothedHeaviside(eps, eps) - smoothedHeaviside(eps - dh, eps)) / dh, 0.0, 1e-5);
}

// A 30-week UFU (an ellipsoid of 300 x 250 x 200 mm) at 1 mm against a capsule trunk: times
// Y + gradient over the trunk mesh's vertices. The UFU is built with the band the 10 mm margin
// needs (the cheap, exact path; widening is timed by the tests above on small grids).
TEST(Contact, ThirtyWeekUfuTiming) {
    openvdb::initialize();
    using clock = std::chrono::steady_clock;
    const double h = 1.0;
    ContactOptions o;  // margin 10 mm, eps 1 voxel
    const auto body =
        shape::levelSetOfShape(*shape::capsule(Vec3d(0, 0, -300), Vec3d(0, 0, 300), 140.0), h, 3);
    const auto ufu = shape::levelSetOfShape(
        *shape::ellipsoid(Vec3d(0, -50, 0), openvdb::Mat3d::identity(), Vec3d(125, 100, 150)), h,
        float(o.marginMm / h + o.heavisideWidthVoxels + 2));
    // the trunk's vertices, normals from the face normals, a third of each face's area
    const TriangleMesh mesh = meshFromLevelSet(*body);
    std::vector<Vec3d> p(mesh.points.begin(), mesh.points.end()), n(p.size(), Vec3d(0.0));
    std::vector<double> a(p.size(), 0.0);
    for (const auto& t : mesh.triangles) {
        const Vec3d cr = (p[t[1]] - p[t[0]]).cross(p[t[2]] - p[t[0]]);
        for (int k = 0; k < 3; ++k) {
            n[t[k]] += cr;
            a[t[k]] += cr.length() / 6.0;
        }
    }
    const auto t0 = clock::now();
    const IntersectionVolume y = intersectionVolume(*ufu, *body, o);
    const auto t1 = clock::now();
    const ContactForces f = contactForces(*ufu, *body, p, n, a, o);
    const double sec = std::chrono::duration<double>(clock::now() - t1).count();
    EXPECT_EQ(y.volumeMm3, f.volume.volumeMm3);
    std::cout << "  UFU " << ufu->activeVoxelCount() << " band voxels, trunk " << p.size()
              << " vertices; Y " << std::chrono::duration<double>(t1 - t0).count()
              << " s, Y + gradient " << sec << " s: Y " << f.volume.volumeMm3 << " mm^3 over "
              << f.volume.samples << " samples, overlap area " << f.overlapAreaMm2 << " mm^2\n";
    RecordProperty("contact_seconds", std::to_string(sec));
    EXPECT_FALSE(f.volume.bandWidened);
    EXPECT_GT(f.volume.volumeMm3, 0.0);
    EXPECT_GT(f.overlapAreaMm2, 0.0);
}
