#include "libfemo/sim/tet_mesh.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>  // parallel_deterministic_reduce

#include <algorithm>
#include <cmath>
#include <map>

#include "libfemo/core/error.h"
#include "libfemo/core/point_index.h"
#include "libfemo/sim/vtu.h"

namespace femo::sim {

using openvdb::Vec3d;

double tetVolume(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d) {
    return (b - a).dot((c - a).cross(d - a)) / 6.0;
}

std::array<double, 6> dihedralAngles(const Vec3d& a, const Vec3d& b, const Vec3d& c,
                                     const Vec3d& d) {
    const Vec3d p[4] = {a, b, c, d};
    // Outward normal of the face opposite vertex k (faces: 0 = bcd, 1 = acd, 2 = abd, 3 = abc).
    Vec3d n[4];
    static constexpr int kFace[4][3] = {{1, 2, 3}, {0, 2, 3}, {0, 1, 3}, {0, 1, 2}};
    for (int k = 0; k < 4; ++k) {
        const Vec3d& u = p[kFace[k][0]];
        Vec3d m = (p[kFace[k][1]] - u).cross(p[kFace[k][2]] - u);
        if ((p[k] - u).dot(m) > 0.0) m = -m;  // point away from the opposite vertex
        const double len = m.length();
        n[k] = len > 0.0 ? m / len : Vec3d(0.0);
    }
    // The edge ij is shared by the faces opposite the two other vertices k, l; the interior
    // dihedral angle is pi minus the angle between their outward normals.
    static constexpr int kEdge[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
    std::array<double, 6> out{};
    for (int e = 0; e < 6; ++e) {
        int other[2], m = 0;
        for (int v = 0; v < 4; ++v)
            if (v != kEdge[e][0] && v != kEdge[e][1]) other[m++] = v;
        const double c = std::clamp(n[other[0]].dot(n[other[1]]), -1.0, 1.0);
        out[e] = 180.0 - std::acos(c) * 180.0 / M_PI;
    }
    return out;
}

TetQuality tetQuality(const TetMesh& mesh, double boundMinDeg, double boundMaxDeg,
                      double sliverDeg) {
    TetQuality q;
    q.elements = mesh.tets.size();
    q.sliverDeg = sliverDeg;
    q.boundMinDeg = boundMinDeg;
    q.boundMaxDeg = boundMaxDeg;
    if (mesh.tets.empty()) return q;
    struct Acc {
        std::size_t inverted = 0, slivers = 0, below = 0, minAt = 0;
        double minDeg = 180.0, maxDeg = 0.0, volume = 0.0, minVolume = 1e300;
    };
    const Acc acc = tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(0, mesh.tets.size(), 4096), Acc{},
        [&](const tbb::blocked_range<std::size_t>& r, Acc a) {
            for (std::size_t e = r.begin(); e != r.end(); ++e) {
                const auto& t = mesh.tets[e];
                const Vec3d &p0 = mesh.points[t[0]], &p1 = mesh.points[t[1]],
                            &p2 = mesh.points[t[2]], &p3 = mesh.points[t[3]];
                const double v = tetVolume(p0, p1, p2, p3);
                a.volume += v;
                a.minVolume = std::min(a.minVolume, v);
                if (v <= 0.0) ++a.inverted;
                const auto ang = dihedralAngles(p0, p1, p2, p3);
                const double lo = *std::min_element(ang.begin(), ang.end());
                const double hi = *std::max_element(ang.begin(), ang.end());
                if (lo < a.minDeg || (lo == a.minDeg && e < a.minAt)) {
                    a.minDeg = lo;
                    a.minAt = e;
                }
                a.maxDeg = std::max(a.maxDeg, hi);
                if (lo < sliverDeg) ++a.slivers;
                if (lo < boundMinDeg || hi > boundMaxDeg) ++a.below;
            }
            return a;
        },
        [](Acc a, const Acc& b) {
            a.inverted += b.inverted;
            a.slivers += b.slivers;
            a.below += b.below;
            if (b.minDeg < a.minDeg || (b.minDeg == a.minDeg && b.minAt < a.minAt)) {
                a.minDeg = b.minDeg;
                a.minAt = b.minAt;
            }
            a.maxDeg = std::max(a.maxDeg, b.maxDeg);
            a.volume += b.volume;
            a.minVolume = std::min(a.minVolume, b.minVolume);
            return a;
        });
    q.inverted = acc.inverted;
    q.slivers = acc.slivers;
    q.belowBound = acc.below;
    q.minDihedralDeg = acc.minDeg;
    q.maxDihedralDeg = acc.maxDeg;
    q.minAt = acc.minAt;
    q.volumeMm3 = acc.volume;
    q.minVolumeMm3 = acc.minVolume;
    return q;
}

std::vector<openvdb::Vec3I> boundaryFaces(const TetMesh& mesh) {
    // Faces sorted by their vertex triple; a face seen once is on the boundary. The winding of
    // face k (opposite vertex k) of a positive element, seen from outside.
    static constexpr int kFace[4][3] = {{1, 3, 2}, {0, 2, 3}, {0, 3, 1}, {0, 1, 2}};
    struct Face {
        std::array<std::int32_t, 3> key, wound;
    };
    std::vector<Face> faces;
    faces.reserve(mesh.tets.size() * 4);
    for (const auto& t : mesh.tets)
        for (const auto& f : kFace) {
            Face face;
            face.wound = {t[f[0]], t[f[1]], t[f[2]]};
            face.key = face.wound;
            std::sort(face.key.begin(), face.key.end());
            faces.push_back(face);
        }
    std::sort(faces.begin(), faces.end(),
              [](const Face& a, const Face& b) { return a.key < b.key; });
    std::vector<openvdb::Vec3I> out;
    for (std::size_t i = 0; i < faces.size();) {
        std::size_t j = i + 1;
        while (j < faces.size() && faces[j].key == faces[i].key) ++j;
        if (j - i == 1) out.emplace_back(faces[i].wound[0], faces[i].wound[1], faces[i].wound[2]);
        i = j;
    }
    return out;
}

namespace {
/// Barycentric coordinates of @a p in the tetrahedron @a t of @a mesh.
std::array<double, 4> barycentric(const TetMesh& mesh, const std::array<std::int32_t, 4>& t,
                                  const Vec3d& p) {
    const Vec3d &a = mesh.points[t[0]], &b = mesh.points[t[1]], &c = mesh.points[t[2]],
                &d = mesh.points[t[3]];
    const double v = tetVolume(a, b, c, d);
    if (!(v > 0.0)) return {-1e9, -1e9, -1e9, -1e9};
    const double w1 = tetVolume(a, p, c, d) / v, w2 = tetVolume(a, b, p, d) / v,
                 w3 = tetVolume(a, b, c, p) / v;
    return {1.0 - w1 - w2 - w3, w1, w2, w3};
}
}  // namespace

TetLocation locatePoints(const TetMesh& mesh, const std::vector<Vec3d>& points) {
    TetLocation loc;
    loc.element.assign(points.size(), -1);
    loc.weights.assign(points.size(), {0.0, 0.0, 0.0, 0.0});
    if (mesh.tets.empty()) {
        loc.outside = points.size();
        return loc;
    }
    std::vector<Vec3d> centroids(mesh.tets.size());
    tbb::parallel_for(std::size_t(0), mesh.tets.size(), [&](std::size_t e) {
        const auto& t = mesh.tets[e];
        centroids[e] =
            (mesh.points[t[0]] + mesh.points[t[1]] + mesh.points[t[2]] + mesh.points[t[3]]) * 0.25;
    });
    const PointIndex index(centroids);
    constexpr std::size_t kCandidates = 16;
    std::vector<std::uint8_t> out(points.size(), 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 1024),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          std::vector<std::uint32_t> idx;
                          std::vector<double> d2;
                          for (std::size_t i = r.begin(); i != r.end(); ++i) {
                              index.knn(points[i], kCandidates, idx, d2);
                              double best = -1e300;
                              for (const std::uint32_t e : idx) {
                                  const auto w = barycentric(mesh, mesh.tets[e], points[i]);
                                  const double m = *std::min_element(w.begin(), w.end());
                                  if (m > best) {
                                      best = m;
                                      loc.element[i] = std::int32_t(e);
                                      loc.weights[i] = w;
                                  }
                              }
                              out[i] = best < -1e-9 ? 1 : 0;
                          }
                      });
    for (const auto o : out) loc.outside += o;
    return loc;
}

std::vector<Vec3d> interpolate(const TetMesh& mesh, const TetLocation& location,
                               const std::vector<Vec3d>& positions) {
    if (positions.size() != mesh.points.size())
        throw InvalidInput(Subject::object("positions"),
                           "interpolate: " + std::to_string(positions.size()) + " positions for " +
                               std::to_string(mesh.points.size()) + " points");
    std::vector<Vec3d> out(location.element.size(), Vec3d(0.0));
    tbb::parallel_for(std::size_t(0), out.size(), [&](std::size_t i) {
        const std::int32_t e = location.element[i];
        if (e < 0) return;
        const auto& t = mesh.tets[std::size_t(e)];
        Vec3d p(0.0);
        for (int k = 0; k < 4; ++k) p += location.weights[i][k] * positions[std::size_t(t[k])];
        out[i] = p;
    });
    return out;
}

void writeTetVtu(const std::string& path, const TetMesh& mesh, const std::vector<Vec3d>& positions,
                 const std::vector<std::uint8_t>& fixed) {
    const std::size_t nn = mesh.points.size();
    if (positions.size() != nn || fixed.size() != nn)
        throw InvalidInput(Subject::file(path),
                           "writeTetVtu: " + std::to_string(positions.size()) + " positions and " +
                               std::to_string(fixed.size()) + " fixed flags for " +
                               std::to_string(nn) + " points");
    VtuGrid g;
    g.cellSize = 4;
    g.cellType = 10;  // VTK_TETRA
    VtuArray disp{"displacement", 3, {}, {}, {}}, fix{"fixed", 1, {}, {}, {}};
    fix.uint8 = fixed;
    for (std::size_t i = 0; i < nn; ++i)
        for (int a = 0; a < 3; ++a) {
            disp.float64.push_back(positions[i][a] - mesh.points[i][a]);
            g.points.push_back(positions[i][a]);
        }
    VtuArray quality{"min_dihedral_deg", 1, {}, {}, {}};
    quality.float64.resize(mesh.tets.size());
    tbb::parallel_for(std::size_t(0), mesh.tets.size(), [&](std::size_t e) {
        const auto& t = mesh.tets[e];
        const auto ang = dihedralAngles(mesh.points[t[0]], mesh.points[t[1]], mesh.points[t[2]],
                                        mesh.points[t[3]]);
        quality.float64[e] = *std::min_element(ang.begin(), ang.end());
    });
    for (const auto& t : mesh.tets)
        for (int k = 0; k < 4; ++k) g.connectivity.push_back(t[k]);
    g.pointData = {std::move(disp), std::move(fix)};
    g.cellData = {std::move(quality)};
    writeVtuFile(path, g);
}

}  // namespace femo::sim
