#include "libfemo/core/mesh_quality.h"

#include <openvdb/math/Proximity.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/point_index.h"

namespace femo {
namespace {

using openvdb::Vec3d;
using FacePair = std::array<std::uint32_t, 2>;

/// Throws InvalidInput for a vertex index out of range or a mask of the wrong size.
void validate(const TriangleMesh& mesh, const std::vector<std::uint8_t>* faceMask) {
    const std::size_t n = mesh.points.size();
    for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
        const openvdb::Vec3I& t = mesh.triangles[f];
        for (int k = 0; k < 3; ++k) {
            if (t[k] >= n) {
                throw InvalidInput(Subject::object("mesh"),
                                   "triangle " + std::to_string(f) + " has vertex index " +
                                       std::to_string(t[k]) + " but the mesh has " +
                                       std::to_string(n) + " points");
            }
        }
    }
    if (faceMask != nullptr && faceMask->size() != mesh.triangles.size()) {
        throw InvalidInput(Subject::object("mesh"),
                           "face mask has " + std::to_string(faceMask->size()) + " entries for " +
                               std::to_string(mesh.triangles.size()) + " triangles");
    }
}

Vec3d point(const TriangleMesh& mesh, std::uint32_t v) {
    return Vec3d(mesh.points[v]);
}

/// Zero-area up to rounding: repeated indices, (nearly) collinear or non-finite vertices.
bool isDegenerate(const TriangleMesh& mesh, const openvdb::Vec3I& t) {
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) return true;
    const Vec3d a = point(mesh, t[0]), b = point(mesh, t[1]), c = point(mesh, t[2]);
    for (int k = 0; k < 3; ++k) {
        if (!std::isfinite(a[k]) || !std::isfinite(b[k]) || !std::isfinite(c[k])) return true;
    }
    const double longest =
        std::max({(b - a).lengthSqr(), (c - b).lengthSqr(), (a - c).lengthSqr()});
    // |cross| = 2 * area; relative to the longest edge squared, 1e-12 is far below any real face.
    return !((b - a).cross(c - a).length() > 1e-12 * longest);
}

bool sharesVertex(const openvdb::Vec3I& s, const openvdb::Vec3I& t) {
    for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) {
            if (s[a] == t[b]) return true;
        }
    }
    return false;
}

// ---- Triangle-triangle overlap ---------------------------------------------------------------
//
// P. Guigue and O. Devillers, "Fast and robust triangle-triangle overlap test using orientation
// predicates", Journal of Graphics Tools 8(1), 2003, 25-32: the non-coplanar case decides the
// overlap from the signs of 3x3 determinants only (no division, no epsilon), in double
// precision. Coplanar pairs are projected onto the axis plane where their common normal is
// largest and decided by 2-D edge-edge and vertex-in-triangle tests, as in T. Moller, "A fast
// triangle-triangle intersection test", Journal of Graphics Tools 2(2), 1997, 25-30. The
// triangles are closed: touching counts as overlapping.

struct P2 {
    double x, y;
};

double orient2d(const P2& a, const P2& b, const P2& c) {
    return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
}

/// @a p, known collinear with segment ab, lies on it.
bool onSegment(const P2& a, const P2& b, const P2& p) {
    return std::min(a.x, b.x) <= p.x && p.x <= std::max(a.x, b.x) && std::min(a.y, b.y) <= p.y &&
           p.y <= std::max(a.y, b.y);
}

/// Closed segments ab and cd intersect (including collinear overlap and endpoint contact).
bool segmentsIntersect(const P2& a, const P2& b, const P2& c, const P2& d) {
    const double d1 = orient2d(c, d, a), d2 = orient2d(c, d, b);
    const double d3 = orient2d(a, b, c), d4 = orient2d(a, b, d);
    if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0))) {
        return true;
    }
    return (d1 == 0 && onSegment(c, d, a)) || (d2 == 0 && onSegment(c, d, b)) ||
           (d3 == 0 && onSegment(a, b, c)) || (d4 == 0 && onSegment(a, b, d));
}

/// @a p lies in the closed triangle abc (either winding).
bool inTriangle(const P2& p, const P2& a, const P2& b, const P2& c) {
    const double u = orient2d(a, b, p), v = orient2d(b, c, p), w = orient2d(c, a, p);
    return (u >= 0 && v >= 0 && w >= 0) || (u <= 0 && v <= 0 && w <= 0);
}

bool coplanarOverlap(const Vec3d& p1, const Vec3d& q1, const Vec3d& r1, const Vec3d& p2,
                     const Vec3d& q2, const Vec3d& r2, const Vec3d& normal) {
    // Drop the coordinate where the normal is largest: the projection keeps both triangles
    // non-degenerate and preserves their overlap.
    const Vec3d an(std::abs(normal[0]), std::abs(normal[1]), std::abs(normal[2]));
    const int drop = an[0] >= an[1] && an[0] >= an[2] ? 0 : (an[1] >= an[2] ? 1 : 2);
    const int i = drop == 0 ? 1 : 0, j = drop == 2 ? 1 : 2;
    const P2 s[3] = {{p1[i], p1[j]}, {q1[i], q1[j]}, {r1[i], r1[j]}};
    const P2 t[3] = {{p2[i], p2[j]}, {q2[i], q2[j]}, {r2[i], r2[j]}};
    for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) {
            if (segmentsIntersect(s[a], s[(a + 1) % 3], t[b], t[(b + 1) % 3])) return true;
        }
    }
    // No edges cross: either one triangle contains the other or they are disjoint.
    return inTriangle(s[0], t[0], t[1], t[2]) || inTriangle(t[0], s[0], s[1], s[2]);
}

/// Guigue-Devillers: with p1 alone on its side of plane 2 and p2 alone on its side of plane 1,
/// both on the positive side, the intervals cut on the planes' common line overlap iff these
/// two orientations are non-positive.
bool checkMinMax(const Vec3d& p1, const Vec3d& q1, const Vec3d& r1, const Vec3d& p2,
                 const Vec3d& q2, const Vec3d& r2) {
    if ((q2 - q1).dot((p2 - q1).cross(p1 - q1)) > 0) return false;
    if ((r2 - p1).dot((p2 - p1).cross(r1 - p1)) > 0) return false;
    return true;
}

/// Permutes triangle 2 so that p2 is alone on the positive side of plane 1 (reversing triangle
/// 1 when the lone vertex is on the negative side), then checks the intervals.
bool triTri3d(const Vec3d& p1, const Vec3d& q1, const Vec3d& r1, const Vec3d& p2, const Vec3d& q2,
              const Vec3d& r2, double dp2, double dq2, double dr2, const Vec3d& n1) {
    if (dp2 > 0) {
        if (dq2 > 0) return checkMinMax(p1, r1, q1, r2, p2, q2);
        if (dr2 > 0) return checkMinMax(p1, r1, q1, q2, r2, p2);
        return checkMinMax(p1, q1, r1, p2, q2, r2);
    }
    if (dp2 < 0) {
        if (dq2 < 0) return checkMinMax(p1, q1, r1, r2, p2, q2);
        if (dr2 < 0) return checkMinMax(p1, q1, r1, q2, r2, p2);
        return checkMinMax(p1, r1, q1, p2, q2, r2);
    }
    if (dq2 < 0) {
        if (dr2 >= 0) return checkMinMax(p1, r1, q1, q2, r2, p2);
        return checkMinMax(p1, q1, r1, p2, q2, r2);
    }
    if (dq2 > 0) {
        if (dr2 > 0) return checkMinMax(p1, r1, q1, p2, q2, r2);
        return checkMinMax(p1, q1, r1, q2, r2, p2);
    }
    if (dr2 > 0) return checkMinMax(p1, q1, r1, r2, p2, q2);
    if (dr2 < 0) return checkMinMax(p1, r1, q1, r2, p2, q2);
    return coplanarOverlap(p1, q1, r1, p2, q2, r2, n1);
}

/// The closed triangles (p1, q1, r1) and (p2, q2, r2), both of non-zero area, overlap.
bool trianglesOverlap(const Vec3d& p1, const Vec3d& q1, const Vec3d& r1, const Vec3d& p2,
                      const Vec3d& q2, const Vec3d& r2) {
    // Signs of the vertices of triangle 1 relative to the plane of triangle 2.
    const Vec3d n2 = (p2 - r2).cross(q2 - r2);
    const double dp1 = (p1 - r2).dot(n2), dq1 = (q1 - r2).dot(n2), dr1 = (r1 - r2).dot(n2);
    if ((dp1 > 0 && dq1 > 0 && dr1 > 0) || (dp1 < 0 && dq1 < 0 && dr1 < 0)) return false;
    // And of triangle 2 relative to the plane of triangle 1.
    const Vec3d n1 = (p1 - r1).cross(q1 - r1);
    const double dp2 = (p2 - r1).dot(n1), dq2 = (q2 - r1).dot(n1), dr2 = (r2 - r1).dot(n1);
    if ((dp2 > 0 && dq2 > 0 && dr2 > 0) || (dp2 < 0 && dq2 < 0 && dr2 < 0)) return false;

    // Permute triangle 1 so that p1 is alone on the positive side of plane 2 (reversing
    // triangle 2 when the lone vertex is on the negative side).
    if (dp1 > 0) {
        if (dq1 > 0) return triTri3d(r1, p1, q1, p2, r2, q2, dp2, dr2, dq2, n1);
        if (dr1 > 0) return triTri3d(q1, r1, p1, p2, r2, q2, dp2, dr2, dq2, n1);
        return triTri3d(p1, q1, r1, p2, q2, r2, dp2, dq2, dr2, n1);
    }
    if (dp1 < 0) {
        if (dq1 < 0) return triTri3d(r1, p1, q1, p2, q2, r2, dp2, dq2, dr2, n1);
        if (dr1 < 0) return triTri3d(q1, r1, p1, p2, q2, r2, dp2, dq2, dr2, n1);
        return triTri3d(p1, q1, r1, p2, r2, q2, dp2, dr2, dq2, n1);
    }
    if (dq1 < 0) {
        if (dr1 >= 0) return triTri3d(q1, r1, p1, p2, r2, q2, dp2, dr2, dq2, n1);
        return triTri3d(p1, q1, r1, p2, q2, r2, dp2, dq2, dr2, n1);
    }
    if (dq1 > 0) {
        if (dr1 > 0) return triTri3d(p1, q1, r1, p2, r2, q2, dp2, dr2, dq2, n1);
        return triTri3d(q1, r1, p1, p2, q2, r2, dp2, dq2, dr2, n1);
    }
    if (dr1 > 0) return triTri3d(r1, p1, q1, p2, q2, r2, dp2, dq2, dr2, n1);
    if (dr1 < 0) return triTri3d(r1, p1, q1, p2, r2, q2, dp2, dr2, dq2, n1);
    return coplanarOverlap(p1, q1, r1, p2, q2, r2, n1);
}

// ---- Uniform hash grid over face bounding boxes ----------------------------------------------

struct Box {
    std::array<float, 3> lo, hi;
};

bool overlaps(const Box& a, const Box& b) {
    for (int k = 0; k < 3; ++k) {
        if (a.hi[k] < b.lo[k] || b.hi[k] < a.lo[k]) return false;
    }
    return true;
}

constexpr std::int64_t kMaxCell = (std::int64_t{1} << 21) - 1;  // 21 bits per axis in a key

struct Grid {
    Vec3d origin;
    double inverseCell = 1.0;
    int shift = 64;                    ///< bucket = (key * golden) >> shift
    std::vector<std::uint32_t> start;  ///< bucket b holds entries [start[b], start[b + 1])

    struct Entry {
        std::uint64_t key;
        std::uint32_t face;
        bool operator<(const Entry& o) const { return key != o.key ? key < o.key : face < o.face; }
    };
    std::vector<Entry> entries;

    std::int64_t cell(float x, int axis) const {
        const double c = std::floor((double(x) - origin[axis]) * inverseCell);
        return static_cast<std::int64_t>(std::clamp(c, 0.0, double(kMaxCell)));
    }
    static std::uint64_t key(std::int64_t i, std::int64_t j, std::int64_t k) {
        return (std::uint64_t(i) << 42) | (std::uint64_t(j) << 21) | std::uint64_t(k);
    }
    std::size_t bucket(std::uint64_t key) const {
        return shift >= 64 ? 0 : std::size_t((key * 0x9E3779B97F4A7C15ull) >> shift);
    }
    std::uint64_t cellCount(const Box& b) const {
        std::uint64_t n = 1;
        for (int a = 0; a < 3; ++a) n *= std::uint64_t(cell(b.hi[a], a) - cell(b.lo[a], a) + 1);
        return n;
    }
    template <class F>
    void forEachCell(const Box& b, F&& f) const {
        const std::int64_t i0 = cell(b.lo[0], 0), i1 = cell(b.hi[0], 0);
        const std::int64_t j0 = cell(b.lo[1], 1), j1 = cell(b.hi[1], 1);
        const std::int64_t k0 = cell(b.lo[2], 2), k1 = cell(b.hi[2], 2);
        for (std::int64_t i = i0; i <= i1; ++i) {
            for (std::int64_t j = j0; j <= j1; ++j) {
                for (std::int64_t k = k0; k <= k1; ++k) f(i, j, k);
            }
        }
    }
};

/// Total number of (cell, face) entries of the faces flagged in @a inserted.
std::uint64_t countEntries(const Grid& grid, const std::vector<Box>& boxes,
                           const std::vector<std::uint8_t>& inserted) {
    return tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, boxes.size(), 4096), std::uint64_t{0},
        [&](const tbb::blocked_range<std::size_t>& r, std::uint64_t sum) {
            for (std::size_t f = r.begin(); f != r.end(); ++f) {
                if (inserted[f]) sum += grid.cellCount(boxes[f]);
            }
            return sum;
        },
        std::plus<>());
}

/// Grid of the faces flagged in @a inserted (at least one), cells ~2x the mean edge length.
Grid buildGrid(const std::vector<Box>& boxes, const std::vector<std::uint8_t>& inserted,
               double meanEdge) {
    Grid grid;
    Box all{{std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
             std::numeric_limits<float>::max()},
            {std::numeric_limits<float>::lowest(), std::numeric_limits<float>::lowest(),
             std::numeric_limits<float>::lowest()}};
    std::size_t count = 0;
    for (std::size_t f = 0; f < boxes.size(); ++f) {
        if (!inserted[f]) continue;
        ++count;
        for (int a = 0; a < 3; ++a) {
            all.lo[a] = std::min(all.lo[a], boxes[f].lo[a]);
            all.hi[a] = std::max(all.hi[a], boxes[f].hi[a]);
        }
    }
    grid.origin = Vec3d(all.lo[0], all.lo[1], all.lo[2]);
    double extent = 0.0;
    for (int a = 0; a < 3; ++a) extent = std::max(extent, double(all.hi[a]) - double(all.lo[a]));
    double cell = 2.0 * meanEdge;
    // Clamp: at most kMaxCell cells along an axis, and no more than ~16 entries per face on
    // average (a few huge faces among small ones would otherwise cover millions of cells).
    cell = std::max(cell, extent / double(kMaxCell - 1));
    if (!(cell > 0.0) || !std::isfinite(cell)) cell = extent > 0.0 ? extent : 1.0;
    const std::uint64_t limit =
        std::min<std::uint64_t>(16 * std::uint64_t(count) + 4096, 0xFFFFFFF0ull);
    std::uint64_t total = 0;
    for (;;) {
        grid.inverseCell = 1.0 / cell;
        total = countEntries(grid, boxes, inserted);
        if (total <= limit || cell > 2.0 * extent) break;
        cell *= 2.0;
    }

    // Bucket table: a power of two of about half the entries (cells hold several faces).
    int bits = 10;
    while (bits < 40 && (std::uint64_t{1} << bits) < total / 2) ++bits;
    grid.shift = 64 - bits;
    const std::size_t buckets = std::size_t{1} << bits;
    std::vector<std::atomic<std::uint32_t>> cursor(buckets);
    const auto forInserted = [&](auto&& perCell) {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, boxes.size(), 1024),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              for (std::size_t f = r.begin(); f != r.end(); ++f) {
                                  if (!inserted[f]) continue;
                                  grid.forEachCell(boxes[f], [&](auto i, auto j, auto k) {
                                      perCell(std::uint32_t(f), Grid::key(i, j, k));
                                  });
                              }
                          });
    };
    forInserted([&](std::uint32_t, std::uint64_t key) {
        cursor[grid.bucket(key)].fetch_add(1, std::memory_order_relaxed);
    });
    grid.start.assign(buckets + 1, 0);
    for (std::size_t b = 0; b < buckets; ++b) {
        grid.start[b + 1] = grid.start[b] + cursor[b].load(std::memory_order_relaxed);
        cursor[b].store(grid.start[b], std::memory_order_relaxed);
    }
    grid.entries.resize(total);
    forInserted([&](std::uint32_t face, std::uint64_t key) {
        const std::uint32_t slot = cursor[grid.bucket(key)].fetch_add(1, std::memory_order_relaxed);
        grid.entries[slot] = {key, face};
    });
    // Sorted inside each bucket (the fill order depends on the threads): a cell's faces are then
    // one run, in increasing index.
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, buckets, 1024),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          for (std::size_t b = r.begin(); b != r.end(); ++b) {
                              std::sort(grid.entries.begin() + grid.start[b],
                                        grid.entries.begin() + grid.start[b + 1]);
                          }
                      });
    return grid;
}

}  // namespace

SelfIntersectionReport findSelfIntersections(const TriangleMesh& mesh,
                                             const std::vector<std::uint8_t>* faceMask,
                                             std::size_t maxPairs) {
    validate(mesh, faceMask);
    SelfIntersectionReport report;
    const std::size_t n = mesh.triangles.size();
    if (n < 2) return report;

    // Per face: bounding box, whether it is usable (non-degenerate), its perimeter.
    std::vector<Box> boxes(n);
    std::vector<std::uint8_t> usable(n, 0);
    std::vector<double> perimeter(n, 0.0);
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, n, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t f = r.begin(); f != r.end(); ++f) {
                const openvdb::Vec3I& t = mesh.triangles[f];
                if (isDegenerate(mesh, t)) continue;
                usable[f] = 1;
                const openvdb::Vec3s& a = mesh.points[t[0]];
                const openvdb::Vec3s& b = mesh.points[t[1]];
                const openvdb::Vec3s& c = mesh.points[t[2]];
                for (int k = 0; k < 3; ++k) {
                    boxes[f].lo[k] = std::min({a[k], b[k], c[k]});
                    boxes[f].hi[k] = std::max({a[k], b[k], c[k]});
                }
                perimeter[f] = (Vec3d(b) - Vec3d(a)).length() + (Vec3d(c) - Vec3d(b)).length() +
                               (Vec3d(a) - Vec3d(c)).length();
            }
        });

    // Active faces own the pairs they are tested in; with a mask, only masked faces are.
    std::vector<std::uint8_t> isActive(n, 0);
    std::vector<std::uint32_t> active;
    double perimeterSum = 0.0;
    std::size_t usableCount = 0;
    for (std::size_t f = 0; f < n; ++f) {
        if (!usable[f]) continue;
        perimeterSum += perimeter[f];
        ++usableCount;
        if (faceMask == nullptr || (*faceMask)[f] != 0) {
            isActive[f] = 1;
            active.push_back(std::uint32_t(f));
        }
    }
    if (active.empty() || usableCount < 2) return report;

    // Faces that can meet an active face: with a mask, those overlapping the active faces' box.
    std::vector<std::uint8_t> inserted = usable;
    if (faceMask != nullptr) {
        Box region = boxes[active.front()];
        for (std::uint32_t f : active) {
            for (int a = 0; a < 3; ++a) {
                region.lo[a] = std::min(region.lo[a], boxes[f].lo[a]);
                region.hi[a] = std::max(region.hi[a], boxes[f].hi[a]);
            }
        }
        for (std::size_t f = 0; f < n; ++f) inserted[f] = usable[f] && overlaps(boxes[f], region);
    }
    const Grid grid = buildGrid(boxes, inserted, perimeterSum / (3.0 * double(usableCount)));

    // Every candidate pair {i, j} is tested once: from the cell holding the lower corner of the
    // intersection of the two boxes, by its active face (the lower index when both are).
    const bool allActive = faceMask == nullptr;
    const auto testFace = [&](std::uint32_t i, std::vector<FacePair>& out) {
        const Box& bi = boxes[i];
        const openvdb::Vec3I& ti = mesh.triangles[i];
        const Vec3d p1 = point(mesh, ti[0]), q1 = point(mesh, ti[1]), r1 = point(mesh, ti[2]);
        grid.forEachCell(bi, [&](std::int64_t ci, std::int64_t cj, std::int64_t ck) {
            const std::uint64_t key = Grid::key(ci, cj, ck);
            const std::size_t b = grid.bucket(key);
            const auto bucketEnd = grid.entries.begin() + grid.start[b + 1];
            // The run of this cell; without a mask every face is active, so only j > i.
            auto e = std::lower_bound(grid.entries.begin() + grid.start[b], bucketEnd,
                                      Grid::Entry{key, allActive ? i + 1 : 0});
            for (; e != bucketEnd && e->key == key; ++e) {
                const std::uint32_t j = e->face;
                if (j <= i && (j == i || isActive[j])) continue;
                const Box& bj = boxes[j];
                if (!overlaps(bi, bj)) continue;
                if (grid.cell(std::max(bi.lo[0], bj.lo[0]), 0) != ci ||
                    grid.cell(std::max(bi.lo[1], bj.lo[1]), 1) != cj ||
                    grid.cell(std::max(bi.lo[2], bj.lo[2]), 2) != ck) {
                    continue;
                }
                const openvdb::Vec3I& tj = mesh.triangles[j];
                if (sharesVertex(ti, tj)) continue;
                if (trianglesOverlap(p1, q1, r1, point(mesh, tj[0]), point(mesh, tj[1]),
                                     point(mesh, tj[2]))) {
                    out.push_back({std::min(i, j), std::max(i, j)});
                }
            }
        });
    };

    // Fixed blocks of active faces in index order, so that stopping at maxPairs is
    // deterministic; inside a block the faces run in parallel.
    constexpr std::size_t kBlock = 16384;
    std::vector<FacePair> found;
    bool stoppedEarly = false;
    for (std::size_t begin = 0; begin < active.size(); begin += kBlock) {
        const std::size_t end = std::min(active.size(), begin + kBlock);
        tbb::enumerable_thread_specific<std::vector<FacePair>> local;
        tbb::parallel_for(tbb::blocked_range<std::size_t>(begin, end, 64),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              std::vector<FacePair>& out = local.local();
                              for (std::size_t k = r.begin(); k != r.end(); ++k) {
                                  testFace(active[k], out);
                              }
                          });
        for (const std::vector<FacePair>& v : local) found.insert(found.end(), v.begin(), v.end());
        if (maxPairs != 0 && found.size() >= maxPairs) {
            stoppedEarly = end < active.size();
            break;
        }
    }
    std::sort(found.begin(), found.end());
    report.pairs = maxPairs != 0 ? std::min(found.size(), maxPairs) : found.size();
    report.truncated =
        maxPairs != 0 && (found.size() > maxPairs || (found.size() == maxPairs && stoppedEarly));
    const std::size_t shown = std::min<std::size_t>(8, report.pairs);
    report.examples.assign(found.begin(), found.begin() + std::ptrdiff_t(shown));
    // Contact area: every face in a reported pair, counted once.
    std::vector<std::uint32_t> faces;
    for (std::size_t k = 0; k < report.pairs; ++k) {
        faces.push_back(found[k][0]);
        faces.push_back(found[k][1]);
    }
    std::sort(faces.begin(), faces.end());
    faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
    for (std::uint32_t f : faces) {
        const auto& t = mesh.triangles[f];
        const openvdb::Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
        report.intersectingAreaMm2 += 0.5 * (b - a).cross(c - a).length();
    }
    return report;
}

BendReport maxBendAngle(const TriangleMesh& mesh, const std::vector<std::uint8_t>* faceMask) {
    validate(mesh, faceMask);
    BendReport report;
    const std::size_t n = mesh.triangles.size();
    if (n < 2) return report;

    // Face normals (not normalised); zero-area faces are flagged and their edges skipped.
    std::vector<Vec3d> normals(n);
    std::vector<std::uint8_t> usable(n, 0);
    // One use of an edge per face side: the edge (lower index in the high half), the face, and
    // whether the face runs along it from the lower to the higher index.
    struct Use {
        std::uint64_t edge;
        std::uint32_t face;
        std::uint32_t forward;
        bool operator<(const Use& o) const {
            return edge != o.edge ? edge < o.edge : face < o.face;
        }
    };
    std::vector<Use> uses(3 * n);
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, n, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t f = r.begin(); f != r.end(); ++f) {
                const openvdb::Vec3I& t = mesh.triangles[f];
                if (!isDegenerate(mesh, t)) {
                    usable[f] = 1;
                    const Vec3d o = point(mesh, t[0]);
                    normals[f] = (point(mesh, t[1]) - o).cross(point(mesh, t[2]) - o);
                }
                for (int k = 0; k < 3; ++k) {
                    const std::uint32_t a = t[k], b = t[(k + 1) % 3];
                    uses[3 * f + k] = {(std::uint64_t(std::min(a, b)) << 32) | std::max(a, b),
                                       std::uint32_t(f), a < b ? 1u : 0u};
                }
            }
        });
    tbb::parallel_sort(uses.begin(), uses.end());

    struct Best {
        double radians = -1.0;
        std::uint64_t edge = 0;
        std::size_t edges = 0;
    };
    // Larger angle wins, a tie goes to the lower edge: a total order, so the reduction is
    // deterministic whatever the split.
    const auto better = [](const Best& a, const Best& b) {
        return a.radians > b.radians || (a.radians == b.radians && a.edge < b.edge);
    };
    const Best best = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, uses.size(), 4096), Best{},
        [&](const tbb::blocked_range<std::size_t>& r, Best acc) {
            for (std::size_t k = r.begin(); k != r.end(); ++k) {
                if (k > 0 && uses[k - 1].edge == uses[k].edge) continue;  // not a group start
                std::size_t end = k + 1;
                while (end < uses.size() && uses[end].edge == uses[k].edge) ++end;
                if (end - k != 2) continue;  // boundary or non-manifold
                const Use& u = uses[k];
                const Use& v = uses[k + 1];
                if (!usable[u.face] || !usable[v.face]) continue;
                if (faceMask != nullptr && (*faceMask)[u.face] == 0 && (*faceMask)[v.face] == 0) {
                    continue;
                }
                const Vec3d& n0 = normals[u.face];
                // Consistent winding traverses the edge in opposite directions.
                const Vec3d n1 = u.forward != v.forward ? normals[v.face] : -normals[v.face];
                const Best here{std::atan2(n0.cross(n1).length(), n0.dot(n1)), u.edge, 0};
                ++acc.edges;
                if (better(here, acc)) {
                    acc.radians = here.radians;
                    acc.edge = here.edge;
                }
            }
            return acc;
        },
        [&](const Best& a, const Best& b) {
            Best c = better(a, b) ? a : b;
            c.edges = a.edges + b.edges;
            return c;
        });

    report.edges = best.edges;
    if (best.edges == 0) return report;
    report.maxBendDegrees = best.radians * (180.0 / std::numbers::pi);
    const Vec3d mid = 0.5 * (point(mesh, std::uint32_t(best.edge >> 32)) +
                             point(mesh, std::uint32_t(best.edge & 0xFFFFFFFFu)));
    report.at = {float(mid[0]), float(mid[1]), float(mid[2])};
    return report;
}

namespace {

/// The closest-point search of closestPointsOnMesh(): the faces around the mesh vertices
/// nearest to a point.
class ClosestPointSearch {
  public:
    explicit ClosestPointSearch(const TriangleMesh& m)
        : mesh_(m), verts_(toVec3d(m.points)), faces_(m.points.size()) {
        for (std::size_t f = 0; f < m.triangles.size(); ++f)
            for (int k = 0; k < 3; ++k) faces_[m.triangles[f][k]].push_back(std::uint32_t(f));
        if (!verts_.empty()) index_.emplace(verts_);
    }
    bool empty() const { return verts_.empty(); }

    /// The closest point to @a p over the faces around its 6 nearest vertices.
    Vec3d closest(const Vec3d& p) const {
        std::vector<std::uint32_t> idx;
        std::vector<double> d2;
        index_->knn(p, 6, idx, d2);
        double best = std::numeric_limits<double>::infinity();
        Vec3d out = p;
        for (const auto v : idx) {
            if ((verts_[v] - p).lengthSqr() < best) {
                best = (verts_[v] - p).lengthSqr();
                out = verts_[v];
            }
            for (const auto f : faces_[v]) {
                const auto& t = mesh_.triangles[f];
                Vec3d uvw;
                const Vec3d c = openvdb::math::closestPointOnTriangleToPoint(
                    verts_[t[0]], verts_[t[1]], verts_[t[2]], p, uvw);
                if ((c - p).lengthSqr() < best) {
                    best = (c - p).lengthSqr();
                    out = c;
                }
            }
        }
        return out;
    }

    const std::vector<Vec3d>& vertices() const { return verts_; }

  private:
    const TriangleMesh& mesh_;
    std::vector<Vec3d> verts_;
    std::vector<std::vector<std::uint32_t>> faces_;
    std::optional<PointIndex> index_;
};

}  // namespace

std::vector<openvdb::Vec3d> closestPointsOnMesh(const std::vector<openvdb::Vec3d>& points,
                                                const TriangleMesh& m) {
    std::vector<openvdb::Vec3d> out(points);
    const ClosestPointSearch search(m);
    if (search.empty()) return out;
    tbb::parallel_for(std::size_t(0), points.size(),
                      [&](std::size_t i) { out[i] = search.closest(points[i]); });
    return out;
}

std::vector<double> distancesToMesh(const std::vector<openvdb::Vec3d>& points,
                                    const TriangleMesh& m) {
    std::vector<double> out(points.size(), std::numeric_limits<double>::infinity());
    if (m.points.empty()) return out;
    const std::vector<openvdb::Vec3d> c = closestPointsOnMesh(points, m);
    for (std::size_t i = 0; i < points.size(); ++i) out[i] = (c[i] - points[i]).length();
    return out;
}

double leastDistanceToMesh(const std::vector<openvdb::Vec3d>& points, const TriangleMesh& m) {
    const ClosestPointSearch search(m);
    if (search.empty() || points.empty()) return std::numeric_limits<double>::infinity();
    // A point's distance to the surface is at least its distance to the mesh's bounding box:
    // the points are taken nearest the box first, in blocks, until the next one's box distance
    // exceeds the least distance found (the rest cannot be nearer).
    openvdb::BBoxd box;
    for (const auto& v : search.vertices()) box.expand(v);
    std::vector<std::pair<double, std::uint32_t>> order(points.size());
    tbb::parallel_for(std::size_t(0), points.size(), [&](std::size_t i) {
        const Vec3d q = minComponent(maxComponent(points[i], box.min()), box.max());
        order[i] = {(q - points[i]).length(), std::uint32_t(i)};
    });
    tbb::parallel_sort(order.begin(), order.end());
    constexpr std::size_t kBlock = 2048;
    double least = std::numeric_limits<double>::infinity();
    for (std::size_t b = 0; b < order.size() && order[b].first <= least; b += kBlock) {
        const std::size_t e = std::min(order.size(), b + kBlock);
        least = std::min(least, tbb::parallel_reduce(
                                    tbb::blocked_range<std::size_t>(b, e),
                                    std::numeric_limits<double>::infinity(),
                                    [&](const tbb::blocked_range<std::size_t>& r, double acc) {
                                        for (std::size_t k = r.begin(); k != r.end(); ++k) {
                                            const Vec3d& p = points[order[k].second];
                                            acc = std::min(acc, (search.closest(p) - p).length());
                                        }
                                        return acc;
                                    },
                                    [](double x, double y) { return std::min(x, y); }));
    }
    return least;
}

}  // namespace femo
