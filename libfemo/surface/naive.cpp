#include "libfemo/surface/naive.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <map>
#include <numeric>

#include "libfemo/core/error.h"

namespace femo::surface {

TriangleMesh naiveMesh(const openvdb::BoolGrid& mask) {
    if (mask.activeVoxelCount() == 0) throw InvalidInput(Subject::none(), "empty mask");
    // Inside 0, outside 1 (volume-to-mesh takes values below the isovalue as inside).
    auto grid = openvdb::FloatGrid::create(1.f);
    grid->setTransform(mask.transform().copy());
    grid->tree().topologyUnion(mask.tree());
    grid->tree().voxelizeActiveTiles();
    for (auto it = grid->tree().beginLeaf(); it; ++it) {
        for (auto v = it->beginValueOn(); v; ++v) v.setValue(0.f);
    }
    // One outside ring is enough: inactive voxels read the background (1).
    openvdb::tools::dilateActiveValues(grid->tree(), 1, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
    std::vector<openvdb::Vec4I> quads;
    openvdb::tools::volumeToMesh(*grid, points, triangles, quads, 0.5, 0.0, true);
    TriangleMesh mesh;
    mesh.points = std::move(points);
    mesh.triangles = std::move(triangles);
    for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
    for (const auto& q : quads) {
        const auto& p = mesh.points;
        if ((p[q[0]] - p[q[2]]).lengthSqr() <= (p[q[1]] - p[q[3]]).lengthSqr()) {
            mesh.triangles.emplace_back(q[0], q[2], q[1]);
            mesh.triangles.emplace_back(q[0], q[3], q[2]);
        } else {
            mesh.triangles.emplace_back(q[1], q[0], q[3]);
            mesh.triangles.emplace_back(q[1], q[3], q[2]);
        }
    }
    // An oblique transform with a reflection (negative determinant) reverses the winding.
    if (enclosedVolume(mesh) < 0.0) flipOrientation(mesh);
    return mesh;
}

openvdb::FloatGrid::Ptr levelSetWithCavities(const TriangleMesh& mesh, double voxelMm,
                                             float halfWidthVoxels) {
    // Connected components by union-find over the triangles' vertices.
    std::vector<std::uint32_t> parent(mesh.points.size());
    std::iota(parent.begin(), parent.end(), 0u);
    auto find = [&](std::uint32_t x) {
        while (parent[x] != x) x = parent[x] = parent[parent[x]];
        return x;
    };
    for (const auto& t : mesh.triangles) {
        for (int e = 1; e < 3; ++e) {
            const auto a = find(t[0]), b = find(t[e]);
            if (a != b) parent[std::max(a, b)] = std::min(a, b);
        }
    }
    std::map<std::uint32_t, TriangleMesh> parts;
    std::vector<std::uint32_t> local(mesh.points.size(), std::uint32_t(-1));
    for (const auto& t : mesh.triangles) {
        TriangleMesh& m = parts[find(t[0])];
        openvdb::Vec3I f;
        for (int e = 0; e < 3; ++e) {
            if (local[t[e]] == std::uint32_t(-1)) {
                local[t[e]] = std::uint32_t(m.points.size());
                m.points.push_back(mesh.points[t[e]]);
            }
            f[e] = local[t[e]];
        }
        m.triangles.push_back(f);
    }
    if (parts.size() <= 1) return femo::levelSetFromMesh(mesh, voxelMm, halfWidthVoxels);
    openvdb::FloatGrid::Ptr solid;
    std::vector<openvdb::FloatGrid::Ptr> cavities;
    for (auto& [root, m] : parts) {
        const bool cavity = enclosedVolume(m) < 0.0;
        if (cavity) flipOrientation(m);
        auto g = femo::levelSetFromMesh(m, voxelMm, halfWidthVoxels);
        if (cavity) {
            cavities.push_back(g);
        } else if (!solid) {
            solid = g;
        } else {
            openvdb::tools::csgUnion(*solid, *g);
        }
    }
    if (!solid) return femo::levelSetFromMesh(mesh, voxelMm, halfWidthVoxels);
    for (auto& c : cavities) openvdb::tools::csgDifference(*solid, *c);
    return solid;
}

}  // namespace femo::surface
