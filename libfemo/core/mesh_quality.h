/// @file mesh_quality.h
/// @brief Geometric quality checks of triangle meshes, meant for surfaces after a deformation:
/// self-intersections (non-adjacent faces that cross or touch) and the largest bend angle
/// between two faces sharing an edge. Both can be restricted to a masked region of faces, so
/// that a locally deformed part of a large body surface is checked quickly.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "libfemo/core/mesh.h"

namespace femo {

/// What findSelfIntersections() found.
struct SelfIntersectionReport {
    /// Intersecting non-adjacent triangle pairs found (counting stops at maxPairs).
    std::size_t pairs = 0;
    /// Up to 8 of them as {lower face index, higher face index}, sorted, deterministic.
    std::vector<std::array<std::uint32_t, 2>> examples;
    /// The search stopped at maxPairs: there may be more pairs than @ref pairs.
    bool truncated = false;
    /// Area of the faces in the reported pairs, each counted once (the contact area), mm^2.
    double intersectingAreaMm2 = 0.0;
};

/// @brief Pairs of non-adjacent triangles of @a mesh that intersect (cross or touch).
///
/// Two faces are adjacent, and never tested, when they share one, two or three vertex
/// *indices*; faces whose vertices coincide in space but not by index (an unwelded seam) are
/// tested like any other pair and reported where they touch. Zero-area faces (repeated indices,
/// collinear or non-finite vertices) are skipped. Candidate pairs are the faces whose bounding
/// boxes overlap in a uniform hash grid (cells about twice the mean edge length); each is
/// decided exactly once by the Guigue-Devillers orientation test in double precision, with a
/// 2-D edge/containment test for coplanar pairs. The result does not depend on the number of
/// threads.
/// @param mesh the surface; its vertex indices are checked
/// @param faceMask optional, one entry per triangle: only pairs with at least one face whose
/// entry is non-zero are tested (the rest of the mesh is assumed clean); nullptr tests all
/// @param maxPairs stop once this many pairs are found (0: no limit). Faces are searched in
/// fixed blocks in index order, so which pairs are found before stopping is deterministic
/// @return the count, sorted examples, and whether the search stopped early
/// @throw femo::InvalidInput if a vertex index is out of range or @a faceMask has the wrong size
SelfIntersectionReport findSelfIntersections(const TriangleMesh& mesh,
                                             const std::vector<std::uint8_t>* faceMask = nullptr,
                                             std::size_t maxPairs = 1000);

/// What maxBendAngle() found.
struct BendReport {
    /// Largest angle between the normals of two faces sharing an edge (0 flat, 180 folded back).
    double maxBendDegrees = 0;
    /// Midpoint of the edge where it occurs (world mm; zero when no edge was measured).
    std::array<float, 3> at{};
    /// Number of edges measured.
    std::size_t edges = 0;
};

/// @brief Largest bend angle over the interior manifold edges (exactly two incident faces) of
/// @a mesh.
///
/// The bend angle of an edge is acos(n1 . n2) of the unit normals of its two faces (computed as
/// atan2(|n1 x n2|, n1 . n2), which is accurate near 0 and 180 degrees). When the two faces wind
/// inconsistently (both traverse the edge in the same direction) one normal is reversed first,
/// so a flat pair is 0 whatever the winding. Edges with a zero-area face, boundary and
/// non-manifold edges are not measured. Ties are broken by the lowest edge (smaller vertex
/// index, then larger), so the result is deterministic.
/// @param mesh the surface; its vertex indices are checked
/// @param faceMask optional, one entry per triangle: only edges with at least one face whose
/// entry is non-zero are measured; nullptr measures all
/// @return the largest angle in degrees, where it occurs, and the number of edges measured
/// @throw femo::InvalidInput if a vertex index is out of range or @a faceMask has the wrong size
BendReport maxBendAngle(const TriangleMesh& mesh,
                        const std::vector<std::uint8_t>* faceMask = nullptr);

/// @brief The distance from each of @a points to the surface of @a mesh: the closest point over
/// the faces around the mesh vertices nearest to it (exact unless the mesh has faces much larger
/// than the spacing of its vertices nearby). TBB-parallel.
std::vector<double> distancesToMesh(const std::vector<openvdb::Vec3d>& points,
                                    const TriangleMesh& mesh);

/// @brief The least of distancesToMesh(@a points, @a mesh), the same value, computed only for
/// the points that can hold it (nearest the mesh's bounding box first); infinity when either is
/// empty. TBB-parallel.
double leastDistanceToMesh(const std::vector<openvdb::Vec3d>& points, const TriangleMesh& mesh);

/// @brief The closest point of the surface of @a mesh to each of @a points (as
/// distancesToMesh()); a point of an empty mesh is returned as it is.
std::vector<openvdb::Vec3d> closestPointsOnMesh(const std::vector<openvdb::Vec3d>& points,
                                                const TriangleMesh& mesh);

}  // namespace femo
