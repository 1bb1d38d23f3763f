/// @file wendland.h
/// @brief Wendland's compactly supported C2 function, the kernel of the point-set surfaces
/// (surface/pss.h) and the profile of the fat strokes (fat/strokes.h).
#pragma once

#include <algorithm>

namespace femo {

/// @brief Wendland's C2 function w(t) = (1 - t)^4 (4 t + 1) on [0, 1), 0 beyond (Wendland,
/// "Piecewise polynomial, positive definite and compactly supported radial functions of minimal
/// degree", Adv. Comput. Math. 4, 1995): w(0) = 1, w(1) = w'(0) = w'(1) = 0. A negative @a t
/// counts as 0, a NaN as beyond the support.
inline double wendlandC2(double t) {
    if (!(t < 1.0)) return 0.0;
    t = std::max(t, 0.0);
    const double u = 1.0 - t;
    return u * u * u * u * (4.0 * t + 1.0);
}

}  // namespace femo
