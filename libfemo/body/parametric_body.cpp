#include "libfemo/body/parametric_body.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "libfemo/body/body_mesh.h"
#include "libfemo/core/error.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/text.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/shape/measure.h"

namespace femo::body {

using namespace femo::shape;

namespace {

double smoothMax(double a, double b, double k) {
    return -smoothMin(-a, -b, k);
}

// A trunk lofted through elliptical sections: at height z the cross-section is the ellipse
// (a(z), b(z)) centred at (0, yc(z)), interpolated by Catmull-Rom splines between the given
// sections, with rounded caps. The value is the exact 2-D distance to the section (a true
// distance where the sections vary slowly), so its Lipschitz constant is ~sqrt(1 + a'^2).
struct Section {
    double z, a, b, yc;
};

class Loft final : public Shape {
  public:
    Loft(std::vector<Section> s, double capBlend) : s_(std::move(s)), k_(capBlend) {
        double amax = 0.0, ymin = 1e30, ymax = -1e30;
        for (const auto& q : s_) {
            amax = std::max(amax, q.a);
            ymin = std::min(ymin, q.yc - q.b);
            ymax = std::max(ymax, q.yc + q.b);
        }
        bounds_ = BBoxd(Vec3d(-amax - 5, ymin - 5, s_.front().z - 5),
                        Vec3d(amax + 5, ymax + 5, s_.back().z + 5));
    }
    double distance(const Vec3d& p) const override {
        const double z0 = s_.front().z, z1 = s_.back().z;
        const double zc = std::clamp(p[2], z0, z1);
        double a, b, yc;
        eval(zc, a, b, yc);
        const double d2 = ellipseDistance(a, b, p[0], p[1] - yc);
        return smoothMax(d2, smoothMax(z0 - p[2], p[2] - z1, k_), k_);
    }
    BBoxd bounds() const override { return bounds_; }
    double lipschitz() const override { return 2.0; }

  private:
    void eval(double z, double& a, double& b, double& yc) const {
        std::size_t i = 0;
        while (i + 2 < s_.size() && z > s_[i + 1].z) ++i;
        const Section& p1 = s_[i];
        const Section& p2 = s_[i + 1];
        const Section& p0 = i > 0 ? s_[i - 1] : p1;
        const Section& p3 = i + 2 < s_.size() ? s_[i + 2] : p2;
        const double t = std::clamp((z - p1.z) / (p2.z - p1.z), 0.0, 1.0);
        auto cr = [&](double v0, double v1, double v2, double v3, double z0, double z1, double z2,
                      double z3) {
            // non-uniform Catmull-Rom (finite-difference tangents), Hermite form
            const double m1 = (v2 - v0) / std::max(1e-9, z2 - z0) * (z2 - z1);
            const double m2 = (v3 - v1) / std::max(1e-9, z3 - z1) * (z2 - z1);
            const double t2 = t * t, t3 = t2 * t;
            return (2 * t3 - 3 * t2 + 1) * v1 + (t3 - 2 * t2 + t) * m1 + (-2 * t3 + 3 * t2) * v2 +
                   (t3 - t2) * m2;
        };
        a = std::max(1.0, cr(p0.a, p1.a, p2.a, p3.a, p0.z, p1.z, p2.z, p3.z));
        b = std::max(1.0, cr(p0.b, p1.b, p2.b, p3.b, p0.z, p1.z, p2.z, p3.z));
        yc = cr(p0.yc, p1.yc, p2.yc, p3.yc, p0.z, p1.z, p2.z, p3.z);
    }
    std::vector<Section> s_;
    double k_;
    BBoxd bounds_;
};

// semi-axis a of an ellipse with b = r a and perimeter g
double semiForGirth(double g, double r) {
    double a = g / (2.0 * M_PI);
    for (int i = 0; i < 60; ++i) a *= g / ellipsePerimeter(a, r * a);
    return a;
}

struct Built {
    ShapePtr shape;
    io::Landmarks landmarks;
    BBoxd trunk;
    Vec3d shoulderJoint;  ///< left arm's shoulder joint (x > 0)
    Vec3d armDir;         ///< left upper arm direction (unit, downward)
};

/// The girths the shape is built from (mm); the fit adjusts them until the measured girths of
/// the implicit match the requested ones.
struct GirthParams {
    double chest, waist, hip, thigh;
};

Built buildShape(const BodyOptions& o, double H, const GirthParams& gp) {
    // Heights as fractions of stature: adult female proportions (Drillis & Contini 1966
    // segment ratios; shoulder ~0.818 H, bust ~0.72 H, waist ~0.62 H, hip ~0.50 H, crotch
    // ~0.46 H, knee ~0.285 H, ankle ~0.04 H).
    const double zCrotch = 0.455 * H, zHip = 0.50 * H, zWaist = 0.62 * H, zBust = 0.72 * H;
    const double zShoulder = 0.815 * H, zNeck = 0.835 * H;
    const double aHip = semiForGirth(0.92 * gp.hip, 0.66), aWaist = semiForGirth(gp.waist, 0.72);
    // chest depth / breadth ~0.78 at the bust (ANSUR II female chest depth ~ 0.8 of the chest
    // breadth, Gordon et al. 2014): a rounder section keeps the chest narrow enough for the
    // arms to hang clear of it
    const double aBust = semiForGirth(0.84 * gp.chest, 0.78);
    const double aUnder = semiForGirth(0.82 * gp.chest, 0.74);
    const double halfShoulder = 0.5 * o.shoulderBreadthMm;
    std::vector<Section> secs{
        {zCrotch - 0.02 * H, 0.80 * aHip, 0.60 * 0.80 * aHip, 8.0},
        {zCrotch + 0.01 * H, 0.93 * aHip, 0.63 * 0.93 * aHip, 12.0},
        {zHip, aHip, 0.66 * aHip, 18.0},
        {0.56 * H, 0.5 * (aHip + aWaist), 0.68 * 0.5 * (aHip + aWaist), 8.0},
        {zWaist, aWaist, 0.72 * aWaist, 0.0},
        {0.675 * H, aUnder, 0.74 * aUnder, 0.0},
        {zBust, aBust, 0.78 * aBust, 4.0},
        {0.775 * H, 0.88 * aBust, 0.72 * aBust, 10.0},
        {zShoulder, halfShoulder - 15.0, 0.36 * halfShoulder, 20.0},
        {zNeck, 0.45 * halfShoulder, 0.33 * halfShoulder, 22.0},
    };
    auto trunk = std::make_shared<Loft>(secs, 25.0);
    std::vector<ShapePtr> trunkParts{trunk};
    // breasts and buttocks
    const double bustFront = -0.78 * aBust + 4.0;
    const double breastR = 0.055 * gp.chest;
    for (double sg : {1.0, -1.0}) {
        trunkParts.push_back(
            ellipsoid(Vec3d(sg * 0.42 * aBust, bustFront + 0.55 * breastR, zBust + 0.01 * H),
                      Mat3d::identity(), Vec3d(1.05 * breastR, 0.85 * breastR, breastR)));
        const double back = 0.66 * aHip + 18.0;
        trunkParts.push_back(ellipsoid(Vec3d(sg * 0.45 * aHip, back - 45.0, zHip - 0.01 * H),
                                       Mat3d::identity(),
                                       Vec3d(0.50 * aHip, 0.45 * aHip * 0.66 + 10.0, 0.07 * H)));
    }
    auto torso = smoothUnion(trunkParts, 30.0);

    // neck and head (head height ~0.13 H, breadth ~146 mm, length ~190 mm scaled with H)
    const double sH = H / 1670.0;
    const double neckR = o.neckGirthMm / (2.0 * M_PI);
    const Vec3d headC(0.0, 8.0, H - 0.066 * H);
    auto neck =
        roundCone(Vec3d(0, 20, zNeck - 0.03 * H), Vec3d(0, 15, 0.885 * H), neckR * 1.15, neckR);
    auto head = ellipsoid(headC, Mat3d::identity(), Vec3d(74.0 * sH, 96.0 * sH, 0.066 * H));
    auto chin = ellipsoid(headC + Vec3d(0, -45.0 * sH, -0.045 * H), Mat3d::identity(),
                          Vec3d(48 * sH, 50 * sH, 40 * sH));

    std::vector<ShapePtr> parts{torso, neck, head, chin};
    io::Landmarks lm;
    // arms: upper arm 0.186 H, forearm 0.146 H, hand 0.108 H (Drillis & Contini)
    const double ab = o.armAbductionDeg * M_PI / 180.0;
    // The shoulder joint sits under the acromion (half the biacromial breadth, less the
    // joint's depth), so that the upper arm leaves the trunk at the axilla, ~0.75 H: ANSUR II
    // female axilla height / stature is about 0.74-0.75 (Gordon et al. 2014, measurement
    // "axilla height"); below it the arms are clear of the trunk.
    Vec3d shLeft, dirLeft;
    for (double sg : {1.0, -1.0}) {
        // a broad chest pushes the joint out (the arm hangs outside the chest wall)
        const double xJoint = std::max(halfShoulder - 4.0 * sH, aBust + 26.0 * sH);
        const Vec3d sh(sg * xJoint, 15.0, zShoulder - 0.022 * H);
        const Vec3d dir = Vec3d(sg * std::sin(ab), -0.05, -std::cos(ab)).unitSafe();
        if (sg > 0) {
            shLeft = sh;
            dirLeft = dir;
        }
        const Vec3d el = sh + dir * (0.186 * H);
        const Vec3d dir2 = Vec3d(sg * std::sin(ab), -0.12, -std::cos(ab)).unitSafe();
        const Vec3d wr = el + dir2 * (0.146 * H);
        parts.push_back(roundCone(sh, el, 44.0 * sH, 34.0 * sH));
        parts.push_back(roundCone(el, wr, 36.0 * sH, 24.0 * sH));
        parts.push_back(ellipsoid(wr + dir2 * (0.05 * H), frameFromAxes(dir2, Vec3d(0, 1, 0)),
                                  Vec3d(16.0 * sH, 42.0 * sH, 0.06 * H)));
        parts.push_back(sphere(sh + Vec3d(0, 0, 0.008 * H), 50.0 * sH));  // deltoid
    }
    // legs: thigh axes separated so the thighs clear each other by legGapMm
    const double rThigh = 0.97 * gp.thigh / (2.0 * M_PI);
    const double xThigh = rThigh + 0.5 * o.legGapMm;
    std::vector<ShapePtr> legs;
    for (double sg : {1.0, -1.0}) {
        // the thigh's top sphere stays below the hip level so that the hip section is the
        // pelvis and buttocks, not the thighs
        const Vec3d top(sg * xThigh, 5.0, zCrotch - 0.005 * H);
        const Vec3d knee(sg * (xThigh + 0.004 * H), 10.0, 0.285 * H);
        const Vec3d calf(sg * (xThigh + 0.006 * H), 25.0, 0.20 * H);
        const Vec3d ankle(sg * (xThigh + 0.008 * H), 20.0, 0.045 * H);
        const Vec3d toe(sg * (xThigh + 0.02 * H), -0.13 * H, 0.018 * H);
        parts.push_back(roundCone(top, knee, rThigh, 0.034 * H));
        parts.push_back(roundCone(knee, calf, 0.034 * H, 0.035 * H));
        parts.push_back(roundCone(calf, ankle, 0.035 * H, 0.0185 * H));
        parts.push_back(
            roundCone(ankle + Vec3d(0, 0.025 * H, -0.012 * H), toe, 0.027 * H, 0.016 * H));
    }
    // blend: limbs join the trunk smoothly; legs use a small blend so the gap stays open
    Built b;
    b.shape = smoothUnion(parts, std::min(15.0, 0.6 * o.legGapMm));
    lm.points["femoral_head_left"] = Vec3d(0.47 * aHip, 5.0, 0.515 * H);
    lm.points["femoral_head_right"] = Vec3d(-0.47 * aHip, 5.0, 0.515 * H);
    lm.points["l3_l4_disc"] = Vec3d(0.0, 0.35 * 0.72 * aWaist, 0.595 * H);
    b.landmarks = lm;
    b.shoulderJoint = shLeft;
    b.armDir = dirLeft;
    b.trunk = BBoxd(Vec3d(-aHip - 20, -0.72 * aBust - 40, zCrotch),
                    Vec3d(aHip + 20, 0.72 * aHip + 40, 0.775 * H));
    return b;
}

// ---- girths of the implicit: tape-measured 2-D sections -----------------------------------

// The section of the implicit at height z, sampled on a pixel grid over a box, with its
// 4-connected inside components (area, centroid). A component's girth is the convex-hull
// perimeter of its boundary points, placed on the zero crossings between inside and outside
// pixels by linear interpolation of the distance: the tape measure measureBody() lays around
// the mesh section.
class Section2D {
  public:
    Section2D(const Shape& shape, double z, double xmin, double xmax, double ymin, double ymax,
              double px)
        : x0_(xmin), y0_(ymin), px_(px) {
        nx_ = static_cast<int>(std::ceil((xmax - xmin) / px)) + 1;
        ny_ = static_cast<int>(std::ceil((ymax - ymin) / px)) + 1;
        d_.resize(static_cast<std::size_t>(nx_) * ny_);
        tbb::parallel_for(tbb::blocked_range<int>(0, ny_), [&](const tbb::blocked_range<int>& r) {
            for (int j = r.begin(); j < r.end(); ++j) {
                for (int i = 0; i < nx_; ++i)
                    d_[idx(i, j)] = shape.distance(Vec3d(x0_ + i * px_, y0_ + j * px_, z));
            }
        });
        comp_.assign(d_.size(), -1);
        std::vector<int> stack;
        for (int j = 0; j < ny_; ++j) {
            for (int i = 0; i < nx_; ++i) {
                if (d_[idx(i, j)] >= 0.0 || comp_[idx(i, j)] >= 0) continue;
                const int c = static_cast<int>(comps_.size());
                Comp k;
                stack.assign(1, static_cast<int>(idx(i, j)));
                comp_[idx(i, j)] = c;
                while (!stack.empty()) {
                    const int q = stack.back();
                    stack.pop_back();
                    const int qi = q % nx_, qj = q / nx_;
                    ++k.n;
                    k.cx += x0_ + qi * px_;
                    k.cy += y0_ + qj * px_;
                    const int ni[4] = {qi - 1, qi + 1, qi, qi}, nj[4] = {qj, qj, qj - 1, qj + 1};
                    for (int e = 0; e < 4; ++e) {
                        if (ni[e] < 0 || nj[e] < 0 || ni[e] >= nx_ || nj[e] >= ny_) continue;
                        const std::size_t w = idx(ni[e], nj[e]);
                        if (d_[w] < 0.0 && comp_[w] < 0) {
                            comp_[w] = c;
                            stack.push_back(static_cast<int>(w));
                        }
                    }
                }
                k.cx /= k.n;
                k.cy /= k.n;
                comps_.push_back(k);
            }
        }
    }
    struct Comp {
        std::int64_t n = 0;
        double cx = 0.0, cy = 0.0;
    };
    const std::vector<Comp>& components() const { return comps_; }
    /// the component holding the pixel nearest to (x, y), -1 if that pixel is outside
    int componentAt(double x, double y) const {
        const int i = static_cast<int>(std::lround((x - x0_) / px_)),
                  j = static_cast<int>(std::lround((y - y0_) / px_));
        if (i < 0 || j < 0 || i >= nx_ || j >= ny_) return -1;
        return comp_[idx(i, j)];
    }
    double girth(int c) const {
        std::vector<openvdb::Vec2d> pts;
        for (int j = 0; j < ny_; ++j) {
            for (int i = 0; i < nx_; ++i) {
                if (comp_[idx(i, j)] != c) continue;
                const double a = d_[idx(i, j)];
                const int ni[4] = {i - 1, i + 1, i, i}, nj[4] = {j, j, j - 1, j + 1};
                for (int e = 0; e < 4; ++e) {
                    if (ni[e] < 0 || nj[e] < 0 || ni[e] >= nx_ || nj[e] >= ny_) continue;
                    const double b = d_[idx(ni[e], nj[e])];
                    if (b < 0.0) continue;
                    const double t = a / (a - b);
                    pts.emplace_back(x0_ + (i + t * (ni[e] - i)) * px_,
                                     y0_ + (j + t * (nj[e] - j)) * px_);
                }
            }
        }
        return convexHullPerimeter(std::move(pts));
    }

  private:
    std::size_t idx(int i, int j) const { return static_cast<std::size_t>(j) * nx_ + i; }
    double x0_, y0_, px_;
    int nx_ = 0, ny_ = 0;
    std::vector<double> d_;
    std::vector<int> comp_;
    std::vector<Comp> comps_;
};

// Girths of the implicit with measureBody()'s rules: chest, waist, hip at 0.72, 0.62, 0.50 of
// the height above the soles on the largest section near the mid-sagittal plane, thigh at 0.43
// on the largest section left of it (x > 0).
GirthParams measureImplicitGirths(const Shape& shape, double zSole, double height) {
    // 4 mm pixels: the distance is exact, so its linear interpolation places the crossings
    // to a fraction of a millimetre
    const double px = 4.0, wx = 0.24 * height, wy = 0.14 * height;
    auto trunk = [&](double f) {
        const Section2D s(shape, zSole + f * height, -wx, wx, -wy, wy, px);
        int best = -1;
        for (std::size_t c = 0; c < s.components().size(); ++c) {
            const auto& k = s.components()[c];
            if (std::abs(k.cx) < 0.05 * height && (best < 0 || k.n > s.components()[best].n))
                best = static_cast<int>(c);
        }
        return best < 0 ? 0.0 : s.girth(best);
    };
    GirthParams g{trunk(0.72), trunk(0.62), trunk(0.50), 0.0};
    const Section2D s(shape, zSole + 0.43 * height, -wx, wx, -wy, wy, px);
    int best = -1;
    for (std::size_t c = 0; c < s.components().size(); ++c) {
        const auto& k = s.components()[c];
        if (k.cx > 0.0 && (best < 0 || k.n > s.components()[best].n)) best = static_cast<int>(c);
    }
    g.thigh = best < 0 ? 0.0 : s.girth(best);
    return g;
}

// Height of the axilla above the soles: scanning down the left upper arm's axis from the
// shoulder joint, the first level where the arm's section is no longer connected to the
// trunk's (the point (0, 0) of the section).
double axillaHeight(const Built& b, double zSole, double height) {
    const double px = 2.0, wy = 0.16 * height;
    for (double z = b.shoulderJoint[2]; z > zSole + 0.5 * height; z -= 4.0) {
        const Vec3d a = b.shoulderJoint + b.armDir * ((b.shoulderJoint[2] - z) / -b.armDir[2]);
        // a box from the mid-sagittal plane to beyond the arm: any bridge lies inside it
        const Section2D s(*b.shape, z, -20.0, a[0] + 80.0, -wy, wy, px);
        const int ca = s.componentAt(a[0], a[1]), ct = s.componentAt(0.0, 0.0);
        if (ca >= 0 && ct >= 0 && ca != ct) return z - zSole;
    }
    return 0.0;
}

}  // namespace

ParametricBody buildParametricBody(const BodyOptions& o,
                                   openvdb::util::NullInterrupter* interrupter) {
    auto check = [](double v, double lo, double hi, const char* what) {
        if (!(v >= lo && v <= hi)) {
            throw InvalidInput(Subject::parameter(what), "must be between " + formatNumber(lo) +
                                                             " and " + formatNumber(hi) + " mm");
        }
    };
    check(o.heightMm, 1300.0, 2100.0, "heightMm");
    check(o.chestGirthMm, 650.0, 1500.0, "chestGirthMm");
    check(o.waistGirthMm, 500.0, 1400.0, "waistGirthMm");
    check(o.hipGirthMm, 700.0, 1600.0, "hipGirthMm");
    check(o.thighGirthMm, 400.0, 900.0, "thighGirthMm");
    if (o.waistGirthMm > o.hipGirthMm * 1.1)
        throw InvalidInput(Subject::parameter("waistGirthMm"),
                           "waist girth far above the hip girth");
    if (!(o.voxelMm >= 0.5 && o.voxelMm <= 10.0))
        throw InvalidInput(Subject::parameter("voxelMm"), "must be 0.5-10 mm");
    if (o.legGapMm < 3.0 * o.voxelMm) {
        throw InvalidInput(Subject::parameter("legGapMm"),
                           "the leg gap must be at least 3 voxels for the legs to stay separate");
    }
    ParametricBody out;
    double H = o.heightMm;
    const GirthParams target{o.chestGirthMm, o.waistGirthMm, o.hipGirthMm, o.thighGirthMm};
    GirthParams gp = target;
    double zSole = 0.0, height = H;  // estimates of the soles and stature, refined per pass
    if (interrupter) interrupter->start("parametric body");
    for (int pass = 0; pass < 4; ++pass) {
        checkInterrupt(interrupter, pass * 25);
        // Fit the girth parameters so that the implicit's tape-measured girths match the
        // request: each girth is (nearly) affine in its own parameter, so a diagonal secant
        // iteration (the first step a plain ratio) converges in a few steps; the coupling
        // between neighbouring sections (the hip blend reaches the thigh level) is weak.
        {
            GirthParams prevP{}, prevG{};
            for (int it = 0; it < 10; ++it) {
                const Built b = buildShape(o, H, gp);
                const GirthParams g = measureImplicitGirths(*b.shape, zSole, height);
                double worst = 0.0;
                double* P[4] = {&gp.chest, &gp.waist, &gp.hip, &gp.thigh};
                const double G[4] = {g.chest, g.waist, g.hip, g.thigh};
                const double T[4] = {target.chest, target.waist, target.hip, target.thigh};
                double* PP[4] = {&prevP.chest, &prevP.waist, &prevP.hip, &prevP.thigh};
                double* PG[4] = {&prevG.chest, &prevG.waist, &prevG.hip, &prevG.thigh};
                for (int k = 0; k < 4; ++k) worst = std::max(worst, std::abs(G[k] / T[k] - 1.0));
                out.fitIterations += 1;
                if (worst < 0.003) break;
                for (int k = 0; k < 4; ++k) {
                    if (G[k] <= 0.0) continue;  // section not found: keep the parameter
                    double next = *P[k] * T[k] / G[k];
                    const double dg = G[k] - *PG[k], dp = *P[k] - *PP[k];
                    if (it > 0 && std::abs(dg) > 1e-6 && std::abs(dp) > 1e-9) {
                        const double slope = dg / dp;
                        if (slope > 0.1) next = *P[k] + (T[k] - G[k]) / slope;
                    }
                    *PP[k] = *P[k];
                    *PG[k] = G[k];
                    *P[k] = std::clamp(next, 0.6 * T[k], 1.6 * T[k]);
                }
            }
        }
        Built b = buildShape(o, H, gp);
        auto grid = levelSetOfShape(*b.shape, o.voxelMm, 3.0f, nullptr);
        TriangleMesh mesh = meshFromLevelSet(*grid, 0.0);
        openvdb::BBoxd bb;
        for (std::size_t i = 0; i < mesh.points.size(); ++i) {
            const Vec3d p(mesh.points[i]);
            if (i == 0)
                bb = BBoxd(p, p);
            else
                bb.expand(p);
        }
        const double measured = bb.max()[2] - bb.min()[2];
        const bool girthLevelsKnown = std::abs(bb.min()[2] - zSole) < 0.5 * o.voxelMm &&
                                      std::abs(measured - height) < 0.5 * o.voxelMm;
        zSole = bb.min()[2];
        height = measured;
        out.shape = b.shape;
        out.mesh = std::move(mesh);
        out.landmarks = b.landmarks;
        out.trunkRegion = b.trunk;
        out.scaleApplied = H / o.heightMm;
        out.girthParams = {gp.chest, gp.waist, gp.hip, gp.thigh};
        out.axillaHeightMm = axillaHeight(b, zSole, height);
        // put the soles on z = 0
        const float dz = static_cast<float>(-bb.min()[2]);
        for (auto& p : out.mesh.points) p[2] += dz;
        for (auto& [n, p] : out.landmarks.points) p[2] += dz;
        out.trunkRegion =
            BBoxd(out.trunkRegion.min() + Vec3d(0, 0, dz), out.trunkRegion.max() + Vec3d(0, 0, dz));
        if (std::abs(measured - o.heightMm) < 0.002 * o.heightMm && girthLevelsKnown) break;
        if (std::abs(measured - o.heightMm) >= 0.002 * o.heightMm) H *= o.heightMm / measured;
    }
    out.levelSet = levelSetFromMesh(out.mesh, o.voxelMm, 3.0f);
    out.levelSet->setName("body");
    if (interrupter) interrupter->end();
    return out;
}

}  // namespace femo::body
