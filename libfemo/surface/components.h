/// @file components.h
/// @brief Clean-up of a PSS level set's components (section IV, step 4): the voxels volume-to-mesh
/// must visit to close the surface, and the components that no label voxel supports.
#pragma once

#include <openvdb/openvdb.h>

#include <vector>

namespace femo::surface {

/// @brief Activate the voxels of every cell (2 x 2 x 2 voxels) of @a grid whose corners change
/// sign, so that volume-to-mesh (which visits active voxels only) closes the surface everywhere.
/// Values are not changed; a voxel in a tile next to such a cell gets a leaf of its own.
void activateCrossings(openvdb::FloatGrid& grid);

/// @brief Remove spurious components of the level set @a grid: interior components (blobs)
/// holding none of @a insidePoints (points known to be inside: the centres of the mask's
/// boundary voxels) are made outside, and components of the band's exterior (bubbles) holding
/// none of @a outsidePoints (the centres of the outside voxels across the boundary faces) and
/// not reaching the unbounded outside are made inside. Components are face-connected (OpenVDB's
/// segmentActiveVoxels). The crossings are activated again and the tree pruned if anything
/// changed.
/// @param grid narrow-band level set, negative inside
/// @param insidePoints world points known to be inside
/// @param outsidePoints world points known to be outside (none: bubbles are kept)
/// @return the number of components removed
std::size_t keepSampledComponents(openvdb::FloatGrid::Ptr& grid,
                                  const std::vector<openvdb::Vec3d>& insidePoints,
                                  const std::vector<openvdb::Vec3d>& outsidePoints = {});

}  // namespace femo::surface
