// MRI phantoms: biometry within the charts' 5th-95th percentiles (computed here from
// growth.h), landmarks inside their structures.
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
    const double ga = o.gaWeeks;
    // each measurement against the chart's 5th-95th percentiles at this age (Hadlock 1984)
    const auto& b = ph.report["biometry"]["fetus1"];
    auto value = [&](const char* k) { return b[k]["value"].get<double>(); };
    EXPECT_TRUE(withinP5P95(value("bpd_mm"), growth::biparietalDiameter(ga))) << "BPD";
    EXPECT_TRUE(withinP5P95(value("hc_mm"), growth::headCircumference(ga))) << "HC";
    EXPECT_TRUE(withinP5P95(value("ac_mm"), growth::abdominalCircumference(ga))) << "AC";
    // FL: the hip-knee joint distance of the landmarks, less the epiphyses (thigh = 1.10 FL)
    const double fl =
        (ph.landmarks.at("femoral_head_l") - ph.landmarks.at("knee_l")).length() / 1.10;
    EXPECT_NEAR(fl, value("fl_mm"), 1e-9);
    EXPECT_TRUE(withinP5P95(fl, growth::femurLength(ga))) << "FL";
    // EFW: Hadlock 1985 from HC, AC, FL against the Hadlock 1991 weight standard
    const double efw = growth::hadlockEfw(value("hc_mm"), value("ac_mm"), fl);
    EXPECT_NEAR(efw, value("efw_g"), 1e-6 * efw);
    EXPECT_TRUE(withinP5P95(efw, growth::fetalWeight(ga))) << "EFW";
    // fetal weight from the volume is consistent with Hadlock's EFW
    EXPECT_NEAR(b["fetal_mass_g"].get<double>() / efw, 1.0, 0.2);
    // amniotic fluid per sac (Brace & Wolf 1989)
    EXPECT_TRUE(withinP5P95(ph.report["volumes_ml"]["amniotic_fluid"]["value"].get<double>(),
                            growth::amnioticFluidVolume(ga)))
        << "amniotic fluid";
    // landmarks inside their structures
    for (const char* n : {"femoral_head_left", "femoral_head_right", "l3_l4_disc"}) {
        EXPECT_EQ(ph.labelAt(ph.landmarks.at(n)), tissue::kMaternalBody) << n;  // in the FOV
    }
    EXPECT_EQ(ph.labelAt(ph.landmarks.at("cortex_center")), tissue::kFetalBrain);
    EXPECT_EQ(ph.labelAt(ph.landmarks.at("bladder")), tissue::kFetalBladder);
    for (const char* n : io::kFetalLandmarks) {
        const int l = ph.labelAt(ph.landmarks.at(n));
        EXPECT_TRUE(l >= tissue::kFetalBody && l <= tissue::kFetalBladder) << n << " -> " << l;
    }
    // the fetus inside the amniotic cavity: a sample of the fetal surface lies in the uterus
    const TissueShape* body = ph.tissue(tissue::kFetalBody);
    const TissueShape* wall = ph.tissue(tissue::kUterineWall);
    ASSERT_TRUE(body && wall);
    const BBoxd bb = body->shape->bounds();
    for (int i = 0; i < 2000; ++i) {
        const Vec3d p =
            bb.min() + Vec3d((i * 37 % 101) / 100.0, (i * 53 % 97) / 96.0, (i * 71 % 89) / 88.0) *
                           bb.extents();
        if (body->shape->distance(p) < 0.0) {
            EXPECT_LT(wall->shape->distance(p), 0.0);
        }
    }
}

INSTANTIATE_TEST_SUITE_P(Ages, MriBiometry,
                         ::testing::Values(std::make_pair(25.0, 1ULL), std::make_pair(34.0, 3ULL),
                                           std::make_pair(39.0, 4ULL)));
