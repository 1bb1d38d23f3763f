/// @file newton.h
/// @brief The pieces of the Newton iterations the FEM solvers share (corotational_hex.h,
/// corotational_tet.h): the convergence test, the inexact-Newton forcing term and the
/// backtracking line search.
#pragma once

#include <functional>
#include <optional>

namespace femo::sim {

/// @brief The Newton stop: |r| <= @a tolerance x @a reference, or a zero reference (no load:
/// nothing to reach).
/// @param residual |r| at the current iterate
/// @param reference the force the residual is measured against (e.g. |f_ext|)
/// @param tolerance the relative tolerance
inline bool newtonConverged(double residual, double reference, double tolerance) {
    return reference == 0.0 || residual <= tolerance * reference;
}

/// @brief The relative tolerance of an inexact Newton step's linear solve: only as accurate as the
/// step needs to reach the Newton stop, eta = 0.5 @a tolerance @a reference / @a residual, clamped
/// to [@a floor, 0.1]. Eisenstat & Walker (SIAM J. Sci. Comput. 17, 1996) take the forcing term
/// from the residual history; the target here is the stop itself, and 0.1 keeps a step a Newton
/// step (Dembo, Eisenstat & Steihaug, SIAM J. Numer. Anal. 19, 1982: eta < 1 converges).
/// @param tolerance the relative tolerance of the Newton stop
/// @param reference the force of the Newton stop (newtonConverged())
/// @param residual |r| at the current iterate (a zero one is taken as 1e-300)
/// @param floor the tightest tolerance asked for
double inexactNewtonForcing(double tolerance, double reference, double residual, double floor);

/// Options of backtrack().
struct LineSearchOptions {
    int maxHalvings = 8;  ///< halvings of the step at the most (>= 0)
    /// Accept a step only if the merit does not rise above the current one (otherwise any
    /// admissible step is taken).
    bool requireDecrease = true;
};

/// What backtrack() did.
struct LineSearchResult {
    double step = 1.0;       ///< the step length taken, 2^-halvings
    int halvings = 0;        ///< halvings done
    bool admissible = true;  ///< false: even the shortest trial was inadmissible
    bool decreased = true;   ///< the merit at the taken step is at most the current one
};

/// @brief Backtracking line search (Nocedal & Wright, "Numerical Optimization", 2nd ed., sec. 3.1,
/// with the halving of Algorithm 3.1 and simple decrease in place of Armijo's condition): try
/// the steps 1, 1/2, 1/4, ... and take the first that is admissible and (with requireDecrease)
/// does not raise the merit. After maxHalvings halvings the last trial is taken as it is:
/// admissible = false or decreased = false then tell the caller so.
/// @param trial (alpha): move the state to x + alpha dx, return the merit there (e.g. |r| or an
/// energy), or nullopt if that state is inadmissible (e.g. an element inverted). On return the
/// state is the last trial's.
/// @param merit the merit at x (alpha = 0)
/// @param options as LineSearchOptions
/// @throw what @a trial throws
LineSearchResult backtrack(const std::function<std::optional<double>(double alpha)>& trial,
                           double merit, const LineSearchOptions& options = {});

}  // namespace femo::sim
