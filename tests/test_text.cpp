// The text helpers of core/text.h: lower-casing and trimming.
#include <gtest/gtest.h>

#include "libfemo/core/text.h"

TEST(Text, LowerAndTrim) {
    EXPECT_EQ(femo::lower("Labels.NII.gz"), "labels.nii.gz");
    EXPECT_EQ(femo::trim(" \t ElementSpacing = 1 2 3 \r\n"), "ElementSpacing = 1 2 3");
    EXPECT_EQ(femo::trim(" \t\r\n"), "");
    EXPECT_EQ(femo::trim("x"), "x");
}
