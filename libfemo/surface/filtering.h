/// @file filtering.h
/// @brief Point-sample filtering (section IV, step 3): smoothing by projection on the PSS and
/// outlier removal with the plane-fit criterion.
///
/// Plane-fit criterion (Weyrich, Pauly, Keiser, Heinzle, Scandella, Gross, "Post-processing of
/// scanned 3D surface data", Eurographics Symposium on Point-Based Graphics 2004, section 4.1):
/// fit a least-squares plane to the k nearest neighbours of p (p excluded); with d the distance
/// of p to that plane and dbar the mean distance of the neighbours to it,
///     chi(p) = d / (d + dbar)  in [0, 1),
/// near 1/2 on a smooth (even curved or noisy) surface and near 1 for a point off the surface.
/// p is an outlier if chi(p) > bound and d > minDistance (the floor keeps chi's noise on a
/// perfectly flat patch from removing good samples). The removal is iterated with a bound that
/// decreases quadratically from maxBound to minBound, normals being re-estimated after each pass.
#pragma once

#include <openvdb/util/NullInterrupter.h>

#include <cstddef>

#include "libfemo/surface/normals.h"
#include "libfemo/surface/pss.h"
#include "libfemo/surface/sampling.h"

namespace femo::surface {

/// What the projection smoothing did.
struct SmoothingStats {
    std::size_t projected = 0;  ///< samples moved onto the surface
    std::size_t dropped = 0;    ///< samples outside the domain (removed)
    double meanSteps = 0.0;     ///< mean projection steps
    int maxSteps = 0;           ///< most projection steps taken by one sample
    double meanMove = 0.0;      ///< mean displacement, mm
    std::vector<char> kept;     ///< per input sample: kept (1) or dropped (0)
};

/// @brief Move every sample onto the PSS of the samples as they were (a Jacobi step: the
/// surface is built once on a copy). Samples that fail the domain test are removed.
/// Normals are kept (re-estimate them afterwards). TBB-parallel.
SmoothingStats smoothByProjection(PointSamples& samples, const PssParameters& parameters,
                                  openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Remove the connected components of the samples (two samples are connected when
/// closer than @a radius) holding fewer than @a minSize samples: outlier islands, which the
/// plane-fit criterion misses when they are clusters (a cluster fits its own plane).
/// @return the number of samples removed
std::size_t removeSmallComponents(PointSamples& samples, double radius, std::size_t minSize);

/// Options of the plane-fit outlier removal.
struct OutlierOptions {
    int neighbours = 80;        ///< k of the plane fit
    int iterations = 3;         ///< passes
    double maxBound = 0.95;     ///< chi bound of the first pass
    double minBound = 0.75;     ///< chi bound of the last pass
    double minDistance = 0.25;  ///< mm: a sample closer than this to its plane is never removed
};

/// @brief The chi bound of pass @a pass (0-based): minBound + (maxBound - minBound)
/// ((iterations - 1 - pass) / (iterations - 1))^2.
double outlierBound(const OutlierOptions& options, int pass);

/// @brief Remove plane-fit outliers, iterated; re-estimates the normals (k = options.neighbours)
/// after each pass. TBB-parallel.
/// @return the number of samples removed
/// @throw femo::InvalidInput if fewer samples than k + 1 remain
/// @param lists if given, each sample's neighbours (at least k + a reserve of a quarter wide),
/// e.g. those of the PCA normals followed through the smoothing; else sheetNeighbourLists()
/// of the samples as they are
std::size_t removeOutliers(PointSamples& samples, const OutlierOptions& options = {},
                           openvdb::util::NullInterrupter* interrupter = nullptr,
                           const NeighbourLists* lists = nullptr);

/// @brief The neighbour-list width removeOutliers uses for k neighbours: k plus a reserve for
/// the samples removed by earlier passes.
std::size_t outlierListWidth(int k);

}  // namespace femo::surface
