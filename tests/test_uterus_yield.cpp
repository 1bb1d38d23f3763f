// The yielding uterus (libfemo/fetus/uterus_yield.h) on analytic uteri: spheres whose volumes,
// draw-in and wall thickness are known in closed form.
#include <gtest/gtest.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <cmath>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/fetus/uterus_yield.h"

namespace {

using femo::fetus::UterusYieldInputs;
using femo::fetus::UterusYieldOptions;
using femo::fetus::yieldUterus;
using openvdb::Vec3f;

openvdb::FloatGrid::Ptr sphere(float radius, const Vec3f& centre, float voxel, float halfWidth) {
    return openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(radius, centre, voxel,
                                                                    halfWidth);
}

/// Volume of the union of two balls (radii r1, r2, centres d apart), mm^3: their volumes less
/// the lens they share (the sum of two spherical caps).
double unionVolume(double r1, double r2, double d) {
    const auto ball = [](double r) { return 4.0 / 3.0 * M_PI * r * r * r; };
    if (d >= r1 + r2) return ball(r1) + ball(r2);
    if (d <= std::abs(r1 - r2)) return ball(std::max(r1, r2));
    const double lens = M_PI * std::pow(r1 + r2 - d, 2) *
                        (d * d + 2.0 * d * (r1 + r2) - 3.0 * std::pow(r1 - r2, 2)) / (12.0 * d);
    return ball(r1) + ball(r2) - lens;
}

/// A spherical uterus: cavity radius 40 mm, wall 7 mm, UFU voxels of 0.5 mm; the fetus a ball of
/// radius 20 mm at x = @a fetusX on 1 mm voxels with a deep band.
struct SphericalUterus {
    openvdb::FloatGrid::Ptr wall = sphere(47.f, Vec3f(0.f), 0.5f, 3.f);
    openvdb::FloatGrid::Ptr cavity = sphere(40.f, Vec3f(0.f), 0.5f, 3.f);
    openvdb::FloatGrid::Ptr fetus;
    explicit SphericalUterus(float fetusX)
        : fetus(sphere(20.f, Vec3f(fetusX, 0.f, 0.f), 1.f, 22.f)) {}
    UterusYieldInputs inputs(const openvdb::FloatGrid* placenta = nullptr) const {
        UterusYieldInputs in;
        in.wall = wall.get();
        in.cavity = cavity.get();
        in.fetusWide = fetus.get();
        in.placenta = placenta;
        return in;
    }
};

double valueAt(const openvdb::FloatGrid& g, double x, double y, double z) {
    const openvdb::Vec3d ijk = g.transform().worldToIndex(openvdb::Vec3d(x, y, z));
    return double(g.tree().getValue(openvdb::Coord::round(ijk)));
}

}  // namespace

TEST(UterusYield, AFetusThatFitsLeavesTheUterusAsItIs) {
    const SphericalUterus u(0.f);  // 20 mm ball at the centre of a 40 mm cavity
    const auto y = yieldUterus(u.inputs());
    EXPECT_FALSE(y.report.deformed);
    EXPECT_TRUE(y.report.fitted);
    // 20 mm, from a cavity widened by fast sweeping on 2 mm voxels (first order: within 3 mm).
    EXPECT_NEAR(y.report.leastClearanceMm, 20.0, 3.0);
    EXPECT_DOUBLE_EQ(femo::levelSetVolume(*y.cavity), femo::levelSetVolume(*u.cavity));
}

TEST(UterusYield, TheCavityTakesTheFetusInAndDrawsInByTheVolumeItAdds) {
    // The fetus reaches 5 mm out of the cavity. With no blend the new cavity is the union of the
    // cavity drawn in by a and the fetus grown by c: a has a closed form through the lens of two
    // balls.
    const SphericalUterus u(25.f);
    UterusYieldOptions o;
    o.blendMm = 0.0;
    const auto y = yieldUterus(u.inputs(), o);
    ASSERT_TRUE(y.report.deformed);
    const double c = o.clearanceMm + o.safetyMm, v0 = 4.0 / 3.0 * M_PI * std::pow(40.0, 3);
    double lo = 0.0, hi = 10.0;
    for (int i = 0; i < 60; ++i) {
        const double a = 0.5 * (lo + hi);
        (unionVolume(40.0 - a, 20.0 + c, 25.0) > v0 ? lo : hi) = a;
    }
    EXPECT_NEAR(y.report.drawInMm, 0.5 * (lo + hi), 0.1);
    EXPECT_GT(y.report.drawInMm, 0.15);  // the fetus adds 4.5 ml to a 268 ml cavity
    // The fetus has its clearance, the volume is kept, the wall keeps its thickness.
    EXPECT_TRUE(y.report.fitted);
    EXPECT_GE(y.report.leastClearanceMm, o.clearanceMm - 0.25);
    EXPECT_NEAR(y.report.cavityVolumeChangePercent, 0.0, 1.0);
    EXPECT_NEAR(y.report.wallThicknessRestMm, 7.0, 0.3);
    EXPECT_LE(y.report.wallThicknessChangeMedianPercent, 10.0);
    // Where the fetus lifts it, the wall keeps its thickness beyond the fetus: the uterus's
    // outer surface at +x is past 45 + c + 7 mm.
    EXPECT_LT(valueAt(*y.wall, 45.0 + c + 7.0 - 0.5, 0.0, 0.0), 0.0);
    EXPECT_LT(valueAt(*y.cavity, 45.0 + c - 0.3, 0.0, 0.0), 0.0);
    // On the far side the cavity and the uterus drew in by a together: the wall is 7 mm there.
    const double a = y.report.drawInMm;
    EXPECT_NEAR(valueAt(*y.cavity, -(40.0 - a), 0.0, 0.0), 0.0, 0.3);
    EXPECT_NEAR(valueAt(*y.wall, -(47.0 - a), 0.0, 0.0), 0.0, 0.4);
}

TEST(UterusYield, AWallOfUnevenThicknessKeepsItsLocalThickness) {
    // The uterus's outer sphere is off centre by 2 mm: the wall is 5 mm thick at +x, 9 mm at -x
    // and 7 mm at +-y. The fetus lifts the wall at +y; elsewhere the cavity and the uterus draw
    // in together, each side keeping its own thickness (not the median's).
    SphericalUterus u(0.f);
    u.wall = sphere(47.f, Vec3f(-2.f, 0.f, 0.f), 0.5f, 3.f);
    u.fetus = sphere(20.f, Vec3f(0.f, 25.f, 0.f), 1.f, 22.f);
    const auto y = yieldUterus(u.inputs());
    ASSERT_TRUE(y.report.deformed);
    const double a = y.report.drawInMm, c = 1.0 + 0.6;
    EXPECT_NEAR(valueAt(*y.cavity, 40.0 - a, 0.0, 0.0), 0.0, 0.3);
    EXPECT_NEAR(valueAt(*y.wall, 45.0 - a, 0.0, 0.0), 0.0, 0.3);       // 5 mm at +x
    EXPECT_NEAR(valueAt(*y.wall, -(49.0 - a), 0.0, 0.0), 0.0, 0.3);    // 9 mm at -x
    EXPECT_LT(valueAt(*y.wall, 0.0, 45.0 + c + 7.0 - 0.5, 0.0), 0.0);  // 7 mm over the fetus
    EXPECT_GT(valueAt(*y.wall, 0.0, 45.0 + c + 7.0 + 1.0, 0.0), 0.0);
    EXPECT_LE(y.report.wallThicknessChangeMedianPercent, 5.0);
}

TEST(UterusYield, APlacentaAwayFromTheFetusMovesInWithTheCavityAndKeepsItsVolume) {
    // A placenta on the cavity at -x (a cap of the shell between radii 40 and 47: the part of a
    // ball at -x inside the uterus and outside the cavity); the fetus pokes out at +x.
    const SphericalUterus u(25.f);
    auto placenta = sphere(25.f, Vec3f(-45.f, 0.f, 0.f), 0.5f, 3.f);
    openvdb::tools::csgIntersection(*placenta, *u.wall->deepCopy());
    openvdb::tools::csgDifference(*placenta, *u.cavity->deepCopy());
    const double before = femo::levelSetVolume(*placenta);
    ASSERT_GT(before, 5000.0);
    const auto y = yieldUterus(u.inputs(placenta.get()));
    ASSERT_TRUE(y.placenta);
    EXPECT_NEAR(y.report.placentaVolumeChangePercent, 0.0, 2.0);
    EXPECT_NEAR(femo::levelSetVolume(*y.placenta), before, 0.02 * before);
    EXPECT_GE(y.report.placentaAttachedPercent, 95.0);
    // It moved in with the cavity: its inner face is at 40 - a.
    const double a = y.report.drawInMm;
    EXPECT_LT(valueAt(*y.placenta, -(40.0 - a) - 1.0, 0.0, 0.0), 0.0);
    EXPECT_GT(valueAt(*y.placenta, -(40.0 - a) + 1.0, 0.0, 0.0), 0.0);
}

TEST(UterusYield, AFetusTooLargeForTheCavityIsRefusedWithItsReason) {
    const SphericalUterus u(25.f);
    UterusYieldOptions o;
    o.maxDrawInMm = 0.2;  // the fetus needs about 1 mm
    try {
        yieldUterus(u.inputs(), o);
        FAIL() << "expected InvalidInput";
    } catch (const femo::InvalidInput& e) {
        EXPECT_NE(std::string(e.what()).find("cannot yield"), std::string::npos) << e.what();
    }
    UterusYieldInputs none = u.inputs();
    none.wall = nullptr;
    EXPECT_THROW(yieldUterus(none), femo::InvalidInput);
    o = {};
    o.leastThicknessFraction = 1.5;
    EXPECT_THROW(yieldUterus(u.inputs(), o), femo::InvalidInput);
}
