#include "libfemo/sim/newton.h"

#include <algorithm>

namespace femo::sim {

double inexactNewtonForcing(double tolerance, double reference, double residual, double floor) {
    return std::clamp(0.5 * tolerance * reference / std::max(residual, 1e-300),
                      std::min(floor, 0.1), 0.1);
}

LineSearchResult backtrack(const std::function<std::optional<double>(double alpha)>& trial,
                           double merit, const LineSearchOptions& options) {
    LineSearchResult result;
    for (;;) {
        const std::optional<double> m = trial(result.step);
        result.admissible = m.has_value();
        result.decreased = m && *m <= merit;
        if ((result.admissible && (result.decreased || !options.requireDecrease)) ||
            result.halvings >= options.maxHalvings)
            return result;
        result.step *= 0.5;
        ++result.halvings;
    }
}

}  // namespace femo::sim
