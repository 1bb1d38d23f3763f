// The Lipschitz bounds of the implicit shapes. The phantom's and the body's samplers
// skip a whole block when |distance(centre)| > L * radius, which is sound only if no shape's
// value changes faster than its declared L. Measured here on dense grids that reach far outside
// each shape (where first-order distance estimates such as the superquadric's are least exact),
// as the largest |d(p) - d(q)| / |p - q| between grid neighbours.
#include <gtest/gtest.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "libfemo/shape/implicit.h"

namespace femo::shape {
namespace {

/// The largest local rate of change of @a s over an n^3 grid on @a region: the central
/// difference gradient norm at each sample (step 1e-3 of the grid's), and the difference quotient
/// to the next sample along each axis (what a block cull spans).
double measuredLipschitz(const Shape& s, const BBoxd& region, int n) {
    const Vec3d step = (region.max() - region.min()) / double(n - 1);
    const double h = 1e-3 * std::min({step[0], step[1], step[2]});
    return tbb::parallel_reduce(
        tbb::blocked_range<int>(0, n), 0.0,
        [&](const tbb::blocked_range<int>& r, double worst) {
            for (int i = r.begin(); i < r.end(); ++i)
                for (int j = 0; j < n; ++j)
                    for (int k = 0; k < n; ++k) {
                        const Vec3d p = region.min() + Vec3d(i * step[0], j * step[1], k * step[2]);
                        const double dp = s.distance(p);
                        Vec3d grad;
                        for (int a = 0; a < 3; ++a) {
                            Vec3d e(0.0);
                            e[a] = h;
                            grad[a] = (s.distance(p + e) - s.distance(p - e)) / (2.0 * h);
                            Vec3d q = p;
                            q[a] += step[a];
                            worst = std::max(worst, std::abs(s.distance(q) - dp) / step[a]);
                        }
                        worst = std::max(worst, grad.length());
                    }
            return worst;
        },
        [](double a, double b) { return std::max(a, b); });
}

/// The shape's bounds grown by their largest extent on every side: the near and the far field.
BBoxd farRegion(const Shape& s) {
    const BBoxd b = s.bounds();
    const Vec3d e = b.max() - b.min();
    const double grow = std::max({e[0], e[1], e[2]});
    return BBoxd(b.min() - Vec3d(grow), b.max() + Vec3d(grow));
}

struct Case {
    std::string name;
    ShapePtr shape;
};

std::vector<Case> cases() {
    const Mat3d tilt = rotationAbout(Vec3d(1, 2, 3).unitSafe(), 0.7);
    std::vector<Case> c = {
        {"sphere", sphere(Vec3d(1, 2, 3), 20)},
        {"capsule", capsule(Vec3d(0, 0, 0), Vec3d(30, 10, 5), 8)},
        {"round cone", roundCone(Vec3d(0, 0, 0), Vec3d(0, 0, 60), 20, 6)},
        {"ellipsoid", ellipsoid(Vec3d(0, 0, 0), tilt, Vec3d(10, 40, 80))},
        {"oriented box", orientedBox(Vec3d(0, 0, 0), tilt, Vec3d(30, 10, 50))},
        // The phantom's maternal trunk (phantom_mri.cpp), then the exponent range of Barr's
        // superellipsoids from boxy (0.1) to pinched (1.9).
        {"superquadric trunk",
         superquadric(Vec3d(0, 10, 150), Mat3d::identity(), Vec3d(165, 110, 420), 0.25, 0.7)},
    };
    for (const double e1 : {0.1, 1.0, 1.9})
        for (const double e2 : {0.1, 1.0, 1.9})
            c.push_back({"superquadric " + std::to_string(e1) + " " + std::to_string(e2),
                         superquadric(Vec3d(0, 0, 0), tilt, Vec3d(40, 25, 70), e1, e2)});
    const auto a = ellipsoid(Vec3d(0, 0, 0), Mat3d::identity(), Vec3d(30, 20, 40));
    const auto b = sphere(Vec3d(25, 0, 20), 15);
    c.push_back({"smooth union", smoothUnion({a, b}, 20)});
    c.push_back({"subtraction", subtract(a, {b})});
    c.push_back({"intersection", intersect({a, b})});
    c.push_back({"offset", offset(a, 12)});
    c.push_back({"offset superquadric", offset(c[5].shape, 20)});
    return c;
}

TEST(ShapeLipschitz, NoShapeChangesFasterThanItsDeclaredBound) {
    for (const auto& [name, shape] : cases()) {
        const double measured = measuredLipschitz(*shape, farRegion(*shape), 48);
        RecordProperty(name, std::to_string(measured));
        std::printf("lipschitz %-28s measured %.4f declared %.1f\n", name.c_str(), measured,
                    shape->lipschitz());                        // docs/performance.md's figures
        EXPECT_LE(measured, shape->lipschitz() * (1.0 + 1e-4))  // finite-difference rounding
            << name << ": measured " << measured << ", declared " << shape->lipschitz();
        // Exact distances are 1-Lipschitz and attain it (a distance grows at unit rate).
        EXPECT_GT(measured, 0.9) << name;
    }
}

TEST(ShapeLipschitz, TheCullingNeverSkipsASurface) {
    // What the bound is for: when |d(c)| > L * r, no point within r of c has the other sign.
    for (const auto& [name, shape] : cases()) {
        const BBoxd region = farRegion(*shape);
        const Vec3d e = region.max() - region.min();
        const double L = shape->lipschitz();
        int culled = 0, wrong = 0;
        for (int t = 0; t < 4000; ++t) {
            // A deterministic low-discrepancy walk (R3 sequence, Roberts 2018) over the region.
            const double u = std::fmod(0.5 + t * 0.8191725134, 1.0),
                         v = std::fmod(0.5 + t * 0.6710436067, 1.0),
                         w = std::fmod(0.5 + t * 0.5497004779, 1.0);
            const Vec3d c = region.min() + Vec3d(u * e[0], v * e[1], w * e[2]);
            const double dc = shape->distance(c);
            const double r = std::abs(dc) / L * 0.999;
            if (r <= 0.0) continue;
            ++culled;
            for (int k = 0; k < 26; ++k) {
                const Vec3d dir = Vec3d((k % 3) - 1, (k / 3 % 3) - 1, (k / 9) - 1).unitSafe();
                if (dir.length() < 0.5) continue;
                if (shape->distance(c + dir * r) * dc < 0.0) ++wrong;
            }
        }
        EXPECT_GT(culled, 1000) << name;
        EXPECT_EQ(wrong, 0) << name;
    }
}

}  // namespace
}  // namespace femo::shape
