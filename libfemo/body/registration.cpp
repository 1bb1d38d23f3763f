#include "libfemo/body/registration.h"

#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <cstdio>

#include "libfemo/core/error.h"

namespace femo::body {

using shape::Mat3d;
using shape::Rigid;
using shape::Vec3d;

namespace {

/// Two maternal landmarks closer than this are taken for a duplicate (a point clicked twice).
constexpr double kMinSeparationMm = 1.0;

std::string mm(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.3g", v);
    return b;
}

/// The three maternal landmarks of a set (left head, right head, L3/L4), checked: present, no
/// two within kMinSeparationMm, triangle area at least @a minArea.
std::array<Vec3d, 3> maternalPoints(const io::Landmarks& lm, const std::string& what,
                                    double minArea) {
    std::array<Vec3d, 3> p;
    for (int i = 0; i < 3; ++i) {
        const char* name = io::kMaternalLandmarks[i];
        if (!lm.has(name))
            throw InvalidInput(Subject::file(what),
                               std::string("maternal landmark '") + name +
                                   "' is missing (registration needs femoral_head_left, "
                                   "femoral_head_right and l3_l4_disc)");
        p[i] = lm.at(name);
    }
    for (int i = 0; i < 3; ++i) {
        for (int j = i + 1; j < 3; ++j) {
            const double d = (p[i] - p[j]).length();
            if (d < kMinSeparationMm)
                throw InvalidInput(Subject::file(what),
                                   std::string("landmarks '") + io::kMaternalLandmarks[i] +
                                       "' and '" + io::kMaternalLandmarks[j] + "' are " + mm(d) +
                                       " mm apart: duplicated (at least " + mm(kMinSeparationMm) +
                                       " mm expected)");
        }
    }
    const double area = 0.5 * (p[0] - p[1]).cross(p[2] - p[1]).length();
    if (area < minArea)
        throw InvalidInput(Subject::file(what),
                           "the three maternal landmarks are collinear: triangle area " + mm(area) +
                               " mm^2 < minTriangleAreaMm2 " + mm(minArea) + " mm^2");
    return p;
}

/// Rodrigues' formula for the rotation about v = a x b by the angle between the unit vectors a
/// and b: R = I + [v]x + [v]x^2 (1 - cos) / sin^2 = I + [v]x + [v]x^2 / (1 + a.b) (e.g. Murray,
/// Li & Sastry, "A mathematical introduction to robotic manipulation", 1994, sec. 2.2).
/// Well conditioned for a.b >= 0, which is the only way it is called.
Mat3d rodrigues(const Vec3d& a, const Vec3d& b) {
    const Vec3d v = a.cross(b);
    const double k = 1.0 / (1.0 + a.dot(b));
    Mat3d vx(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0);
    return Mat3d::identity() + vx + (vx * vx) * k;
}

/// A unit vector perpendicular to the unit @a a.
Vec3d perpendicular(const Vec3d& a) {
    const Vec3d e = std::abs(a[0]) < 0.6 ? Vec3d(1, 0, 0) : Vec3d(0, 1, 0);
    return (e - a * e.dot(a)).unitSafe();
}

/// The rotation of the method (Bibin et al. 2010, sec. V.A) taking the UFU's pelvis onto the
/// body's, applied about the origin (the midpoints are matched by the caller).
Mat3d methodRotation(const std::array<Vec3d, 3>& u, const std::array<Vec3d, 3>& b,
                     const std::string& what) {
    const Vec3d mu = 0.5 * (u[0] + u[1]), mb = 0.5 * (b[0] + b[1]);
    const Vec3d au = (u[0] - u[1]).unitSafe(), ab = (b[0] - b[1]).unitSafe();
    // 1. the UFU's femoral-head axis onto the body's, by the minimal rotation
    const Mat3d r1 = minimalRotation(au, ab);
    // 2. about that axis, the UFU's L3/L4 into the body's half-plane: the signed angle between
    // the components of the two L3/L4 offsets perpendicular to the axis
    Vec3d pu = r1 * (u[2] - mu), pb = b[2] - mb;
    pu -= ab * pu.dot(ab);
    pb -= ab * pb.dot(ab);
    const double tiny = 1e-9 * (b[0] - b[1]).length();
    if (pu.length() <= tiny || pb.length() <= tiny)
        throw SolverError(Subject::file(what),
                          "the L3/L4 point lies on the femoral-head axis: the rotation "
                          "about the axis is undetermined");
    const double phi = std::atan2(ab.dot(pu.cross(pb)), pu.dot(pb));
    return shape::rotationAbout(ab, phi) * r1;
}

/// The least-squares rotation of the pairs (u_i -> b_i) about their centroids (Kabsch 1976,
/// Acta Cryst. A32:922; Arun, Huang & Blostein 1987, IEEE PAMI 9:698, with Umeyama's 1991
/// reflection fix): H = sum (u_i - u0)(b_i - b0)^T = U S V^T, R = V diag(1, 1, d) U^T with
/// d = sign det(V U^T). Three points span a plane, so s3 = 0 always; s2 = 0 (collinear or
/// coincident points) leaves the rotation undetermined.
Mat3d kabschRotation(const std::array<Vec3d, 3>& u, const std::array<Vec3d, 3>& b,
                     const std::string& what) {
    const Vec3d u0 = (u[0] + u[1] + u[2]) / 3.0, b0 = (b[0] + b[1] + b[2]) / 3.0;
    Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
    for (int i = 0; i < 3; ++i) {
        const Vec3d p = u[i] - u0, q = b[i] - b0;
        h += Eigen::Vector3d(p[0], p[1], p[2]) * Eigen::Vector3d(q[0], q[1], q[2]).transpose();
    }
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Eigen::Vector3d s = svd.singularValues();  // decreasing
    // JacobiSVD reports no failure; check what it returned instead
    if (!s.allFinite() || !(s(1) > 1e-12 * s(0)))
        throw SolverError(Subject::file(what),
                          "least-squares registration: the landmark configuration is "
                          "degenerate (singular values " +
                              mm(s(0)) + ", " + mm(s(1)) + ", " + mm(s(2)) + ")");
    const Eigen::Matrix3d uu = svd.matrixU(), vv = svd.matrixV();
    Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
    if ((vv * uu.transpose()).determinant() < 0.0) d(2, 2) = -1.0;  // a reflection: flip v3
    const Eigen::Matrix3d r = vv * d * uu.transpose();
    Mat3d out;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) out(i, j) = r(i, j);
    return out;
}

void checkOptions(const RegistrationOptions& o) {
    if (!(o.maxResidualMm > 0.0) || !std::isfinite(o.maxResidualMm))
        throw InvalidInput(Subject::parameter("maxResidualMm"), "must be a positive number of mm");
    if (!(o.minTriangleAreaMm2 >= 0.0) || !std::isfinite(o.minTriangleAreaMm2))
        throw InvalidInput(Subject::parameter("minTriangleAreaMm2"),
                           "must be a non-negative number of mm^2");
}

}  // namespace

Mat3d minimalRotation(const Vec3d& from, const Vec3d& to) {
    const Vec3d a = from.unitSafe(), b = to.unitSafe();
    if (a.dot(b) >= 0.0) return rodrigues(a, b);
    // Obtuse: a half turn about n (n perpendicular to a) takes a to -a exactly, and Rodrigues
    // takes -a to b, well conditioned. With n along a x b this is the minimal rotation about
    // a x b (rot(k, theta - pi) rot(k, pi)); for antiparallel a, b (a x b vanishes) any n will
    // do, which is the half turn the minimal rotation degenerates to.
    Vec3d n = a.cross(b);
    n -= a * n.dot(a);
    n = n.length() > 1e-12 ? n.unit() : perpendicular(a);
    Mat3d half;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) half(i, j) = 2.0 * n[i] * n[j] - (i == j ? 1.0 : 0.0);
    return rodrigues(-a, b) * half;
}

Mat3d pelvicFrame(const io::Landmarks& landmarks, const std::string& what) {
    const auto p = maternalPoints(landmarks, what, RegistrationOptions{}.minTriangleAreaMm2);
    const Vec3d m = 0.5 * (p[0] + p[1]);
    const Vec3d x = (p[0] - p[1]).unit();
    // z: M -> L3/L4 without its component along x; then x is exactly the hint, y = z x x
    return shape::frameFromAxes(p[2] - m - x * (p[2] - m).dot(x), x);
}

Registration registerLandmarks(const io::Landmarks& ufu, const io::Landmarks& body,
                               const RegistrationOptions& o) {
    checkOptions(o);
    const auto u = maternalPoints(ufu, o.ufuName, o.minTriangleAreaMm2);
    const auto b = maternalPoints(body, o.bodyName, o.minTriangleAreaMm2);
    Registration r;
    if (o.method == RegistrationMethod::Method) {
        r.method = "method";
        r.transform.rotation = methodRotation(u, b, o.ufuName);
        // the femoral-head midpoints coincide
        r.transform.translation =
            0.5 * (b[0] + b[1]) - r.transform.rotation * (0.5 * (u[0] + u[1]));
    } else {
        r.method = "least_squares";
        r.transform.rotation = kabschRotation(u, b, o.ufuName);
        // the centroids coincide (the least-squares translation)
        r.transform.translation =
            (b[0] + b[1] + b[2]) / 3.0 - r.transform.rotation * ((u[0] + u[1] + u[2]) / 3.0);
    }
    double sum2 = 0.0;
    std::string worst;
    for (int i = 0; i < 3; ++i) {
        const double e = (r.transform.apply(u[i]) - b[i]).length();
        r.residualMm[io::kMaternalLandmarks[i]] = e;
        sum2 += e * e;
        if (e >= r.maxResidualMm) {
            r.maxResidualMm = e;
            worst = io::kMaternalLandmarks[i];
        }
    }
    r.rmsMm = std::sqrt(sum2 / 3.0);
    if (r.maxResidualMm > o.maxResidualMm)
        throw InvalidInput(Subject::file(o.ufuName),
                           "the mother's pelvis in the images and the body's (" + o.bodyName +
                               ") differ too much for a rigid fit: landmark '" + worst + "' is " +
                               mm(r.maxResidualMm) + " mm off after registration (" + r.method +
                               "), above the tolerance maxResidualMm " + mm(o.maxResidualMm) +
                               " mm");
    return r;
}

nlohmann::json Registration::toJson() const {
    nlohmann::json rows = nlohmann::json::array();
    for (int i = 0; i < 3; ++i)
        rows.push_back(
            {transform.rotation(i, 0), transform.rotation(i, 1), transform.rotation(i, 2)});
    const Vec3d& t = transform.translation;
    return {{"method", method},          {"rotation", rows}, {"translation_mm", {t[0], t[1], t[2]}},
            {"residual_mm", residualMm}, {"rms_mm", rmsMm},  {"max_residual_mm", maxResidualMm}};
}

io::Landmarks transformLandmarks(const io::Landmarks& landmarks, const Rigid& rigid) {
    io::Landmarks out;
    for (const auto& [name, p] : landmarks.points) out.points[name] = rigid.apply(p);
    return out;
}

void applyRigid(openvdb::GridBase& grid, const Rigid& rigid) {
    // OpenVDB maps row vectors (x = [ijk 1] M), so x' = R x + t is [x 1] times the matrix with
    // R^T in its upper 3x3 and t in its last row; postMult appends it after the grid's map.
    openvdb::Mat4d m = openvdb::Mat4d::identity();
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) m(i, j) = rigid.rotation(j, i);
    m.setTranslation(rigid.translation);
    // a copy: grids may share one transform object, and only this grid moves
    openvdb::math::Transform::Ptr xf = grid.transform().copy();
    xf->postMult(m);
    grid.setTransform(xf);
}

Rigid defaultPelvicPlacement(const io::Landmarks& body, const openvdb::Vec3d& ufuCentroid,
                             const PelvicPlacementOptions& o) {
    const std::string what = "bodyLandmarks";
    const Mat3d f = pelvicFrame(body, what);
    const Vec3d l = body.at("femoral_head_left"), r = body.at("femoral_head_right");
    const Vec3d m = 0.5 * (l + r), d = body.at("l3_l4_disc");
    const Vec3d posterior(f(0, 1), f(1, 1), f(2, 1));
    const Vec3d target =
        m + o.superiorFraction * (d - m) - o.anteriorFraction * (l - r).length() * posterior;
    return Rigid{f, target - f * ufuCentroid};
}

}  // namespace femo::body
