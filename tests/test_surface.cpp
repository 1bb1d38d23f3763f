// Section IV (femo::surface): kernels and operators on exact data, then the whole pipeline on
// analytic shapes sampled at 1 x 1 x 4 mm with an oblique slice direction, against the exact
// surfaces (two-sided, area-sampled distances).
#include <gtest/gtest.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <cmath>
#include <functional>
#include <map>
#include <set>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/surface/components.h"
#include "libfemo/surface/filtering.h"
#include "libfemo/surface/metrics.h"
#include "libfemo/surface/naive.h"
#include "libfemo/surface/normals.h"
#include "libfemo/surface/poisson.h"
#include "libfemo/surface/pss.h"
#include "libfemo/surface/pss_level_set.h"
#include "libfemo/surface/reconstruct.h"
#include "test_support.h"
#include "tests/test_surface_shapes.h"

using namespace femo;
using femo::surface::PointSamples;
using openvdb::Vec3d;

namespace {
const openvdb::Mat3d kOblique = test::rotation(Vec3d(1, 2, 0), 27.0);
const Vec3d kMri(1, 1, 4);

/// Points on a sphere (Fibonacci lattice) with exact outward normals.
PointSamples sphereSamples(const Vec3d& c, double R, int n, bool skipCap = false) {
    PointSamples s;
    const double golden = M_PI * (3.0 - std::sqrt(5.0));
    for (int i = 0; i < n; ++i) {
        const double z = 1.0 - 2.0 * (i + 0.5) / n, r = std::sqrt(1 - z * z), phi = golden * i;
        const Vec3d d(r * std::cos(phi), r * std::sin(phi), z);
        if (skipCap && d.z() > 0.8) continue;
        s.points.push_back(c + R * d);
        s.normals.push_back(d);
        s.reference.push_back(d);
        s.weights.push_back(1.f);
        s.areas.push_back(float(4 * M_PI * R * R / n));
    }
    return s;
}

struct ShapeRun {
    surface::LabelSurface s;
    surface::SurfaceDistance d;
    double volumeError = 0.0;  // relative
};

ShapeRun runShape(const test::Shape& shape, const surface::ReconstructOptions& o,
                  const TriangleMesh* truth = nullptr) {
    auto labels = test::labelMapOf(shape, kMri, kOblique, 20);
    auto result = surface::reconstructLabels(*labels, {20}, TissueTable::builtin(), o);
    ShapeRun r;
    r.s = result.at(0);
    EXPECT_TRUE(r.s.error.empty()) << r.s.error;
    const TriangleMesh t = truth ? *truth : test::truthMesh(shape, 0.25);
    r.d = surface::compareToTruth(
        r.s.mesh, t, shape.sdf, [&](const Vec3d& p) { return shape.normal(p); }, 40000);
    r.volumeError = (r.s.meshReport.volumeMm3 - shape.volume) / shape.volume;
    std::printf("%s: RMS %.3f mm, max %.3f mm, volume %+.2f %%, genus %d\n", shape.name.c_str(),
                r.d.rms, r.d.max, 100.0 * r.volumeError, r.s.meshReport.genus());
    return r;
}
using test::invalidInput;
}  // namespace

namespace {
/// A closed mesh of the axis-aligned cube of half size @a h about the origin (12 triangles,
/// outward).
TriangleMesh cubeMesh(double h) {
    TriangleMesh m;
    for (int i = 0; i < 8; ++i)
        m.points.emplace_back(float(i & 1 ? h : -h), float(i & 2 ? h : -h), float(i & 4 ? h : -h));
    const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                             {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& q : quads) {
        m.triangles.emplace_back(q[0], q[1], q[2]);
        m.triangles.emplace_back(q[0], q[2], q[3]);
    }
    return m;
}

/// A sphere of radius @a r: an octahedron subdivided @a levels times, vertices on the sphere.
TriangleMesh sphereMesh(double r, int levels) {
    TriangleMesh m;
    for (int a = 0; a < 3; ++a)
        for (double s : {1.0, -1.0}) {
            openvdb::Vec3s p(0.f);
            p[a] = float(s);
            m.points.push_back(p);
        }
    // vertices: 0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z
    const int faces[8][3] = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                             {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
    for (const auto& f : faces) m.triangles.emplace_back(f[0], f[1], f[2]);
    for (int l = 0; l < levels; ++l) m = subdivideMidpoint(m);
    for (auto& p : m.points) p = openvdb::Vec3s(Vec3d(p).unit() * r);
    return m;
}
}  // namespace

// compareToTruth on analytic cases. Two cubes 0.4 mm apart, the truth's distance the Chebyshev
// one (max |x_i| - h, exactly 0.4 everywhere on the outer cube), its normal the face's: every
// figure is the offset, the normals agree. Two concentric spheres 0.5 mm apart (finely
// triangulated, sag about 5 um): every figure is 0.5 mm within twice the sag.
TEST(Metrics, CompareToTruthOfConcentricSurfacesIsTheirOffset) {
    const double h = 10.0, offset = 0.4;
    const auto chebyshev = [&](const Vec3d& p) {
        return std::max({std::abs(p.x()), std::abs(p.y()), std::abs(p.z())}) - h;
    };
    const auto faceNormal = [](const Vec3d& p) {
        int a = 0;
        for (int k = 1; k < 3; ++k)
            if (std::abs(p[k]) > std::abs(p[a])) a = k;
        Vec3d n(0.0);
        n[a] = p[a] > 0 ? 1.0 : -1.0;
        return n;
    };
    const surface::SurfaceDistance c =
        surface::compareToTruth(cubeMesh(h + offset), cubeMesh(h), chebyshev, faceNormal, 20000);
    EXPECT_EQ(c.samples, 40000u);
    for (double v : {c.mean, c.rms, c.p95, c.max, c.meanToTruth, c.meanToMesh})
        EXPECT_NEAR(v, offset, 1e-5);
    EXPECT_NEAR(c.normalMeanDeg, 0.0, 1e-6);

    const double r = 20.0, dr = 0.5;
    const auto sphereDistance = [&](const Vec3d& p) { return p.length() - r; };
    const auto radial = [](const Vec3d& p) { return p.unit(); };
    // The inner sphere is the truth, the outer the mesh; and the other way round.
    for (const double sign : {1.0, -1.0}) {
        const double meshR = r + sign * dr;
        const surface::SurfaceDistance s = surface::compareToTruth(
            sphereMesh(meshR, 6), sphereMesh(r, 6), sphereDistance, radial, 20000);
        for (double v : {s.mean, s.rms, s.p95, s.max, s.meanToTruth, s.meanToMesh})
            EXPECT_NEAR(v, dr, 0.02 * dr) << "mesh radius " << meshR;
        EXPECT_LT(s.normalMeanDeg, 1.0);  // facets 1.4 degrees across
    }
}

TEST(Wendland, KernelShape) {
    const double h = 4.0;
    EXPECT_DOUBLE_EQ(surface::wendland(0.0, h), 1.0);
    EXPECT_DOUBLE_EQ(surface::wendland(h * h, h), 0.0);
    EXPECT_DOUBLE_EQ(surface::wendland(2 * h * h, h), 0.0);
    double prev = 1.0;
    for (double t = 0.1; t < h; t += 0.1) {
        const double w = surface::wendland(t * t, h);
        EXPECT_LT(w, prev);
        prev = w;
    }
    // C2 at the support: value and slope vanish, (1-t)^4 (4t+1) at t = 1 - 1e-3 is ~ 5e-12.
    EXPECT_LT(surface::wendland(std::pow(h * (1 - 1e-3), 2), h), 1e-10);
}

TEST(Pss, ProjectsOntoAPlaneExactly) {
    PointSamples s;
    for (int i = -10; i <= 10; ++i)
        for (int j = -10; j <= 10; ++j) {
            s.points.emplace_back(i * 0.7, j * 0.7, 0.3);
            s.normals.emplace_back(0, 0, 1);
            s.reference.emplace_back(0, 0, 1);
            s.weights.push_back(1.f + 0.5f * float((i + j) & 1));
            s.areas.push_back(0.49f);
        }
    for (double lambda : {0.0, 0.5, 1.0}) {
        surface::PssParameters p;
        p.support = 3.0;
        p.hermite = lambda;
        const surface::PointSetSurface pss(s, p);
        Vec3d q(1.1, -0.4, 1.7);
        int steps = 0;
        ASSERT_TRUE(pss.project(q, &steps));
        EXPECT_NEAR(q.z(), 0.3, 1e-5);
        EXPECT_NEAR(q.x(), 1.1, 1e-4);
        EXPECT_LE(steps, 5);
        EXPECT_NEAR(pss.evaluate(Vec3d(0, 0, 1.3)).value, 1.0, 1e-4);  // signed distance, + outside
        EXPECT_NEAR(pss.evaluate(Vec3d(0, 0, -0.7)).value, -1.0, 1e-4);
        // Domain test: far from the data there is no surface.
        Vec3d far(40, 0, 0.3);
        EXPECT_FALSE(pss.project(far));
        EXPECT_FALSE(pss.evaluate(far).inDomain);
    }
}

TEST(Pss, SimpleShrinksHermiteGrowsAndTheMixCancels) {
    const Vec3d c(1, 2, 3);
    const double R = 15.0;
    const PointSamples s = sphereSamples(c, R, 6000);
    double radius[3];
    int n = 0;
    for (double lambda : {0.0, 0.5, 1.0}) {
        surface::PssParameters p;
        p.support = 8.0;
        p.hermite = lambda;
        const surface::PointSetSurface pss(s, p);
        Vec3d q = c + Vec3d(R + 0.8, 0.3, -0.2);
        ASSERT_TRUE(pss.project(q));
        radius[n++] = (q - c).length();
    }
    EXPECT_LT(radius[0], R - 0.2);  // simple PSS: the weighted centroid lies inside
    EXPECT_GT(radius[2], R + 0.2);  // Hermite PSS: the tangent planes lie outside
    EXPECT_LT(std::abs(radius[1] - R), 0.2 * std::min(R - radius[0], radius[2] - R));
}

TEST(Normals, PcaNormalsPointOutward) {
    const Vec3d c(-4, 0, 7);
    PointSamples s = sphereSamples(c, 12.0, 3000);
    // Scramble the normals; the references (face normals) only give the side.
    for (auto& n : s.normals) n = Vec3d(0, 0, 1);
    surface::estimateNormals(s, 60);
    for (std::size_t i = 0; i < s.size(); ++i) {
        EXPECT_GT(s.normals[i].dot((s.points[i] - c).unitSafe()), 0.98);
    }
    const InvalidInput tooMany =
        invalidInput([&] { surface::estimateNormals(s, int(s.size()) + 1); });
    EXPECT_NE(tooMany.reason().find("neighbours exceeds the 3000 boundary samples"),
              std::string::npos)
        << tooMany.reason();
    const InvalidInput tooFew = invalidInput([&] { surface::estimateNormals(s, 2); });
    EXPECT_EQ(tooFew.subject(), Subject::parameter("k"));
    EXPECT_EQ(tooFew.reason(), "must be at least 3");
}

TEST(Normals, NeighbourListsFollowTheKeptSamples) {
    const Vec3d c(1, 2, 3);
    PointSamples s = sphereSamples(c, 10.0, 2000);
    surface::NeighbourLists lists = surface::sheetNeighbourLists(s, 30);
    ASSERT_EQ(lists.size(), s.size());
    // Drop every third sample: rows of the kept ones keep their kept neighbours, renumbered,
    // in the same order.
    std::vector<char> flags(s.size());
    std::vector<std::uint32_t> newIndex(s.size(), surface::NeighbourLists::kNone);
    std::uint32_t next = 0;
    for (std::size_t i = 0; i < s.size(); ++i) {
        flags[i] = i % 3 != 0;
        if (flags[i]) newIndex[i] = next++;
    }
    const surface::NeighbourLists before = lists;
    lists.keep(flags);
    ASSERT_EQ(lists.size(), std::size_t(next));
    for (std::size_t i = 0; i < s.size(); ++i) {
        if (!flags[i]) continue;
        std::vector<std::uint32_t> expected;
        for (std::size_t m = 0; m < before.width; ++m) {
            const std::uint32_t j = before.row(i)[m];
            if (j != surface::NeighbourLists::kNone && flags[j]) expected.push_back(newIndex[j]);
        }
        expected.resize(lists.width, surface::NeighbourLists::kNone);
        const std::uint32_t* row = lists.row(newIndex[i]);
        EXPECT_EQ(std::vector<std::uint32_t>(row, row + lists.width), expected);
    }
    // PCA normals from the lists equal those from a fresh query on the same points.
    PointSamples a = s, b = s;
    const surface::NeighbourLists full = surface::sheetNeighbourLists(s, 59);
    surface::estimateNormals(a, 60, &full);
    surface::estimateNormals(b, 60);
    for (std::size_t i = 0; i < s.size(); ++i)
        EXPECT_NEAR(a.normals[i].dot(b.normals[i]), 1.0, 1e-9);
}

TEST(Outliers, QuadraticBoundAndRemoval) {
    surface::OutlierOptions o;
    EXPECT_DOUBLE_EQ(surface::outlierBound(o, 0), o.maxBound);
    EXPECT_DOUBLE_EQ(surface::outlierBound(o, 2), o.minBound);
    EXPECT_NEAR(surface::outlierBound(o, 1), o.minBound + 0.25 * (o.maxBound - o.minBound), 1e-12);
    PointSamples s = sphereSamples(Vec3d(0), 15.0, 4000);
    const std::size_t clean = s.size();
    // 5 stray points 4-8 mm off the surface.
    for (int i = 0; i < 5; ++i) {
        const Vec3d d = Vec3d(1, 0.1 * i, 0.2).unitSafe();
        s.points.push_back((15.0 + 4.0 + i) * d);
        s.normals.push_back(d), s.reference.push_back(d), s.weights.push_back(1.f),
            s.areas.push_back(1.f);
    }
    const std::size_t removed = surface::removeOutliers(s, o);
    EXPECT_GE(removed, 5u);
    EXPECT_LE(removed, 5u + clean / 200);  // good samples stay
    for (const auto& p : s.points) EXPECT_LT(std::abs(p.length() - 15.0), 1.0);
}

TEST(Sampling, FaceSamplesRespectAnisotropyAndObliqueness) {
    const auto shape = test::sphere(Vec3d(0), 10.0);
    auto labels = test::labelMapOf(shape, kMri, kOblique, 5);
    auto mask = labelMask(*labels, 5);
    const PointSamples s = surface::sampleBoundary(*mask);
    ASSERT_GT(s.size(), 500u);
    double area = 0.0;
    for (std::size_t i = 0; i < s.size(); ++i) {
        // Face centres lie within half a voxel diagonal of the surface, normals roughly outward.
        EXPECT_LT(std::abs(shape.sdf(s.points[i])), 0.5 * std::sqrt(1 + 1 + 16.0));
        EXPECT_GT(s.normals[i].dot(s.points[i].unitSafe()), -0.2);
        area += s.areas[i];
    }
    // The staircase area exceeds the sphere's, by at most the L1/L2 factor (~1.5).
    EXPECT_GT(area, 4 * M_PI * 100.0);
    EXPECT_LT(area, 1.6 * 4 * M_PI * 100.0);
}

TEST(Sampling, LabelSetMaskTakesVoxelsAndTilesOfTheSet) {
    // Voxels of labels 1, 2, 3 and an 8^3 tile (level 1) of label 2: the mask of {2, 3} must hold
    // exactly the voxels of 2 and 3, the tile's included, and keep the transform.
    openvdb::Int32Grid labels(0);
    labels.setTransform(openvdb::math::Transform::createLinearTransform(0.7));
    std::map<int, openvdb::Index64> count;
    for (int i = -20; i < 20; ++i)
        for (int j = -3; j < 4; ++j) {
            const int l = 1 + ((i + 20) * 7 + j + 3) % 3;
            labels.tree().setValueOn(openvdb::Coord(i, j, 5), l);
            ++count[l];
        }
    labels.tree().addTile(1, openvdb::Coord(64, 64, 64), 2, true);
    const auto mask = femo::labelMask(labels, std::set<int>{2, 3});
    EXPECT_EQ(mask->activeVoxelCount(), count[2] + count[3] + 8 * 8 * 8);
    for (auto it = mask->cbeginValueOn(); it; ++it) {
        const int l = labels.tree().getValue(it.getCoord());
        EXPECT_TRUE(l == 2 || l == 3) << it.getCoord();
    }
    EXPECT_EQ(mask->transform(), labels.transform());
    EXPECT_EQ(femo::labelMask(labels, 1)->activeVoxelCount(), count[1]);
}

TEST(Sampling, MergingSmallFacesKeepsAreaWeightAndPlanes) {
    const auto shape = test::sphere(Vec3d(0.3, -0.2, 0.1), 15.0);
    auto labels = test::labelMapOf(shape, kMri, kOblique, 5);
    auto mask = labelMask(*labels, 5);
    const PointSamples faces = surface::sampleBoundary(*mask);
    const PointSamples merged = surface::mergeSmallFaces(faces, mask->transform());
    // 1 x 1 x 4: the faces between slices (area 1) go in 2 x 2 blocks, lateral ones (area 4)
    // stay; about two thirds of a sphere's faces are between slices.
    ASSERT_LT(merged.size(), 0.6 * faces.size());
    ASSERT_GT(merged.size(), 0.4 * faces.size());
    auto sum = [](const std::vector<float>& v) {
        double t = 0.0;
        for (float x : v) t += x;
        return t;
    };
    EXPECT_NEAR(sum(merged.areas), sum(faces.areas), 1e-6 * sum(faces.areas));
    EXPECT_NEAR(sum(merged.weights), sum(faces.weights), 1e-6 * sum(faces.weights));
    for (std::size_t i = 0; i < merged.size(); ++i) {
        // A merged sample stays on its faces' plane (half-integer index along the normal's
        // axis), no larger than the largest face, and keeps its face normal.
        const auto& xf = mask->transform();
        const Vec3d idx = xf.worldToIndex(merged.points[i]);
        const Vec3d n = xf.worldToIndex(merged.points[i] + merged.normals[i]) - idx;
        int a = 0;
        for (int d = 1; d < 3; ++d)
            if (std::abs(n[d]) > std::abs(n[a])) a = d;
        EXPECT_NEAR(idx[a] - std::floor(idx[a]), 0.5, 1e-6);
        EXPECT_LE(merged.areas[i], 4.0 + 1e-4);
        EXPECT_NEAR(merged.normals[i].length(), 1.0, 1e-9);
    }
    // Isotropic spacing: nothing to merge, the samples come back as they were.
    auto us = test::labelMapOf(shape, Vec3d(0.6), kOblique, 5);
    auto usMask = labelMask(*us, 5);
    const PointSamples usFaces = surface::sampleBoundary(*usMask);
    EXPECT_EQ(surface::mergeSmallFaces(usFaces, usMask->transform()).points, usFaces.points);
}

TEST(Normals, SheetNeighboursStayOnTheirSideOfAThinShell) {
    // A 5 mm shell at 1 x 1 x 4 mm: the k = 80 nearest reach the other surface; the sheet
    // neighbourhood keeps only the samples facing the same way, so the PCA normals stay radial.
    const auto shape = test::shell(Vec3d(0.0), 25.0, 30.0);
    auto labels = test::labelMapOf(shape, kMri, kOblique, 5);
    auto mask = labelMask(*labels, 5);
    PointSamples s = surface::mergeSmallFaces(surface::sampleBoundary(*mask), mask->transform());
    surface::PointIndex index(s.points);
    std::vector<std::uint32_t> nb, candidates;
    std::vector<double> d2;
    std::size_t crossing = 0, plainCrossing = 0;
    for (std::size_t i = 0; i < s.size(); i += 7) {
        const bool outer = s.points[i].length() > 27.5;
        surface::sheetNeighbours(index, s, i, 80, nb, candidates, d2);
        for (auto j : nb) crossing += (s.points[j].length() > 27.5) != outer;
        for (auto j : candidates) plainCrossing += (s.points[j].length() > 27.5) != outer;
    }
    std::printf("crossing neighbours: %zu of the plain k nearest, %zu of the sheet's\n",
                plainCrossing, crossing);
    EXPECT_GT(plainCrossing, 1000u);  // the plain k nearest do cross
    EXPECT_LT(crossing, plainCrossing / 20);
    surface::estimateNormals(s, 80);
    double worst = 1.0;
    for (std::size_t i = 0; i < s.size(); ++i) {
        const double sign = s.points[i].length() > 27.5 ? 1.0 : -1.0;
        worst = std::min(worst, sign * s.normals[i].dot(s.points[i].unitSafe()));
    }
    EXPECT_GT(worst, std::cos(30.0 * M_PI / 180.0));
}

TEST(Reconstruct, SphereBeatsNaiveAndIsClosed) {
    const auto shape = test::sphere(Vec3d(3.3, -7.1, 12.9), 18.0);
    const TriangleMesh truth = test::truthMesh(shape, 0.25);
    surface::ReconstructOptions o;
    const ShapeRun pss = runShape(shape, o, &truth);
    o.method = surface::Method::Naive;
    const ShapeRun naive = runShape(shape, o, &truth);
    EXPECT_TRUE(pss.s.meshReport.closed);
    EXPECT_EQ(pss.s.meshReport.components, 1);
    EXPECT_EQ(pss.s.meshReport.genus(), 0);
    EXPECT_GT(pss.s.meshReport.volumeMm3, 0.0);  // outward winding
    EXPECT_LT(pss.d.rms, 0.2);                   // measured 0.11
    EXPECT_LT(pss.d.max, 1.5);
    EXPECT_LT(std::abs(pss.volumeError), 0.02);
    EXPECT_GT(naive.d.rms, 3.0 * pss.d.rms);                      // measured 3.9x
    EXPECT_LT(pss.d.normalMeanDeg, 0.4 * naive.d.normalMeanDeg);  // smoother
    // The level set is a valid femo level set.
    EXPECT_EQ(pss.s.levelSet->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_EQ(pss.s.levelSet->getName(), "fetal_body");
    EXPECT_EQ(tissueIdOf(*pss.s.levelSet), 20);
    EXPECT_NEAR(pss.s.levelSet->voxelSize()[0], 0.5, 1e-9);
}

TEST(Reconstruct, TorusKeepsGenusOne) {
    const auto shape = test::torus(Vec3d(0.4, 0.2, -1.1), Vec3d(0.3, 0.2, 1.0), 20.0, 8.0);
    const ShapeRun r = runShape(shape, {});
    EXPECT_TRUE(r.s.meshReport.closed);
    EXPECT_EQ(r.s.meshReport.genus(), 1);
    EXPECT_LT(r.d.rms, 0.3);
    EXPECT_LT(std::abs(r.volumeError), 0.03);
}

TEST(Reconstruct, ObliqueCapsuleAndHermiteVolume) {
    const auto shape = test::capsule(Vec3d(-15, -6, -13), Vec3d(15, 6, 13), 9.0);
    const TriangleMesh truth = test::truthMesh(shape, 0.25);
    surface::ReconstructOptions o;
    const ShapeRun mix = runShape(shape, o, &truth);
    EXPECT_TRUE(mix.s.meshReport.closed);
    EXPECT_LT(mix.d.rms, 0.3);
    o.pss.hermite = 0.0;
    const ShapeRun simple = runShape(shape, o, &truth);
    o.pss.hermite = 1.0;
    const ShapeRun hermite = runShape(shape, o, &truth);
    // Simple PSS loses volume, Hermite does not; the default mix is closest.
    EXPECT_LT(simple.volumeError, -0.02);
    EXPECT_GT(hermite.s.meshReport.volumeMm3, simple.s.meshReport.volumeMm3);
    EXPECT_GT(hermite.volumeError, 0.0);
    EXPECT_LT(std::abs(mix.volumeError), std::abs(simple.volumeError) / 3);
    EXPECT_LT(std::abs(mix.volumeError), std::abs(hermite.volumeError) / 3);
}

TEST(Reconstruct, OutlierIslandIsRemoved) {
    const auto ball = test::sphere(Vec3d(0), 16.0);
    auto labels = test::labelMapOf(ball, kMri, kOblique, 20, 20.0);
    // A stray 2-voxel island about 12 mm outside the sphere.
    const openvdb::Coord c = labels->transform().worldToIndexCellCentered(Vec3d(0, 28.0, 0));
    labels->tree().setValue(c, 20);
    labels->tree().setValue(c.offsetBy(1, 0, 0), 20);
    auto out = surface::reconstructLabels(*labels, {20}, TissueTable::builtin(), {});
    ASSERT_TRUE(out[0].error.empty()) << out[0].error;
    EXPECT_EQ(out[0].meshReport.components, 1);
    EXPECT_TRUE(out[0].meshReport.closed);
    EXPECT_GT(out[0].report.outliersRemoved + out[0].report.outsideDomain, 0u);
    EXPECT_LT(out[0].meshReport.bounds.max().y(), 18.0);
}

TEST(Reconstruct, BadInputIsReportedNotCrashed) {
    const auto ball = test::sphere(Vec3d(0), 12.0);
    auto labels = test::labelMapOf(ball, kMri, kOblique, 20);
    // Absent label: a clear error.
    EXPECT_EQ(invalidInput([&] {
                  surface::reconstructLabels(*labels, {33}, TissueTable::builtin(), {});
              }).reason(),
              "label 33 is absent");
    EXPECT_EQ(invalidInput([&] { surface::reconstruct(*labels, 33); }).reason(),
              "label 33 is absent");
    // Single voxel and a tiny label (fewer samples than k): skipped with a reason.
    labels->tree().setValue(openvdb::Coord(1, 1, 1), 21);
    labels->tree().setValue(openvdb::Coord(3, 3, 1), 22);
    labels->tree().setValue(openvdb::Coord(4, 3, 1), 22);
    auto out = surface::reconstructLabels(*labels, {20, 21, 22}, TissueTable::builtin(), {});
    ASSERT_EQ(out.size(), 3u);
    for (const auto& s : out) {
        if (s.label == 20) {
            EXPECT_TRUE(s.error.empty());
        } else {
            EXPECT_FALSE(s.error.empty());
            EXPECT_FALSE(s.levelSet);
        }
        if (s.label == 21) {
            EXPECT_NE(s.error.find("single-voxel"), std::string::npos) << s.error;
        }
        if (s.label == 22) {
            EXPECT_NE(s.error.find("k + 1"), std::string::npos) << s.error;
        }
    }
    surface::ReconstructOptions big;
    big.neighbours = 100000;
    const InvalidInput k = invalidInput([&] { surface::reconstruct(*labels, 20, big); });
    EXPECT_EQ(k.subject(), Subject::parameter("neighbours"));
    EXPECT_EQ(k.reason(), "must lie in 3-1000 (the method uses 50-120)");
}

TEST(Reconstruct, BadOptionsNameTheirField) {
    // The library names the options' field (the command maps it to its flag).
    const auto ball = test::sphere(Vec3d(0), 12.0);
    auto labels = test::labelMapOf(ball, kMri, kOblique, 20);
    struct Case {
        std::function<void(surface::ReconstructOptions&)> spoil;
        std::string file, reason;
    };
    const Case cases[] = {
        {[](auto& o) { o.voxelMm = 0.f; }, "voxelMm", "must be positive"},
        {[](auto& o) { o.neighbours = 2; }, "neighbours",
         "must lie in 3-1000 (the method uses 50-120)"},
        {[](auto& o) { o.supportMm = -1.f; }, "supportMm", "must not be negative"},
        {[](auto& o) { o.supportFactor = 0.f; }, "supportFactor", "must be positive"},
        {[](auto& o) { o.minSupportFactor = -1.f; }, "minSupportFactor", "must not be negative"},
        {[](auto& o) { o.pss.hermite = 1.5; }, "pss.hermite", "must lie in [0, 1]"},
        {[](auto& o) { o.pss.maxSteps = 0; }, "pss.maxSteps", "must be at least 1"},
    };
    for (const auto& c : cases) {
        surface::ReconstructOptions o;
        c.spoil(o);
        const InvalidInput t = invalidInput(
            [&] { surface::reconstructLabels(*labels, {20}, TissueTable::builtin(), o); });
        EXPECT_EQ(t.subject(), Subject::parameter(c.file));
        EXPECT_EQ(t.reason(), c.reason) << c.file;
    }
    // The level set and the PSS name theirs.
    const PointSamples s = sphereSamples(Vec3d(0), 10.0, 500);
    surface::PssParameters p;
    const surface::PointSetSurface pss(s, p);
    surface::PssLevelSetOptions lo;
    lo.voxelMm = 0.0;
    const InvalidInput voxel = invalidInput([&] { surface::pssLevelSet(pss, s.points, lo); });
    EXPECT_EQ(voxel.subject(), Subject::parameter("voxelMm"));
    EXPECT_EQ(voxel.reason(), "must be positive");
    surface::PoissonOptions po;
    po.voxelMm = -1.0;
    const InvalidInput poisson = invalidInput([&] { surface::screenedPoisson(s, po); });
    EXPECT_EQ(poisson.subject(), Subject::parameter("voxelMm"));
    EXPECT_EQ(poisson.reason(), "must be positive");
    p.hermite = -0.1;
    const InvalidInput lambda = invalidInput([&] { surface::PointSetSurface bad(s, p); });
    EXPECT_EQ(lambda.subject(), Subject::parameter("hermite"));
    EXPECT_EQ(lambda.reason(), "must lie in [0, 1]");
}

TEST(Reconstruct, BorderTouchingLabelIsClosedAndReported) {
    const auto ball = test::sphere(Vec3d(0), 14.0);
    auto labels = test::labelMapOf(ball, kMri, openvdb::Mat3d::identity(), 20);
    // Crop the image through the ball: x index < cut only.
    const int cut = labels->transform().worldToIndexCellCentered(Vec3d(6.0, 0, 0)).x();
    std::vector<openvdb::Coord> drop;
    for (auto it = labels->cbeginValueOn(); it; ++it)
        if (it.getCoord().x() >= cut) drop.push_back(it.getCoord());
    for (const auto& ijk : drop) labels->tree().setValueOff(ijk, 0);
    auto size = labels->getMetadata<openvdb::Vec3IMetadata>(meta::kImageSize)->value();
    labels->insertMeta(meta::kImageSize,
                       openvdb::Vec3IMetadata(openvdb::Vec3i(cut, size[1], size[2])));
    auto out = surface::reconstructLabels(*labels, {20}, TissueTable::builtin(), {});
    ASSERT_TRUE(out[0].error.empty()) << out[0].error;
    EXPECT_TRUE(out[0].report.touchesBorder);
    EXPECT_NE(out[0].report.note.find("border"), std::string::npos);
    EXPECT_TRUE(out[0].meshReport.closed);
    EXPECT_GT(out[0].meshReport.volumeMm3, 0.0);
}

TEST(Reconstruct, NestedOrganStaysInsideTheBody) {
    const auto body = test::sphere(Vec3d(0), 20.0);
    auto labels = test::labelMapOf(body, kMri, kOblique, 20);
    const auto organ = test::sphere(Vec3d(9, 0, 0), 9.0);
    for (auto it = labels->beginValueOn(); it; ++it) {
        if (organ.sdf(labels->transform().indexToWorld(it.getCoord())) < 0)
            it.setValue(21);  // reaches the skin
    }
    const auto parents = surface::nestingParents(*labels, TissueTable::builtin());
    ASSERT_TRUE(parents.count(21));
    EXPECT_EQ(parents.at(21), 20);
    EXPECT_FALSE(parents.count(20));
    surface::ReconstructOptions o;
    o.clampToParent = true;
    auto out = surface::reconstructLabels(*labels, {21, 20}, TissueTable::builtin(), o);
    ASSERT_EQ(out.size(), 2u);
    EXPECT_EQ(out[0].label, 20);  // parents first
    ASSERT_TRUE(out[0].error.empty() && out[1].error.empty());
    // The body's surface encloses the organ: its volume is the whole ball, not a hollow one.
    EXPECT_NEAR(out[0].meshReport.volumeMm3, body.volume, 0.03 * body.volume);
    EXPECT_TRUE(out[1].report.clamped);
    openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> bodyLs(
        *out[0].levelSet);
    for (const auto& p : out[1].mesh.points) EXPECT_LE(bodyLs.wsSample(Vec3d(p)), 1e-3);
}

TEST(Poisson, ClosesAHoleInTheSampling) {
    const Vec3d c(2, -1, 0);
    const double R = 14.0;
    const PointSamples s = sphereSamples(c, R, 5000, /*skipCap=*/true);  // a 37 degree cap missing
    surface::PoissonOptions o;
    o.voxelMm = 1.0;
    o.bandVoxels = 8;
    surface::PoissonStats st;
    auto ls = surface::screenedPoisson(s, o, &st);
    const TriangleMesh mesh = meshFromLevelSet(*ls);
    const MeshReport r = analyzeMesh(mesh);
    EXPECT_TRUE(r.closed);
    EXPECT_EQ(r.components, 1);
    EXPECT_GT(st.unknowns, 0u);
    const auto shape = test::sphere(c, R);
    // Away from the hole the surface is accurate; the hole is closed near the sphere.
    double sum = 0.0, worst = 0.0;
    int n = 0;
    for (const auto& p : mesh.points) {
        const double d = std::abs(shape.sdf(Vec3d(p)));
        worst = std::max(worst, d);
        if ((Vec3d(p) - c).unitSafe().z() < 0.6) sum += d * d, ++n;
    }
    EXPECT_LT(std::sqrt(sum / n), 0.35);
    EXPECT_LT(worst, 3.0);
    EXPECT_GT(r.bounds.max().z(), c.z() + 0.8 * R);  // the cap is there
}

TEST(Reconstruct, ThinShellKeepsBothSurfaces) {
    // A 7 mm spherical shell (the bar of docs/design.md): thinner than the support, so the two
    // sides must not be averaged (normal-compatible neighbourhoods) and the band must stay closed.
    const auto shape = test::shell(Vec3d(1.3, -2.2, 0.7), 16.0, 23.0);
    const ShapeRun r = runShape(shape, {});
    EXPECT_TRUE(r.s.meshReport.closed);
    EXPECT_EQ(r.s.meshReport.components, 2);
    EXPECT_EQ(r.s.report.method, "pss-hermite");  // no Poisson fallback
    EXPECT_LT(r.d.rms, 0.25);                     // measured 0.11 (16-23 mm)
    EXPECT_LT(std::abs(r.volumeError), 0.03);
}

TEST(Components, BlobsAndBubblesWithoutSamplesAreRemovedCavitiesKept) {
    // A ball of radius 12 with a 6 mm cavity (sampled: a true cavity), plus a spurious blob
    // outside and a spurious bubble inside the wall (neither holds a sample).
    const float v = 0.5f;
    auto ls = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(12.f, {0, 0, 0}, v, 3.f);
    auto cavity = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(6.f, {0, 0, 0}, v, 3.f);
    openvdb::tools::csgDifference(*ls, *cavity);
    auto blob = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(1.5f, {16, 0, 0}, v, 3.f);
    openvdb::tools::csgUnion(*ls, *blob);
    auto bubble = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(1.5f, {0, 9, 0}, v, 3.f);
    openvdb::tools::csgDifference(*ls, *bubble);
    ASSERT_EQ(analyzeMesh(meshFromLevelSet(*ls)).components, 4);
    std::vector<Vec3d> inside, outside;
    const PointSamples s = sphereSamples(Vec3d(0), 1.0, 500);
    for (const auto& d : s.points) {
        inside.push_back(11.5 * d), outside.push_back(12.5 * d);  // outer surface
        inside.push_back(6.5 * d), outside.push_back(5.5 * d);    // cavity surface
    }
    EXPECT_EQ(surface::keepSampledComponents(ls, inside, outside), 2u);
    const MeshReport r = analyzeMesh(meshFromLevelSet(*ls));
    EXPECT_TRUE(r.closed);
    EXPECT_EQ(r.components, 2);  // the ball and its cavity
    const double expected = 4.0 / 3.0 * M_PI * (12.0 * 12.0 * 12.0 - 6.0 * 6.0 * 6.0);
    EXPECT_NEAR(r.volumeMm3, expected, 0.02 * expected);
}

TEST(PssLevelSet, SubsampledNearBandMatchesExactEvaluation) {
    // Near the zero set f is evaluated on every other voxel and interpolated between (error
    // d^2 |f''| / 8 with |f''| ~ 1/R): compare with f evaluated at every voxel.
    const Vec3d c(0.3, -0.2, 0.1);
    const double R = 12.0;
    const PointSamples s = sphereSamples(c, R, 5000);
    surface::PssParameters p;
    p.support = 6.0;
    p.hermite = 0.5;
    const surface::PointSetSurface pss(s, p);
    surface::PssLevelSetOptions fine, sub;
    fine.voxelMm = sub.voxelMm = 0.5;
    fine.maxNodeSpacingMm = 0.0;
    sub.maxNodeSpacingMm = 1.0;
    surface::PssLevelSetStats fineStats, subStats;
    auto exact = surface::pssLevelSet(pss, s.points, fine, &fineStats);
    auto fast = surface::pssLevelSet(pss, s.points, sub, &subStats);
    EXPECT_LT(subStats.evaluations, fineStats.evaluations * 6 / 10)
        << subStats.leaves << " " << fineStats.leaves << " " << subStats.activeVoxels << " "
        << fineStats.activeVoxels;
    auto acc = fast->getConstAccessor();
    double maxDiff = 0.0;
    std::size_t near = 0;
    for (auto it = exact->cbeginValueOn(); it; ++it) {
        if (std::abs(*it) > 0.6f) continue;
        ++near;
        maxDiff = std::max(maxDiff, double(std::abs(acc.getValue(it.getCoord()) - *it)));
        // The exact band holds f itself.
        if (near % 97 == 0) {
            const Vec3d w = exact->indexToWorld(it.getCoord());
            EXPECT_NEAR(*it, pss.evaluate(w).value, 1e-4);
        }
    }
    EXPECT_GT(near, 10000u);
    // 1 mm span on a 12 mm radius: 1 / (8 x 12) = 0.01 mm.
    EXPECT_LT(maxDiff, 0.012);
    EXPECT_NEAR(levelSetVolume(*fast), levelSetVolume(*exact), 1e-3 * levelSetVolume(*exact));
}

TEST(Reconstruct, ThinRimGrowsNoFin) {
    // A lens (two spheres of radius 40 intersected, 8 mm thick, 35 mm across) tapers to a sharp
    // rim like the placenta's. Each side's PSS extrapolates its plane past the rim; outside the
    // mask's one-voxel neighbourhood the mask's sign must win, or a fin grows there.
    const Vec3d c(0.7, -0.3, 0.4), axis = Vec3d(0.2, 0.9, 0.35).unit();
    test::Shape lens;
    lens.name = "lens";
    lens.sdf = [=](const Vec3d& p) {
        return std::max((p - (c + 36.0 * axis)).length() - 40.0,
                        (p - (c - 36.0 * axis)).length() - 40.0);
    };
    lens.bounds = openvdb::BBoxd(c - Vec3d(20.0), c + Vec3d(20.0));
    const double capH = 4.0;  // each spherical cap: height 40 - 36
    lens.volume = 2.0 * M_PI * capH * capH * (3.0 * 40.0 - capH) / 3.0;
    const ShapeRun r = runShape(lens, {});
    EXPECT_TRUE(r.s.meshReport.closed);
    EXPECT_EQ(r.s.meshReport.components, 1u);
    // A fin would reach ~10 mm (the support) past the rim; without the label-map bound the
    // maximum was 3.9 mm, RMS 0.65 mm, volume +7 %. The bound lets f claim a point up to one
    // label voxel from an inside centre, 2 mm beyond the face along the 4 mm axis: with merged
    // faces the rim's samples extrapolate that far (max 2.8 mm, RMS 0.34, +0.0 %; one sample per
    // face gave 1.5 mm, 0.28, -2.6 %). (Small handles at the rim: genus 1-2, not asserted.)
    EXPECT_LT(r.d.max, 3.0);
    EXPECT_LT(r.d.rms, 0.45);
    EXPECT_LT(std::abs(r.volumeError), 0.04);
}
