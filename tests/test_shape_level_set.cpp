// Level-set operations of libfemo/shape/level_set.h against analytic distances: a rigid motion
// of a level set.
#include <gtest/gtest.h>
#include <openvdb/openvdb.h>

#include <algorithm>
#include <cmath>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"

using namespace femo;
using openvdb::Vec3d;

namespace {

/// x' = R x + t as OpenVDB's row-vector matrix.
openvdb::Mat4d rigid(const openvdb::Mat3d& r, const Vec3d& t) {
    openvdb::Mat4d m = openvdb::Mat4d::identity();
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) m(i, j) = r(j, i);
    m.setTranslation(t);
    return m;
}

}  // namespace

TEST(RigidlyMovedLevelSet, IsTheDistanceToTheMovedShape) {
    openvdb::initialize();
    // An ellipsoid off the origin, turned 30 degrees about an oblique axis and shifted: a wrong
    // rotation's direction or order (row against column vectors) moves it by centimetres.
    const Vec3d centre(12.0, -5.0, 3.0), semi(14.0, 9.0, 6.0);
    const double h = 0.5;
    const auto rest = shape::levelSetOfShape(
        *shape::ellipsoid(centre, openvdb::Mat3d::identity(), semi), h, 3.0f);
    rest->setName("ellipsoid");
    const openvdb::Mat3d r = openvdb::math::rotation<openvdb::Mat3d>(
        Vec3d(1.0, 2.0, 2.0).unitSafe(), 30.0 * M_PI / 180.0);
    const Vec3d t(4.5, -7.25, 10.0);
    const auto moved = shape::rigidlyMovedLevelSet(*rest, rigid(r, t));
    const auto truth = shape::ellipsoid(r * centre + t, r, semi);

    EXPECT_EQ(moved->getName(), "ellipsoid");
    EXPECT_EQ(moved->getGridClass(), openvdb::GRID_LEVEL_SET);
    double worst = 0.0;
    std::size_t band = 0;
    for (auto v = moved->cbeginValueOn(); v; ++v) {
        if (std::abs(*v) >= 1.0) continue;  // within two voxels of the surface
        ++band;
        const double d = truth->distance(moved->indexToWorld(v.getCoord()));
        worst = std::max(worst, std::abs(double(*v) - d));
    }
    EXPECT_GT(band, 10000u);
    EXPECT_LT(worst, 0.1 * h);  // trilinear resampling of a smooth distance
    // The interior signed by the flood fill: the volume is the ellipsoid's, 4/3 pi abc.
    const double exact = 4.0 / 3.0 * M_PI * semi[0] * semi[1] * semi[2];
    EXPECT_NEAR(levelSetVolume(*moved), exact, 0.005 * exact);
}

TEST(RigidlyMovedLevelSet, RefusesAMotionThatIsNotRigid) {
    openvdb::initialize();
    const auto ball = shape::levelSetOfShape(*shape::sphere(Vec3d(0.0), 5.0), 1.0, 3.0f);
    openvdb::Mat4d scaled = openvdb::Mat4d::identity();
    scaled(0, 0) = 1.1;
    EXPECT_THROW(shape::rigidlyMovedLevelSet(*ball, scaled), InvalidInput);
    openvdb::Mat4d mirror = openvdb::Mat4d::identity();
    mirror(2, 2) = -1.0;
    EXPECT_THROW(shape::rigidlyMovedLevelSet(*ball, mirror), InvalidInput);
}
