// MRI phantoms: biometry within the charts' 5th-95th percentiles (computed here from
// growth.h), landmarks inside their structures.
#include <gtest/gtest.h>

#include <algorithm>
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
    const double fl = value("fl_mm"), efw = value("efw_g");
    EXPECT_TRUE(withinP5P95(fl, growth::femurLength(ga))) << "FL";
    EXPECT_TRUE(withinP5P95(efw, growth::fetalWeight(ga))) << "EFW";
    // The same against published numbers typed in here, not growth.cpp's: Hadlock et al.,
    // Radiology 1984;152:497-501, mean FL 46.4, 66.8, 75.7 mm at 25, 34, 39 weeks (its
    // regression FL = -3.91 + 0.427 GA - 0.0034 GA^2 cm, evaluated by hand), with a 5th-95th
    // band of +/- 4.5 mm (1.645 SD of the paper's +/- 2 SD age spread, 2.1-3.1 weeks, at the
    // curve's slope); Hadlock et al., Radiology 1991;181:129-133, 50th-percentile weight 785,
    // 2377, 3435 g, SD 12.7 % (5th-95th: +/- 21 %).
    const struct {
        double ga, flMm, efwG;
    } published[] = {{25.0, 46.4, 785.0}, {34.0, 66.8, 2377.0}, {39.0, 75.7, 3435.0}};
    const auto row = std::find_if(std::begin(published), std::end(published),
                                  [&](const auto& r) { return r.ga == ga; });
    ASSERT_NE(row, std::end(published)) << ga;
    EXPECT_NEAR(fl, row->flMm, 4.5) << "FL against Hadlock 1984";
    EXPECT_NEAR(efw, row->efwG, 0.21 * row->efwG) << "EFW against Hadlock 1991";
    // EFW is Hadlock 1985's of the reported HC, AC and FL (Am J Obstet Gynecol 1985;151:333,
    // cm): log10 EFW = 1.326 - 0.00326 AC FL + 0.0107 HC + 0.0438 AC + 0.158 FL.
    const double hcCm = value("hc_mm") / 10, acCm = value("ac_mm") / 10, flCm = fl / 10;
    EXPECT_NEAR(efw,
                std::pow(10.0, 1.326 - 0.00326 * acCm * flCm + 0.0107 * hcCm + 0.0438 * acCm +
                                   0.158 * flCm),
                1e-6 * efw);
    // FL is what the leg of the landmarks shows: the hip-knee distance is the femur and its
    // epiphyses, 1.05-1.15 FL.
    const double thigh = (ph.landmarks.at("femoral_head_l") - ph.landmarks.at("knee_l")).length();
    EXPECT_GT(thigh / fl, 1.05);
    EXPECT_LT(thigh / fl, 1.15);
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
