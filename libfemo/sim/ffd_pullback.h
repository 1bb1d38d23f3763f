/// @file ffd_pullback.h
/// @brief Grids of a body deformed by the lattice FFD, rebuilt only where the lattice moved: each
/// voxel of a moved element takes the rest grid's value at its pre-image (inverse FFD).
///
/// A body embedded in a HexLattice deforms with the trilinear map of each element
/// (hex_lattice.h). Its level set after the deformation is, to first order in the stretch,
///     phi_t(x) = phi_0(F^-1(x)),
/// the rest level set pulled back through the inverse map (the zero set is exactly the image of
/// the rest surface under the FFD; the values are rest distances, so |grad phi_t| differs from 1
/// by the local stretch, which is small where the lattice is smooth). The same holds for a label
/// map with nearest-neighbour sampling. Only moved elements are recomputed (the issue's
/// "re-rasterize only the cells that moved"): for each of them the voxels whose centre lies in
/// its rest cell are first cleared (outside: the background), then every voxel whose centre lies
/// inside its deformed hexahedron gets the rest value at its pre-image, found by Newton's method
/// on the trilinear map (Hughes, "The Finite Element Method", sec. 3.5). A voxel of a rest cell
/// that no deformed element covers any more is outside the deformed body. Unmoved elements and
/// everything outside the lattice keep their rest values. Writes are applied in element order,
/// so the result does not depend on the thread count.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <vector>

#include "libfemo/sim/hex_lattice.h"

namespace femo::sim {

/// Options of the pull-back.
struct PullBackOptions {
    /// An element moved when one of its nodes is this far from its rest position, mm.
    double movedToleranceMm = 1e-3;
    /// Newton iterations of the inverse trilinear map per voxel.
    int newtonIterations = 12;
};

/// What a pull-back did.
struct PullBackReport {
    std::size_t movedElements = 0;  ///< elements recomputed
    std::size_t voxelsCleared = 0;  ///< voxels of moved rest cells set to the background
    std::size_t voxelsWritten = 0;  ///< voxels that received a pulled-back value
    std::size_t deepElements = 0;   ///< moved elements wholly inside: set inside, not remapped
};

/// @brief The level set of the body of @a rest deformed by moving the lattice nodes to
/// @a positions (see the file comment). Deep-inside values (at or below minus the background)
/// stay inactive, so the result keeps the narrow-band layout; it is pruned.
/// @param rest the rest body level set (GRID_LEVEL_SET, uniform voxels), which the lattice was
/// built over
/// @throw femo::InvalidInput for a grid that is not a level set or @a positions of the wrong
/// size; femo::Interrupted
openvdb::FloatGrid::Ptr pullBackLevelSet(const openvdb::FloatGrid& rest, const HexLattice& lattice,
                                         const std::vector<openvdb::Vec3d>& positions,
                                         const PullBackOptions& options = {},
                                         PullBackReport* report = nullptr,
                                         openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief The label map @a rest deformed the same way, nearest-neighbour: each recomputed voxel
/// takes the label of the rest voxel nearest its pre-image; cleared voxels take the background.
/// @throw as pullBackLevelSet (any grid class)
openvdb::Int32Grid::Ptr pullBackLabels(const openvdb::Int32Grid& rest, const HexLattice& lattice,
                                       const std::vector<openvdb::Vec3d>& positions,
                                       const PullBackOptions& options = {},
                                       PullBackReport* report = nullptr,
                                       openvdb::util::NullInterrupter* interrupter = nullptr);

namespace detail {
/// One voxel written by a pull-back: its value and whether it is active.
template <typename Value>
struct VoxelWrite {
    openvdb::Coord ijk;
    Value value;
    bool active;
};
}  // namespace detail

/// @brief The pulled-back level set kept up to date over many lattice states: update() re-maps
/// only the elements with a corner farther than options.movedToleranceMm from where it was when
/// the element was last mapped (its old image cleared, its new image filled), so that a step
/// that moves a few elements costs a few elements. Each element's image is within that
/// tolerance of the exact pull-back. The lattice must outlive this object.
class PulledBackLevelSet {
  public:
    /// @throw femo::InvalidInput if @a rest is not a level set
    PulledBackLevelSet(openvdb::FloatGrid::ConstPtr rest, const HexLattice& lattice,
                       const PullBackOptions& options = {});
    /// @brief Bring the grid to the lattice state @a positions; with @a within, only where it
    /// is read: the elements whose old and new images both lie outside that world box wait (their
    /// voxels, all outside it, keep the state they were last mapped to) until an update whose box
    /// reaches them. Inside the box the grid is then what a full update gives.
    /// @throw femo::InvalidInput for positions of the wrong size; femo::Interrupted (the grid is
    /// then unchanged)
    PullBackReport update(const std::vector<openvdb::Vec3d>& positions,
                          openvdb::util::NullInterrupter* interrupter = nullptr,
                          const openvdb::BBoxd* within = nullptr);
    /// The level set of the last state.
    openvdb::FloatGrid::Ptr grid() const { return grid_; }

  private:
    openvdb::FloatGrid::ConstPtr rest_;
    const HexLattice* lattice_;
    PullBackOptions options_;
    openvdb::FloatGrid::Ptr grid_;
    std::vector<std::array<openvdb::Vec3d, 8>> corners_;  ///< per element, as last mapped
    std::vector<std::int32_t> incStart_, incElem_;        ///< node -> elements (CSR)
    std::vector<std::uint8_t> deep_;  ///< elements wholly inside the rest band (not remapped)
    /// Per element, the voxels of its last image (empty until first mapped): the next update
    /// clears them, or refills them for a halo element, without inverting the map again.
    std::vector<std::vector<detail::VoxelWrite<float>>> images_;
};

/// @brief The trilinear map of one deformed hexahedron (node a at the natural corner
/// kHexCorner[a]) in its monomial form x(u, v, w) = c0 + c1 u + c2 v + c3 w + c4 uv + c5 vw +
/// c6 uw + c7 uvw, set up once for the many voxels of its image.
class TrilinearMap {
  public:
    explicit TrilinearMap(const std::array<openvdb::Vec3d, 8>& corners);
    /// @brief The natural coordinates xi in [0,1]^3 whose image is @a p, by Newton's method
    /// from @a xi's value on entry.
    /// @return true when it converged to a point inside the element (within 1e-6 in xi)
    bool invert(const openvdb::Vec3d& p, openvdb::Vec3d& xi, int iterations = 12) const;

  private:
    std::array<openvdb::Vec3d, 8> c_;
};

}  // namespace femo::sim
