// The parametric body's girth fit for a non-default set of measures (its own executable to
// keep each test binary under a minute).
#include <gtest/gtest.h>

#include "libfemo/body/body_mesh.h"
#include "libfemo/body/parametric_body.h"
#include "libfemo/core/mesh.h"

using namespace femo;

TEST(ParametricBody, NonDefaultGirthsAreMet) {
    body::BodyOptions o;
    o.voxelMm = 4.0;
    o.chestGirthMm = 1000.0;
    o.hipGirthMm = 1100.0;
    o.waistGirthMm = 860.0;
    o.thighGirthMm = 650.0;
    const auto b = body::buildParametricBody(o);
    const MeshReport r = analyzeMesh(b.mesh);
    ASSERT_TRUE(r.closed);
    EXPECT_EQ(r.genus(), 0);
    const auto m = body::measureBody(b.mesh, r);
    EXPECT_NEAR(m["girths"]["chest_mm"].get<double>(), 1000.0, 20.0);
    EXPECT_NEAR(m["girths"]["waist_mm"].get<double>(), 860.0, 17.2);
    EXPECT_NEAR(m["girths"]["hip_mm"].get<double>(), 1100.0, 22.0);
    EXPECT_NEAR(m["girths"]["thigh_left_mm"].get<double>(), 650.0, 13.0);
    EXPECT_GT(b.axillaHeightMm, 0.74 * o.heightMm);
}
