/// @file phantom_test_support.h
/// @brief Helpers shared by the phantom test executables.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <string>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/core/tissue.h"
#include "libfemo/phantom/growth.h"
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

/// @brief Whether @a value lies within the 5th-95th percentiles of @a chart, for EXPECT_TRUE:
/// the failure message gives the value and the band. The band comes from the growth-chart
/// function the test calls, not from the phantom's report.
inline ::testing::AssertionResult withinP5P95(double value,
                                              const phantom::growth::ChartValue& chart) {
    if (value >= chart.p5 && value <= chart.p95) return ::testing::AssertionSuccess();
    return ::testing::AssertionFailure()
           << value << " outside the chart's 5th-95th percentiles [" << chart.p5 << ", "
           << chart.p95 << "] (median " << chart.median << ")";
}

/// @brief That @a call throws femo::InvalidInput naming @a parameter (a Subject::parameter) with a
/// reason containing @a reasonPart.
inline void expectInvalidInput(const std::function<void()>& call, const std::string& parameter,
                               const std::string& reasonPart) {
    try {
        call();
        ADD_FAILURE() << "no InvalidInput for " << parameter;
    } catch (const InvalidInput& e) {
        EXPECT_EQ(e.subject(), femo::Subject::parameter(parameter)) << e.what();
        EXPECT_NE(e.reason().find(reasonPart), std::string::npos)
            << "reason '" << e.reason() << "' lacks '" << reasonPart << "'";
    }
}

}  // namespace femo::phantom_test
