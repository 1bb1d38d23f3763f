/// @file contour.h
/// @brief The PSS implicit f(q) = n(q).(q - c(q)) sampled on a sparse VDB narrow band, as a
/// level set, and contoured (section IV, step 4).
///
/// The band is found without evaluating f everywhere: leaf nodes (8^3 voxels) near the samples
/// are candidates; f is evaluated at the leaf centre (a leaf farther from f's zero set than its
/// half-diagonal plus the band, or, outside the PSS domain, with no sample that close, is
/// decided at once), then on a 3 x 3 x 3 lattice of the leaf, whose trilinear interpolation
/// tells which voxels can lie within the band. Near the zero set (within exactHalfWidth voxels,
/// or where the lattice left the domain) f is evaluated exactly on a sub-lattice of nodes and
/// interpolated between them with a curvature correction (see maxNodeSpacingMm); the other band
/// voxels keep the lattice's interpolated value (f is smooth on the scale of the support, so the
/// interpolation error is far below a voxel). Signs of the rest of the volume come from
/// OpenVDB's signed flood fill. With a mask (ContourOptions::mask) the band is a closed shell
/// around the mask's boundary, every voxel of it gets a sign that agrees with the mask far from
/// the boundary (and f is bounded by the label map near it, see insideCentres), and the flood
/// fill cannot leak through gaps: the zero set is closed and no sheet grows away from the data. f
/// is close to a signed distance near the surface (|grad f| = 1 on the surface up to curvature
/// terms), so the band is a valid narrow-band level set.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/surface/pss.h"

namespace femo::surface {

/// Options of the level-set sampling of a PSS.
struct ContourOptions {
    double voxelMm = 0.5;          ///< level-set voxel size, mm, independent of the input's
    float halfWidthVoxels = 3.f;   ///< narrow-band half width, voxels (>= 3)
    float exactHalfWidth = 1.25f;  ///< voxels: f is evaluated exactly within this distance
    /// Near the zero set, f is evaluated exactly on every other voxel (leaf coordinates 0, 2, 4,
    /// 6, 7) and the voxels between get the mean of their two neighbours per axis, when that node
    /// spacing (2 voxels) is at most this. The error of linear interpolation over a span d is
    /// d^2 |f''| / 8, and |f''| is about the surface's curvature near the surface: 0.006 mm for
    /// d = 1 mm on a 20 mm radius, far below the voxel. 0 = every voxel exactly.
    double maxNodeSpacingMm = 1.0;
    double seedRadiusMm = 4.0;  ///< the zero crossing lies within this distance of a sample
    /// The label mask (active = inside), any transform, or null. When given, it decides the sign
    /// wherever the PSS cannot: outside the PSS domain, and where f contradicts the mask's sign
    /// farther than @c signToleranceMm from f's zero set (a voxel farther than the label voxel's
    /// half diagonal from the true surface has the mask's sign). The seeds must then be the
    /// mask's boundary face centres, so that the band is a closed shell around the boundary.
    const openvdb::BoolGrid* mask = nullptr;
    double signToleranceMm = 2.5;  ///< see @c mask
    /// With a mask: world centres of the mask's voxels behind its boundary faces (inside) and
    /// across them (outside), or null. Where f contradicts the mask within the tolerance, f is
    /// bounded by the excess distance (label-map index units beyond one) to the nearest centre of
    /// the sign f claims: the PSS cannot extrapolate a fin past a thin layer's rim, nor open a
    /// hole, farther than one label voxel from the label map's boundary.
    const std::vector<openvdb::Vec3d>* insideCentres = nullptr;
    const std::vector<openvdb::Vec3d>* outsideCentres = nullptr;  ///< see @c insideCentres
};

/// What the band evaluation did.
struct ContourStats {
    std::size_t leaves = 0;         ///< candidate leaf nodes
    std::size_t evaluations = 0;    ///< exact evaluations of f (lattice and voxels)
    std::size_t outsideDomain = 0;  ///< exact evaluations that failed the domain test
    std::size_t activeVoxels = 0;   ///< band voxels of the level set
};

/// @brief Narrow-band level set (negative inside, GRID_LEVEL_SET, isotropic transform of
/// options.voxelMm) of the PSS @a surface, seeded at @a seeds (points on or near the surface,
/// typically the projected samples). TBB-parallel over leaf nodes.
/// @throw femo::InvalidInput on a non-positive voxel size; femo::Interrupted
openvdb::FloatGrid::Ptr pssLevelSet(const PointSetSurface& surface,
                                    const std::vector<openvdb::Vec3d>& seeds,
                                    const ContourOptions& options = {},
                                    ContourStats* stats = nullptr,
                                    openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Remove spurious components of the level set @a grid: interior components (blobs)
/// holding none of @a insidePoints (points known to be inside: the centres of the mask's
/// boundary voxels) are made outside, and components of the band's exterior (bubbles) holding
/// none of @a outsidePoints (the centres of the outside voxels across the boundary faces) and
/// not reaching the unbounded outside are made inside. Components are face-connected (OpenVDB's
/// segmentActiveVoxels).
/// @return the number of components removed
std::size_t keepSampledComponents(openvdb::FloatGrid::Ptr& grid,
                                  const std::vector<openvdb::Vec3d>& insidePoints,
                                  const std::vector<openvdb::Vec3d>& outsidePoints = {});

}  // namespace femo::surface
