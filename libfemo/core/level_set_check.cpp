#include "libfemo/core/level_set_check.h"

#include <cmath>
#include <string>

namespace femo {
namespace {

/// Why @a grid fails @a requirements, or empty if it passes.
std::string levelSetDefect(const openvdb::FloatGrid& grid,
                           const LevelSetRequirements& requirements) {
    const std::string name = "'" + grid.getName() + "'";
    if (grid.getGridClass() != openvdb::GRID_LEVEL_SET) {
        return "grid " + name + " is not a level set (class " +
               openvdb::FloatGrid::gridClassToString(grid.getGridClass()) + ")";
    }
    if (!(grid.background() > 0.0f))
        return "level set " + name + " has a non-positive background (not negative-inside)";
    const openvdb::math::Transform& xf = grid.transform();
    if (requirements.linear && !xf.isLinear())
        return "level set " + name + " has a non-linear transform";
    // The world vectors of the three index axes at the index origin: for a linear map the map
    // itself, for a frustum its local voxel.
    const openvdb::Vec3d o = xf.indexToWorld(openvdb::Vec3d(0.0));
    openvdb::Vec3d axis[3];
    for (int c = 0; c < 3; ++c) {
        openvdb::Vec3d e(0.0);
        e[c] = 1.0;
        axis[c] = xf.indexToWorld(e) - o;
    }
    const double h2 = axis[0].lengthSqr();
    if (!(h2 > 0.0) || !std::isfinite(h2))
        return "level set " + name + " has a degenerate voxel size";
    for (int i = 0; i < 3; ++i) {
        for (int j = i; j < 3; ++j) {
            const double want = i == j ? h2 : 0.0;
            if (!(std::abs(axis[i].dot(axis[j]) - want) <= 1e-6 * h2)) {
                return "level set " + name +
                       " has non-isotropic voxels (axes of unequal lengths or not orthogonal)";
            }
        }
    }
    if (requirements.nonEmpty && grid.activeVoxelCount() == 0)
        return "level set " + name + " has no active voxels";
    return {};
}

}  // namespace

void requireLevelSet(const openvdb::FloatGrid& grid, const Subject& subject,
                     const LevelSetRequirements& requirements) {
    const std::string defect = levelSetDefect(grid, requirements);
    if (!defect.empty()) throw InvalidInput(subject, defect);
}

bool isLevelSet(const openvdb::FloatGrid& grid, const LevelSetRequirements& requirements) {
    return levelSetDefect(grid, requirements).empty();
}

}  // namespace femo
