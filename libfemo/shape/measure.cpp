#include "libfemo/shape/measure.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace femo::shape {

double rayToSurface(const Shape& shape, const Vec3d& c, const Vec3d& dir, double maxR) {
    const int steps = 800;
    const double dr = maxR / steps;
    double r0 = 0.0;
    for (int i = 1; i <= steps; ++i) {
        const double r = i * dr;
        if (shape.distance(c + dir * r) >= 0.0) {
            double lo = r0, hi = r;
            for (int k = 0; k < 50; ++k) {
                const double mid = 0.5 * (lo + hi);
                if (shape.distance(c + dir * mid) < 0.0) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return 0.5 * (lo + hi);
        }
        r0 = r;
    }
    return maxR;
}

Section measureSection(const Shape& shape, const Vec3d& c, const Vec3d& u, const Vec3d& v,
                       double maxR, int rays) {
    std::vector<Vec3d> pts(rays);
    std::vector<double> radius(rays);
    for (int i = 0; i < rays; ++i) {
        const double a = 2.0 * M_PI * i / rays;
        const Vec3d d = u * std::cos(a) + v * std::sin(a);
        radius[i] = rayToSurface(shape, c, d, maxR);
        pts[i] = c + d * radius[i];
    }
    Section s;
    for (int i = 0; i < rays; ++i) s.perimeter += (pts[(i + 1) % rays] - pts[i]).length();
    s.diameterU = radius[0] + radius[rays / 2];
    s.diameterV = radius[rays / 4] + radius[(3 * rays) / 4];
    return s;
}

double sampledVolume(const Shape& shape, double h) {
    const BBoxd b = shape.bounds();
    const Vec3d ext = b.extents();
    const int nx = std::max(1, static_cast<int>(std::ceil(ext[0] / h)));
    const int ny = std::max(1, static_cast<int>(std::ceil(ext[1] / h)));
    const int nz = std::max(1, static_cast<int>(std::ceil(ext[2] / h)));
    const long long count = tbb::parallel_reduce(
        tbb::blocked_range<int>(0, nz), 0LL,
        [&](const tbb::blocked_range<int>& r, long long acc) {
            for (int k = r.begin(); k < r.end(); ++k) {
                for (int j = 0; j < ny; ++j) {
                    for (int i = 0; i < nx; ++i) {
                        const Vec3d p =
                            b.min() + Vec3d((i + 0.5) * h, (j + 0.5) * h, (k + 0.5) * h);
                        if (shape.distance(p) < 0.0) ++acc;
                    }
                }
            }
            return acc;
        },
        [](long long a, long long c) { return a + c; });
    return static_cast<double>(count) * h * h * h;
}

double convexHullPerimeter(std::vector<openvdb::Vec2d> p) {
    if (p.size() < 3) return 0.0;
    std::sort(p.begin(), p.end(), [](const auto& a, const auto& b) {
        return a[0] < b[0] || (a[0] == b[0] && a[1] < b[1]);
    });
    auto cross = [](const openvdb::Vec2d& o, const openvdb::Vec2d& a, const openvdb::Vec2d& b) {
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    };
    std::vector<openvdb::Vec2d> h(2 * p.size());
    std::size_t k = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
        while (k >= 2 && cross(h[k - 2], h[k - 1], p[i]) <= 0) --k;
        h[k++] = p[i];
    }
    for (std::size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
        while (k >= t && cross(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
        h[k++] = p[i - 1];
    }
    h.resize(k - 1);
    double per = 0.0;
    for (std::size_t i = 0; i < h.size(); ++i) per += (h[(i + 1) % h.size()] - h[i]).length();
    return per;
}

double ellipsePerimeter(double a, double b) {
    // Ramanujan (1914): P ~ pi (a + b) (1 + 3h / (10 + sqrt(4 - 3h))), h = ((a-b)/(a+b))^2
    const double s = a + b;
    if (s <= 0.0) return 0.0;
    const double h = ((a - b) / s) * ((a - b) / s);
    return M_PI * s * (1.0 + 3.0 * h / (10.0 + std::sqrt(4.0 - 3.0 * h)));
}

}  // namespace femo::shape
