// MRI phantoms: biometry within the charts, landmarks inside their structures.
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

class MriBiometry : public ::testing::TestWithParam<std::pair<double, std::uint64_t>> {};

TEST_P(MriBiometry, WithinChartBandsAndLandmarksInside) {
    PhantomOptions o;
    o.gaWeeks = GetParam().first;
    o.seed = GetParam().second;
    o.variation = 0.6;
    if (o.seed == 3) o.presentation = Presentation::Breech;
    if (o.seed == 4) o.placenta = PlacentaSite::Posterior;
    const Phantom ph = buildPhantom(o, table());
    const auto& b = ph.report["biometry"]["fetus1"];
    for (const char* k : {"bpd_mm", "hc_mm", "ac_mm", "fl_mm", "efw_g"}) {
        EXPECT_TRUE(b[k]["within_p5_p95"].get<bool>()) << k << " " << b[k].dump();
    }
    // fetal weight from the volume is consistent with Hadlock's EFW
    EXPECT_NEAR(b["mass_vs_efw"].get<double>(), 1.0, 0.2);
    EXPECT_TRUE(ph.report["volumes_ml"]["amniotic_fluid"]["within_p5_p95"].get<bool>())
        << ph.report["volumes_ml"].dump();
    // landmarks inside their structures
    for (const char* n : {"femoral_head_left", "femoral_head_right", "l3_l4_disc"}) {
        EXPECT_EQ(ph.labelAt(ph.landmarks.at(n)), 1) << n;  // maternal tissue, in the FOV
    }
    EXPECT_EQ(ph.labelAt(ph.landmarks.at("cortex_center")), 21);
    EXPECT_EQ(ph.labelAt(ph.landmarks.at("bladder")), 28);
    for (const char* n : io::kFetalLandmarks) {
        const int l = ph.labelAt(ph.landmarks.at(n));
        EXPECT_TRUE(l >= 20 && l <= 28) << n << " -> " << l;
    }
    // the fetus inside the amniotic cavity: a sample of the fetal surface lies in the uterus
    const TissueShape* body = ph.tissue(20);
    const TissueShape* wall = ph.tissue(10);
    ASSERT_TRUE(body && wall);
    const BBoxd bb = body->shape->bounds();
    for (int i = 0; i < 2000; ++i) {
        const Vec3d p =
            bb.min() + Vec3d((i * 37 % 101) / 100.0, (i * 53 % 97) / 96.0, (i * 71 % 89) / 88.0) *
                           bb.extents();
        if (body->shape->distance(p) < 0.0) EXPECT_LT(wall->shape->distance(p), 0.0);
    }
}

INSTANTIATE_TEST_SUITE_P(Ages, MriBiometry,
                         ::testing::Values(std::make_pair(25.0, 1ULL), std::make_pair(34.0, 3ULL),
                                           std::make_pair(39.0, 4ULL)));
