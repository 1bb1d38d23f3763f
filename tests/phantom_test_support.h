/// @file phantom_test_support.h
/// @brief Helpers shared by the phantom test executables.
#pragma once

#include <algorithm>
#include <vector>

#include "libfemo/core/tissue.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/shape/measure.h"

namespace femo::phantom_test {

/// The built-in tissue table.
inline const TissueTable& table() {
    return TissueTable::builtin();
}

/// Brute-force distance from @a p to a surface given by dense samples.
inline double bruteDistance(const std::vector<openvdb::Vec3d>& surface, const openvdb::Vec3d& p) {
    double d = 1e30;
    for (const auto& s : surface) d = std::min(d, (s - p).length());
    return d;
}

}  // namespace femo::phantom_test
