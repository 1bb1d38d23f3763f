/// @file mesh.h
/// @brief Triangle meshes (the data model), their topology/volume analysis, and conversions to
/// and from level sets.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <cstddef>
#include <vector>

namespace femo {

/// Indexed triangle mesh in world coordinates (LPS mm once loaded by femo).
struct TriangleMesh {
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> triangles;
    bool empty() const { return triangles.empty(); }
};

/// What `femo inspect` and the checks of later stages report about a mesh.
struct MeshReport {
    std::size_t vertices = 0;
    std::size_t faces = 0;
    std::size_t edges = 0;
    std::size_t boundaryEdges = 0;      ///< edges with one incident face
    std::size_t nonManifoldEdges = 0;   ///< edges with more than two incident faces
    std::size_t inconsistentEdges = 0;  ///< interior edges whose two faces disagree on orientation
    std::size_t degenerateFaces = 0;    ///< zero-area or repeated-index faces
    int components = 0;                 ///< connected components (by shared vertices)
    int eulerCharacteristic = 0;        ///< V - E + F (over referenced vertices)
    bool closed = false;                ///< no boundary, no non-manifold edge, consistent
    double volumeMm3 = 0.0;             ///< signed enclosed volume (divergence theorem)
    double areaMm2 = 0.0;
    openvdb::BBoxd bounds;
    /// Genus of a closed single-component mesh: (2 - chi) / 2; -1 otherwise.
    int genus() const { return closed && components == 1 ? (2 - eulerCharacteristic) / 2 : -1; }
};

/// @brief @a points in double precision (a mesh's vertices for the double-precision geometry of
/// the later stages).
std::vector<openvdb::Vec3d> toVec3d(const std::vector<openvdb::Vec3s>& points);

/// @brief Topology, area and enclosed volume of @a mesh.
MeshReport analyzeMesh(const TriangleMesh& mesh);

/// @brief Signed enclosed volume (positive when faces wind outward), mm^3.
double enclosedVolume(const TriangleMesh& mesh);

/// @brief Reverse the winding of every triangle (turns inside-out meshes outward).
void flipOrientation(TriangleMesh& mesh);

/// @brief One level of midpoint subdivision: every triangle split into four at its edge
/// midpoints (shared edges share their midpoint, so a closed manifold mesh stays closed and
/// manifold). The surface does not change: the new vertices lie on the old faces, the old
/// vertices keep their positions and indices (new ones are appended).
TriangleMesh subdivideMidpoint(const TriangleMesh& mesh);

/// @brief Closed triangle mesh of the zero (or @a isovalue) crossing of a level set, in world
/// coordinates; quads are split into triangles (adaptivity 0, which never self-intersects).
TriangleMesh meshFromLevelSet(const openvdb::FloatGrid& grid, double isovalue = 0.0);

/// @brief Narrow-band level set (negative inside) of a closed mesh on an isotropic grid.
/// @param voxelMm voxel size of the level set
/// @param halfWidthVoxels narrow-band half width, in voxels (>= 3)
openvdb::FloatGrid::Ptr levelSetFromMesh(const TriangleMesh& mesh, double voxelMm,
                                         float halfWidthVoxels = 3.0f);
/// @brief The same on the voxels of @a transform (a linear, uniform-scale transform), so the
/// result composes with grids that share it (CSG needs one transform).
openvdb::FloatGrid::Ptr levelSetFromMesh(const TriangleMesh& mesh,
                                         const openvdb::math::Transform& transform,
                                         float halfWidthVoxels = 3.0f);

/// @brief Area-weighted vertex normals (unit, outward for an outward mesh) and dual areas (a
/// third of the incident triangles' areas) of @a mesh at @a points (one per mesh vertex).
void vertexNormalsAndAreas(const TriangleMesh& mesh, const std::vector<openvdb::Vec3d>& points,
                           std::vector<openvdb::Vec3d>& normals, std::vector<double>& areas);

}  // namespace femo
