// Mesh quality checks (femo::findSelfIntersections, femo::maxBendAngle): the triangle test
// against an exact integer reference on random small-integer triangles (where double arithmetic
// is exact, so every touching and coplanar case must agree), the hash grid against a brute-force
// pair loop, closed and deliberately broken meshes, the face mask, thread-count independence,
// and bend angles against values computed analytically from the tessellation.
#include <gtest/gtest.h>
#include <openvdb/math/Proximity.h>
#include <openvdb/tools/LevelSetSphere.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <set>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/core/moved_mesh_level_set.h"

using femo::BendReport;
using femo::SelfIntersectionReport;
using femo::TriangleMesh;
using openvdb::Vec3d;
using openvdb::Vec3I;
using openvdb::Vec3s;
using Pair = std::array<std::uint32_t, 2>;

namespace {

constexpr double kPi = std::numbers::pi;

double degrees(double radians) {
    return radians * 180.0 / kPi;
}

/// Signed enclosed volume (divergence theorem), to orient the test meshes outward.
double signedVolume(const TriangleMesh& m) {
    double v = 0;
    for (const Vec3I& t : m.triangles) {
        v += Vec3d(m.points[t[0]]).dot(Vec3d(m.points[t[1]]).cross(Vec3d(m.points[t[2]])));
    }
    return v / 6.0;
}

void orientOutward(TriangleMesh& m) {
    if (signedVolume(m) < 0) {
        for (Vec3I& t : m.triangles) std::swap(t[1], t[2]);
    }
}

/// Welded UV sphere: poles, rings-1 latitude rings of @a segments vertices, quads split along a
/// diagonal, pole fans. 2 * segments * (rings - 1) triangles, wound outward.
TriangleMesh uvSphere(int segments, int rings, double radius, Vec3d center = Vec3d(0.0)) {
    TriangleMesh m;
    const auto at = [&](double theta, double phi) {
        return Vec3s(center + radius * Vec3d(std::sin(theta) * std::cos(phi),
                                             std::sin(theta) * std::sin(phi), std::cos(theta)));
    };
    m.points.push_back(at(0, 0));
    for (int k = 1; k < rings; ++k) {
        for (int s = 0; s < segments; ++s)
            m.points.push_back(at(k * kPi / rings, 2 * kPi * s / segments));
    }
    m.points.push_back(at(kPi, 0));
    const std::uint32_t south = std::uint32_t(m.points.size() - 1);
    const auto v = [&](int k, int s) {
        return std::uint32_t(1 + (k - 1) * segments + s % segments);
    };
    for (int s = 0; s < segments; ++s) m.triangles.push_back(Vec3I(0, v(1, s), v(1, s + 1)));
    for (int k = 1; k + 1 < rings; ++k) {
        for (int s = 0; s < segments; ++s) {
            const std::uint32_t a = v(k, s), b = v(k, s + 1), c = v(k + 1, s + 1), d = v(k + 1, s);
            m.triangles.push_back(Vec3I(b, a, d));
            m.triangles.push_back(Vec3I(b, d, c));
        }
    }
    for (int s = 0; s < segments; ++s) {
        m.triangles.push_back(Vec3I(south, v(rings - 1, s + 1), v(rings - 1, s)));
    }
    orientOutward(m);
    return m;
}

/// Welded axis-aligned box, 8 vertices (index x + 2y + 4z), 12 triangles wound outward.
TriangleMesh box(Vec3d lo, Vec3d hi) {
    TriangleMesh m;
    for (int i = 0; i < 8; ++i) {
        m.points.push_back(
            Vec3s(i & 1 ? hi[0] : lo[0], i & 2 ? hi[1] : lo[1], i & 4 ? hi[2] : lo[2]));
    }
    // Each face as a loop of corners; every triangle oriented by its outward axis.
    const int quads[6][4] = {{0, 1, 3, 2}, {4, 5, 7, 6}, {0, 1, 5, 4},
                             {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 3, 7, 5}};
    const Vec3d mid = 0.5 * (lo + hi);
    for (const auto& q : quads) {
        for (const auto& t : {Vec3I(q[0], q[1], q[2]), Vec3I(q[0], q[2], q[3])}) {
            const Vec3d a(m.points[t[0]]), b(m.points[t[1]]), c(m.points[t[2]]);
            const bool outward = (b - a).cross(c - a).dot(a + b + c - 3.0 * mid) > 0;
            m.triangles.push_back(outward ? t : Vec3I(t[0], t[2], t[1]));
        }
    }
    return m;
}

/// The faces of @a b appended to @a a (indices shifted).
TriangleMesh merged(TriangleMesh a, const TriangleMesh& b) {
    const std::uint32_t offset = std::uint32_t(a.points.size());
    a.points.insert(a.points.end(), b.points.begin(), b.points.end());
    for (const Vec3I& t : b.triangles) a.triangles.push_back(t + Vec3I(offset));
    return a;
}

/// Unwelded two-triangle mesh.
TriangleMesh twoTriangles(const std::array<Vec3d, 3>& s, const std::array<Vec3d, 3>& t) {
    TriangleMesh m;
    for (const Vec3d& p : s) m.points.push_back(Vec3s(p));
    for (const Vec3d& p : t) m.points.push_back(Vec3s(p));
    m.triangles = {Vec3I(0, 1, 2), Vec3I(3, 4, 5)};
    return m;
}

bool intersects(const std::array<Vec3d, 3>& s, const std::array<Vec3d, 3>& t) {
    return femo::findSelfIntersections(twoTriangles(s, t)).pairs == 1;
}

void expectSameReport(const SelfIntersectionReport& a, const SelfIntersectionReport& b) {
    EXPECT_EQ(a.pairs, b.pairs);
    EXPECT_EQ(a.truncated, b.truncated);
    EXPECT_EQ(a.examples, b.examples);
}

void expectWellFormed(const SelfIntersectionReport& r) {
    EXPECT_LE(r.examples.size(), 8u);
    EXPECT_EQ(r.examples.size(), std::min<std::size_t>(8, r.pairs));
    EXPECT_TRUE(std::is_sorted(r.examples.begin(), r.examples.end()));
    for (const Pair& p : r.examples) EXPECT_LT(p[0], p[1]);
}

// ---- Exact reference on integer coordinates --------------------------------------------------

using I3 = std::array<long long, 3>;

I3 sub(const I3& a, const I3& b) {
    return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
I3 cross(const I3& a, const I3& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
long long dot(const I3& a, const I3& b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
/// Six times the signed volume of tetrahedron abcd.
long long volume(const I3& a, const I3& b, const I3& c, const I3& d) {
    return dot(sub(a, d), cross(sub(b, d), sub(c, d)));
}

struct I2 {
    long long x, y;
};
long long orient(const I2& a, const I2& b, const I2& c) {
    return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
}
bool between(const I2& a, const I2& b, const I2& p) {
    return std::min(a.x, b.x) <= p.x && p.x <= std::max(a.x, b.x) && std::min(a.y, b.y) <= p.y &&
           p.y <= std::max(a.y, b.y);
}
bool segSeg(const I2& a, const I2& b, const I2& c, const I2& d) {
    const long long d1 = orient(c, d, a), d2 = orient(c, d, b), d3 = orient(a, b, c),
                    d4 = orient(a, b, d);
    if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0))) {
        return true;
    }
    return (d1 == 0 && between(c, d, a)) || (d2 == 0 && between(c, d, b)) ||
           (d3 == 0 && between(a, b, c)) || (d4 == 0 && between(a, b, d));
}
bool inside(const I2& p, const std::array<I2, 3>& t) {
    const long long u = orient(t[0], t[1], p), v = orient(t[1], t[2], p), w = orient(t[2], t[0], p);
    return (u >= 0 && v >= 0 && w >= 0) || (u <= 0 && v <= 0 && w <= 0);
}
/// Projection dropping the dominant axis of @a n.
std::array<I2, 3> project(const std::array<I3, 3>& t, const I3& n) {
    const long long ax = std::llabs(n[0]), ay = std::llabs(n[1]), az = std::llabs(n[2]);
    const int drop = ax >= ay && ax >= az ? 0 : (ay >= az ? 1 : 2);
    const int i = drop == 0 ? 1 : 0, j = drop == 2 ? 1 : 2;
    return {I2{t[0][i], t[0][j]}, I2{t[1][i], t[1][j]}, I2{t[2][i], t[2][j]}};
}

/// Closed segment ab meets the closed triangle t (non-degenerate).
bool segmentMeetsTriangle(const I3& a, const I3& b, const std::array<I3, 3>& t) {
    const long long da = volume(t[0], t[1], t[2], a), db = volume(t[0], t[1], t[2], b);
    if ((da > 0 && db > 0) || (da < 0 && db < 0)) return false;
    if (da == 0 && db == 0) {  // in the plane: 2-D segment against triangle
        const I3 n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
        const std::array<I2, 3> p = project({a, b, a}, n), q = project(t, n);
        for (int e = 0; e < 3; ++e) {
            if (segSeg(p[0], p[1], q[e], q[(e + 1) % 3])) return true;
        }
        return inside(p[0], q);
    }
    // The line crosses the plane inside the segment: it meets the triangle iff it passes on the
    // same side (or on) each of its edges.
    const long long s1 = volume(a, b, t[0], t[1]), s2 = volume(a, b, t[1], t[2]),
                    s3 = volume(a, b, t[2], t[0]);
    return (s1 >= 0 && s2 >= 0 && s3 >= 0) || (s1 <= 0 && s2 <= 0 && s3 <= 0);
}

bool referenceIntersect(const std::array<I3, 3>& s, const std::array<I3, 3>& t) {
    const I3 n = cross(sub(s[1], s[0]), sub(s[2], s[0]));
    if (volume(s[0], s[1], s[2], t[0]) == 0 && volume(s[0], s[1], s[2], t[1]) == 0 &&
        volume(s[0], s[1], s[2], t[2]) == 0) {
        const std::array<I2, 3> p = project(s, n), q = project(t, n);
        for (int a = 0; a < 3; ++a) {
            for (int b = 0; b < 3; ++b) {
                if (segSeg(p[a], p[(a + 1) % 3], q[b], q[(b + 1) % 3])) return true;
            }
        }
        return inside(p[0], q) || inside(q[0], p);
    }
    // Non-coplanar: the intersection is a segment whose ends lie on edges of the triangles.
    for (int e = 0; e < 3; ++e) {
        if (segmentMeetsTriangle(s[e], s[(e + 1) % 3], t)) return true;
        if (segmentMeetsTriangle(t[e], t[(e + 1) % 3], s)) return true;
    }
    return false;
}

bool degenerate(const std::array<I3, 3>& t) {
    const I3 n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
    return n[0] == 0 && n[1] == 0 && n[2] == 0;
}

std::array<Vec3d, 3> toVec(const std::array<I3, 3>& t) {
    std::array<Vec3d, 3> v;
    for (int k = 0; k < 3; ++k) v[k] = Vec3d(double(t[k][0]), double(t[k][1]), double(t[k][2]));
    return v;
}

/// Every intersecting non-adjacent pair by a loop over all pairs (boxes first), each decided by
/// findSelfIntersections on the two faces alone.
std::vector<Pair> bruteForcePairs(const TriangleMesh& m, const std::vector<std::uint8_t>* mask) {
    const std::size_t n = m.triangles.size();
    std::vector<openvdb::BBoxd> boxes(n);
    for (std::size_t f = 0; f < n; ++f) {
        boxes[f] =
            openvdb::BBoxd(Vec3d(m.points[m.triangles[f][0]]), Vec3d(m.points[m.triangles[f][0]]));
        for (int k = 1; k < 3; ++k) boxes[f].expand(Vec3d(m.points[m.triangles[f][k]]));
    }
    std::vector<Pair> pairs;
    for (std::uint32_t i = 0; i < n; ++i) {
        for (std::uint32_t j = i + 1; j < n; ++j) {
            if (mask && !(*mask)[i] && !(*mask)[j]) continue;
            if (!boxes[i].hasOverlap(boxes[j])) continue;
            bool adjacent = false;
            for (int a = 0; a < 3; ++a) {
                for (int b = 0; b < 3; ++b) adjacent |= m.triangles[i][a] == m.triangles[j][b];
            }
            if (adjacent) continue;
            std::array<Vec3d, 3> s, t;
            for (int k = 0; k < 3; ++k) {
                s[k] = Vec3d(m.points[m.triangles[i][k]]);
                t[k] = Vec3d(m.points[m.triangles[j][k]]);
            }
            if (intersects(s, t)) pairs.push_back({i, j});
        }
    }
    return pairs;
}

/// Two overlapping UV spheres: many intersecting pairs.
TriangleMesh twoSpheres(int segments) {
    return merged(uvSphere(segments, segments / 2, 10.0),
                  uvSphere(segments, segments / 2, 8.0, Vec3d(7.0, 2.0, 1.0)));
}

}  // namespace

// ---- The triangle-triangle test --------------------------------------------------------------

TEST(TriangleTriangle, AgreesWithExactReferenceOnRandomIntegerTriangles) {
    std::mt19937 rng(20240611);
    std::uniform_int_distribution<int> coord(0, 3);
    std::size_t hits = 0, coplanar = 0, compared = 0;
    for (int trial = 0; trial < 12000; ++trial) {
        std::array<I3, 3> s, t;
        const int kind = trial % 3;  // 0: general, 1: plane z = 1, 2: plane x + y + z = 3
        for (auto* tri : {&s, &t}) {
            for (I3& p : *tri) {
                p = {coord(rng), coord(rng), coord(rng)};
                if (kind == 1) p[2] = 1;
                if (kind == 2) p[2] = 3 - p[0] - p[1];
            }
        }
        if (degenerate(s) || degenerate(t)) continue;
        ++compared;
        const bool expected = referenceIntersect(s, t);
        hits += expected;
        coplanar += kind != 0;
        const std::array<Vec3d, 3> a = toVec(s), b = toVec(t);
        // Every order of the triangles and of their vertices (both windings) must agree.
        const std::array<Vec3d, 3> a2 = {a[1], a[2], a[0]}, ar = {a[0], a[2], a[1]};
        const std::array<Vec3d, 3> b2 = {b[2], b[0], b[1]}, br = {b[1], b[0], b[2]};
        ASSERT_EQ(intersects(a, b), expected) << "trial " << trial;
        ASSERT_EQ(intersects(b, a), expected) << "trial " << trial;
        ASSERT_EQ(intersects(a2, br), expected) << "trial " << trial;
        ASSERT_EQ(intersects(ar, b2), expected) << "trial " << trial;
        ASSERT_EQ(intersects(br, ar), expected) << "trial " << trial;
    }
    // The sample exercised both outcomes and the coplanar path.
    EXPECT_GT(compared, 8000u);
    EXPECT_GT(hits, compared / 10);
    EXPECT_LT(hits, compared - compared / 10);
    EXPECT_GT(coplanar, 4000u);
}

TEST(TriangleTriangle, CrossingTrianglesAreExactlyOnePair) {
    const TriangleMesh m = twoTriangles({Vec3d(0, 0, 0), Vec3d(4, 0, 0), Vec3d(0, 4, 0)},
                                        {Vec3d(1, 1, -1), Vec3d(1, 1, 1), Vec3d(1.5, -2, 0.2)});
    const SelfIntersectionReport r = femo::findSelfIntersections(m);
    EXPECT_EQ(r.pairs, 1u);
    EXPECT_FALSE(r.truncated);
    EXPECT_EQ(r.examples, (std::vector<Pair>{{0, 1}}));
    // Lifted clear of the first triangle's plane: no pair.
    TriangleMesh lifted = m;
    for (int k = 3; k < 6; ++k) lifted.points[k][2] += 1.5f;
    EXPECT_EQ(femo::findSelfIntersections(lifted).pairs, 0u);
}

TEST(TriangleTriangle, Coplanar) {
    const std::array<Vec3d, 3> base = {Vec3d(0, 0, 2), Vec3d(4, 0, 2), Vec3d(0, 4, 2)};
    // Overlapping (edges cross), contained (no edges cross), disjoint, touching at a point.
    EXPECT_TRUE(intersects(base, {Vec3d(1, 1, 2), Vec3d(5, 1, 2), Vec3d(1, -3, 2)}));
    EXPECT_TRUE(intersects(base, {Vec3d(0.5, 0.5, 2), Vec3d(1.5, 0.5, 2), Vec3d(0.5, 1.5, 2)}));
    EXPECT_TRUE(intersects({Vec3d(0.5, 0.5, 2), Vec3d(1.5, 0.5, 2), Vec3d(0.5, 1.5, 2)}, base));
    EXPECT_FALSE(intersects(base, {Vec3d(3, 3, 2), Vec3d(6, 3, 2), Vec3d(3, 6, 2)}));
    EXPECT_FALSE(intersects(base, {Vec3d(-0.1, -0.1, 2), Vec3d(-3, -0.1, 2), Vec3d(-0.1, -3, 2)}));
    EXPECT_TRUE(intersects(base, {Vec3d(4, 0, 2), Vec3d(6, 0, 2), Vec3d(6, 2, 2)}));
    // A tilted plane (dominant normal axis not a coordinate axis of the data).
    const Vec3d u(1, 2, -1), v(-2, 1, 0.5), o(3, -1, 2);
    const auto on = [&](double a, double b) { return o + a * u + b * v; };
    EXPECT_TRUE(intersects({on(0, 0), on(4, 0), on(0, 4)}, {on(1, 1), on(5, 1), on(1, -3)}));
    EXPECT_FALSE(intersects({on(0, 0), on(4, 0), on(0, 4)}, {on(3, 3), on(6, 3), on(3, 6)}));
}

TEST(TriangleTriangle, AdjacentAndDegenerateFacesAreSkipped) {
    // Sharing one index (coplanar, overlapping near the shared vertex) or two: adjacent.
    TriangleMesh m;
    m.points = {Vec3s(0, 0, 0), Vec3s(4, 0, 0), Vec3s(0, 4, 0), Vec3s(4, 1, 0), Vec3s(1, 4, 0)};
    m.triangles = {Vec3I(0, 1, 2), Vec3I(0, 3, 4)};
    EXPECT_EQ(femo::findSelfIntersections(m).pairs, 0u);
    m.triangles = {Vec3I(0, 1, 2), Vec3I(0, 1, 4)};
    EXPECT_EQ(femo::findSelfIntersections(m).pairs, 0u);
    // The same geometry with the shared vertex duplicated (unwelded): reported.
    m.points.push_back(m.points[0]);
    m.triangles = {Vec3I(0, 1, 2), Vec3I(5, 3, 4)};
    EXPECT_EQ(femo::findSelfIntersections(m).pairs, 1u);
    // A zero-area face (collinear, or a repeated index) through a triangle: skipped.
    const std::array<Vec3d, 3> tri = {Vec3d(0, 0, 0), Vec3d(4, 0, 0), Vec3d(0, 4, 0)};
    EXPECT_FALSE(intersects(tri, {Vec3d(1, 1, -1), Vec3d(1, 1, 1), Vec3d(1, 1, 3)}));
    m = twoTriangles(tri, {Vec3d(1, 1, -1), Vec3d(1, 1, 1), Vec3d(1.5, -2, 0.2)});
    m.triangles[1] = Vec3I(3, 4, 4);
    EXPECT_EQ(femo::findSelfIntersections(m).pairs, 0u);
}

TEST(TriangleTriangle, OutOfRangeIndexAndBadMaskThrow) {
    TriangleMesh m = twoTriangles({Vec3d(0, 0, 0), Vec3d(1, 0, 0), Vec3d(0, 1, 0)},
                                  {Vec3d(0, 0, 1), Vec3d(1, 0, 1), Vec3d(0, 1, 1)});
    const std::vector<std::uint8_t> shortMask(1, 1);
    EXPECT_THROW(femo::findSelfIntersections(m, &shortMask), femo::InvalidInput);
    EXPECT_THROW(femo::maxBendAngle(m, &shortMask), femo::InvalidInput);
    m.triangles[1] = Vec3I(3, 4, 6);
    EXPECT_THROW(femo::findSelfIntersections(m), femo::InvalidInput);
    EXPECT_THROW(femo::maxBendAngle(m), femo::InvalidInput);
}

// ---- Whole meshes ----------------------------------------------------------------------------

TEST(SelfIntersections, ClosedSpheresAndDisjointBoxesAreClean) {
    for (const auto& [segments, rings] :
         {std::pair{12, 6}, std::pair{64, 32}, std::pair{300, 150}}) {
        const SelfIntersectionReport r =
            femo::findSelfIntersections(uvSphere(segments, rings, 50.0));
        EXPECT_EQ(r.pairs, 0u) << segments << " segments";
        EXPECT_TRUE(r.examples.empty());
        EXPECT_FALSE(r.truncated);
    }
    EXPECT_EQ(femo::findSelfIntersections(box(Vec3d(0.0), Vec3d(1.0))).pairs, 0u);
    const TriangleMesh two = merged(box(Vec3d(0.0), Vec3d(1.0)), box(Vec3d(1.5), Vec3d(2.5)));
    EXPECT_EQ(femo::findSelfIntersections(two).pairs, 0u);
    // Nested without contact: no face meets another either.
    const TriangleMesh nested = merged(box(Vec3d(0.0), Vec3d(3.0)), box(Vec3d(1.0), Vec3d(2.0)));
    EXPECT_EQ(femo::findSelfIntersections(nested).pairs, 0u);
    EXPECT_EQ(femo::findSelfIntersections(TriangleMesh{}).pairs, 0u);
}

TEST(SelfIntersections, OverlappingBoxesNameFacesOfBoth) {
    const TriangleMesh a = box(Vec3d(0.0), Vec3d(2.0));
    const TriangleMesh m = merged(a, box(Vec3d(1.0, 0.5, 0.25), Vec3d(3.0, 2.5, 2.25)));
    const SelfIntersectionReport r = femo::findSelfIntersections(m);
    EXPECT_GT(r.pairs, 0u);
    expectWellFormed(r);
    EXPECT_EQ(r.pairs, bruteForcePairs(m, nullptr).size());
    for (const Pair& p : r.examples) {
        EXPECT_LT(p[0], a.triangles.size());
        EXPECT_GE(p[1], a.triangles.size());
    }
}

TEST(SelfIntersections, VertexPushedThroughTheSphereIsFound) {
    TriangleMesh m = uvSphere(40, 20, 30.0);
    EXPECT_EQ(femo::findSelfIntersections(m).pairs, 0u);
    const std::uint32_t moved = 1 + 9 * 40;  // ring 10 of 20: on the equator
    m.points[moved] = Vec3s(-1.3 * Vec3d(m.points[moved]));
    std::set<std::uint32_t> incident;
    std::vector<std::uint8_t> mask(m.triangles.size(), 0);
    for (std::uint32_t f = 0; f < m.triangles.size(); ++f) {
        const Vec3I& t = m.triangles[f];
        if (t[0] == moved || t[1] == moved || t[2] == moved) {
            incident.insert(f);
            mask[f] = 1;
        }
    }
    const SelfIntersectionReport r = femo::findSelfIntersections(m);
    EXPECT_GT(r.pairs, 0u);
    expectWellFormed(r);
    const std::vector<Pair> all = bruteForcePairs(m, nullptr);
    EXPECT_EQ(r.pairs, all.size());
    // Every pair involves a moved face (the rest is a convex polyhedron).
    for (const Pair& p : all) EXPECT_TRUE(incident.count(p[0]) || incident.count(p[1]));
    // So a mask of the moved faces finds exactly the same pairs.
    expectSameReport(femo::findSelfIntersections(m, &mask), r);
    // A mask away from them finds none.
    std::vector<std::uint8_t> far(m.triangles.size(), 0);
    for (std::size_t f = 0; f < 40; ++f) far[f] = 1;  // the north pole fan
    EXPECT_EQ(femo::findSelfIntersections(m, &far).pairs, 0u);
}

TEST(SelfIntersections, MaskRestrictsToPairsWithAMaskedFace) {
    // Faces 0 and 1 cross; faces 2 and 3 cross far away.
    const std::array<Vec3d, 3> s = {Vec3d(0, 0, 0), Vec3d(4, 0, 0), Vec3d(0, 4, 0)};
    const std::array<Vec3d, 3> t = {Vec3d(1, 1, -1), Vec3d(1, 1, 1), Vec3d(1.5, -2, 0.2)};
    const Vec3d far(100, 0, 0);
    const TriangleMesh m = merged(
        twoTriangles(s, t),
        twoTriangles({s[0] + far, s[1] + far, s[2] + far}, {t[0] + far, t[1] + far, t[2] + far}));
    EXPECT_EQ(femo::findSelfIntersections(m).examples, (std::vector<Pair>{{0, 1}, {2, 3}}));
    const auto withMask = [&](std::vector<std::uint8_t> mask) {
        return femo::findSelfIntersections(m, &mask).examples;
    };
    EXPECT_EQ(withMask({1, 0, 0, 0}), (std::vector<Pair>{{0, 1}}));
    EXPECT_EQ(withMask({0, 1, 0, 0}), (std::vector<Pair>{{0, 1}}));
    EXPECT_EQ(withMask({0, 0, 0, 1}), (std::vector<Pair>{{2, 3}}));
    EXPECT_EQ(withMask({1, 1, 0, 0}), (std::vector<Pair>{{0, 1}}));  // counted once
    EXPECT_EQ(withMask({0, 1, 1, 0}), (std::vector<Pair>{{0, 1}, {2, 3}}));
    EXPECT_TRUE(withMask({0, 0, 0, 0}).empty());
}

TEST(SelfIntersections, GridMatchesBruteForceWithAndWithoutMask) {
    const TriangleMesh m = twoSpheres(48);
    const std::vector<Pair> all = bruteForcePairs(m, nullptr);
    ASSERT_GT(all.size(), 50u);
    const SelfIntersectionReport r = femo::findSelfIntersections(m, nullptr, 0);
    EXPECT_EQ(r.pairs, all.size());
    EXPECT_FALSE(r.truncated);
    EXPECT_EQ(r.examples, std::vector<Pair>(all.begin(), all.begin() + 8));

    std::mt19937 rng(7);
    std::vector<std::uint8_t> mask(m.triangles.size());
    for (auto& x : mask) x = rng() % 4 == 0;
    const std::vector<Pair> masked = bruteForcePairs(m, &mask);
    ASSERT_GT(masked.size(), 10u);
    ASSERT_LT(masked.size(), all.size());
    const SelfIntersectionReport rm = femo::findSelfIntersections(m, &mask, 0);
    EXPECT_EQ(rm.pairs, masked.size());
    EXPECT_EQ(rm.examples, std::vector<Pair>(masked.begin(), masked.begin() + 8));
}

TEST(SelfIntersections, MaxPairsTruncates) {
    const TriangleMesh m = twoSpheres(48);
    const std::size_t total = femo::findSelfIntersections(m, nullptr, 0).pairs;
    const SelfIntersectionReport r = femo::findSelfIntersections(m, nullptr, 20);
    EXPECT_EQ(r.pairs, 20u);
    EXPECT_TRUE(r.truncated);
    expectWellFormed(r);
    const SelfIntersectionReport exact = femo::findSelfIntersections(m, nullptr, total);
    EXPECT_EQ(exact.pairs, total);
    EXPECT_FALSE(exact.truncated);
    EXPECT_FALSE(femo::findSelfIntersections(m, nullptr, total + 1).truncated);
}

TEST(SelfIntersections, IndependentOfThreadCount) {
    const TriangleMesh m = twoSpheres(160);
    std::vector<std::uint8_t> mask(m.triangles.size());
    for (std::size_t f = 0; f < mask.size(); ++f) mask[f] = (f / 7) % 3 == 0;
    for (const std::size_t maxPairs : {std::size_t{0}, std::size_t{1000}, std::size_t{37}}) {
        for (const auto* faceMask : {static_cast<std::vector<std::uint8_t>*>(nullptr), &mask}) {
            SelfIntersectionReport one, two;
            {
                tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
                one = femo::findSelfIntersections(m, faceMask, maxPairs);
            }
            {
                tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
                two = femo::findSelfIntersections(m, faceMask, maxPairs);
            }
            EXPECT_GT(one.pairs, 0u);
            expectSameReport(one, two);
        }
    }
}

// ---- Bend angles -----------------------------------------------------------------------------

TEST(BendAngle, CubeEdgesAreNinetyDiagonalsFlat) {
    const TriangleMesh cube = box(Vec3d(0.0), Vec3d(2.0));
    const BendReport r = femo::maxBendAngle(cube);
    EXPECT_EQ(r.edges, 18u);  // 12 cube edges at 90 degrees, 6 face diagonals at 0
    EXPECT_NEAR(r.maxBendDegrees, 90.0, 1e-9);
    // Ties go to the lowest edge: among the cube edges (corners differing in one coordinate),
    // the smallest (lower index, higher index) is 0-1, midpoint (1, 0, 0).
    EXPECT_EQ(r.at, (std::array<float, 3>{1.0f, 0.0f, 0.0f}));
    // With the winding of some faces reversed the angles are the same.
    TriangleMesh mixed = cube;
    for (std::size_t f = 0; f < mixed.triangles.size(); f += 3)
        std::swap(mixed.triangles[f][1], mixed.triangles[f][2]);
    EXPECT_NEAR(femo::maxBendAngle(mixed).maxBendDegrees, 90.0, 1e-9);
    // Mask of the two triangles of one face: its 4 edges (90) and its diagonal (0).
    std::vector<std::uint8_t> mask(12, 0);
    mask[0] = mask[1] = 1;
    const BendReport rm = femo::maxBendAngle(cube, &mask);
    EXPECT_EQ(rm.edges, 5u);
    EXPECT_NEAR(rm.maxBendDegrees, 90.0, 1e-9);
}

TEST(BendAngle, UvSphereMatchesTheAnalyticMaximum) {
    for (const int segments : {16, 64, 200}) {
        const int rings = segments / 2;
        const BendReport r = femo::maxBendAngle(uvSphere(segments, rings, 50.0));
        EXPECT_EQ(r.edges, std::size_t(3 * segments * (rings - 1)));  // 3F/2, closed
        // Each quad of the tessellation is an isosceles trapezoid, hence planar (diagonals: 0).
        // Rotated to its mid-longitude, its normal lies in the meridian plane, normal to the
        // chord between its two latitudes squeezed by cos(delta) (delta = half the longitude
        // step): polar angle alpha_k. Across a latitude edge the bend is alpha_{k+1} - alpha_k,
        // across a longitude edge acos(sin^2(alpha) cos(2 delta) + cos^2(alpha)).
        const double delta = kPi / segments;
        std::vector<double> alpha(rings);
        for (int k = 0; k < rings; ++k) {
            const double t0 = k * kPi / rings, t1 = (k + 1) * kPi / rings;
            alpha[k] = std::atan2(std::cos(t0) - std::cos(t1),
                                  (std::sin(t1) - std::sin(t0)) * std::cos(delta));
        }
        double expected = 0;
        for (int k = 0; k < rings; ++k) {
            const double s = std::sin(alpha[k]), c = std::cos(alpha[k]);
            expected = std::max(expected, std::acos(s * s * std::cos(2 * delta) + c * c));
            if (k + 1 < rings) expected = std::max(expected, std::abs(alpha[k + 1] - alpha[k]));
        }
        EXPECT_NEAR(r.maxBendDegrees, degrees(expected), 2e-3) << segments << " segments";
        EXPECT_LT(r.maxBendDegrees, 1.5 * 360.0 / segments);
        EXPECT_GT(r.maxBendDegrees, 0.9 * 360.0 / segments);
    }
}

namespace {

/// A strip along x: @a flatRows rows of quads in z = 0 (y from -flatRows to 0), then one row
/// folded up about the x axis through the direction (0, c, s). 3 quads long, wound +z.
TriangleMesh foldedStrip(double c, double s, int flatRows = 1) {
    TriangleMesh m;
    const int n = 3;
    for (int row = 0; row <= flatRows + 1; ++row) {
        for (int i = 0; i <= n; ++i) {
            m.points.push_back(row <= flatRows ? Vec3s(float(i), float(row - flatRows), 0.f)
                                               : Vec3s(float(i), float(c), float(s)));
        }
    }
    const auto v = [&](int row, int i) { return std::uint32_t(row * (n + 1) + i); };
    for (int row = 0; row <= flatRows; ++row) {
        for (int i = 0; i < n; ++i) {
            m.triangles.push_back(Vec3I(v(row, i), v(row, i + 1), v(row + 1, i + 1)));
            m.triangles.push_back(Vec3I(v(row, i), v(row + 1, i + 1), v(row + 1, i)));
        }
    }
    return m;
}

}  // namespace

TEST(BendAngle, FoldedStripGivesTheFoldAngle) {
    // Exactly representable fold directions (Pythagorean triples): the angle is exact.
    const std::array<std::array<double, 2>, 9> directions = {
        {{1, 0}, {4, 3}, {3, 4}, {12, 5}, {0, 1}, {-3, 4}, {-4, 3}, {-15, 8}, {-1, 0}}};
    for (const auto& [c, s] : directions) {
        const BendReport r = femo::maxBendAngle(foldedStrip(c, s));
        EXPECT_NEAR(r.maxBendDegrees, degrees(std::atan2(s, c)), 1e-6) << c << ", " << s;
        EXPECT_EQ(r.edges, 13u);  // 6 diagonals, 4 row-internal edges, 3 on the hinge
        EXPECT_EQ(r.at[2], 0.0f);
        if (s != 0 || c < 0) {
            EXPECT_EQ(r.at[1], 0.0f);  // on the hinge (when not flat)
        }
    }
    // Arbitrary angles: exact for the (float) coordinates actually stored.
    for (double deg = 1.0; deg < 180.0; deg += 7.3) {
        const float c = float(5.0 * std::cos(deg * kPi / 180.0));
        const float s = float(5.0 * std::sin(deg * kPi / 180.0));
        const BendReport r = femo::maxBendAngle(foldedStrip(c, s));
        EXPECT_NEAR(r.maxBendDegrees, degrees(std::atan2(double(s), double(c))), 1e-6) << deg;
        EXPECT_NEAR(r.maxBendDegrees, deg, 1e-4) << deg;
        // Folding reverses nothing: the folded row wound the other way gives the same angle.
        TriangleMesh flipped = foldedStrip(c, s);
        for (std::size_t f = 6; f < 12; ++f)
            std::swap(flipped.triangles[f][1], flipped.triangles[f][2]);
        EXPECT_NEAR(femo::maxBendAngle(flipped).maxBendDegrees, r.maxBendDegrees, 1e-9) << deg;
    }
}

TEST(BendAngle, MaskBoundaryAndNonManifold) {
    // Two flat rows then the fold; masking only the first row's faces sees none of the hinge.
    const TriangleMesh m = foldedStrip(3, 4, 2);
    EXPECT_NEAR(femo::maxBendAngle(m).maxBendDegrees, degrees(std::atan2(4.0, 3.0)), 1e-6);
    std::vector<std::uint8_t> mask(m.triangles.size(), 0);
    for (int f = 0; f < 6; ++f) mask[f] = 1;
    const BendReport rm = femo::maxBendAngle(m, &mask);
    EXPECT_EQ(rm.maxBendDegrees, 0.0);
    EXPECT_EQ(rm.edges, 5u + 3u);  // the row's 5 interior edges and the 3 it shares with row 2
    // A lone triangle has no interior edge.
    TriangleMesh one;
    one.points = {Vec3s(0, 0, 0), Vec3s(1, 0, 0), Vec3s(0, 1, 0), Vec3s(0, 0, 1)};
    one.triangles = {Vec3I(0, 1, 2)};
    EXPECT_EQ(femo::maxBendAngle(one).edges, 0u);
    // Three faces on edge 0-1 (non-manifold): not measured, although they bend sharply.
    one.points.push_back(Vec3s(0, -1, 0.1f));
    one.triangles = {Vec3I(0, 1, 2), Vec3I(1, 0, 3), Vec3I(1, 0, 4)};
    EXPECT_EQ(femo::maxBendAngle(one).edges, 0u);
    one.triangles.pop_back();
    const BendReport pair = femo::maxBendAngle(one);
    EXPECT_EQ(pair.edges, 1u);
    EXPECT_NEAR(pair.maxBendDegrees, 90.0, 1e-9);
    EXPECT_EQ(pair.at, (std::array<float, 3>{0.5f, 0.0f, 0.0f}));
}

TEST(LeastDistance, EqualsTheLeastOfEveryPointsDistance) {
    // The pruned search must give exactly the minimum of distancesToMesh, wherever the points
    // lie: a shell of points around a sphere, points inside its bounding box, and a far cloud.
    const TriangleMesh sphere = uvSphere(64, 32, 50.0, Vec3d(10.0, -5.0, 20.0));
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (const double reach : {60.0, 75.0, 200.0, 1000.0}) {
        std::vector<Vec3d> pts(20000);
        for (auto& p : pts) {
            Vec3d d(u(rng), u(rng), u(rng));
            d.normalize();
            p = Vec3d(10.0, -5.0, 20.0) + d * (reach * (0.95 + 0.1 * (u(rng) + 1.0)));
        }
        const std::vector<double> all = femo::distancesToMesh(pts, sphere);
        const double least = *std::min_element(all.begin(), all.end());
        EXPECT_EQ(femo::leastDistanceToMesh(pts, sphere), least) << reach;
        // Near the analytic truth too: the shell's least radius less the sphere's.
        EXPECT_NEAR(least, reach * 0.95 - 50.0, 0.02 * reach + 0.5) << reach;
    }
    // Points in the corners of the sphere's box come first by box distance (under 1 mm) but lie
    // 36 mm from the sphere: the nearest point, 5 mm off the sphere and its box, comes after
    // several blocks of them.
    std::vector<Vec3d> corners;
    for (int i = 0; i < 10000; ++i) {
        const Vec3d s(i % 2 ? 1.0 : -1.0, i / 2 % 2 ? 1.0 : -1.0, i / 4 % 2 ? 1.0 : -1.0);
        corners.push_back(Vec3d(10.0, -5.0, 20.0) + s * (50.0 - 0.5 * (u(rng) + 1.0)) * Vec3d(1.0));
    }
    corners.push_back(Vec3d(10.0 + 55.0, -5.0, 20.0));
    EXPECT_NEAR(femo::leastDistanceToMesh(corners, sphere), 5.0, 0.1);
    const std::vector<double> all = femo::distancesToMesh(corners, sphere);
    EXPECT_EQ(femo::leastDistanceToMesh(corners, sphere),
              *std::min_element(all.begin(), all.end()));
    EXPECT_EQ(femo::leastDistanceToMesh({}, sphere), std::numeric_limits<double>::infinity());
    EXPECT_EQ(femo::leastDistanceToMesh({Vec3d(0.0)}, TriangleMesh{}),
              std::numeric_limits<double>::infinity());
}

// A sphere with one side pushed out by up to 6 mm (and its band moved past its old one): the
// level set recomputed near the moved faces holds the exact distances to the moved mesh (brute
// force over every face), the band of a full conversion, and its signs everywhere, inside tiles
// included.
TEST(MovedMeshLevelSet, MatchesTheMovedMeshsExactDistancesAndAFullConversion) {
    const double voxel = 1.0, r = 30.0;
    const auto sphere = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(r), openvdb::Vec3f(0.0f), float(voxel), 3.0f);
    const femo::TriangleMesh before = femo::meshFromLevelSet(*sphere);
    femo::TriangleMesh after = before;
    for (auto& p : after.points)
        if (p.x() > 10.0f) {
            const float t = (p.x() - 10.0f) / float(r - 10.0);
            p *= 1.0f + 0.2f * t * t;  // radially out, 6 mm at the pole, C1 at x = 10
        }
    const auto rest = femo::levelSetFromMesh(before, voxel, 3.0f);
    femo::MovedMeshLevelSetReport rep;
    const auto moved = femo::levelSetOfMovedMesh(*rest, before, after, {}, &rep);
    const auto full = femo::levelSetFromMesh(after, voxel, 3.0f);
    EXPECT_FALSE(rep.wholeMesh);
    EXPECT_GT(rep.movedFaces, 0u);
    EXPECT_LT(rep.movedFaces, after.triangles.size() / 2);
    EXPECT_LT(rep.recomputedFaces, after.triangles.size());
    // Every 20th recomputed voxel against the distance to the nearest of all faces.
    const auto macc = moved->getConstAccessor();
    const auto racc = rest->getConstAccessor();
    double worstExact = 0.0;
    std::size_t checked = 0, seen = 0;
    for (auto v = moved->cbeginValueOn(); v; ++v) {
        if (*v == racc.getValue(v.getCoord()) || seen++ % 20 != 0) continue;
        const openvdb::Vec3d p = moved->indexToWorld(v.getCoord());
        double best = std::numeric_limits<double>::infinity();
        for (const auto& t : after.triangles) {
            openvdb::Vec3d uvw;
            const openvdb::Vec3d c = openvdb::math::closestPointOnTriangleToPoint(
                openvdb::Vec3d(after.points[t[0]]), openvdb::Vec3d(after.points[t[1]]),
                openvdb::Vec3d(after.points[t[2]]), p, uvw);
            best = std::min(best, (p - c).length());
        }
        worstExact = std::max(worstExact, std::abs(std::abs(double(*v)) - best));
        ++checked;
    }
    EXPECT_GT(checked, 300u);
    EXPECT_LT(worstExact, 1e-4);
    // The full conversion's band: the same voxels, values within a tenth of a voxel (OpenVDB
    // renormalises near the surface and takes a neighbour's nearest face at the band's rim).
    double worst = 0.0;
    std::size_t common = 0, onlyOne = 0;
    for (auto v = full->cbeginValueOn(); v; ++v) {
        float m = 0.0f;
        if (!macc.probeValue(v.getCoord(), m)) {
            ++onlyOne;
            continue;
        }
        ++common;
        worst = std::max(worst, double(std::abs(m - *v)));
    }
    EXPECT_GT(common, 30000u);
    EXPECT_LT(double(onlyOne), 0.002 * double(common));
    EXPECT_LT(worst, 0.1 * voxel);
    // Signs on a lattice through the whole volume, band and tiles: the moved sphere's.
    const auto facc = full->getConstAccessor();
    std::size_t wrong = 0, tested = 0;
    for (int i = -45; i <= 45; ++i)
        for (int j = -40; j <= 40; j += 2)
            for (int k = -40; k <= 40; k += 2) {
                const openvdb::Coord c(i, j, k);
                const float f = facc.getValue(c);
                if (std::abs(f) < 0.5f) continue;  // on the surface either sign is right
                wrong += (f < 0.0f) != (macc.getValue(c) < 0.0f);
                ++tested;
            }
    EXPECT_GT(tested, 100000u);
    EXPECT_EQ(wrong, 0u);
    // Unmoved: a copy. Other faces: refused.
    EXPECT_EQ(femo::levelSetOfMovedMesh(*rest, before, before)->activeVoxelCount(),
              rest->activeVoxelCount());
    femo::TriangleMesh fewer = before;
    fewer.triangles.pop_back();
    EXPECT_THROW(femo::levelSetOfMovedMesh(*rest, before, fewer), femo::InvalidInput);
}
