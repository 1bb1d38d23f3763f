#include "mesh.h"

#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/VolumeToMesh.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include "error.h"

namespace femo {
namespace {

/// One directed use of an edge: the undirected edge (smaller index in the high half) shifted
/// left by one, the low bit set for a use as (a -> b) with a < b. Sorting these groups the uses
/// of each edge (a hash map of a few million edges was the slowest part of the analysis).
std::uint64_t edgeUse(std::uint32_t a, std::uint32_t b) {
    const std::uint64_t key = (static_cast<std::uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
    return (key << 1) | (a < b ? 1u : 0u);
}

int findRoot(std::vector<std::uint32_t>& parent, std::uint32_t x) {
    while (parent[x] != x) {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    return static_cast<int>(x);
}

}  // namespace

double enclosedVolume(const TriangleMesh& mesh) {
    // Divergence theorem: V = 1/6 sum over faces of p0 . (p1 x p2) (exact for closed meshes).
    double v = 0.0;
    for (const auto& t : mesh.triangles) {
        const openvdb::Vec3d a = mesh.points[t[0]], b = mesh.points[t[1]], c = mesh.points[t[2]];
        v += a.dot(b.cross(c));
    }
    return v / 6.0;
}

void flipOrientation(TriangleMesh& mesh) {
    for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
}

MeshReport analyzeMesh(const TriangleMesh& mesh) {
    MeshReport r;
    r.vertices = mesh.points.size();
    r.faces = mesh.triangles.size();
    std::vector<std::uint64_t> uses;
    uses.reserve(mesh.triangles.size() * 3);
    std::vector<char> used(mesh.points.size(), 0);
    std::vector<std::uint32_t> parent(mesh.points.size());
    std::iota(parent.begin(), parent.end(), 0u);
    for (const auto& p : mesh.points) r.bounds.expand(openvdb::Vec3d(p));
    for (const auto& t : mesh.triangles) {
        if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
            ++r.degenerateFaces;
            continue;
        }
        const openvdb::Vec3d a = mesh.points[t[0]], b = mesh.points[t[1]], c = mesh.points[t[2]];
        const double area = 0.5 * (b - a).cross(c - a).length();
        if (area == 0.0) ++r.degenerateFaces;
        r.areaMm2 += area;
        for (int k = 0; k < 3; ++k) {
            const std::uint32_t u = t[k], w = t[(k + 1) % 3];
            used[u] = 1;
            uses.push_back(edgeUse(u, w));
            const int ru = findRoot(parent, u), rw = findRoot(parent, w);
            if (ru != rw) parent[ru] = rw;
        }
    }
    tbb::parallel_sort(uses.begin(), uses.end());
    for (std::size_t i = 0; i < uses.size();) {
        std::size_t j = i;
        int forward = 0;
        for (; j < uses.size() && (uses[j] >> 1) == (uses[i] >> 1); ++j)
            forward += int(uses[j] & 1);
        const std::size_t count = j - i;
        ++r.edges;
        if (count == 1)
            ++r.boundaryEdges;
        else if (count > 2)
            ++r.nonManifoldEdges;
        else if (forward != 1)
            ++r.inconsistentEdges;
        i = j;
    }
    std::size_t usedVertices = 0;
    for (std::size_t i = 0; i < used.size(); ++i) {
        if (!used[i]) continue;
        ++usedVertices;
        if (findRoot(parent, static_cast<std::uint32_t>(i)) == static_cast<int>(i)) ++r.components;
    }
    r.eulerCharacteristic = static_cast<int>(usedVertices) - static_cast<int>(r.edges) +
                            static_cast<int>(r.faces - r.degenerateFaces);
    r.closed =
        r.faces > 0 && r.boundaryEdges == 0 && r.nonManifoldEdges == 0 && r.inconsistentEdges == 0;
    r.volumeMm3 = enclosedVolume(mesh);
    return r;
}

std::vector<openvdb::Vec3d> toVec3d(const std::vector<openvdb::Vec3s>& points) {
    std::vector<openvdb::Vec3d> out(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) out[i] = openvdb::Vec3d(points[i]);
    return out;
}

TriangleMesh meshFromLevelSet(const openvdb::FloatGrid& grid, double isovalue) {
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
    std::vector<openvdb::Vec4I> quads;
    openvdb::tools::volumeToMesh(grid, points, triangles, quads, isovalue, 0.0, true);
    TriangleMesh mesh;
    mesh.points = std::move(points);
    mesh.triangles = std::move(triangles);
    mesh.triangles.reserve(mesh.triangles.size() + 2 * quads.size());
    // OpenVDB emits faces wound clockwise seen from outside; femo winds outward
    // (counter-clockwise), so each quad (and triangle) is reversed. Quads are split along the
    // shorter diagonal, which avoids slivers.
    for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
    for (const auto& q : quads) {
        const auto& p = mesh.points;
        const float d02 = (p[q[0]] - p[q[2]]).lengthSqr(), d13 = (p[q[1]] - p[q[3]]).lengthSqr();
        if (d02 <= d13) {
            mesh.triangles.emplace_back(q[0], q[2], q[1]);
            mesh.triangles.emplace_back(q[0], q[3], q[2]);
        } else {
            mesh.triangles.emplace_back(q[1], q[0], q[3]);
            mesh.triangles.emplace_back(q[1], q[3], q[2]);
        }
    }
    return mesh;
}

TriangleMesh subdivideMidpoint(const TriangleMesh& mesh) {
    TriangleMesh out;
    out.points = mesh.points;
    out.triangles.reserve(4 * mesh.triangles.size());
    std::unordered_map<std::uint64_t, unsigned> midpoint;
    midpoint.reserve(3 * mesh.triangles.size() / 2);
    const auto mid = [&](unsigned a, unsigned b) {
        const std::uint64_t key = std::uint64_t(std::min(a, b)) << 32 | std::max(a, b);
        const auto [it, inserted] = midpoint.try_emplace(key, unsigned(out.points.size()));
        if (inserted) out.points.push_back(0.5f * (mesh.points[a] + mesh.points[b]));
        return it->second;
    };
    for (const auto& t : mesh.triangles) {
        const unsigned ab = mid(t[0], t[1]), bc = mid(t[1], t[2]), ca = mid(t[2], t[0]);
        out.triangles.emplace_back(t[0], ab, ca);
        out.triangles.emplace_back(ab, t[1], bc);
        out.triangles.emplace_back(ca, bc, t[2]);
        out.triangles.emplace_back(ab, bc, ca);
    }
    return out;
}

openvdb::FloatGrid::Ptr levelSetFromMesh(const TriangleMesh& mesh, double voxelMm,
                                         float halfWidthVoxels) {
    if (mesh.empty()) throw InvalidInput(Subject::none(), "mesh has no faces");
    if (!(voxelMm > 0.0)) throw InvalidInput(Subject::none(), "voxel size must be positive");
    return levelSetFromMesh(mesh, *openvdb::math::Transform::createLinearTransform(voxelMm),
                            halfWidthVoxels);
}

openvdb::FloatGrid::Ptr levelSetFromMesh(const TriangleMesh& mesh,
                                         const openvdb::math::Transform& transform,
                                         float halfWidthVoxels) {
    if (mesh.empty()) throw InvalidInput(Subject::none(), "mesh has no faces");
    const float hw = std::max(halfWidthVoxels, 3.0f);
    // meshToLevelSet takes world-space points and handles the sign by inside/outside flood fill.
    return openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(transform, mesh.points,
                                                              mesh.triangles, hw);
}

void vertexNormalsAndAreas(const TriangleMesh& mesh, const std::vector<openvdb::Vec3d>& points,
                           std::vector<openvdb::Vec3d>& normals, std::vector<double>& areas) {
    normals.assign(points.size(), openvdb::Vec3d(0.0));
    areas.assign(points.size(), 0.0);
    for (const auto& t : mesh.triangles) {
        const openvdb::Vec3d a = points[t[0]], b = points[t[1]], c = points[t[2]];
        const openvdb::Vec3d n2 = (b - a).cross(c - a);  // twice the area times the unit normal
        const double area = 0.5 * n2.length();
        for (int k = 0; k < 3; ++k) {
            normals[t[k]] += n2;  // area weighting
            areas[t[k]] += area / 3.0;
        }
    }
    for (auto& n : normals) {
        const double l = n.length();
        n = l > 0.0 ? n / l : openvdb::Vec3d(0.0);
    }
}

}  // namespace femo
