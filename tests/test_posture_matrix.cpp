// The standing posture (fat/posture.h) on phantoms of several ages and seeds, without and with a
// maternal bladder meshed with the UFU (empty and full), with and without a fat layer: the UFU
// turned by the angle, the margin kept, no element of the lattice inverted or crushed.
// bench/posture_matrix.sh runs the whole set (4 ages x 3 seeds x 3 bladders) at the commands'
// defaults; these cases use 2 mm UFU surfaces and a 4 mm body to stay within a few minutes.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/fat/posture.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/sim/corotational_hex.h"
#include "test_support.h"

using namespace femo;
using openvdb::Vec3d;

namespace {

struct MatrixCase {
    int gaWeeks;
    int seed;
    std::string bladder;  ///< none (labels 10-28), empty or full (labels 4,10-28)
    bool fat;             ///< also femo fat --preset average, then the posture of that
};

std::string caseName(const ::testing::TestParamInfo<MatrixCase>& info) {
    const MatrixCase& c = info.param;
    return "ga" + std::to_string(c.gaWeeks) + "_seed" + std::to_string(c.seed) + "_" + c.bladder +
           (c.fat ? "_fat" : "");
}

/// The lowest point (z) of the surface voxels of the outer UFU grids: the uterine wall and the
/// maternal organs meshed with it (ids below 10).
double lowestOuterSurfaceZ(const openvdb::GridPtrVec& grids) {
    double z = std::numeric_limits<double>::infinity();
    for (const auto& g : grids) {
        const auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        const int id = f ? tissueIdOf(*f) : -1;
        if (!f || id == tissue::kMaternalBody || id == tissue::kMaternalFat ||
            id == tissue::kMaternalSkin || id > tissue::kUterineWall)
            continue;
        const float band = float(f->voxelSize()[0]);
        for (auto v = f->cbeginValueOn(); v; ++v)
            if (v.isVoxelValue() && std::abs(*v) <= band)
                z = std::min(z, f->indexToWorld(v.getCoord())[2]);
    }
    return z;
}

/// The posture of the model @a model (femo insert's or femo fat's model.vdb) and its checks.
void standAndCheck(const std::string& model, bool layered) {
    SCOPED_TRACE(model);
    openvdb::MetaMap meta;
    const openvdb::GridPtrVec grids = io::readVdb(model, &meta);
    const io::Landmarks lm = io::modelLandmarks(meta, model);
    fat::PostureOptions o;
    o.angleDeg = 20.0;
    o.modelName = model;
    if (const auto s = meta.getMetadata<openvdb::DoubleMetadata>("femo:skin_mm"))
        o.skinMm = s->value();
    fat::PostureResult r;
    try {
        r = fat::standingPosture(grids, lm, o);
    } catch (const Error& e) {
        FAIL() << "the posture failed: " << e.what();
    }
    const fat::PostureReport& rep = r.report;
    const body::InsertReport& turn = r.insertion.report;
    EXPECT_EQ(rep.layered, layered);
    EXPECT_TRUE(turn.converged) << turn.note;
    EXPECT_TRUE(turn.deformed);
    // The UFU turned by the angle about the femoral-head axis.
    EXPECT_NEAR(rep.ufuRotation.aboutAxisDeg, 20.0, 1e-3);
    EXPECT_LT(rep.ufuRotation.axisDeviationDeg, 1e-3);
    // The margin is kept (10 mm, to the half voxel of the contact's sampling) and the standing
    // envelope is closed and does not cut itself.
    EXPECT_GE(rep.leastWallMarginMm, 9.5);
    EXPECT_TRUE(rep.envelopeClosed);
    EXPECT_EQ(turn.deformedMesh.selfIntersections.pairs, 0u);
    // The fetus, inside the UFU, stays at least the margin from the skin. With the fat layer it
    // comes forward: the supine UFU lies the layer deeper than the margin, and standing it may
    // reach into the fat (posture.h); without it the supine wall already holds it at the
    // margin, and the turn keeps it there (the distance changes by about a millimetre).
    ASSERT_TRUE(rep.fetusToSkinMm);
    EXPECT_GE(rep.fetusToSkinMm->afterMm, rep.leastWallMarginMm - 0.5);
    if (layered) {
        EXPECT_LT(rep.fetusToSkinMm->afterMm, rep.fetusToSkinMm->beforeMm - 3.0);
    }
    // No element of the final lattice is inverted or crushed: the corotational forces of the
    // final node positions evaluate (they throw at det F <= 0.01 at a Gauss point).
    sim::CorotationalSolver solver(r.insertion.lattice);
    solver.setPositions(r.insertion.nodePositions);
    EXPECT_NO_THROW(solver.internalForces());
    // The fixed bottom face of the lattice lies at least the posture's clearance (30 mm)
    // below the turned UFU's lowest point less the margin and its safety.
    const double margin = o.insert.marginMm + o.insert.marginSafetyMm;
    EXPECT_LE(turn.trunkRegion.min()[2], lowestOuterSurfaceZ(r.insertion.ufuGrids) - margin -
                                             o.insert.bottomClearanceMm + 1e-6);
}

class PostureMatrix : public ::testing::TestWithParam<MatrixCase> {};

TEST_P(PostureMatrix, TurnsHoldsTheMarginAndCrushesNoElement) {
    const MatrixCase& c = GetParam();
    test::ScratchDir dir("posture-matrix");
    const std::string body = dir.file("body"), p = dir.file("p"), m = dir.file("m"),
                      ins = dir.file("i"), fat = dir.file("f");
    const auto femo = [](const std::string& args) {
        const test::RunResult r = test::runFemo("-q " + args);
        EXPECT_EQ(r.status, 0) << args << ": " << r.err;
        return r.status == 0;
    };
    ASSERT_TRUE(femo("body --voxel 4 --out " + body));
    ASSERT_TRUE(femo("phantom --ga " + std::to_string(c.gaWeeks) + " --seed " +
                     std::to_string(c.seed) + " --maternal-bladder " +
                     (c.bladder == "full" ? "full" : "empty") + " --no-truth --out " + p));
    ASSERT_TRUE(femo("mesh " + p + "/labels.nii.gz --voxel 2 --labels " +
                     (c.bladder == "none" ? "10-28" : "4,10-28") + " --out " + m));
    // The bladder reaches to or below the bottom of femo insert's default trunk region, so it
    // is inserted as pipelines/mri-30wg-bladder-full.json does (--trunk-below 90), lower where
    // it needs (--bottom-clearance 10); the posture is given nothing and starts from its own
    // default (60 mm).
    ASSERT_TRUE(femo("insert --body " + body + " --ufu " + m + "/surfaces.vdb --ufu-landmarks " +
                     p + "/landmarks.json" +
                     (c.bladder == "none" ? "" : " --trunk-below 90 --bottom-clearance 10") +
                     " --out " + ins));
    standAndCheck(ins + "/model.vdb", false);
    if (c.fat) {
        ASSERT_TRUE(femo("fat " + ins + " --preset average --lattice 10 --out " + fat));
        standAndCheck(fat + "/model.vdb", true);
    }
}

// Ages, seeds and bladders spread over the bench's set, each standing without and (fat) with
// the fat layer; the 30 WG empty bladder is the case whose lowest lattice element under the
// turned bladder was crushed (cell (9, 10, 0), det F 0.0074) before the trunk region was lowered
// to hold the turned UFU.
INSTANTIATE_TEST_SUITE_P(Posture, PostureMatrix,
                         ::testing::Values(MatrixCase{24, 2, "none", false},
                                           MatrixCase{28, 1, "full", true},
                                           MatrixCase{30, 0, "empty", true},
                                           MatrixCase{33, 2, "empty", false}),
                         caseName);

}  // namespace
