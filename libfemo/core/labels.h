/// @file labels.h
/// @brief Label maps (openvdb::Int32Grid "labels", background 0): counting, masks, and
/// per-tissue level sets of the labels.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <cstdint>
#include <map>
#include <set>

#include "libfemo/core/tissue.h"

namespace femo {

/// @brief Number of voxels of each non-zero label.
std::map<int, std::int64_t> labelVoxelCounts(const openvdb::Int32Grid& labels);

/// @brief Boolean mask (active = inside) of the voxels equal to @a label, same transform.
openvdb::BoolGrid::Ptr labelMask(const openvdb::Int32Grid& labels, int label);

/// @brief Boolean mask (active = inside) of the active voxels and tiles whose label is in
/// @a set, same transform. One pass, TBB-parallel over leaves.
openvdb::BoolGrid::Ptr labelMask(const openvdb::Int32Grid& labels, const std::set<int>& set);

/// @brief Level set of one label, exact for the label's voxels taken as boxes.
///
/// The union of the label's voxel boxes (world coordinates, so anisotropic and oblique voxels
/// are respected) is turned into its boundary faces and converted to a signed distance on an
/// isotropic grid (OpenVDB's level-set tools need uniform voxels). This is the staircase truth
/// of a label map, not a smooth surface: section IV (femo::surface) gives the smooth one.
/// @param voxelMm voxel size of the level set; 0 = the smallest label-map spacing
/// @param halfWidthVoxels narrow band half width in voxels (>= 3)
/// @throw femo::InvalidInput if the label is absent
openvdb::FloatGrid::Ptr labelLevelSet(const openvdb::Int32Grid& labels, int label,
                                      double voxelMm = 0.0, float halfWidthVoxels = 3.0f,
                                      openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Level sets of every label of a label map, each named after its tissue
/// (TissueTable::nameOf) and stamped with its tissue id, priority, units and version.
openvdb::GridPtrVec tissueLevelSets(const openvdb::Int32Grid& labels, const TissueTable& tissues,
                                    double voxelMm = 0.0, float halfWidthVoxels = 3.0f,
                                    openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Volume inside a level set (negative values), mm^3, with a linear partial-volume
/// estimate for voxels within one voxel of the surface.
double levelSetVolume(const openvdb::FloatGrid& levelSet);

}  // namespace femo
