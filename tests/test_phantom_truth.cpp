// MRI phantom: label-map volumes against the analytic truth level sets (oblique slices).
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

TEST(Phantom, MriLabelsMatchTruthVolumes) {
    PhantomOptions o;
    o.gaWeeks = 26;
    o.seed = 7;
    o.truthVoxelMm = 1.0;
    o.truthMaxVoxelMm = 1.0;
    o.truthIds = {tissue::kUterineWall, tissue::kFetalBody, tissue::kFetalBrain,
                  tissue::kFetalEyes};
    o.fovMarginMm = 5.0;
    o.obliqueXDeg = 15.0;  // oblique slices
    const Phantom ph = buildPhantom(o, table());
    auto labels = sampleLabels(ph);
    const auto counts = labelVoxelCounts(*labels);
    using namespace femo::tissue;
    for (int id : {kMaternalBody, kMaternalBladder, kUterineWall, kPlacenta, kAmnioticFluid,
                   kUmbilicalCord, kFetalBody, kFetalBrain, kFetalCsf, kFetalSpine, kFetalEyes,
                   kFetalLungs, kFetalHeart, kFetalStomach, kFetalBladder}) {
        EXPECT_GT(counts.count(id) ? counts.at(id) : 0, 0) << "label " << id << " missing";
    }
    std::vector<TruthInfo> info;
    const auto grids = truthLevelSets(ph, &info);
    ASSERT_EQ(grids.size(), o.truthIds.size());
    const double vv = ph.geometry.voxelVolume();
    for (std::size_t i = 0; i < grids.size(); ++i) {
        auto g = openvdb::gridPtrCast<openvdb::FloatGrid>(grids[i]);
        ASSERT_TRUE(g);
        EXPECT_EQ(g->getGridClass(), openvdb::GRID_LEVEL_SET);
        EXPECT_EQ(tissueIdOf(*g), info[i].id);
        EXPECT_EQ(g->getName(), table().nameOf(info[i].id));
        const double area = analyzeMesh(meshFromLevelSet(*g)).areaMm2;
        const double truth = levelSetVolume(*g);
        const double lab = counts.at(info[i].id) * vv;
        // partial-volume error of 1 x 1 x 4 mm point sampling: a small fraction of area x spacing
        const double tol = 0.05 * 4.0 * area + 200.0;
        EXPECT_NEAR(lab, truth, tol) << info[i].name << " area " << area;
    }
}
