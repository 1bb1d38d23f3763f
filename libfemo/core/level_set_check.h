/// @file level_set_check.h
/// @brief The one test that a FloatGrid is a level set femo can use: every stage that takes a
/// level set validates it here, so the requirements and their messages are the same everywhere.
#pragma once

#include <openvdb/openvdb.h>

#include "libfemo/core/error.h"

namespace femo {

/// @brief What a caller needs of a level set beyond the common requirements (class
/// GRID_LEVEL_SET, positive background, isotropic voxels).
struct LevelSetRequirements {
    bool nonEmpty = false;  ///< at least one active voxel
    bool linear = false;    ///< an affine index-to-world map (no frustum), for a caller that
                            ///< maps indices with one matrix
};

/// @brief Throw unless @a grid is a usable level set: class GRID_LEVEL_SET, a positive background
/// (negative inside), isotropic voxels (the index axes map to orthogonal world vectors of one
/// length: three equal voxel lengths alone would let a shear through), and what @a requirements
/// add.
/// @param subject what the errors name (the grid's file, its tissue, its role)
/// @throw femo::InvalidInput "grid 'NAME' is not a level set (class fog volume)", "level set
/// 'NAME' has a non-positive background (not negative-inside)", "... has non-isotropic voxels
/// (axes of unequal lengths or not orthogonal)", "... has a non-linear transform" or "... has no
/// active voxels"
void requireLevelSet(const openvdb::FloatGrid& grid, const Subject& subject,
                     const LevelSetRequirements& requirements = {});

/// @brief Whether requireLevelSet() would accept @a grid with @a requirements: for code that
/// picks the level sets out of a file and skips the other grids.
bool isLevelSet(const openvdb::FloatGrid& grid, const LevelSetRequirements& requirements = {});

}  // namespace femo
