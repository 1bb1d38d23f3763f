#include "libfemo/surface/filtering.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <atomic>
#include <cmath>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/progress.h"
#include "libfemo/surface/normals.h"

namespace femo::surface {

SmoothingStats smoothByProjection(PointSamples& samples, const PssParameters& parameters,
                                  openvdb::util::NullInterrupter* interrupter) {
    const PointSamples original = samples;
    const PointSetSurface pss(original, parameters);
    std::vector<char> keep(samples.size(), 1);
    std::vector<int> steps(samples.size(), 0);
    std::vector<double> moved(samples.size(), 0.0);
    std::atomic<bool> stop{false};
    SerialInterrupter serial(interrupter, true);  // polled from worker threads
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, samples.size(), 512),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          if (stop) return;
                          if (interrupter && serial.wasInterrupted()) {
                              stop = true;
                              return;
                          }
                          for (std::size_t i = r.begin(); i != r.end(); ++i) {
                              openvdb::Vec3d q = original.points[i];
                              if (!pss.project(q, &steps[i])) {
                                  keep[i] = 0;
                                  continue;
                              }
                              moved[i] = (q - original.points[i]).length();
                              samples.points[i] = q;
                          }
                      });
    if (stop) throw Interrupted("", "interrupted");
    SmoothingStats stats;
    double sumSteps = 0.0, sumMove = 0.0;
    for (std::size_t i = 0; i < keep.size(); ++i) {
        if (!keep[i]) {
            ++stats.dropped;
            continue;
        }
        ++stats.projected;
        sumSteps += steps[i];
        sumMove += moved[i];
        stats.maxSteps = std::max(stats.maxSteps, steps[i]);
    }
    if (stats.projected) {
        stats.meanSteps = sumSteps / double(stats.projected);
        stats.meanMove = sumMove / double(stats.projected);
    }
    samples.keep(keep);
    stats.kept = std::move(keep);
    return stats;
}

std::size_t removeSmallComponents(PointSamples& samples, double radius, std::size_t minSize) {
    const std::size_t n = samples.size();
    if (n == 0) return 0;
    // Union-find over the radius graph.
    std::vector<std::uint32_t> parent(n);
    for (std::size_t i = 0; i < n; ++i) parent[i] = std::uint32_t(i);
    auto find = [&](std::uint32_t x) {
        while (parent[x] != x) x = parent[x] = parent[parent[x]];
        return x;
    };
    PointIndex index(samples.points);
    std::vector<std::uint32_t> nb;
    std::vector<double> d2;
    for (std::size_t i = 0; i < n; ++i) {
        index.radius(samples.points[i], radius, nb, d2);
        for (auto j : nb) {
            const std::uint32_t a = find(std::uint32_t(i)), b = find(j);
            if (a != b) parent[std::max(a, b)] = std::min(a, b);
        }
    }
    std::vector<std::size_t> size(n, 0);
    for (std::size_t i = 0; i < n; ++i) ++size[find(std::uint32_t(i))];
    std::vector<char> keep(n, 1);
    std::size_t removed = 0;
    for (std::size_t i = 0; i < n; ++i) {
        if (size[find(std::uint32_t(i))] < minSize) {
            keep[i] = 0;
            ++removed;
        }
    }
    if (removed) samples.keep(keep);
    return removed;
}

double outlierBound(const OutlierOptions& options, int pass) {
    if (options.iterations <= 1) return options.minBound;
    const double t = double(options.iterations - 1 - pass) / double(options.iterations - 1);
    return options.minBound + (options.maxBound - options.minBound) * t * t;
}

std::size_t outlierListWidth(int k) {
    const std::size_t kk = std::size_t(std::max(k, 3));
    return kk + std::max<std::size_t>(16, kk / 4);
}

std::size_t removeOutliers(PointSamples& samples, const OutlierOptions& options,
                           openvdb::util::NullInterrupter* interrupter,
                           const NeighbourLists* given) {
    const std::size_t k = std::size_t(std::max(options.neighbours, 3));
    if (samples.size() < k + 1) {
        throw InvalidInput(Subject::none(),
                           std::to_string(samples.size()) +
                               " samples, fewer than k + 1 = " + std::to_string(k + 1));
    }
    if (given && (given->size() != samples.size() || given->width < k))
        throw InvalidInput(Subject::none(),
                           "neighbour lists do not match the samples or are narrower than k");
    // The samples do not move during the removal: one list per sample (k plus a reserve for the
    // removed ones, on the sample's own sheet) serves every pass; each pass uses the first k
    // neighbours still present.
    NeighbourLists own;
    if (!given) own = sheetNeighbourLists(samples, outlierListWidth(options.neighbours));
    const NeighbourLists& nl = given ? *given : own;
    const std::size_t reserve = nl.width;
    const std::size_t n = samples.size();
    const std::vector<std::uint32_t>& lists = nl.ids;
    std::vector<char> alive(n, 1);
    std::vector<openvdb::Vec3d> normals = samples.normals;
    // The fit of a sample depends only on its first k surviving neighbours: it is kept from one
    // pass to the next unless one of them was removed (usually none is), only the bound changes.
    std::vector<double> chi(n, 0.0), planeDistance(n, 0.0);
    std::vector<char> stale(n, 1);
    std::size_t removedTotal = 0;
    for (int pass = 0; pass < options.iterations; ++pass) {
        checkInterrupt(interrupter);
        const double bound = outlierBound(options, pass);
        tbb::parallel_for(
            tbb::blocked_range<std::size_t>(0, n, 256),
            [&](const tbb::blocked_range<std::size_t>& r) {
                std::vector<std::uint32_t> nb;
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                    if (!alive[i] || !stale[i]) continue;
                    nb.clear();
                    for (std::size_t m = 0; m < reserve && nb.size() < k; ++m) {
                        const std::uint32_t j = lists[i * reserve + m];
                        if (j != std::uint32_t(-1) && alive[j]) nb.push_back(j);
                    }
                    const PlaneFit fit = fitPlane(samples.points, nb);
                    const double d = std::abs(fit.normal.dot(samples.points[i] - fit.centroid));
                    double dbar = 0.0;
                    openvdb::Vec3d ref(0.0);
                    for (auto j : nb) {
                        dbar += std::abs(fit.normal.dot(samples.points[j] - fit.centroid));
                        ref += samples.reference[j];
                    }
                    dbar /= double(std::max<std::size_t>(nb.size(), 1));
                    chi[i] = d / (d + dbar + 1e-300);
                    planeDistance[i] = d;
                    // Normal re-estimated on the surviving neighbourhood, oriented outward.
                    ref += samples.reference[i];
                    normals[i] = fit.normal.dot(ref) < 0.0 ? -fit.normal : fit.normal;
                }
            });
        std::vector<char> removedNow(n, 0);
        std::size_t removed = 0;
        for (std::size_t i = 0; i < n; ++i) {
            if (alive[i] && chi[i] > bound && planeDistance[i] > options.minDistance) {
                removedNow[i] = 1;
                ++removed;
            }
        }
        removedTotal += removed;
        if (removed == 0) {
            std::fill(stale.begin(), stale.end(), 0);
            continue;
        }
        // A fit is stale if a sample among the neighbours it used was removed.
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              for (std::size_t i = r.begin(); i != r.end(); ++i) {
                                  stale[i] = 0;
                                  if (!alive[i] || removedNow[i]) continue;
                                  std::size_t used = 0;
                                  for (std::size_t m = 0; m < reserve && used < k; ++m) {
                                      const std::uint32_t j = lists[i * reserve + m];
                                      if (j == std::uint32_t(-1) || !alive[j]) continue;
                                      ++used;
                                      if (removedNow[j]) {
                                          stale[i] = 1;
                                          break;
                                      }
                                  }
                              }
                          });
        for (std::size_t i = 0; i < n; ++i) {
            if (removedNow[i]) alive[i] = 0;
        }
    }
    samples.normals = std::move(normals);
    samples.keep(alive);
    if (samples.size() < k + 1) {
        throw InvalidInput(Subject::none(),
                           "outlier removal left " + std::to_string(samples.size()) +
                               " samples, fewer than k + 1 = " + std::to_string(k + 1));
    }
    return removedTotal;
}

}  // namespace femo::surface
