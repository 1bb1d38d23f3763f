#include "render.h"

#include <openvdb/math/Ray.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/RayIntersector.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "libfemo/io/slice.h"

namespace femo::io {

RenderView parseRenderView(const std::string& name) {
    if (name == "front") return RenderView::Front;
    if (name == "back") return RenderView::Back;
    if (name == "left" || name == "side") return RenderView::Left;
    if (name == "right") return RenderView::Right;
    throw InvalidInput(Subject::parameter("view"),
                       "must be front, back, left, right or side, not '" + name + "'");
}

RenderCut parseRenderCut(const std::string& name) {
    if (name == "none" || name.empty()) return RenderCut::None;
    if (name == "sagittal") return RenderCut::Sagittal;
    if (name == "coronal") return RenderCut::Coronal;
    throw InvalidInput(Subject::parameter("cut"),
                       "must be none, sagittal or coronal, not '" + name + "'");
}

namespace {

using Vec3d = openvdb::Vec3d;
using RayT = openvdb::math::Ray<double>;
using Intersector = openvdb::tools::LevelSetRayIntersector<openvdb::FloatGrid>;

/// One drawn surface.
struct Surface {
    openvdb::FloatGrid::ConstPtr grid;
    std::array<double, 3> colour;
    double alpha;
    bool maternal;  ///< cut away by a cut
};

/// Opacity of a maternal tissue's section by a cut (it reads as a cut face, not a surface).
constexpr double kSectionAlpha = 0.7;

/// How a tissue is drawn: its opacity, 0 = not drawn.
double opacityOf(int id, const RenderOptions& o) {
    const int base = id >= tissue::kFetalBody + tissue::kSecondFetusOffset
                         ? id - tissue::kSecondFetusOffset
                         : id;
    switch (base) {
        case tissue::kMaternalBody:
        case tissue::kMaternalFat:
        case tissue::kMaternalSkin:
            return o.maternalAlpha;
        case tissue::kMaternalBladder:
            return 0.6;
        case tissue::kUterineWall:
            return o.uterusAlpha;
        case tissue::kPlacenta:
            return 0.6;  // an anterior placenta would hide the fetus
        case tissue::kUmbilicalCord:
        case tissue::kFetalBody:
            return 1.0;
        case tissue::kEndometrium:
        case tissue::kTrophoblast:
        case tissue::kYolkSac:
        case tissue::kGestationalSac:
            return 0.5;
        default:
            return 0.0;  // amniotic fluid, fetal organs (inside the fetal body)
    }
}

/// The view's axes: the direction the camera looks along, the picture's right and up.
void viewAxes(RenderView v, Vec3d& look, Vec3d& right, Vec3d& up) {
    up = Vec3d(0, 0, 1);  // LPS: +z superior
    switch (v) {
        case RenderView::Front:  // from anterior (-y), looking posteriorly
            look = Vec3d(0, 1, 0);
            right = Vec3d(1, 0, 0);  // the patient's left on the right
            break;
        case RenderView::Back:
            look = Vec3d(0, -1, 0);
            right = Vec3d(-1, 0, 0);
            break;
        case RenderView::Left:  // from the patient's left (+x), anterior on the left
            look = Vec3d(-1, 0, 0);
            right = Vec3d(0, 1, 0);
            break;
        case RenderView::Right:
            look = Vec3d(1, 0, 0);
            right = Vec3d(0, -1, 0);
            break;
    }
}

/// 5 x 7 glyphs of the scale bar's label (bit 4 is the left column).
const std::array<std::uint8_t, 7>* glyph(char c) {
    static const std::array<std::array<std::uint8_t, 7>, 12> g{{
        {0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E},  // 0
        {0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E},  // 1
        {0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F},  // 2
        {0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E},  // 3
        {0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02},  // 4
        {0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E},  // 5
        {0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E},  // 6
        {0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08},  // 7
        {0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E},  // 8
        {0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C},  // 9
        {0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11},  // m
        {0, 0, 0, 0, 0, 0, 0},                       // space
    }};
    if (c >= '0' && c <= '9') return &g[std::size_t(c - '0')];
    if (c == 'm') return &g[10];
    return &g[11];
}

void fill(Picture& p, int x0, int y0, int w, int h, std::uint8_t v) {
    for (int y = std::max(0, y0); y < std::min(p.height, y0 + h); ++y)
        for (int x = std::max(0, x0); x < std::min(p.width, x0 + w); ++x)
            for (int c = 0; c < 3; ++c) p.rgb[3 * (std::size_t(y) * p.width + x) + c] = v;
}

}  // namespace

void drawScaleBar(Picture& p) {
    if (p.width < 20 || p.height < 20 || !(p.pixelMm > 0.0)) return;
    double mm = 10.0;
    for (double c : {10.0, 20.0, 50.0, 100.0, 200.0, 500.0})
        if (c / p.pixelMm <= 0.25 * p.width) mm = c;
    const int len = int(std::lround(mm / p.pixelMm));
    const int s = std::max(1, p.height / 300);  // glyph pixel
    const int thick = 2 * s, x0 = 4 * s + 2, y0 = p.height - 14 * s - 6;
    // Ink that shows on the corner's background (black on light, white on dark), with a halo.
    double sum = 0.0;
    int n = 0;
    for (int y = std::max(0, y0 - 4 * s); y < p.height; ++y)
        for (int x = 0; x < std::min(p.width, x0 + len + 4 * s); ++x, ++n)
            for (int c = 0; c < 3; ++c) sum += p.rgb[3 * (std::size_t(y) * p.width + x) + c];
    const std::uint8_t ink = n > 0 && sum / (3.0 * n) < 128.0 ? 255 : 0, halo = 255 - ink;
    fill(p, x0 - s, y0 - s, len + 2 * s, thick + 2 * s, halo);
    fill(p, x0, y0, len, thick, ink);
    fill(p, x0, y0 - 3 * s, 2 * s, thick + 4 * s, ink);  // end ticks, inside the bar's length
    fill(p, x0 + len - 2 * s, y0 - 3 * s, 2 * s, thick + 4 * s, ink);
    const std::string label = std::to_string(int(mm)) + " mm";
    int x = x0;
    const int ty = y0 + thick + 3 * s;
    for (char c : label) {
        const auto& gl = *glyph(c);
        for (int r = 0; r < 7; ++r)
            for (int q = 0; q < 5; ++q)
                if (gl[std::size_t(r)] & (0x10 >> q)) fill(p, x + q * s, ty + r * s, s, s, ink);
        x += 6 * s;
    }
}

Picture renderModel(const openvdb::GridPtrVec& grids, const TissueTable& tissues,
                    const RenderOptions& o, openvdb::util::NullInterrupter* interrupter) {
    if (o.heightPx < 32 || o.heightPx > 8192)
        throw InvalidInput(Subject::parameter("heightPx"),
                           "the picture height must be 32-8192 pixels");
    if (!(o.maternalAlpha >= 0.0 && o.maternalAlpha <= 1.0) ||
        !(o.uterusAlpha >= 0.0 && o.uterusAlpha <= 1.0))
        throw InvalidInput(Subject::parameter("maternalAlpha"), "opacities must be in [0, 1]");
    std::vector<Surface> surfaces;
    openvdb::BBoxd box;
    std::optional<Vec3d> fetusCentre;
    for (const auto& g : grids) {
        const auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        if (!f || !isLevelSet(*f)) continue;
        const int id = tissueIdOf(*f);
        const double alpha = opacityOf(id, o);
        if (alpha <= 0.0 || f->activeVoxelCount() == 0) continue;
        const Tissue* t = tissues.byId(id);
        const auto c = t ? t->color : std::array<std::uint8_t, 3>{180, 180, 180};
        surfaces.push_back({f,
                            {c[0] / 255.0, c[1] / 255.0, c[2] / 255.0},
                            alpha,
                            id >= tissue::kMaternalBody && id <= tissue::kMaternalBladder});
        const openvdb::BBoxd b = f->transform().indexToWorld(f->evalActiveVoxelBoundingBox());
        box.expand(b);
        if (id == tissue::kFetalBody && !fetusCentre) fetusCentre = b.getCenter();
    }
    if (surfaces.empty())
        throw InvalidInput(Subject::parameter("grids"),
                           "no level set with a drawable tissue (body, uterus, fetus)");

    Vec3d look, right, up;
    viewAxes(o.view, look, right, up);
    // The picture plane covers the box's projection, with a 3 % border.
    const Vec3d corners[2] = {box.min(), box.max()};
    double rMin = 1e300, rMax = -1e300, uMin = 1e300, uMax = -1e300, lMin = 1e300;
    for (int i = 0; i < 8; ++i) {
        const Vec3d c(corners[i & 1].x(), corners[(i >> 1) & 1].y(), corners[(i >> 2) & 1].z());
        rMin = std::min(rMin, c.dot(right));
        rMax = std::max(rMax, c.dot(right));
        uMin = std::min(uMin, c.dot(up));
        uMax = std::max(uMax, c.dot(up));
        lMin = std::min(lMin, c.dot(look));
    }
    const double border = 0.03 * std::max(rMax - rMin, uMax - uMin);
    rMin -= border;
    rMax += border;
    uMin -= border;
    uMax += border;
    Picture pic;
    pic.height = o.heightPx;
    pic.pixelMm = (uMax - uMin) / pic.height;
    pic.width = std::max(16, int(std::ceil((rMax - rMin) / pic.pixelMm)));
    pic.rgb.assign(std::size_t(pic.width) * pic.height * 3, 255);

    // The cut: maternal surfaces on the viewer's side of the plane through the fetus go.
    Vec3d cutNormal(0.0);
    const Vec3d cutPoint = fetusCentre ? *fetusCentre : box.getCenter();
    if (o.cut == RenderCut::Sagittal) cutNormal = Vec3d(1, 0, 0);
    if (o.cut == RenderCut::Coronal) cutNormal = Vec3d(0, 1, 0);
    if (cutNormal.dot(look) > 0.0) cutNormal = -cutNormal;  // toward the camera
    const bool cutting = o.cut != RenderCut::None;
    const Vec3d light = (-look + 0.35 * up - 0.25 * right).unit();

    std::vector<Intersector> prototypes;
    for (const auto& s : surfaces) prototypes.emplace_back(*s.grid);
    SerialInterrupter serial(interrupter);
    tbb::parallel_for(
        tbb::blocked_range<int>(0, pic.height, 8), [&](const tbb::blocked_range<int>& rows) {
            std::vector<Intersector> inter(prototypes);  // an intersector holds per-ray state
            std::vector<openvdb::FloatGrid::ConstAccessor> acc;
            for (const auto& s : surfaces) acc.push_back(s.grid->getConstAccessor());
            struct Hit {
                double t;
                std::size_t surface;
                Vec3d normal;
                bool section = false;
            };
            std::vector<Hit> hits;
            for (int y = rows.begin(); y < rows.end(); ++y) {
                if (serial.wasInterrupted(int(100.0 * y / pic.height))) return;
                for (int x = 0; x < pic.width; ++x) {
                    const double r = rMin + (x + 0.5) * pic.pixelMm,
                                 u = uMax - (y + 0.5) * pic.pixelMm;
                    const Vec3d eye = r * right + u * up + (lMin - 10.0) * look;
                    hits.clear();
                    for (std::size_t k = 0; k < surfaces.size(); ++k) {
                        double t0 = 0.0;
                        if (cutting && surfaces[k].maternal) {
                            // The ray enters the kept half at the plane (or is parallel to it).
                            const double dn = look.dot(cutNormal);
                            const double side = (eye - cutPoint).dot(cutNormal);
                            if (std::abs(dn) < 1e-12) {
                                if (side > 0.0) continue;
                            } else if (side > 0.0) {
                                t0 = -side / dn;
                                const Vec3d p = eye + t0 * look;
                                const Vec3d ip = surfaces[k].grid->transform().worldToIndex(p);
                                const float phi = openvdb::tools::BoxSampler::sample(acc[k], ip);
                                if (phi < 0.0f) {  // the cut face, drawn as a section
                                    hits.push_back({t0, k, cutNormal, true});
                                    continue;
                                }
                            }
                        }
                        const RayT ray(eye, look, t0);
                        Vec3d w, n;
                        double t = 0.0;
                        if (inter[k].intersectsWS(ray, w, n, t))
                            hits.push_back({t, k, n.unitSafe(), false});
                    }
                    std::sort(hits.begin(), hits.end(),
                              [](const Hit& a, const Hit& b) { return a.t < b.t; });
                    std::array<double, 3> c{0, 0, 0};
                    double transmit = 1.0;
                    for (const Hit& h : hits) {
                        const Surface& s = surfaces[h.surface];
                        const double lambert = std::abs(h.normal.dot(light));
                        const double shade = 0.35 + 0.65 * lambert;
                        const double alpha = h.section ? std::max(s.alpha, kSectionAlpha) : s.alpha;
                        const double a = transmit * alpha;
                        for (int q = 0; q < 3; ++q) c[q] += a * shade * s.colour[q];
                        transmit *= 1.0 - alpha;
                        if (transmit < 1e-3) break;
                    }
                    auto* px = &pic.rgb[3 * (std::size_t(y) * pic.width + x)];
                    for (int q = 0; q < 3; ++q)
                        px[q] = std::uint8_t(std::clamp(255.0 * (c[q] + transmit), 0.0, 255.0));
                }
            }
        });
    checkInterrupt(interrupter);
    if (o.scaleBar) drawScaleBar(pic);
    return pic;
}

Picture renderView(const openvdb::GridPtrVec& grids, const TissueTable& tissues,
                   const std::string& view, const RenderOptions& options,
                   openvdb::util::NullInterrupter* interrupter) {
    if (view != "coronal" && view != "sagittal" && view != "axial") {
        RenderOptions o = options;
        o.view = parseRenderView(view);
        return renderModel(grids, tissues, o, interrupter);
    }
    openvdb::Int32Grid::Ptr labels;
    std::optional<Vec3d> centre;
    for (const auto& g : grids) {
        if (auto l = openvdb::gridPtrCast<openvdb::Int32Grid>(g); l && g->getName() == "labels")
            labels = l;
        if (tissueIdOf(*g) == tissue::kFetalBody && !centre)
            centre = g->transform().indexToWorld(g->evalActiveVoxelBoundingBox()).getCenter();
    }
    if (!labels)
        throw InvalidInput(Subject::parameter("view"),
                           "a " + view +
                               " slice needs the label grid 'labels' (femo "
                               "rasterize, or femo run's model.vdb)");
    const SliceAxis axis = parseSliceAxis(view);
    std::optional<double> at;
    if (centre)
        at = (*centre)[axis == SliceAxis::Sagittal ? 0 : axis == SliceAxis::Coronal ? 1 : 2];
    const Slice s = sliceGrid(*labels, axis, at, tissues);
    Picture p{s.width, s.height, s.pixelMm, s.rgb};
    if (options.scaleBar) drawScaleBar(p);
    return p;
}

}  // namespace femo::io
