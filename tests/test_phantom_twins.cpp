// Twins, determinism and segmentation-realism degradations.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/phantom/fetus_shape.h"
#include "libfemo/phantom/growth.h"
#include "libfemo/phantom/phantom.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/shape/measure.h"
#include "tests/phantom_test_support.h"
#include "tests/test_support.h"

using namespace femo;
using namespace femo::phantom;
using namespace femo::shape;
using namespace femo::phantom_test;

TEST(Phantom, DeterministicAndSeeded) {
    PhantomOptions o;
    o.gaWeeks = 26;
    o.seed = 11;
    o.spacingMm = openvdb::Vec3d(2, 2, 4);
    o.realism.boundaryNoise = 0.2;
    o.realism.islands = 5;
    o.realism.holes = 3;
    o.realism.missingSlab = 2;
    const Phantom a = buildPhantom(o, table()), b = buildPhantom(o, table());
    auto la = sampleLabels(a), lb = sampleLabels(b);
    const auto before = labelVoxelCounts(*la);
    const auto ra = applyRealism(*la, a), rb = applyRealism(*lb, b);
    EXPECT_EQ(ra.dump(), rb.dump());
    EXPECT_GT(ra["boundary_noise_voxels"].get<int>(), 0);
    EXPECT_EQ(ra["islands"].size(), 5u);
    EXPECT_EQ(ra["holes"].size(), 3u);
    EXPECT_GT(ra["missing_slab"]["voxels_removed"].get<int>(), 0);
    EXPECT_EQ(la->activeVoxelCount(), lb->activeVoxelCount());
    auto acc = lb->getConstAccessor();
    for (auto it = la->cbeginValueOn(); it; ++it) ASSERT_EQ(acc.getValue(it.getCoord()), *it);
    EXPECT_NE(labelVoxelCounts(*la), before);
    // the missing slab is empty
    const int k0 = ra["missing_slab"]["first_slice"].get<int>();
    for (auto it = la->cbeginValueOn(); it; ++it) {
        ASSERT_TRUE(it.getCoord().z() < k0 || it.getCoord().z() >= k0 + 2);
    }
    o.seed = 12;
    const Phantom c = buildPhantom(o, table());
    EXPECT_NE(c.report["biometry"].dump(), a.report["biometry"].dump());
}

TEST(Phantom, TwinsHaveTwoFetusesInTheirOwnSacs) {
    PhantomOptions o;
    o.gaWeeks = 30;
    o.twins = true;
    o.seed = 2;
    const Phantom ph = buildPhantom(o, table());
    EXPECT_TRUE(ph.landmarks.has("fetus2_cortex_center"));
    EXPECT_EQ(ph.labelAt(ph.landmarks.at("fetus2_cortex_center")), 41);
    EXPECT_EQ(ph.labelAt(ph.landmarks.at("cortex_center")), 21);
    // the two fetal bodies do not overlap: each one's landmarks are outside the other
    const TissueShape* f1 = ph.tissue(20);
    const TissueShape* f2 = ph.tissue(40);
    for (const char* n : io::kFetalLandmarks) {
        EXPECT_GT(f2->shape->distance(ph.landmarks.at(n)), 0.0) << n;
        EXPECT_GT(f1->shape->distance(ph.landmarks.at(std::string("fetus2_") + n)), 0.0) << n;
    }
}
