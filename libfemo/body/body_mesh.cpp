#include "libfemo/body/body_mesh.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <unordered_map>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/io/json_io.h"
#include "libfemo/shape/measure.h"

namespace femo::body {

using openvdb::Vec3d;
using shape::convexHullPerimeter;

double windingNumber(const TriangleMesh& mesh, const Vec3d& p) {
    // Deterministic reduce: the same sum, bit for bit, on every run.
    const double total = tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(0, mesh.triangles.size(), 4096), 0.0,
        [&](const tbb::blocked_range<std::size_t>& r, double acc) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                const auto& t = mesh.triangles[i];
                const Vec3d a = Vec3d(mesh.points[t[0]]) - p, b = Vec3d(mesh.points[t[1]]) - p,
                            c = Vec3d(mesh.points[t[2]]) - p;
                const double la = a.length(), lb = b.length(), lc = c.length();
                const double num = a.dot(b.cross(c));
                const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
                acc += 2.0 * std::atan2(num, den);
            }
            return acc;
        },
        [](double x, double y) { return x + y; });
    return total / (4.0 * M_PI);
}

void checkBody(const TriangleMesh& mesh, const io::Landmarks& landmarks, const Subject& subject) {
    const MeshReport r = analyzeMesh(mesh);
    if (r.faces == 0) throw TopologyError(subject, "mesh has no faces");
    if (r.boundaryEdges > 0) {
        throw TopologyError(
            subject, "mesh is open (" + std::to_string(r.boundaryEdges) + " boundary edges)");
    }
    if (r.nonManifoldEdges > 0) {
        throw TopologyError(
            subject, "mesh is not manifold (" + std::to_string(r.nonManifoldEdges) + " edges)");
    }
    if (r.inconsistentEdges > 0) {
        throw TopologyError(subject, "mesh orientation is inconsistent (" +
                                         std::to_string(r.inconsistentEdges) + " edges)");
    }
    if (r.volumeMm3 <= 0.0) throw TopologyError(subject, "mesh is inside-out (faces wind inward)");
    for (const char* n : io::kMaternalLandmarks) {
        if (!landmarks.has(n))
            throw InvalidInput(subject, std::string("landmark ") + n + " is missing");
    }
    for (const auto& [name, p] : landmarks.points) {
        if (windingNumber(mesh, p) < 0.5) {
            throw InvalidInput(subject, "landmark " + name + " lies outside the body");
        }
    }
}

BodyMesh loadBodyMesh(const std::string& meshPath, const io::Frame& frame,
                      const std::string& landmarksPath) {
    BodyMesh b;
    b.mesh = io::readMesh(meshPath, frame);
    b.report = analyzeMesh(b.mesh);
    if (!landmarksPath.empty()) {
        const nlohmann::json j = io::readJson(landmarksPath);
        b.landmarks = j.contains("frame") ? io::readLandmarks(landmarksPath)
                                          : io::readLandmarks(landmarksPath, &frame);
    }
    checkBody(b.mesh, b.landmarks, Subject::file(meshPath));
    return b;
}

namespace {

struct Loop {
    std::vector<openvdb::Vec2d> pts;
    double area = 0.0;
    openvdb::Vec2d centroid{0.0, 0.0};
};

std::vector<Loop> sectionLoops(const TriangleMesh& mesh, double z) {
    // crossing points keyed by the mesh edge; each crossed triangle links two edges
    auto key = [](std::uint32_t a, std::uint32_t b) {
        return (static_cast<std::uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
    };
    std::unordered_map<std::uint64_t, openvdb::Vec2d> point;
    std::unordered_map<std::uint64_t, std::vector<std::uint64_t>> adj;
    auto above = [&](std::uint32_t v) { return mesh.points[v][2] > z; };
    for (const auto& t : mesh.triangles) {
        std::uint64_t ks[2];
        int n = 0;
        for (int e = 0; e < 3; ++e) {
            const std::uint32_t a = t[e], b = t[(e + 1) % 3];
            if (above(a) == above(b)) continue;
            const Vec3d pa(mesh.points[a]), pb(mesh.points[b]);
            const double u = (z - pa[2]) / (pb[2] - pa[2]);
            const std::uint64_t k = key(a, b);
            point[k] = openvdb::Vec2d(pa[0] + u * (pb[0] - pa[0]), pa[1] + u * (pb[1] - pa[1]));
            if (n < 2) ks[n++] = k;
        }
        if (n == 2) {
            adj[ks[0]].push_back(ks[1]);
            adj[ks[1]].push_back(ks[0]);
        }
    }
    std::vector<Loop> loops;
    std::unordered_map<std::uint64_t, bool> seen;
    std::vector<std::uint64_t> keys;
    keys.reserve(adj.size());
    for (const auto& kv : adj) keys.push_back(kv.first);
    std::sort(keys.begin(), keys.end());  // deterministic
    for (std::uint64_t start : keys) {
        if (seen[start]) continue;
        Loop l;
        std::uint64_t prev = start, cur = start;
        seen[start] = true;
        l.pts.push_back(point[start]);
        for (;;) {
            std::uint64_t next = 0;
            bool found = false;
            for (std::uint64_t c : adj[cur]) {
                if (c != prev && !seen[c]) {
                    next = c;
                    found = true;
                    break;
                }
            }
            if (!found) break;
            seen[next] = true;
            l.pts.push_back(point[next]);
            prev = cur;
            cur = next;
        }
        if (l.pts.size() < 3) continue;
        double a = 0.0, cx = 0.0, cy = 0.0;
        for (std::size_t i = 0; i < l.pts.size(); ++i) {
            const auto& p = l.pts[i];
            const auto& q = l.pts[(i + 1) % l.pts.size()];
            const double c = p[0] * q[1] - q[0] * p[1];
            a += c;
            cx += (p[0] + q[0]) * c;
            cy += (p[1] + q[1]) * c;
        }
        l.area = std::abs(0.5 * a);
        if (std::abs(a) > 1e-12) l.centroid = openvdb::Vec2d(cx / (3.0 * a), cy / (3.0 * a));
        loops.push_back(std::move(l));
    }
    return loops;
}

}  // namespace

nlohmann::json measureBody(const TriangleMesh& mesh, const MeshReport& report) {
    const double z0 = report.bounds.min()[2], H = report.bounds.max()[2] - report.bounds.min()[2];
    nlohmann::json girths = nlohmann::json::object();
    auto trunkGirth = [&](double frac) {
        const double z = z0 + frac * H;
        const auto loops = sectionLoops(mesh, z + 1e-4);
        // the trunk: the largest loop whose centroid is near the mid-sagittal plane
        const Loop* best = nullptr;
        for (const auto& l : loops) {
            if (std::abs(l.centroid[0]) < 0.05 * H && (!best || l.area > best->area)) best = &l;
        }
        return best ? convexHullPerimeter(best->pts) : 0.0;
    };
    girths["chest_mm"] = trunkGirth(0.72);
    girths["waist_mm"] = trunkGirth(0.62);
    girths["hip_mm"] = trunkGirth(0.50);
    {
        const auto loops = sectionLoops(mesh, z0 + 0.43 * H + 1e-4);
        const Loop* best = nullptr;
        for (const auto& l : loops) {
            if (l.centroid[0] > 0.0 && (!best || l.area > best->area)) best = &l;
        }
        girths["thigh_left_mm"] = best ? convexHullPerimeter(best->pts) : 0.0;
    }
    girths["levels"] =
        "fractions of the height above the soles: chest 0.72, waist 0.62, hip 0.50, thigh 0.43; "
        "girth = convex-hull perimeter of the section (a tape measure)";
    return {{"height_mm", H},
            {"volume_l", report.volumeMm3 / 1e6},
            {"area_m2", report.areaMm2 / 1e6},
            {"girths", girths},
            {"bounds_mm",
             {{report.bounds.min()[0], report.bounds.min()[1], report.bounds.min()[2]},
              {report.bounds.max()[0], report.bounds.max()[1], report.bounds.max()[2]}}},
            {"mesh",
             {{"vertices", report.vertices},
              {"faces", report.faces},
              {"closed", report.closed},
              {"components", report.components},
              {"genus", report.genus()},
              {"boundary_edges", report.boundaryEdges},
              {"non_manifold_edges", report.nonManifoldEdges}}}};
}

}  // namespace femo::body
