/// @file hex_lattice.h
/// @brief A sparse lattice of cubic hexahedra over the matter of a region, and the free-form
/// deformation (FFD) of points embedded in it (as SOFA's SparseGridTopology + BarycentricMapping).
///
/// The region is cut into cubes of edge @c cellMm from its minimum corner; a cube becomes an
/// element only if it holds matter. Nodes are the cube corners, shared between neighbouring
/// elements (one node per lattice position). Elements list their 8 nodes in the standard order of
/// the trilinear hexahedron (Hughes, "The Finite Element Method", section 3.5; VTK_HEXAHEDRON):
/// the bottom face (z = 0) counter-clockwise seen from +z, then the top face:
///     0 (0,0,0)  1 (1,0,0)  2 (1,1,0)  3 (0,1,0)  4 (0,0,1)  5 (1,0,1)  6 (1,1,1)  7 (0,1,1).
/// A point inside an element moves with its 8 nodes by trilinear interpolation, which reproduces
/// every affine map of the nodes exactly. Units: millimetres (world frame, LPS).
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <unordered_map>
#include <vector>

namespace femo::sim {

/// Lattice offset (0 or 1 per axis) of each of the 8 nodes of an element, standard order.
inline constexpr int kHexCorner[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                                         {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};

/// Bits of a node's fixed mask: which displacement components are held by a constraint.
enum FixedAxes : std::uint8_t { kFixX = 1, kFixY = 2, kFixZ = 4, kFixAll = 7 };

/// @brief Sparse hexahedral lattice: elements (cubes holding matter), shared nodes, rest
/// positions, per-node fixed masks.
class HexLattice {
  public:
    /// Tells whether a cell (its world box, mm) holds matter. Called from several threads.
    using CellPredicate = std::function<bool(const openvdb::BBoxd& cell)>;

    HexLattice() = default;

    /// @brief Lattice of the cells of @a region that @a holdsMatter accepts.
    /// @param region world box, mm; cells start at its minimum corner and cover it (the last
    /// layer may overhang the maximum corner)
    /// @param cellMm cell edge, mm (default 10)
    /// @throw femo::InvalidInput for an empty region, a cell size that is not positive, or more
    /// than 2^31 cells; femo::Interrupted
    static HexLattice fromPredicate(const openvdb::BBoxd& region, const CellPredicate& holdsMatter,
                                    double cellMm = 10.0,
                                    openvdb::util::NullInterrupter* interrupter = nullptr);

    /// @brief Lattice of the cells of @a region any part of which is inside the level set
    /// (negative inside). A cell is tested by recursive octree subdivision: a box whose centre
    /// value d proves it outside (d at least its half diagonal, where d is a distance: inside the
    /// narrow band, or with the half diagonal below the background) is rejected, a negative d
    /// keeps the cell, otherwise the box is split down to half a voxel, where d below the half
    /// diagonal keeps it. So every cell that reaches inside is kept, and a kept cell reaches
    /// within half a voxel of the inside.
    /// @throw femo::InvalidInput if the grid is not a level set (GRID_LEVEL_SET, positive
    /// background), plus fromPredicate's
    static HexLattice fromLevelSet(const openvdb::FloatGrid& levelSet, const openvdb::BBoxd& region,
                                   double cellMm = 10.0,
                                   openvdb::util::NullInterrupter* interrupter = nullptr);

    /// @brief As above over the world bounding box of the level set's active voxels.
    static HexLattice fromLevelSet(const openvdb::FloatGrid& levelSet, double cellMm = 10.0,
                                   openvdb::util::NullInterrupter* interrupter = nullptr);

    /// Cell edge, mm.
    double cellMm() const { return cellMm_; }
    /// World position of lattice coordinate (0,0,0), mm.
    const openvdb::Vec3d& origin() const { return origin_; }
    std::size_t nodeCount() const { return rest_.size(); }
    std::size_t elementCount() const { return elements_.size(); }
    bool empty() const { return elements_.empty(); }

    /// Rest (undeformed) node positions, mm.
    const std::vector<openvdb::Vec3d>& restPositions() const { return rest_; }
    /// The 8 node indices of every element, standard order.
    const std::vector<std::array<std::int32_t, 8>>& elements() const { return elements_; }
    const std::array<std::int32_t, 8>& element(std::size_t e) const { return elements_[e]; }
    /// Lattice coordinate of an element's cell (its node 0).
    const openvdb::Coord& elementCell(std::size_t e) const { return cells_[e]; }
    /// Lattice coordinate of a node.
    const openvdb::Coord& nodeCoord(std::size_t n) const { return nodeCoords_[n]; }
    /// World box of an element's cell, mm.
    openvdb::BBoxd cellBox(std::size_t e) const;
    /// Node at lattice coordinate @a ijk, or -1.
    std::int32_t findNode(const openvdb::Coord& ijk) const;
    /// Element whose cell is @a ijk, or -1.
    std::int32_t findElement(const openvdb::Coord& ijk) const;

    /// Fixed mask (FixedAxes bits) of every node; 0 = free.
    const std::vector<std::uint8_t>& fixedMasks() const { return fixed_; }
    std::uint8_t fixedMask(std::size_t n) const { return fixed_[n]; }
    /// @brief Set node @a n's fixed mask (FixedAxes bits; 0 frees it).
    /// @throw femo::InvalidInput for a node index out of range
    void setFixed(std::size_t n, std::uint8_t mask);
    /// @brief Add @a mask to every node whose rest position satisfies @a where.
    /// @return the number of nodes matched
    std::size_t fixWhere(const std::function<bool(const openvdb::Vec3d&)>& where,
                         std::uint8_t mask = kFixAll);

  private:
    static HexLattice build(const openvdb::BBoxd& region, double cellMm,
                            const std::function<void(const openvdb::Coord& dims, std::int64_t begin,
                                                     std::int64_t end, std::uint8_t* keep)>& mark,
                            openvdb::util::NullInterrupter* interrupter);

    double cellMm_ = 10.0;
    openvdb::Vec3d origin_{0.0};
    std::vector<openvdb::Vec3d> rest_;
    std::vector<openvdb::Coord> nodeCoords_;
    std::vector<std::uint8_t> fixed_;
    std::vector<std::array<std::int32_t, 8>> elements_;
    std::vector<openvdb::Coord> cells_;
    std::unordered_map<std::uint64_t, std::int32_t> nodeIndex_, elementIndex_;
};

/// @brief Points embedded in a lattice: per point its element, the element's 8 nodes and the
/// trilinear weights (in [0,1], summing to 1), or element -1 for a point in no element.
struct Embedding {
    std::vector<std::int32_t> element;               ///< element of each point, or -1
    std::vector<std::array<std::int32_t, 8>> nodes;  ///< its nodes (all -1 if outside)
    std::vector<std::array<double, 8>> weights;      ///< trilinear weights of those nodes
    std::vector<openvdb::Vec3d> rest;                ///< the embedded points as given
    std::size_t outside = 0;                         ///< points in no element
    std::size_t size() const { return rest.size(); }
};

/// @brief Embed @a points (world, mm) in the elements of @a lattice at rest. A point on a face
/// shared with an empty cell is embedded in the element on the other side.
Embedding embed(const HexLattice& lattice, const std::vector<openvdb::Vec3d>& points);

/// @brief The FFD: each embedded point moved by trilinear interpolation of @a nodePositions;
/// points in no element stay where they were (their rest position).
/// @throw femo::InvalidInput if a node index of the embedding is out of @a nodePositions' range
std::vector<openvdb::Vec3d> deform(const Embedding& embedding,
                                   const std::vector<openvdb::Vec3d>& nodePositions);

/// @brief Write the lattice deformed to @a positions (one per node, mm) as a VTK XML
/// unstructured grid (.vtu, ASCII, VTK_HEXAHEDRON cells) with point data "displacement"
/// (positions - rest, mm) and "fixed" (the fixed masks), and cell data "element" (the index),
/// for ParaView. Written atomically (temporary file + rename).
/// @throw femo::InvalidInput if @a positions has the wrong size; femo::IoError
void writeVtu(const std::string& path, const HexLattice& lattice,
              const std::vector<openvdb::Vec3d>& positions);

}  // namespace femo::sim
