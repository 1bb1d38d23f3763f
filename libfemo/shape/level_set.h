/// @file level_set.h
/// @brief Narrow-band OpenVDB level sets of implicit shapes (the truth grids of phantoms, the
/// parametric body's surface, later stages' offsets).
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <cstdint>

#include "libfemo/shape/implicit.h"

namespace femo::shape {

/// @brief Narrow-band level set of an arbitrary shape : the exact distance sampled on the
/// 8^3 blocks that may hold band voxels (culled with the shape's Lipschitz bound), GRID_LEVEL_SET
/// on an isotropic transform of @a voxelMm, signs of the rest by signed flood fill. TBB-parallel;
/// deterministic.
/// @param halfWidthVoxels narrow-band half width, voxels
/// @param interrupter OpenVDB-style interrupter, may be null
/// @throw femo::Interrupted
openvdb::FloatGrid::Ptr levelSetOfShape(const Shape& shape, double voxelMm, float halfWidthVoxels,
                                        openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief The level set @a fine resampled on an axis-aligned grid of voxel @a voxelMm (coarser or
/// finer): every voxel that holds an active input voxel (dilated to close the band when finer)
/// takes the input's distance at its centre (trilinear), the interior is signed by flood fill. The
/// band is the fine band's width, which the contact's fast-sweeping extension widens;
/// openvdb::tools::levelSetRebuild gives the same surface through a mesh at several times the cost
/// on a fine UFU grid. Metadata and name are copied from @a fine. TBB-parallel; deterministic.
openvdb::FloatGrid::Ptr resampledLevelSet(const openvdb::FloatGrid& fine, double voxelMm);

/// @brief @a g resampled (resampledLevelSet) on voxels of @a voxelMm with its band widened by
/// fast sweeping (Zhao 2004, as OpenVDB's dilateSdf) to @a outsideMm outside and @a insideMm
/// inside (each at least the resampled band), the interior signed again by flood fill.
openvdb::FloatGrid::Ptr widenedLevelSet(const openvdb::FloatGrid& g, double voxelMm,
                                        double outsideMm, double insideMm);

/// @brief The level set @a g moved rigidly by @a motion (world to world, a rotation and a
/// translation), on @a g's own voxels: a signed distance stays one under a rigid motion, so each
/// voxel of the moved band takes @a g's value at its preimage (trilinear), at a fraction of the
/// cost of moving a mesh of the surface and converting it. The band is @a g's: the images of its
/// voxels, dilated by one voxel to close it; the interior is signed by flood fill. Name, class
/// and metadata are @a g's. TBB-parallel; deterministic.
/// @throw femo::InvalidInput when @a motion is not rigid (to 1e-6) or @a g is not a level set
openvdb::FloatGrid::Ptr rigidlyMovedLevelSet(const openvdb::FloatGrid& g,
                                             const openvdb::Mat4d& motion);

/// @brief Number of 8^3 blocks the narrow band of @a shape touches at @a voxelMm (cheap).
std::int64_t narrowBandBlocks(const Shape& shape, double voxelMm, float halfWidthVoxels);

}  // namespace femo::shape
