#include "libfemo/shape/implicit.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace femo::shape {

namespace {

constexpr double kHuge = 1e9;

BBoxd hugeBox() {
    return BBoxd(Vec3d(-kHuge), Vec3d(kHuge));
}

double robustLength(double a, double b) {
    const double m = std::max(std::abs(a), std::abs(b));
    if (m == 0.0) return 0.0;
    const double x = a / m, y = b / m;
    return m * std::sqrt(x * x + y * y);
}
double robustLength(double a, double b, double c) {
    const double m = std::max({std::abs(a), std::abs(b), std::abs(c)});
    if (m == 0.0) return 0.0;
    const double x = a / m, y = b / m, z = c / m;
    return m * std::sqrt(x * x + y * y + z * z);
}

// Root s of F(s) = sum_i (n_i / (s + r_i))^2 - 1 on (s0, s1), r_i >= 1 (Eberly's GetRoot).
// F is strictly decreasing and convex for s > -1, so Newton's iteration started at the lower
// bracket end (F >= 0 there) approaches the root monotonically from the left, never
// overshooting, and converges quadratically (typically 5-10 steps instead of the ~60-100 of
// Eberly's bisection). Far from the root (s0 near -1, F steep) Newton only grows s + 1 by ~1.5x
// a step; after 64 steps the remaining bracket is bisected, so the result is that of the
// bisection to within rounding in every case.
template <int N>
double getRootNewton(const double* r, const double* n, double s0, double s1) {
    // every term alone reaches 1 at s = n_k - r_k, so the root is at least the largest of these
    // (a much better start than Eberly's s0 when the point is near a symmetry plane, where
    // s0 sits next to the pole s = -1 and Newton steps are tiny)
    for (int k = 0; k < N; ++k) s0 = std::max(s0, n[k] - r[k]);
    if (s0 >= s1) return s1;
    double s = s0;
    for (int i = 0; i < 64; ++i) {
        double f = -1.0, df = 0.0;
        for (int k = 0; k < N; ++k) {
            const double q = n[k] / (s + r[k]);
            f += q * q;
            df -= 2.0 * q * q / (s + r[k]);
        }
        if (f <= 0.0) return s;  // at the root (to rounding)
        if (!(df < 0.0)) break;
        const double next = s - f / df;
        if (!(next > s) || next >= s1) break;  // no progress / left the bracket: bisect
        if (next - s <= 1e-15 * std::max(1.0, std::abs(next)) && f < 1e-12) return next;
        s = next;
    }
    s0 = s;
    for (int i = 0; i < 1100; ++i) {
        s = 0.5 * (s0 + s1);
        if (s == s0 || s == s1) break;
        double f = -1.0;
        for (int k = 0; k < N; ++k) {
            const double q = n[k] / (s + r[k]);
            f += q * q;
        }
        if (f > 0.0) {
            s0 = s;
        } else if (f < 0.0) {
            s1 = s;
        } else {
            break;
        }
    }
    return s;
}

// Eberly's GetRoot for the ellipse: root s of (r0 z0/(s+r0))^2 + (z1/(s+1))^2 - 1.
double getRoot2(double r0, double z0, double z1, double g) {
    const double n0 = r0 * z0;
    const double s0 = z1 - 1.0, s1 = g < 0.0 ? 0.0 : robustLength(n0, z1) - 1.0;
    const double r[2] = {r0, 1.0}, n[2] = {n0, z1};
    return getRootNewton<2>(r, n, s0, s1);
}

double getRoot3(double r0, double r1, double z0, double z1, double z2, double g) {
    const double n0 = r0 * z0, n1 = r1 * z1;
    const double s0 = z2 - 1.0, s1 = g < 0.0 ? 0.0 : robustLength(n0, n1, z2) - 1.0;
    const double r[3] = {r0, r1, 1.0}, n[3] = {n0, n1, z2};
    return getRootNewton<3>(r, n, s0, s1);
}

// Unsigned distance from (y0,y1) >= 0 to the ellipse e0 >= e1 > 0.
double distEllipseSorted(double e0, double e1, double y0, double y1) {
    if (y1 > 0.0) {
        if (y0 > 0.0) {
            const double z0 = y0 / e0, z1 = y1 / e1, g = z0 * z0 + z1 * z1 - 1.0;
            if (g == 0.0) return 0.0;
            const double r0 = (e0 / e1) * (e0 / e1);
            const double sbar = getRoot2(r0, z0, z1, g);
            const double x0 = r0 * y0 / (sbar + r0), x1 = y1 / (sbar + 1.0);
            return std::sqrt((x0 - y0) * (x0 - y0) + (x1 - y1) * (x1 - y1));
        }
        return std::abs(y1 - e1);
    }
    const double numer0 = e0 * y0, denom0 = e0 * e0 - e1 * e1;
    if (numer0 < denom0) {
        const double xde0 = numer0 / denom0;
        const double x0 = e0 * xde0, x1 = e1 * std::sqrt(std::max(0.0, 1.0 - xde0 * xde0));
        return std::sqrt((x0 - y0) * (x0 - y0) + x1 * x1);
    }
    return std::abs(y0 - e0);
}

// Unsigned distance from y >= 0 to the ellipsoid e0 >= e1 >= e2 > 0.
double distEllipsoidSorted(double e0, double e1, double e2, double y0, double y1, double y2) {
    if (y2 > 0.0) {
        if (y1 > 0.0) {
            if (y0 > 0.0) {
                const double z0 = y0 / e0, z1 = y1 / e1, z2 = y2 / e2;
                const double g = z0 * z0 + z1 * z1 + z2 * z2 - 1.0;
                if (g == 0.0) return 0.0;
                const double r0 = (e0 / e2) * (e0 / e2), r1 = (e1 / e2) * (e1 / e2);
                const double sbar = getRoot3(r0, r1, z0, z1, z2, g);
                const double x0 = r0 * y0 / (sbar + r0), x1 = r1 * y1 / (sbar + r1),
                             x2 = y2 / (sbar + 1.0);
                return std::sqrt((x0 - y0) * (x0 - y0) + (x1 - y1) * (x1 - y1) +
                                 (x2 - y2) * (x2 - y2));
            }
            return distEllipseSorted(e1, e2, y1, y2);
        }
        if (y0 > 0.0) return distEllipseSorted(e0, e2, y0, y2);
        return std::abs(y2 - e2);
    }
    const double denom0 = e0 * e0 - e2 * e2, denom1 = e1 * e1 - e2 * e2;
    const double numer0 = e0 * y0, numer1 = e1 * y1;
    if (numer0 < denom0 && numer1 < denom1) {
        const double xde0 = numer0 / denom0, xde1 = numer1 / denom1;
        const double discr = 1.0 - xde0 * xde0 - xde1 * xde1;
        if (discr > 0.0) {
            const double x0 = e0 * xde0, x1 = e1 * xde1, x2 = e2 * std::sqrt(discr);
            return std::sqrt((x0 - y0) * (x0 - y0) + (x1 - y1) * (x1 - y1) + x2 * x2);
        }
    }
    return distEllipseSorted(e0, e1, y0, y1);
}

// ---------------------------------------------------------------------------------------------

class Sphere final : public Shape {
  public:
    Sphere(const Vec3d& c, double r) : c_(c), r_(r) {}
    double distance(const Vec3d& p) const override { return (p - c_).length() - r_; }
    BBoxd bounds() const override { return BBoxd(c_ - Vec3d(r_), c_ + Vec3d(r_)); }

  private:
    Vec3d c_;
    double r_;
};

class RoundCone final : public Shape {
  public:
    RoundCone(const Vec3d& a, const Vec3d& b, double ra, double rb)
        : a_(a), b_(b), ra_(ra), rb_(rb) {
        ba_ = b_ - a_;
        l2_ = ba_.lengthSqr();
        rr_ = ra_ - rb_;
        a2_ = l2_ - rr_ * rr_;
        degenerate_ = l2_ <= 1e-18 || a2_ <= 1e-12;
        il2_ = degenerate_ ? 0.0 : 1.0 / l2_;
    }
    double distance(const Vec3d& p) const override {
        if (degenerate_) {
            return ra_ >= rb_ ? (p - a_).length() - ra_ : (p - b_).length() - rb_;
        }
        if (rr_ == 0.0) {  // capsule
            const Vec3d pa = p - a_;
            const double h = std::clamp(pa.dot(ba_) * il2_, 0.0, 1.0);
            return (pa - ba_ * h).length() - ra_;
        }
        // Inigo Quilez, "distance functions": exact round cone.
        const Vec3d pa = p - a_;
        const double y = pa.dot(ba_);
        const double z = y - l2_;
        const double x2 = (pa * l2_ - ba_ * y).lengthSqr();
        const double y2 = y * y * l2_;
        const double z2 = z * z * l2_;
        const double k = (rr_ > 0 ? 1.0 : -1.0) * rr_ * rr_ * x2;
        if ((z > 0 ? 1.0 : (z < 0 ? -1.0 : 0.0)) * a2_ * z2 > k) {
            return std::sqrt(x2 + z2) * il2_ - rb_;
        }
        if ((y > 0 ? 1.0 : (y < 0 ? -1.0 : 0.0)) * a2_ * y2 < k) {
            return std::sqrt(x2 + y2) * il2_ - ra_;
        }
        return (std::sqrt(x2 * a2_ * il2_) + y * rr_) * il2_ - ra_;
    }
    BBoxd bounds() const override {
        BBoxd b(a_ - Vec3d(ra_), a_ + Vec3d(ra_));
        b.expand(BBoxd(b_ - Vec3d(rb_), b_ + Vec3d(rb_)));
        return b;
    }

  private:
    Vec3d a_, b_, ba_;
    double ra_, rb_, l2_, rr_, a2_, il2_;
    bool degenerate_;
};

class Ellipsoid final : public Shape {
  public:
    Ellipsoid(const Vec3d& c, const Mat3d& r, const Vec3d& e) : c_(c), r_(r), e_(e) {}
    double distance(const Vec3d& p) const override {
        const Vec3d d = p - c_;
        // local coordinates: rotation columns are the local axes
        const Vec3d q(d.dot(column(r_, 0)), d.dot(column(r_, 1)), d.dot(column(r_, 2)));
        return ellipsoidDistance(e_, q);
    }
    BBoxd bounds() const override {
        // support of the ellipsoid along each world axis: sqrt(sum_k (R_ik e_k)^2)
        Vec3d h;
        for (int i = 0; i < 3; ++i) {
            double s = 0.0;
            for (int k = 0; k < 3; ++k) s += (r_(i, k) * e_[k]) * (r_(i, k) * e_[k]);
            h[i] = std::sqrt(s);
        }
        return BBoxd(c_ - h, c_ + h);
    }

  private:
    Vec3d c_;
    Mat3d r_;
    Vec3d e_;
};

class OrientedBox final : public Shape {
  public:
    OrientedBox(const Vec3d& c, const Mat3d& r, const Vec3d& h) : c_(c), r_(r), h_(h) {}
    double distance(const Vec3d& p) const override {
        const Vec3d d = p - c_;
        Vec3d q;
        for (int k = 0; k < 3; ++k) {
            q[k] = std::abs(d.dot(column(r_, k))) - h_[k];
        }
        const Vec3d qp(std::max(q[0], 0.0), std::max(q[1], 0.0), std::max(q[2], 0.0));
        return qp.length() + std::min(std::max({q[0], q[1], q[2]}), 0.0);
    }
    BBoxd bounds() const override {
        Vec3d h;
        for (int i = 0; i < 3; ++i) {
            h[i] = 0.0;
            for (int k = 0; k < 3; ++k) h[i] += std::abs(r_(i, k)) * h_[k];
        }
        return BBoxd(c_ - h, c_ + h);
    }

  private:
    Vec3d c_;
    Mat3d r_;
    Vec3d h_;
};

class Superquadric final : public Shape {
  public:
    Superquadric(const Vec3d& c, const Mat3d& r, const Vec3d& e, double e1, double e2)
        : c_(c), r_(r), e_(e), e1_(e1), e2_(e2), emin_(std::min({e[0], e[1], e[2]})) {
        // M = max |grad g| over all of space. g + 1 is homogeneous of degree one about the
        // centre, so grad g is homogeneous of degree zero: its largest norm over the space is
        // its largest over one sphere of directions (sampled on a Fibonacci sphere, 2 % margin).
        const double golden = M_PI * (3.0 - std::sqrt(5.0));
        const int n = 8192;
        for (int k = 0; k < n; ++k) {
            const double z = 1.0 - (k + 0.5) * 2.0 / n, rho = std::sqrt(1.0 - z * z);
            const Vec3d dir(rho * std::cos(golden * k), rho * std::sin(golden * k), z);
            const Vec3d q(dir[0] * e_[0], dir[1] * e_[1], dir[2] * e_[2]);
            gradMax_ = std::max(gradMax_, grad(q, 1e-4 * emin_).length());
        }
        gradMax_ *= 1.02;
    }
    // g = F^(e1/2) - 1 is homogeneous of degree one about the centre (g + 1 scales like the
    // radius). Near the surface, g / |grad g| is its first-order (Newton) distance, refined by
    // one projection step: within 1e-3 of the exact distance in the band the level sets use.
    // Away from it that estimate changes many times faster than a distance (inside, where
    // |grad g| depends on the direction, and far outside, where the projection lands anywhere),
    // so the value there is g / M, M = max |grad g|: 1-Lipschitz, exact in sign, a lower bound
    // of the distance's magnitude. The two are blended over [0.1, 0.2] * the least semi-axis.
    double g(const Vec3d& q) const {
        const double ax = std::abs(q[0] / e_[0]), ay = std::abs(q[1] / e_[1]),
                     az = std::abs(q[2] / e_[2]);
        const double xy = std::pow(ax, 2.0 / e2_) + std::pow(ay, 2.0 / e2_);
        const double f = std::pow(xy, e2_ / e1_) + std::pow(az, 2.0 / e1_);
        return std::pow(f, e1_ / 2.0) - 1.0;
    }
    Vec3d grad(const Vec3d& q, double h) const {
        Vec3d gr;
        for (int k = 0; k < 3; ++k) {
            Vec3d a = q, b = q;
            a[k] += h;
            b[k] -= h;
            gr[k] = (g(a) - g(b)) / (2.0 * h);
        }
        return gr;
    }
    double distance(const Vec3d& p) const override {
        const Vec3d d = p - c_;
        Vec3d q(d.dot(column(r_, 0)), d.dot(column(r_, 1)), d.dot(column(r_, 2)));
        const double h = 1e-4 * emin_;
        const double g0 = g(q);
        const double conservative = g0 / gradMax_;
        const Vec3d gr = grad(q, h);
        const double gl = gr.length();
        if (!(gl > 1e-12)) return conservative;
        double dist = g0 / gl;
        const double away = std::abs(dist) / emin_;
        if (away >= 0.2) return conservative;
        const Vec3d n = gr / gl;
        const Vec3d q1 = q - n * dist;
        const Vec3d gr1 = grad(q1, h);
        const double gl1 = gr1.length();
        if (gl1 > 1e-12) dist += g(q1) / gl1;
        if (!std::isfinite(dist)) return conservative;
        if (away <= 0.1) return dist;
        const double w = (0.2 - away) / 0.1;
        return w * dist + (1.0 - w) * conservative;
    }
    BBoxd bounds() const override {
        Vec3d h;
        for (int i = 0; i < 3; ++i) {
            h[i] = 0.0;
            for (int k = 0; k < 3; ++k) h[i] += std::abs(r_(i, k)) * e_[k];
        }
        return BBoxd(c_ - h, c_ + h);
    }
    // Measured (tests/test_lipschitz, 48^3 samples reaching one shape size beyond the bounds):
    // at most 1.40 for rounded to boxy exponents (<= 1; 1.03 on the phantom's trunk), up to
    // 2.74 for pinched ones (1.9), whose first-order estimate is poor near their cusps.
    double lipschitz() const override { return std::max(e1_, e2_) <= 1.0 ? 1.5 : 4.0; }

  private:
    Vec3d c_;
    Mat3d r_;
    Vec3d e_;
    double e1_, e2_, emin_;
    double gradMax_ = 0.0;
};

class Union final : public Shape {
  public:
    Union(std::vector<ShapePtr> c, double k) : c_(std::move(c)), k_(std::max(0.0, k)) {
        bounds_ = BBoxd();
        bool first = true;
        lip_ = 1.0;
        for (const auto& s : c_) {
            const BBoxd b = s->bounds();
            boxes_.push_back(b);
            if (first) {
                bounds_ = b;
                first = false;
            } else {
                bounds_.expand(b);
            }
            lip_ = std::max(lip_, s->lipschitz());
        }
        // the smooth minimum lowers the value by at most k/4: the surface grows by <= k/4
        bounds_ = BBoxd(bounds_.min() - Vec3d(0.25 * k_), bounds_.max() + Vec3d(0.25 * k_));
    }
    double distance(const Vec3d& p) const override {
        double v = std::numeric_limits<double>::max();
        // Children whose bounding-box distance (a lower bound of their value, divided by the
        // Lipschitz constant) already exceeds v + k cannot change the result: skip them.
        std::array<double, 64> lower;
        const std::size_t n = c_.size();
        if (n <= lower.size()) {
            std::size_t best = 0;
            for (std::size_t i = 0; i < n; ++i) {
                lower[i] = distanceToBox(boxes_[i], p);
                if (lower[i] < lower[best]) best = i;
            }
            v = c_[best]->distance(p);
            for (std::size_t i = 0; i < n; ++i) {
                if (i == best) continue;
                // Only outside a child's box is the box distance a lower bound of its value.
                if (lower[i] > 0.0 && lower[i] / c_[i]->lipschitz() >= v + k_) continue;
                v = smoothMin(v, c_[i]->distance(p), k_);
            }
            return v;
        }
        bool first = true;
        for (std::size_t i = 0; i < n; ++i) {
            const double lowerBound = first ? 0.0 : distanceToBox(boxes_[i], p);
            if (lowerBound > 0.0 && lowerBound / c_[i]->lipschitz() >= v + k_) continue;
            const double d = c_[i]->distance(p);
            v = first ? d : smoothMin(v, d, k_);
            first = false;
        }
        return v;
    }
    BBoxd bounds() const override { return bounds_; }
    double lipschitz() const override { return lip_; }

  private:
    std::vector<ShapePtr> c_;
    std::vector<BBoxd> boxes_;
    BBoxd bounds_;
    double k_, lip_;
};

class Intersection final : public Shape {
  public:
    explicit Intersection(std::vector<ShapePtr> c) : c_(std::move(c)) {
        bounds_ = hugeBox();
        lip_ = 1.0;
        for (const auto& s : c_) {
            const BBoxd b = s->bounds();
            bounds_ = BBoxd(openvdb::math::maxComponent(bounds_.min(), b.min()),
                            openvdb::math::minComponent(bounds_.max(), b.max()));
            lip_ = std::max(lip_, s->lipschitz());
        }
    }
    double distance(const Vec3d& p) const override {
        double v = -std::numeric_limits<double>::max();
        for (const auto& s : c_) v = std::max(v, s->distance(p));
        return v;
    }
    BBoxd bounds() const override { return bounds_; }
    double lipschitz() const override { return lip_; }

  private:
    std::vector<ShapePtr> c_;
    BBoxd bounds_;
    double lip_;
};

class Subtraction final : public Shape {
  public:
    Subtraction(ShapePtr a, std::vector<ShapePtr> holes)
        : a_(std::move(a)), holes_(std::move(holes)) {
        lip_ = a_->lipschitz();
        for (const auto& h : holes_) {
            boxes_.push_back(h->bounds());
            lip_ = std::max(lip_, h->lipschitz());
        }
    }
    double distance(const Vec3d& p) const override {
        double v = a_->distance(p);
        for (std::size_t i = 0; i < holes_.size(); ++i) {
            // Outside the hole's box its value is >= the box distance / L: if that already
            // exceeds -v the hole cannot win. Inside the box (the hole itself) it always may.
            const double box = distanceToBox(boxes_[i], p);
            if (box > 0.0 && box / holes_[i]->lipschitz() >= -v) continue;
            v = std::max(v, -holes_[i]->distance(p));
        }
        return v;
    }
    BBoxd bounds() const override { return a_->bounds(); }
    double lipschitz() const override { return lip_; }

  private:
    ShapePtr a_;
    std::vector<ShapePtr> holes_;
    std::vector<BBoxd> boxes_;
    double lip_;
};

class Offset final : public Shape {
  public:
    Offset(ShapePtr a, double d) : a_(std::move(a)), d_(d) {}
    double distance(const Vec3d& p) const override { return a_->distance(p) - d_; }
    BBoxd bounds() const override {
        const BBoxd b = a_->bounds();
        const double g = std::max(0.0, d_) * a_->lipschitz();
        return BBoxd(b.min() - Vec3d(g), b.max() + Vec3d(g));
    }
    double lipschitz() const override { return a_->lipschitz(); }

  private:
    ShapePtr a_;
    double d_;
};

}  // namespace

double distanceToBox(const BBoxd& b, const Vec3d& p) {
    double s = 0.0;
    for (int k = 0; k < 3; ++k) {
        const double d = std::max({b.min()[k] - p[k], 0.0, p[k] - b.max()[k]});
        s += d * d;
    }
    return std::sqrt(s);
}

Mat3d frameFromAxes(const Vec3d& zAxis, const Vec3d& xHint) {
    Vec3d z = zAxis.unitSafe();
    Vec3d x = xHint - z * xHint.dot(z);
    if (x.length() < 1e-9) {
        x = std::abs(z[0]) < 0.9 ? Vec3d(1, 0, 0) : Vec3d(0, 1, 0);
        x = x - z * x.dot(z);
    }
    x.normalize();
    return matrixFromColumns(x, z.cross(x), z);
}

Mat3d matrixFromColumns(const Vec3d& x, const Vec3d& y, const Vec3d& z) {
    Mat3d m;
    for (int i = 0; i < 3; ++i) {
        m(i, 0) = x[i];
        m(i, 1) = y[i];
        m(i, 2) = z[i];
    }
    return m;
}

Mat3d rotationAbout(const Vec3d& axisIn, double a) {
    const Vec3d u = axisIn.unitSafe();
    const double c = std::cos(a), s = std::sin(a), t = 1.0 - c;
    Mat3d m;
    m(0, 0) = c + u[0] * u[0] * t;
    m(0, 1) = u[0] * u[1] * t - u[2] * s;
    m(0, 2) = u[0] * u[2] * t + u[1] * s;
    m(1, 0) = u[1] * u[0] * t + u[2] * s;
    m(1, 1) = c + u[1] * u[1] * t;
    m(1, 2) = u[1] * u[2] * t - u[0] * s;
    m(2, 0) = u[2] * u[0] * t - u[1] * s;
    m(2, 1) = u[2] * u[1] * t + u[0] * s;
    m(2, 2) = c + u[2] * u[2] * t;
    return m;
}

double ellipsoidDistance(const Vec3d& e, const Vec3d& p) {
    // sort the axes in decreasing order, take absolute coordinates (symmetry)
    std::array<int, 3> idx{0, 1, 2};
    std::sort(idx.begin(), idx.end(), [&](int a, int b) { return e[a] > e[b]; });
    const double e0 = e[idx[0]], e1 = e[idx[1]], e2 = e[idx[2]];
    const double y0 = std::abs(p[idx[0]]), y1 = std::abs(p[idx[1]]), y2 = std::abs(p[idx[2]]);
    const double d = distEllipsoidSorted(e0, e1, e2, y0, y1, y2);
    const double f = (y0 / e0) * (y0 / e0) + (y1 / e1) * (y1 / e1) + (y2 / e2) * (y2 / e2);
    return f < 1.0 ? -d : d;
}

double ellipseDistance(double a, double b, double x, double y) {
    const bool swap = b > a;
    const double e0 = swap ? b : a, e1 = swap ? a : b;
    const double y0 = std::abs(swap ? y : x), y1 = std::abs(swap ? x : y);
    const double d = distEllipseSorted(e0, e1, y0, y1);
    const double f = (y0 / e0) * (y0 / e0) + (y1 / e1) * (y1 / e1);
    return f < 1.0 ? -d : d;
}

ShapePtr sphere(const Vec3d& c, double r) {
    return std::make_shared<Sphere>(c, r);
}
ShapePtr capsule(const Vec3d& a, const Vec3d& b, double r) {
    return std::make_shared<RoundCone>(a, b, r, r);
}
ShapePtr roundCone(const Vec3d& a, const Vec3d& b, double ra, double rb) {
    return std::make_shared<RoundCone>(a, b, ra, rb);
}
ShapePtr ellipsoid(const Vec3d& c, const Mat3d& r, const Vec3d& semi) {
    return std::make_shared<Ellipsoid>(c, r, semi);
}
ShapePtr orientedBox(const Vec3d& c, const Mat3d& r, const Vec3d& half) {
    return std::make_shared<OrientedBox>(c, r, half);
}
ShapePtr superquadric(const Vec3d& c, const Mat3d& r, const Vec3d& semi, double e1, double e2) {
    return std::make_shared<Superquadric>(c, r, semi, e1, e2);
}
ShapePtr unite(std::vector<ShapePtr> children) {
    if (children.size() == 1) return children.front();
    return std::make_shared<Union>(std::move(children), 0.0);
}
ShapePtr smoothUnion(std::vector<ShapePtr> children, double k) {
    if (children.size() == 1) return children.front();
    return std::make_shared<Union>(std::move(children), k);
}
ShapePtr intersect(std::vector<ShapePtr> children) {
    if (children.size() == 1) return children.front();
    return std::make_shared<Intersection>(std::move(children));
}
ShapePtr subtract(ShapePtr a, std::vector<ShapePtr> holes) {
    if (holes.empty()) return a;
    return std::make_shared<Subtraction>(std::move(a), std::move(holes));
}
ShapePtr offset(ShapePtr a, double amount) {
    if (amount == 0.0) return a;
    return std::make_shared<Offset>(std::move(a), amount);
}

}  // namespace femo::shape
