#include "transform.h"

#include <openvdb/math/Maps.h>

#include <cmath>

#include "error.h"
#include "metadata.h"
#include "text.h"

namespace femo {

openvdb::Vec3d ImageGeometry::indexToWorld(const openvdb::Vec3d& ijk) const {
    openvdb::Vec3d x = origin;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) x[r] += direction(r, c) * spacing[c] * ijk[c];
    return x;
}

openvdb::Vec3d ImageGeometry::worldToIndex(const openvdb::Vec3d& xyz) const {
    openvdb::Mat3d m;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) m(r, c) = direction(r, c) * spacing[c];
    return m.inverse() * (xyz - origin);
}

openvdb::math::Transform::Ptr makeTransform(const ImageGeometry& g) {
    for (int k = 0; k < 3; ++k) {
        if (!(g.spacing[k] > 0.0) || !std::isfinite(g.spacing[k])) {
            throw InvalidInput(Subject::none(), "voxel spacing must be positive and finite");
        }
    }
    if (std::abs(g.direction.det()) < 1e-9)
        throw InvalidInput(Subject::none(), "direction cosines are singular");
    // Row-vector affine map (OpenVDB): world = index * M, so row k of M is the world vector of
    // index axis k: spacing_k times column k of ITK's direction matrix.
    openvdb::Mat4d m = openvdb::Mat4d::identity();
    for (int k = 0; k < 3; ++k) {
        for (int r = 0; r < 3; ++r) m(k, r) = g.direction(r, k) * g.spacing[k];
        m(3, k) = g.origin[k];
    }
    // An AffineMap keeps the matrix exactly as given (createLinearTransform would simplify to
    // scale maps, which is fine too, but the affine form round-trips oblique matrices bit for bit).
    try {
        auto map = std::make_shared<openvdb::math::AffineMap>(m);
        return std::make_shared<openvdb::math::Transform>(map);
    } catch (const openvdb::ArithmeticError&) {
        // OpenVDB's own, stricter test (a nearly singular spacing-times-direction matrix).
        throw InvalidInput(Subject::none(),
                           "voxel axes are nearly singular (spacing times direction)");
    }
}

ImageGeometry geometryFromTransform(const openvdb::math::Transform& transform,
                                    const openvdb::Coord& size) {
    if (!transform.isLinear()) throw InvalidInput(Subject::none(), "grid transform is not affine");
    const openvdb::Mat4d m = transform.baseMap()->getAffineMap()->getMat4();
    ImageGeometry g;
    g.size = size;
    for (int k = 0; k < 3; ++k) {
        const openvdb::Vec3d axis(m(k, 0), m(k, 1), m(k, 2));
        g.spacing[k] = axis.length();
        for (int r = 0; r < 3; ++r) g.direction(r, k) = axis[r] / g.spacing[k];
        g.origin[k] = m(3, k);
    }
    // Snap direction cosines that are exactly axis-aligned up to rounding (keeps 1.0 and 0.0
    // exact for the common case; oblique directions are left as computed).
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
            double& d = g.direction(r, c);
            if (std::abs(d) < 1e-15) d = 0.0;
            if (std::abs(std::abs(d) - 1.0) < 1e-15) d = d > 0 ? 1.0 : -1.0;
        }
    return g;
}

ImageGeometry geometryOfGrid(const openvdb::GridBase& grid) {
    if (auto m = grid.getMetadata<openvdb::Vec3IMetadata>(meta::kImageSize)) {
        const auto v = m->value();
        return geometryFromTransform(grid.constTransform(), openvdb::Coord(v[0], v[1], v[2]));
    }
    const openvdb::CoordBBox box = grid.evalActiveVoxelBoundingBox();
    ImageGeometry g =
        geometryFromTransform(grid.constTransform(), box.empty() ? openvdb::Coord(0) : box.dim());
    if (!box.empty()) g.origin = grid.constTransform().indexToWorld(box.min());
    return g;
}

openvdb::math::Transform::Ptr makeIsotropicTransform(double voxelMm) {
    if (!(voxelMm > 0.0) || !std::isfinite(voxelMm)) {
        throw InvalidInput(Subject::none(),
                           "voxel size must be positive, got " + formatNumber(voxelMm));
    }
    return openvdb::math::Transform::createLinearTransform(voxelMm);
}

openvdb::BBoxd worldBounds(const openvdb::math::Transform& transform, const openvdb::CoordBBox& box,
                           double pad) {
    openvdb::BBoxd world;
    if (box.empty()) return world;
    for (int c = 0; c < 8; ++c) {
        const openvdb::Vec3d corner((c & 1) ? box.max().x() + pad : box.min().x() - pad,
                                    (c & 2) ? box.max().y() + pad : box.min().y() - pad,
                                    (c & 4) ? box.max().z() + pad : box.min().z() - pad);
        world.expand(transform.indexToWorld(corner));
    }
    return world;
}

double voxelVolume(const openvdb::math::Transform& transform) {
    const openvdb::Mat4d m = transform.baseMap()->getAffineMap()->getMat4();
    return std::abs(m.getMat3().det());
}

}  // namespace femo
