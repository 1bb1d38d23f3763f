/// @file pss_level_set.h
/// @brief The PSS implicit f(q) = n(q).(q - c(q)) sampled on a sparse VDB narrow band, as a
/// level set (section IV, step 4): the PssLevelSet class and its one-call form pssLevelSet().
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
/// OpenVDB's signed flood fill. With a mask (PssLevelSetOptions::mask) the band is a closed shell
/// around the mask's boundary, every voxel of it gets a sign that agrees with the mask far from
/// the boundary (and f is bounded by the label map near it, see insideCentres), and the flood
/// fill cannot leak through gaps: the zero set is closed and no sheet grows away from the data. f
/// is close to a signed distance near the surface (|grad f| = 1 on the surface up to curvature
/// terms), so the band is a valid narrow-band level set.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <memory>
#include <vector>

#include "libfemo/surface/normals.h"
#include "libfemo/surface/pss.h"

namespace femo::surface {

/// Options of the level-set sampling of a PSS.
struct PssLevelSetOptions {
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
struct PssLevelSetStats {
    std::size_t leaves = 0;         ///< candidate leaf nodes
    std::size_t evaluations = 0;    ///< exact evaluations of f (lattice and voxels)
    std::size_t outsideDomain = 0;  ///< exact evaluations that failed the domain test
    std::size_t activeVoxels = 0;   ///< band voxels of the level set
};

/// @brief Samples the PSS implicit of one surface on a narrow band (see the file's description).
/// The steps of sample(): candidateLeaves(), evaluateLeaves() (per leaf: evaluateLeaf(), with
/// isFar(), uniformLeaf() and a LeafEvaluation of the lattice and the voxels), then signTiles().
/// The surface, the mask and the centres of the options must outlive the object.
class PssLevelSet {
  public:
    /// @param surface the PSS (its support sets how far each leaf gathers samples)
    /// @param options voxel, band, mask (see PssLevelSetOptions)
    /// @param interrupter OpenVDB-style interrupter polled per chunk of leaves, may be null
    /// @throw femo::InvalidInput naming @c voxelMm if it is not positive
    PssLevelSet(const PointSetSurface& surface, const PssLevelSetOptions& options = {},
                openvdb::util::NullInterrupter* interrupter = nullptr);
    ~PssLevelSet();
    PssLevelSet(const PssLevelSet&) = delete;
    PssLevelSet& operator=(const PssLevelSet&) = delete;

    /// @brief Narrow-band level set (negative inside, GRID_LEVEL_SET, isotropic transform of
    /// options.voxelMm) seeded at @a seeds (points on or near the surface, typically the
    /// projected samples, or the mask's boundary face centres). TBB-parallel over leaf nodes.
    /// @throw femo::Interrupted
    openvdb::FloatGrid::Ptr sample(const std::vector<openvdb::Vec3d>& seeds);

    /// What the last sample() did.
    const PssLevelSetStats& stats() const { return stats_; }

  private:
    using LeafT = openvdb::FloatTree::LeafNodeType;
    struct Worker;
    class LeafEvaluation;

    /// Origins of the leaves whose box comes within seedRadiusMm plus the band of a seed, sorted
    /// by coordinate: only there can the band lie.
    std::vector<openvdb::Coord> candidateLeaves(const std::vector<openvdb::Vec3d>& seeds) const;
    /// The leaf of every origin (null: no band voxel there), evaluated in parallel; counts the
    /// evaluations into stats_. Polls the interrupter once per chunk of leaves.
    /// @throw femo::Interrupted (no leaf is kept)
    std::vector<LeafT*> evaluateLeaves(const std::vector<openvdb::Coord>& origins);
    /// One leaf: f at its centre decides whether it is far from the zero set (then null, or with
    /// a mask one uniform leaf); otherwise a LeafEvaluation fills its voxels.
    LeafT* evaluateLeaf(const openvdb::Coord& origin, Worker& worker) const;
    /// Whether the leaf centred at @a centre, where f is @a atCentre, lies beyond the band: |f|
    /// at the centre exceeds the leaf's half diagonal plus the band, or, outside the PSS domain
    /// and with a mask, no sample lies that close (the smoothed samples lie on the zero set, and
    /// outside the domain there is no surface).
    bool isFar(const openvdb::Vec3d& centre, const PointSetSurface::Local& atCentre,
               const Worker& worker) const;
    /// A far leaf as one inactive leaf of one sign (f's, or the mask's outside the domain), when
    /// the mask has that sign at the leaf's centre and corners; null where it does not. Kept as
    /// a leaf, not a tile, so that the band stays a closed shell for the sign fill.
    LeafT* uniformLeaf(const openvdb::Coord& origin, const openvdb::Vec3d& centre,
                       const PointSetSurface::Local& atCentre, Worker& worker) const;
    /// -1 if the mask's voxel nearest to @a world is inside, else +1.
    float maskSign(const openvdb::Vec3d& world, Worker& worker) const;
    /// f at a voxel whose sign contradicts the mask's (@a inside) within the tolerance, bounded
    /// by the label map: the smooth excess distance from @a maskIndex (the voxel in the mask's
    /// index space) to the nearest centre of the sign f claims (see insideCentres).
    float labelMapBound(float f, bool inside, const openvdb::Vec3d& maskIndex,
                        Worker& worker) const;
    /// Signs of the tiles: with a mask every leaf voxel already has its sign, so each tile takes
    /// the mask's sign at its centre and both sides of every sign change are activated (see
    /// activateCrossings); without one, OpenVDB's signed flood fill.
    void signTiles(openvdb::FloatGrid& grid) const;

    const PointSetSurface& surface_;
    PssLevelSetOptions options_;
    openvdb::util::NullInterrupter* interrupter_;
    openvdb::math::Transform::Ptr xform_;  ///< isotropic, options_.voxelMm
    double voxel_;                         ///< options_.voxelMm
    double band_;                          ///< narrow-band half width, mm
    double exact_;                         ///< f exact within this distance of its zero set, mm
    double support_;                       ///< the surface's Wendland support, mm
    double halfDiag_;                      ///< half diagonal of a leaf (centres), mm
    double octantHalfDiag_;                ///< half diagonal of a leaf's 4^3 octant, mm
    bool subsample_;                       ///< exact f on the node sub-lattice only
    // The label-map bound (PssLevelSetOptions::insideCentres): the centres in the mask's index
    // space and the trees that index them.
    std::vector<openvdb::Vec3d> insideIndex_, outsideIndex_;
    std::unique_ptr<PointIndex> insideTree_, outsideTree_;
    double minSpacing_ = 1.0;  ///< the mask's smallest spacing, mm
    PssLevelSetStats stats_;
};

/// @brief Narrow-band level set (negative inside, GRID_LEVEL_SET, isotropic transform of
/// options.voxelMm) of the PSS @a surface, seeded at @a seeds (points on or near the surface,
/// typically the projected samples). TBB-parallel over leaf nodes. One call of
/// PssLevelSet::sample().
/// @param stats if non-null, receives what the evaluation did
/// @throw femo::InvalidInput naming @c voxelMm if it is not positive; femo::Interrupted
openvdb::FloatGrid::Ptr pssLevelSet(const PointSetSurface& surface,
                                    const std::vector<openvdb::Vec3d>& seeds,
                                    const PssLevelSetOptions& options = {},
                                    PssLevelSetStats* stats = nullptr,
                                    openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::surface
