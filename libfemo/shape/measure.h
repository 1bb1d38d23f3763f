/// @file measure.h
/// @brief Measurements of implicit shapes and point sets: ray-to-surface distances, cross-section
/// perimeters, sampled volumes, convex-hull (tape-measure) perimeters, ellipse perimeters.
#pragma once

#include <openvdb/openvdb.h>

#include <vector>

#include "libfemo/shape/implicit.h"

namespace femo::shape {

/// @brief Distance from @a centre to the zero crossing of @a shape along the unit @a dir
/// (the shape must be negative at @a centre); @a maxR bounds the search.
double rayToSurface(const Shape& shape, const Vec3d& centre, const Vec3d& dir, double maxR);

/// @brief Perimeter and the two diameters (along @a u and @a v) of the cross-section of
/// @a shape in the plane through @a centre spanned by the unit vectors @a u, @a v, traced by
/// @a rays rays from the centre (the section must be star-shaped about it).
struct Section {
    double perimeter = 0.0;
    double diameterU = 0.0;
    double diameterV = 0.0;
};
Section measureSection(const Shape& shape, const Vec3d& centre, const Vec3d& u, const Vec3d& v,
                       double maxR, int rays = 720);

/// @brief Volume (mm^3) of {shape < 0} by midpoint sampling on a grid of step @a h over the
/// shape's bounds (TBB-parallel).
double sampledVolume(const Shape& shape, double h);

/// @brief Perimeter of the convex hull of 2-D points (Andrew's monotone chain): the length a
/// tape measure laid around the points takes.
double convexHullPerimeter(std::vector<openvdb::Vec2d> points);

/// @brief Perimeter of an ellipse with semi-axes @a a, @a b (Ramanujan's second
/// approximation, relative error < 1e-9 for the aspect ratios of heads and abdomens).
double ellipsePerimeter(double a, double b);

}  // namespace femo::shape
