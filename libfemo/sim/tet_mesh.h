/// @file tet_mesh.h
/// @brief Tetrahedral meshes: the data model of the volume meshes the FEM of the fat layer runs
/// on, their element quality (dihedral angles, the measure isosurface stuffing bounds), their
/// boundary, point location, and a VTK XML writer for ParaView.
#pragma once

#include <openvdb/openvdb.h>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace femo::sim {

/// Tetrahedral mesh in world coordinates (LPS mm). Elements are positively oriented:
/// (p1 - p0) . ((p2 - p0) x (p3 - p0)) > 0.
struct TetMesh {
    std::vector<openvdb::Vec3d> points;
    std::vector<std::array<std::int32_t, 4>> tets;
    bool empty() const { return tets.empty(); }
};

/// Signed volume of the tetrahedron (a, b, c, d): (b - a) . ((c - a) x (d - a)) / 6, mm^3.
double tetVolume(const openvdb::Vec3d& a, const openvdb::Vec3d& b, const openvdb::Vec3d& c,
                 const openvdb::Vec3d& d);

/// @brief The six interior dihedral angles (degrees) of a tetrahedron, at its edges 01, 02, 03,
/// 12, 13, 23: the angle between the two faces that share the edge, from the face normals
/// (pi minus the angle between the outward normals).
std::array<double, 6> dihedralAngles(const openvdb::Vec3d& a, const openvdb::Vec3d& b,
                                     const openvdb::Vec3d& c, const openvdb::Vec3d& d);

/// Quality of a tetrahedral mesh.
struct TetQuality {
    std::size_t elements = 0;
    std::size_t inverted = 0;       ///< signed volume <= 0
    double minDihedralDeg = 180.0;  ///< smallest dihedral angle over all elements
    double maxDihedralDeg = 0.0;    ///< largest
    std::size_t minAt = 0;          ///< element of the smallest
    std::size_t slivers = 0;        ///< elements with a dihedral angle below sliverDeg
    double sliverDeg = 5.0;         ///< the threshold used
    std::size_t belowBound = 0;     ///< elements outside [boundMinDeg, boundMaxDeg]
    double boundMinDeg = 0.0, boundMaxDeg = 180.0;  ///< the bound checked
    double volumeMm3 = 0.0;                         ///< total volume
    double minVolumeMm3 = 0.0;                      ///< smallest element volume
};

/// @brief Dihedral angles and volumes of every element (TBB-parallel), counted against
/// [@a boundMinDeg, @a boundMaxDeg] and the sliver threshold @a sliverDeg.
TetQuality tetQuality(const TetMesh& mesh, double boundMinDeg = 0.0, double boundMaxDeg = 180.0,
                      double sliverDeg = 5.0);

/// @brief The boundary faces of @a mesh (faces of exactly one element), wound outward, as
/// vertex-index triples.
std::vector<openvdb::Vec3I> boundaryFaces(const TetMesh& mesh);

/// Barycentric location of points in a tetrahedral mesh.
struct TetLocation {
    std::vector<std::int32_t> element;           ///< containing (or nearest) element, -1 none
    std::vector<std::array<double, 4>> weights;  ///< barycentric coordinates in it (sum 1)
    std::size_t outside = 0;  ///< points in no element (extrapolated from the nearest one)
};

/// @brief Locate @a points in @a mesh: each point gets the element that contains it, or, for a
/// point outside every element (a surface sampled finer than the mesh), the element among the
/// nearest ones (by centroid) whose smallest barycentric coordinate is largest, with its
/// barycentric coordinates (negative ones extrapolate linearly). TBB-parallel; deterministic.
TetLocation locatePoints(const TetMesh& mesh, const std::vector<openvdb::Vec3d>& points);

/// @brief The points moved with the mesh: p' = sum_k w_k x_k over the located element's
/// vertices at @a positions (one per mesh point).
std::vector<openvdb::Vec3d> interpolate(const TetMesh& mesh, const TetLocation& location,
                                        const std::vector<openvdb::Vec3d>& positions);

/// @brief Write @a mesh as a VTK XML unstructured grid (.vtu, ASCII, VTK_TETRA cells), with
/// point data "displacement" (positions - mesh.points, mm) and "fixed" (0/1) and cell data
/// "min_dihedral_deg", for ParaView. Written atomically.
/// @throw femo::InvalidInput if @a positions or @a fixed has the wrong size; femo::IoError
void writeTetVtu(const std::string& path, const TetMesh& mesh,
                 const std::vector<openvdb::Vec3d>& positions,
                 const std::vector<std::uint8_t>& fixed);

}  // namespace femo::sim
