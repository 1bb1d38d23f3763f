// 3-D views ray-traced from level sets (io/render): the picture shows what is where, in the
// display convention, with translucency, the cut and a scale bar.
#include <gtest/gtest.h>
#include <openvdb/tools/LevelSetSphere.h>

#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/render.h"

namespace {

using femo::io::Picture;

openvdb::FloatGrid::Ptr sphere(double radius, const openvdb::Vec3f& centre, int tissue) {
    auto g = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(float(radius), centre, 1.0f);
    femo::stampTissueMetadata(*g, tissue, 0);
    g->setName(femo::TissueTable::builtin().nameOf(tissue));
    return g;
}

std::array<int, 3> pixel(const Picture& p, int x, int y) {
    const auto* c = &p.rgb[3 * (std::size_t(y) * p.width + x)];
    return {c[0], c[1], c[2]};
}

/// The picture column of world x (front view) or of world y (left view) at the picture's scale.
int column(const Picture& p, double along, double minAlong) {
    return int((along - minAlong) / p.pixelMm);
}

}  // namespace

TEST(Render, FrontViewShowsTheFetusThroughTheTranslucentBody) {
    const auto& table = femo::TissueTable::builtin();
    // A body sphere of 100 mm, a fetus sphere of 30 mm on its patient-left side (+x).
    openvdb::GridPtrVec grids{sphere(100, {0, 0, 0}, femo::tissue::kMaternalBody),
                              sphere(30, {50, 0, 0}, femo::tissue::kFetalBody)};
    femo::io::RenderOptions o;
    o.heightPx = 200;
    o.scaleBar = false;
    const Picture p = femo::io::renderModel(grids, table, o);
    ASSERT_EQ(p.height, 200);
    // 206 mm (the sphere and its 3-voxel band) and 3 % borders on each side.
    EXPECT_NEAR(p.pixelMm, 206.0 * 1.06 / 200, 0.02);
    EXPECT_NEAR(p.width, p.height, 1);
    // Corners are background (white); the body's centre is a light tint of its colour.
    EXPECT_EQ(pixel(p, 0, 0), (std::array<int, 3>{255, 255, 255}));
    const auto body = pixel(p, p.width / 2, p.height / 2);
    EXPECT_LT(body[0] + body[1] + body[2], 3 * 255);
    EXPECT_GT(body[0] + body[1] + body[2], 2 * 255);  // 20 % opaque: mostly background
    // The fetus shows on the picture's right (patient left, +x), strongly coloured.
    const double minX = -103.0 * 1.06;
    const auto fetus = pixel(p, column(p, 50.0, minX), p.height / 2);
    const auto mirror = pixel(p, column(p, -50.0, minX), p.height / 2);
    const auto c = table.byId(femo::tissue::kFetalBody)->color;
    const int fetusSum = fetus[0] + fetus[1] + fetus[2];
    EXPECT_LT(fetusSum, body[0] + body[1] + body[2] - 60);
    // The other side: the body alone, as a body-only picture has it.
    const Picture bodyOnly = femo::io::renderModel({grids[0]}, table, o);
    EXPECT_EQ(mirror, pixel(bodyOnly, column(bodyOnly, -50.0, minX), p.height / 2));
    // Opaque and head-on: 80 % the fetus's colour (shade 0.35 + 0.65 cos, cos = 0.92 for the
    // light), 20 % the body's tint over it, nothing of the background.
    for (int q = 0; q < 3; ++q) EXPECT_NEAR(fetus[q], 0.8 * 0.947 * c[q], 0.2 * 255 + 5) << q;
    // From the left (+x) the fetus is in front, centred; a sagittal cut removes the body there.
    o.view = femo::io::RenderView::Left;
    const Picture side = femo::io::renderModel(grids, table, o);
    const auto centre = pixel(side, side.width / 2, side.height / 2);
    EXPECT_LT(centre[0] + centre[1] + centre[2], body[0] + body[1] + body[2] - 60);
    o.cut = femo::io::RenderCut::Sagittal;
    o.view = femo::io::RenderView::Front;
    const Picture cut = femo::io::renderModel(grids, table, o);
    // The cut plane x = 50 (the fetus centre): the body beyond it (patient left) is gone.
    EXPECT_EQ(pixel(cut, column(cut, 90.0, minX), cut.height / 2),
              (std::array<int, 3>{255, 255, 255}));
    EXPECT_EQ(pixel(cut, column(cut, -50.0, minX), cut.height / 2), mirror);
}

TEST(Render, ScaleBarHasTheLengthItSays) {
    Picture p;
    p.width = 400;
    p.height = 300;
    p.pixelMm = 1.0;
    p.rgb.assign(std::size_t(p.width) * p.height * 3, 255);
    femo::io::drawScaleBar(p);
    // 100 mm at 1 mm a pixel (the largest round length within a quarter of the width).
    int dark = 0, first = -1, last = -1;
    const int y = p.height - 14 - 6;  // the bar's first row (glyph pixel 1)
    for (int x = 0; x < p.width; ++x)
        if (pixel(p, x, y)[0] == 0) {
            ++dark;
            if (first < 0) first = x;
            last = x;
        }
    EXPECT_EQ(last - first + 1, 100);
    EXPECT_EQ(dark, 100);
}

TEST(Render, BadOptionsAndEmptyModelsAreRefused) {
    const auto& table = femo::TissueTable::builtin();
    EXPECT_THROW(femo::io::parseRenderView("top"), femo::InvalidInput);
    EXPECT_THROW(femo::io::parseRenderCut("oblique"), femo::InvalidInput);
    EXPECT_THROW(femo::io::renderModel({}, table), femo::InvalidInput);
    femo::io::RenderOptions o;
    o.heightPx = 4;
    openvdb::GridPtrVec grids{sphere(10, {0, 0, 0}, femo::tissue::kFetalBody)};
    EXPECT_THROW(femo::io::renderModel(grids, table, o), femo::InvalidInput);
    EXPECT_THROW(femo::io::renderView(grids, table, "coronal"), femo::InvalidInput);  // no labels
}
