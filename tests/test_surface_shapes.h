/// @file test_surface_shapes.h
/// @brief Analytic shapes (sphere, torus, capsule, spherical shell) with exact distance
/// functions, sampled into anisotropic, oblique label maps; shared by the surface tests and
/// bench/bench_surface.cpp (header only).
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/tools/SignedFloodFill.h>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/transform.h"

namespace femo::test {

/// An analytic solid: signed distance (negative inside), bounds, exact volume and genus.
struct Shape {
    std::string name;
    std::function<double(const openvdb::Vec3d&)> sdf;
    openvdb::BBoxd bounds;
    double volume = 0.0;  ///< mm^3
    int genus = 0;
    int components = 1;  ///< closed surfaces bounding it

    /// Outward unit normal (central differences of the distance).
    openvdb::Vec3d normal(const openvdb::Vec3d& p) const {
        const double e = 1e-4;
        openvdb::Vec3d g;
        for (int a = 0; a < 3; ++a) {
            openvdb::Vec3d d(0.0);
            d[a] = e;
            g[a] = sdf(p + d) - sdf(p - d);
        }
        return g.unitSafe();
    }
};

inline Shape sphere(const openvdb::Vec3d& c, double R) {
    Shape s;
    s.name = "sphere";
    s.sdf = [c, R](const openvdb::Vec3d& p) { return (p - c).length() - R; };
    s.bounds = openvdb::BBoxd(c - openvdb::Vec3d(R), c + openvdb::Vec3d(R));
    s.volume = 4.0 / 3.0 * M_PI * R * R * R;
    return s;
}

/// Torus of major radius R, minor radius r, around unit axis @a axis.
inline Shape torus(const openvdb::Vec3d& c, openvdb::Vec3d axis, double R, double r) {
    axis.normalize();
    Shape s;
    s.name = "torus";
    s.sdf = [c, axis, R, r](const openvdb::Vec3d& p) {
        const openvdb::Vec3d d = p - c;
        const double h = d.dot(axis);
        const double q = (d - h * axis).length() - R;
        return std::sqrt(q * q + h * h) - r;
    };
    s.bounds = openvdb::BBoxd(c - openvdb::Vec3d(R + r), c + openvdb::Vec3d(R + r));
    s.volume = 2.0 * M_PI * M_PI * R * r * r;
    s.genus = 1;
    return s;
}

/// Capsule: the points within r of segment [a, b].
inline Shape capsule(const openvdb::Vec3d& a, const openvdb::Vec3d& b, double r) {
    Shape s;
    s.name = "capsule";
    s.sdf = [a, b, r](const openvdb::Vec3d& p) {
        const openvdb::Vec3d ab = b - a;
        const double t = std::clamp((p - a).dot(ab) / ab.lengthSqr(), 0.0, 1.0);
        return (p - (a + t * ab)).length() - r;
    };
    openvdb::BBoxd box(a, a);
    box.expand(b);
    box.expand(r);
    s.bounds = box;
    s.volume = M_PI * r * r * (b - a).length() + 4.0 / 3.0 * M_PI * r * r * r;
    return s;
}

/// Spherical shell between radii Ri and Ro (two surfaces).
inline Shape shell(const openvdb::Vec3d& c, double Ri, double Ro) {
    Shape s;
    s.name = "shell";
    s.sdf = [c, Ri, Ro](const openvdb::Vec3d& p) {
        const double d = (p - c).length();
        return std::max(d - Ro, Ri - d);
    };
    s.bounds = openvdb::BBoxd(c - openvdb::Vec3d(Ro), c + openvdb::Vec3d(Ro));
    s.volume = 4.0 / 3.0 * M_PI * (Ro * Ro * Ro - Ri * Ri * Ri);
    s.components = 2;
    return s;
}

/// Rotation matrix (ITK direction: columns are the index axes) of @a degrees about @a axis.
inline openvdb::Mat3d rotation(openvdb::Vec3d axis, double degrees) {
    axis.normalize();
    openvdb::Mat3d m;
    m.setToRotation(axis, degrees * M_PI / 180.0);
    return m;
}

/// @brief Label map of @a shape: a voxel is @a label where the distance at its centre is
/// negative. The image box covers the shape with @a margin mm; femo:image_size is set.
inline openvdb::Int32Grid::Ptr labelMapOf(const Shape& shape, const openvdb::Vec3d& spacing,
                                          const openvdb::Mat3d& direction, int label = 1,
                                          double margin = 6.0,
                                          ImageGeometry* geometryOut = nullptr) {
    ImageGeometry g;
    g.spacing = spacing;
    g.direction = direction;
    g.origin = openvdb::Vec3d(0.0);
    // Index box of the world box (through the provisional geometry), then shift the origin.
    openvdb::BBoxd wb = shape.bounds;
    wb.expand(margin);
    openvdb::Vec3d lo(1e300), hi(-1e300);
    for (int c = 0; c < 8; ++c) {
        const openvdb::Vec3d w((c & 1) ? wb.max()[0] : wb.min()[0],
                               (c & 2) ? wb.max()[1] : wb.min()[1],
                               (c & 4) ? wb.max()[2] : wb.min()[2]);
        const openvdb::Vec3d i = g.worldToIndex(w);
        lo = openvdb::math::minComponent(lo, i);
        hi = openvdb::math::maxComponent(hi, i);
    }
    // Half-integer offset so slices do not line up with the shape's centre.
    g.origin = g.indexToWorld(openvdb::Vec3d(std::floor(lo[0]) + 0.37, std::floor(lo[1]) + 0.21,
                                             std::floor(lo[2]) + 0.43));
    g.size = openvdb::Coord(int(std::ceil(hi[0] - lo[0])) + 2, int(std::ceil(hi[1] - lo[1])) + 2,
                            int(std::ceil(hi[2] - lo[2])) + 2);
    auto grid = openvdb::Int32Grid::create(0);
    grid->setName("labels");
    grid->setTransform(makeTransform(g));
    auto acc = grid->getAccessor();
    for (int i = 0; i < g.size[0]; ++i)
        for (int j = 0; j < g.size[1]; ++j)
            for (int k = 0; k < g.size[2]; ++k) {
                const openvdb::Vec3d w = g.indexToWorld(openvdb::Vec3d(i, j, k));
                if (shape.sdf(w) < 0.0) acc.setValue(openvdb::Coord(i, j, k), label);
            }
    grid->insertMeta(meta::kImageSize,
                     openvdb::Vec3IMetadata(openvdb::Vec3i(g.size[0], g.size[1], g.size[2])));
    if (geometryOut) *geometryOut = g;
    return grid;
}

/// @brief Fine triangulation of the shape's zero level (sparse narrow band at @a voxel mm).
inline TriangleMesh truthMesh(const Shape& shape, double voxel = 0.2) {
    auto grid = openvdb::FloatGrid::create(float(3 * voxel));
    grid->setTransform(openvdb::math::Transform::createLinearTransform(voxel));
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    auto acc = grid->getAccessor();
    const double cell = 8 * voxel;  // coarse cells of 8 voxels
    openvdb::BBoxd b = shape.bounds;
    b.expand(2 * cell);
    const openvdb::Coord lo = openvdb::Coord::floor(b.min() / cell),
                         hi = openvdb::Coord::floor(b.max() / cell);
    for (int x = lo.x(); x <= hi.x(); ++x)
        for (int y = lo.y(); y <= hi.y(); ++y)
            for (int z = lo.z(); z <= hi.z(); ++z) {
                const openvdb::Vec3d c = (openvdb::Vec3d(x, y, z) + openvdb::Vec3d(0.5)) * cell;
                if (std::abs(shape.sdf(c)) > cell) continue;
                for (int i = 0; i < 8; ++i)
                    for (int j = 0; j < 8; ++j)
                        for (int k = 0; k < 8; ++k) {
                            const openvdb::Coord ijk(x * 8 + i, y * 8 + j, z * 8 + k);
                            const double d = shape.sdf(ijk.asVec3d() * voxel);
                            if (std::abs(d) < 3 * voxel) acc.setValue(ijk, float(d));
                        }
            }
    openvdb::tools::signedFloodFill(grid->tree());
    return meshFromLevelSet(*grid);
}

/// The surface benchmarks' shapes (bench_surface, bench_peer_cgal): sphere R 20, torus 24 / 9,
/// capsule r 10 oblique, 7 mm spherical shell 23-30.
inline std::vector<Shape> benchShapes() {
    const openvdb::Vec3d c(3.3, -7.1, 12.9);
    return {
        sphere(c, 20.0),
        torus(c, openvdb::Vec3d(0.3, 0.2, 1.0), 24.0, 9.0),
        capsule(c + openvdb::Vec3d(-20, -8, -17), c + openvdb::Vec3d(20, 8, 17), 10.0),
        shell(c, 23.0, 30.0),
    };
}

/// A label-map geometry of the surface benchmarks.
struct BenchGrid {
    std::string name;
    openvdb::Vec3d spacing;
    openvdb::Mat3d direction;
};

/// MRI 1 x 1 x 4 mm axial and 27 degrees oblique, US 0.6 mm isotropic tilted 15 degrees.
inline std::vector<BenchGrid> benchGrids() {
    return {
        {"mri-axial", {1, 1, 4}, openvdb::Mat3d::identity()},
        {"mri-oblique", {1, 1, 4}, rotation(openvdb::Vec3d(1, 2, 0), 27.0)},
        {"us", {0.6, 0.6, 0.6}, rotation(openvdb::Vec3d(0, 1, 1), 15.0)},
    };
}

/// @brief The benchmark cases: for every shape of benchShapes() and grid of benchGrids() whose
/// names @a wantShape and @a wantGrid accept, calls @a f(shape, truth, grid, labels) with the
/// shape's truth mesh (0.2 mm) and its label map on that grid (label 20).
template <typename ShapeFilter, typename GridFilter, typename F>
void forEachBenchCase(ShapeFilter&& wantShape, GridFilter&& wantGrid, F&& f) {
    const std::vector<BenchGrid> grids = benchGrids();
    for (const Shape& shape : benchShapes()) {
        if (!wantShape(shape.name)) continue;
        const TriangleMesh truth = truthMesh(shape, 0.2);
        for (const BenchGrid& g : grids) {
            if (!wantGrid(g.name)) continue;
            const openvdb::Int32Grid::Ptr labels = labelMapOf(shape, g.spacing, g.direction, 20);
            f(shape, truth, g, labels);
        }
    }
}

}  // namespace femo::test
