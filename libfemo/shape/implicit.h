/// @file implicit.h
/// @brief Implicit primitives with exact (or near-exact) signed distance, their CSG, and rigid
/// maps: the shape layer below the phantom, body, fat and fetus stages.
///
/// Every shape answers distance(p): negative inside, world millimetres. The primitives are
/// exact Euclidean signed distances (sphere, capsule, round cone, oriented box, half-space,
/// ellipsoid by Eberly's robust root finder), except the superquadric whose value near its
/// surface is the first-order distance g/|grad g| refined by one Newton step (error
/// O(d^2 * curvature), exact on the surface) and, beyond a fifth of its least semi-axis, the
/// conservative g / max|grad g| (exact in sign, 1-Lipschitz). CSG keeps the zero set exact: union =
/// min, intersection = max, subtraction = max(a, -b); the smooth union is Quilez's polynomial
/// smooth minimum, whose zero set is the blended surface and whose value is 1-Lipschitz (a convex
/// combination of the gradients).
///
/// Every shape also has conservative world bounds of its inside region, which the samplers use
/// to skip work, and a Lipschitz constant (1 for exact distances) used to cull whole blocks:
/// if |distance(c)| > L * r, the ball of radius r around c is entirely outside (or inside).
#pragma once

#include <openvdb/openvdb.h>

#include <memory>
#include <vector>

namespace femo::shape {

using Vec3d = openvdb::Vec3d;
using Mat3d = openvdb::Mat3d;
using BBoxd = openvdb::BBoxd;

/// A signed-distance shape (negative inside, mm).
class Shape {
  public:
    virtual ~Shape() = default;
    /// @brief Signed distance (or a 1-Lipschitz-bounded estimate, see lipschitz()) at @a p.
    virtual double distance(const Vec3d& p) const = 0;
    /// @brief Conservative world bounds of the inside region (may be huge for half-spaces).
    virtual BBoxd bounds() const = 0;
    /// @brief Upper bound of |grad distance| (1 for exact Euclidean distances).
    virtual double lipschitz() const { return 1.0; }
};
using ShapePtr = std::shared_ptr<const Shape>;

/// A rigid map local -> world: x_world = rotation * x_local + translation.
struct Rigid {
    Mat3d rotation = Mat3d::identity();
    Vec3d translation{0.0, 0.0, 0.0};
    Vec3d apply(const Vec3d& p) const { return rotation * p + translation; }
    Vec3d applyDir(const Vec3d& d) const { return rotation * d; }
};

/// @brief Distance from @a p to the box @a b (0 inside): a lower bound of the distance to any
/// shape whose bounds are @a b.
double distanceToBox(const BBoxd& b, const Vec3d& p);

/// @brief Rotation matrix (column k = local axis k in world coordinates) from two directions:
/// local z along @a zAxis, local x as close as possible to @a xHint.
Mat3d frameFromAxes(const Vec3d& zAxis, const Vec3d& xHint);

/// @brief The matrix whose columns are @a x, @a y, @a z (a frame's local axes in world
/// coordinates, when they are orthonormal).
Mat3d matrixFromColumns(const Vec3d& x, const Vec3d& y, const Vec3d& z);

/// @brief Column @a k of @a m.
inline Vec3d column(const Mat3d& m, int k) {
    return Vec3d(m(0, k), m(1, k), m(2, k));
}

/// @brief Rotation of @a angleRad about the unit @a axis (right-handed).
Mat3d rotationAbout(const Vec3d& axis, double angleRad);

/// @brief Exact signed distance from a point to an axis-aligned ellipsoid with semi-axes
/// @a e (any order) centred at the origin (Eberly 2013, "Distance from a point to an
/// ellipse, an ellipsoid, or a hyperellipsoid", Geometric Tools; bisection on the root of
/// the Lagrange condition, robust for all inputs).
double ellipsoidDistance(const Vec3d& e, const Vec3d& p);

/// @brief Exact signed distance to an axis-aligned ellipse (semi-axes a, b) in 2-D.
double ellipseDistance(double a, double b, double x, double y);

/// Sphere of radius @a r.
ShapePtr sphere(const Vec3d& centre, double r);
/// Capsule: all points within @a r of the segment ab.
ShapePtr capsule(const Vec3d& a, const Vec3d& b, double r);
/// Round cone (tapered capsule): spheres of radii ra at a and rb at b and their tangent cone
/// (Quilez's exact formula; requires |ra - rb| < |b - a|, otherwise the larger sphere).
ShapePtr roundCone(const Vec3d& a, const Vec3d& b, double ra, double rb);
/// Ellipsoid centred at @a centre, local axes = columns of @a rotation, semi-axes @a semi.
ShapePtr ellipsoid(const Vec3d& centre, const Mat3d& rotation, const Vec3d& semi);
/// Oriented box (exact distance), half sizes @a half along the columns of @a rotation.
ShapePtr orientedBox(const Vec3d& centre, const Mat3d& rotation, const Vec3d& half);
/// Superquadric (superellipsoid) |x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1) <= 1
/// in its local frame (Barr 1981); near-exact distance (see the file comment).
ShapePtr superquadric(const Vec3d& centre, const Mat3d& rotation, const Vec3d& semi, double e1,
                      double e2);

/// Union (min) of @a children.
ShapePtr unite(std::vector<ShapePtr> children);
/// Polynomial smooth union of @a children with blend radius @a k mm (k = 0: plain union).
ShapePtr smoothUnion(std::vector<ShapePtr> children, double k);
/// Intersection (max).
ShapePtr intersect(std::vector<ShapePtr> children);
/// @a a minus the union of @a holes.
ShapePtr subtract(ShapePtr a, std::vector<ShapePtr> holes);
/// The shape grown by @a amount mm (negative shrinks); exact offset of an exact distance.
ShapePtr offset(ShapePtr a, double amount);

/// @brief Polynomial smooth minimum (Quilez): min(a,b) - h^2 k/4, h = max(k-|a-b|,0)/k.
inline double smoothMin(double a, double b, double k) {
    if (k <= 0.0) return a < b ? a : b;
    const double h = std::max(k - std::abs(a - b), 0.0) / k;
    return std::min(a, b) - h * h * k * 0.25;
}

}  // namespace femo::shape
