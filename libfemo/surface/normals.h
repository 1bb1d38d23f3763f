/// @file normals.h
/// @brief PCA normals (section IV, step 1).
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

#include "libfemo/core/point_index.h"
#include "libfemo/surface/sampling.h"

namespace femo::surface {

/// The kD-tree of core (surface code names it as before).
using femo::PointIndex;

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
