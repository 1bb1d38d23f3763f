// The one level-set validation (libfemo/core/level_set_check.h): each rejection, its message and
// subject, the optional requirements, and the predicate that agrees with it.
#include <gtest/gtest.h>
#include <openvdb/math/Maps.h>
#include <openvdb/openvdb.h>

#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"
#include "test_support.h"

using namespace femo;
using femo::test::invalidInput;

namespace {

openvdb::FloatGrid::Ptr checkedSphere() {
    openvdb::initialize();
    auto g = shape::levelSetOfShape(*shape::sphere(openvdb::Vec3d(0.0), 10.0), 1.0, 3.0f);
    g->setName("ball");
    return g;
}

/// That @a grid is refused with exactly @a reason, naming @a subject, and that isLevelSet()
/// agrees.
void expectRefused(const openvdb::FloatGrid& grid, const std::string& reason,
                   const LevelSetRequirements& requirements = {}) {
    const Subject subject = Subject::object("ball tissue");
    const InvalidInput e = invalidInput([&] { requireLevelSet(grid, subject, requirements); });
    EXPECT_EQ(e.subject(), subject);
    EXPECT_EQ(e.reason(), reason);
    EXPECT_EQ(std::string(e.what()), "ball tissue: " + reason);
    EXPECT_FALSE(isLevelSet(grid, requirements));
}

}  // namespace

TEST(LevelSetCheck, AcceptsANarrowBandLevelSet) {
    const auto g = checkedSphere();
    EXPECT_NO_THROW(requireLevelSet(*g, Subject::none(), {.nonEmpty = true, .linear = true}));
    EXPECT_TRUE(isLevelSet(*g, {.nonEmpty = true, .linear = true}));
    // A rotation keeps the voxels isotropic.
    auto turned = g->deepCopy();
    auto xf = openvdb::math::Transform::createLinearTransform(1.0);
    xf->preRotate(0.5, openvdb::math::Z_AXIS);
    turned->setTransform(xf);
    EXPECT_TRUE(isLevelSet(*turned));
}

TEST(LevelSetCheck, RefusesAnotherGridClass) {
    auto fog = checkedSphere();
    fog->setGridClass(openvdb::GRID_FOG_VOLUME);
    expectRefused(*fog, "grid 'ball' is not a level set (class fog volume)");
}

TEST(LevelSetCheck, RefusesANonPositiveBackground) {
    auto inverted = checkedSphere();
    inverted->tree().root().setBackground(-3.0f, true);
    expectRefused(*inverted,
                  "level set 'ball' has a non-positive background (not negative-inside)");
}

TEST(LevelSetCheck, RefusesStretchedOrShearedVoxels) {
    auto stretched = checkedSphere();
    stretched->setTransform(openvdb::math::Transform::createLinearTransform(
        openvdb::Mat4d(1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 2., 0., 0., 0., 0., 1.)));
    const std::string reason =
        "level set 'ball' has non-isotropic voxels (axes of unequal lengths or not orthogonal)";
    expectRefused(*stretched, reason);
    // Equal voxel lengths, axes not orthogonal: comparing the three lengths would pass it.
    auto sheared = checkedSphere();
    sheared->setTransform(openvdb::math::Transform::createLinearTransform(
        openvdb::Mat4d(1., 0., 0., 0., 0.6, 0.8, 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.)));
    EXPECT_NEAR(sheared->voxelSize()[0], sheared->voxelSize()[1], 1e-12);
    EXPECT_NEAR(sheared->voxelSize()[0], sheared->voxelSize()[2], 1e-12);
    expectRefused(*sheared, reason);
}

TEST(LevelSetCheck, RefusesAnEmptyGridWhenAsked) {
    auto empty = checkedSphere();
    empty->clear();
    EXPECT_TRUE(isLevelSet(*empty));
    expectRefused(*empty, "level set 'ball' has no active voxels", {.nonEmpty = true});
}

TEST(LevelSetCheck, RefusesANonLinearTransformWhenAsked) {
    auto frustum = checkedSphere();
    const openvdb::BBoxd box(openvdb::Vec3d(0.0), openvdb::Vec3d(10.0));
    frustum->setTransform(openvdb::math::Transform::createFrustumTransform(box, 1.0, 1.0, 1.0));
    ASSERT_FALSE(frustum->transform().isLinear());
    expectRefused(*frustum, "level set 'ball' has a non-linear transform", {.linear = true});
}
