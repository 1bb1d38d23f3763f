/// @file normals.h
/// @brief k-nearest-neighbour queries (nanoflann kD-tree) and PCA normals (section IV, step 1).
///
/// The normal of a sample is the eigenvector of the smallest eigenvalue of the covariance of its
/// k nearest neighbours (Hoppe et al., "Surface reconstruction from unorganized points",
/// SIGGRAPH 1992). Its sign is chosen outward: towards the boundary of the dilated label mask,
/// i.e. along the summed outward face normals (PointSamples::reference) of the neighbourhood.
#pragma once

#include <openvdb/openvdb.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "libfemo/surface/sampling.h"

namespace femo::surface {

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

/// @brief Least-squares plane of a point subset: centroid, unit normal (smallest eigenvector)
/// and the three eigenvalues of the covariance (ascending).
struct PlaneFit {
    openvdb::Vec3d centroid{0.0};
    openvdb::Vec3d normal{0.0, 0.0, 1.0};
    openvdb::Vec3d eigenvalues{0.0};
};
PlaneFit fitPlane(const std::vector<openvdb::Vec3d>& points,
                  const std::vector<std::uint32_t>& subset);

/// @brief The samples among the @a k nearest of sample @a i (itself excluded) that lie on its
/// own sheet, nearest first: those whose reference (face) normal points into the
/// half-space of the summed references of its 10 nearest. Why: on a 1 x 1 x 4 mm map k = 80
/// samples reach about 10 mm, farther than a thin layer (a 7 mm shell, a placenta) is thick,
/// and the far side's samples, facing the other way, would tilt the fit. The nearest 10 stay
/// within about 5 mm. Falls back to the plain k nearest if fewer than 3 qualify.
/// @param scratch buffers reused between calls (squared distances, candidates)
void sheetNeighbours(const PointIndex& index, const PointSamples& samples, std::size_t i,
                     std::size_t k, std::vector<std::uint32_t>& neighbours,
                     std::vector<std::uint32_t>& candidates, std::vector<double>& scratch);

/// @brief Neighbour lists of a sample set: row i holds up to @c width indices (nearest first,
/// the sample itself excluded), padded with kNone. Computed once and shared by the PCA normals
/// and the outlier passes, which need the same neighbourhoods.
struct NeighbourLists {
    static constexpr std::uint32_t kNone = std::uint32_t(-1);
    std::size_t width = 0;
    std::vector<std::uint32_t> ids;  ///< size() x width
    std::size_t size() const { return width ? ids.size() / width : 0; }
    const std::uint32_t* row(std::size_t i) const { return ids.data() + i * width; }
    /// @brief Follow PointSamples::keep(@a flags): drop the rows and the entries of the samples
    /// whose flag is false, renumber the rest (order preserved).
    void keep(const std::vector<char>& flags);
};

/// @brief sheetNeighbours() of every sample, @a width of them. TBB-parallel.
NeighbourLists sheetNeighbourLists(const PointSamples& samples, std::size_t width);

/// @brief Replace samples.normals by oriented PCA normals of the @a k nearest neighbours on
/// the sample's sheet (sheetNeighbours).
/// TBB-parallel.
/// @throw femo::InvalidInput naming "k" if @a k < 3; if k exceeds the number of samples
/// @param lists if given, the neighbourhoods to use (the first k - 1 present entries of each
/// row, plus the sample itself); else sheetNeighbours() of the samples as they are
void estimateNormals(PointSamples& samples, int k, const NeighbourLists* lists = nullptr);

}  // namespace femo::surface
