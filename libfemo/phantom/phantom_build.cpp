// The helpers of phantom_build.h shared by the MRI and ultrasound builders.
#include "libfemo/phantom/phantom_build.h"

#include <cmath>
#include <string>

#include "libfemo/core/error.h"

namespace femo::phantom::detail {

using namespace femo::shape;

double atZ(const growth::ChartValue& v, double z) {
    // 1.6448536269514722: the standard normal quantile of 0.95
    return z >= 0.0 ? v.median + z * (v.p95 - v.median) / 1.6448536269514722
                    : v.median + z * (v.median - v.p5) / 1.6448536269514722;
}

json chartJson(double value, const growth::ChartValue& c, const char* source) {
    return json{{"value", value},     {"chart_median", c.median},           {"chart_p5", c.p5},
                {"chart_p95", c.p95}, {"within_p5_p95", c.contains(value)}, {"source", source}};
}

std::vector<Vec3d> surfacePoints(const Shape& shape, double h) {
    std::vector<Vec3d> pts;
    const BBoxd b = shape.bounds();
    const double e = 1e-3 * h;
    for (double z = b.min()[2] + 0.5 * h; z < b.max()[2]; z += h) {
        for (double y = b.min()[1] + 0.5 * h; y < b.max()[1]; y += h) {
            for (double x = b.min()[0] + 0.5 * h; x < b.max()[0]; x += h) {
                Vec3d p(x, y, z);
                double d = shape.distance(p);
                if (std::abs(d) > 0.5 * h) continue;
                for (int it = 0; it < 3 && std::abs(d) > 1e-4 * h; ++it) {
                    Vec3d g;
                    for (int k = 0; k < 3; ++k) {
                        Vec3d a = p, c = p;
                        a[k] += e;
                        c[k] -= e;
                        g[k] = (shape.distance(a) - shape.distance(c)) / (2 * e);
                    }
                    const double gl = g.lengthSqr();
                    if (gl < 1e-12) break;
                    p -= g * (d / gl);
                    d = shape.distance(p);
                }
                pts.push_back(p);
            }
        }
    }
    return pts;
}

Vec3d placentaDirection(PlacentaSite s) {
    switch (s) {
        case PlacentaSite::Anterior:
            return Vec3d(0, -1, 0);
        case PlacentaSite::Posterior:
            return Vec3d(0, 1, 0);
        case PlacentaSite::Fundal:
            return Vec3d(0, 0, 1);
        case PlacentaSite::Left:
            return Vec3d(1, 0, 0);
        case PlacentaSite::Right:
            return Vec3d(-1, 0, 0);
    }
    return Vec3d(0, -1, 0);
}

Mat3d presentationRotation(Presentation p) {
    // Cephalic unless another presentation is named (the switch covers every enumerator).
    const double c = std::cos(M_PI / 6.0), s = std::sin(M_PI / 6.0);
    Vec3d zf(0, 0, -1), yf(c, -s, 0);
    switch (p) {
        case Presentation::Cephalic:  // vertex down, back to the mother's left-anterior (LOA)
            zf = Vec3d(0, 0, -1);
            yf = Vec3d(c, -s, 0);
            break;
        case Presentation::Breech:  // head in the fundus, back left-anterior
            zf = Vec3d(0, 0, 1);
            yf = Vec3d(c, -s, 0);
            break;
        case Presentation::Transverse:  // head to the mother's left, back anterior
            zf = Vec3d(1, 0, 0);
            yf = Vec3d(0, -1, 0);
            break;
    }
    return matrixFromColumns(yf.cross(zf), yf, zf);
}

void addTissue(Phantom& ph, const TissueTable& table, int id, ShapePtr shape) {
    const Tissue* t = table.byId(id);
    if (!t)
        throw InvalidInput(Subject::file(table.source()),
                           "tissue table lacks id " + std::to_string(id));
    ph.tissues.push_back({id, t->name, t->priority, std::move(shape)});
}

double tissueDensity(const TissueTable& table, int id) {
    const Tissue* t = table.byId(id);
    return t ? t->densityKgM3 / 1000.0 : 1.0;  // g/ml
}

}  // namespace femo::phantom::detail
