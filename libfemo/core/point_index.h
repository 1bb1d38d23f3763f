/// @file point_index.h
/// @brief k-nearest-neighbour and radius queries over a point array (nanoflann kD-tree), for
/// every stage that needs them (surface sampling and normals, fetal skin-weight transfer).
#pragma once

#include <openvdb/openvdb.h>

#include <cstdint>
#include <memory>
#include <vector>

namespace femo {

/// @brief Static kD-tree over a point array (nanoflann, L2 metric). The points must outlive it.
///
/// nanoflann's L2 metric takes and returns SQUARED distances; this wrapper takes radii and
/// returns squared distances, named as such.
class PointIndex {
  public:
    explicit PointIndex(const std::vector<openvdb::Vec3d>& points);
    ~PointIndex();
    PointIndex(const PointIndex&) = delete;
    PointIndex& operator=(const PointIndex&) = delete;

    /// @brief The @a k nearest points of @a q (fewer if the set is smaller), nearest first.
    void knn(const openvdb::Vec3d& q, std::size_t k, std::vector<std::uint32_t>& indices,
             std::vector<double>& squaredDistances) const;
    /// @brief All points within @a radius of @a q (unsorted), with squared distances.
    void radius(const openvdb::Vec3d& q, double radius, std::vector<std::uint32_t>& indices,
                std::vector<double>& squaredDistances) const;
    std::size_t size() const;
    const std::vector<openvdb::Vec3d>& points() const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace femo
