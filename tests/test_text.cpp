// The text helpers of core/text.h: numbers in messages as a person writes them, lower-casing
// and trimming.
#include <gtest/gtest.h>

#include <limits>

#include "libfemo/core/text.h"

TEST(Text, NumbersAsAPersonWritesThem) {
    EXPECT_EQ(femo::formatNumber(50.0), "50");
    EXPECT_EQ(femo::formatNumber(0.45), "0.45");
    EXPECT_EQ(femo::formatNumber(2.5), "2.5");
    EXPECT_EQ(femo::formatNumber(-11.75), "-11.75");
    EXPECT_EQ(femo::formatNumber(0.1 + 0.2), "0.3");  // 0.30000000000000004
    EXPECT_EQ(femo::formatNumber(1.0 / 3.0), "0.333333");
    EXPECT_EQ(femo::formatNumber(2.0 / 3.0 * 100.0), "66.6667");
    EXPECT_EQ(femo::formatNumber(9.9999996), "10");  // rounding carries into a new digit
    EXPECT_EQ(femo::formatNumber(0.0001), "0.0001");
    EXPECT_EQ(femo::formatNumber(900e6), "900000000");
    EXPECT_EQ(femo::formatNumber(1e-7), "1e-7");
    EXPECT_EQ(femo::formatNumber(-2.5e20), "-2.5e+20");
    EXPECT_EQ(femo::formatNumber(0.0), "0");
    EXPECT_EQ(femo::formatNumber(-0.0), "0");
    EXPECT_EQ(femo::formatNumber(std::numeric_limits<double>::infinity()), "inf");
    EXPECT_EQ(femo::formatNumber(std::numeric_limits<double>::quiet_NaN()), "nan");
}

TEST(Text, LowerAndTrim) {
    EXPECT_EQ(femo::lower("Labels.NII.gz"), "labels.nii.gz");
    EXPECT_EQ(femo::trim(" \t ElementSpacing = 1 2 3 \r\n"), "ElementSpacing = 1 2 3");
    EXPECT_EQ(femo::trim(" \t\r\n"), "");
    EXPECT_EQ(femo::trim("x"), "x");
}
