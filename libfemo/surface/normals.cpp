#include "libfemo/surface/normals.h"

#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>
#include <string>

#include "libfemo/core/error.h"

namespace femo::surface {

PlaneFit fitPlane(const std::vector<openvdb::Vec3d>& points,
                  const std::vector<std::uint32_t>& subset) {
    PlaneFit fit;
    if (subset.empty()) return fit;
    openvdb::Vec3d c(0.0);
    for (auto i : subset) c += points[i];
    c /= double(subset.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (auto i : subset) {
        const openvdb::Vec3d d = points[i] - c;
        const Eigen::Vector3d e(d[0], d[1], d[2]);
        cov += e * e.transpose();
    }
    cov /= double(subset.size());
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
    es.computeDirect(cov);
    const Eigen::Vector3d n = es.eigenvectors().col(0);  // eigenvalues ascending
    fit.centroid = c;
    fit.normal = openvdb::Vec3d(n[0], n[1], n[2]).unitSafe();
    fit.eigenvalues = openvdb::Vec3d(es.eigenvalues()[0], es.eigenvalues()[1], es.eigenvalues()[2]);
    return fit;
}

void sheetNeighbours(const PointIndex& index, const PointSamples& samples, std::size_t i,
                     std::size_t k, std::vector<std::uint32_t>& neighbours,
                     std::vector<std::uint32_t>& candidates, std::vector<double>& scratch) {
    index.knn(samples.points[i], k + 1, candidates, scratch);
    constexpr std::size_t kNearest = 10;
    openvdb::Vec3d side = samples.reference[i];
    for (std::size_t m = 0, used = 0; m < candidates.size() && used < kNearest; ++m) {
        if (candidates[m] == i) continue;
        side += samples.reference[candidates[m]];
        ++used;
    }
    neighbours.clear();
    for (auto j : candidates) {
        if (neighbours.size() == k) break;
        if (j != i && samples.reference[j].dot(side) > 0.0) neighbours.push_back(j);
    }
    if (neighbours.size() < 3) {
        neighbours.clear();
        for (auto j : candidates) {
            if (neighbours.size() == k) break;
            if (j != i) neighbours.push_back(j);
        }
    }
}

NeighbourLists sheetNeighbourLists(const PointSamples& samples, std::size_t width) {
    NeighbourLists lists;
    lists.width = width;
    lists.ids.assign(samples.size() * width, NeighbourLists::kNone);
    PointIndex index(samples.points);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, samples.size(), 256),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          std::vector<std::uint32_t> nb, candidates;
                          std::vector<double> d2;
                          for (std::size_t i = r.begin(); i != r.end(); ++i) {
                              sheetNeighbours(index, samples, i, width, nb, candidates, d2);
                              std::copy(nb.begin(), nb.end(), lists.ids.begin() + i * width);
                          }
                      });
    return lists;
}

void NeighbourLists::keep(const std::vector<char>& flags) {
    std::vector<std::uint32_t> renumber(flags.size(), kNone);
    std::uint32_t n = 0;
    for (std::size_t i = 0; i < flags.size(); ++i)
        if (flags[i]) renumber[i] = n++;
    std::vector<std::uint32_t> out(std::size_t(n) * width, kNone);
    for (std::size_t i = 0; i < flags.size(); ++i) {
        if (!flags[i]) continue;
        std::uint32_t* dst = out.data() + std::size_t(renumber[i]) * width;
        for (std::size_t m = 0; m < width; ++m) {
            const std::uint32_t j = ids[i * width + m];
            if (j != kNone && renumber[j] != kNone) *dst++ = renumber[j];
        }
    }
    ids = std::move(out);
}

void estimateNormals(PointSamples& samples, int k, const NeighbourLists* lists) {
    if (k < 3) throw InvalidInput(Subject::parameter("k"), "must be at least 3");
    if (static_cast<std::size_t>(k) > samples.size()) {
        throw InvalidInput(Subject::none(),
                           "k = " + std::to_string(k) + " neighbours exceeds the " +
                               std::to_string(samples.size()) + " boundary samples");
    }
    if (lists && lists->size() != samples.size())
        throw InvalidInput(Subject::none(), "neighbour lists do not match the samples");
    std::unique_ptr<PointIndex> index;
    if (!lists) index = std::make_unique<PointIndex>(samples.points);
    std::vector<openvdb::Vec3d> normals(samples.size());
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, samples.size(), 256),
        [&](const tbb::blocked_range<std::size_t>& r) {
            std::vector<std::uint32_t> nb, candidates;
            std::vector<double> d2;
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                if (lists) {
                    nb.clear();
                    const std::uint32_t* row = lists->row(i);
                    for (std::size_t m = 0; m < lists->width && nb.size() + 1 < std::size_t(k); ++m)
                        if (row[m] != NeighbourLists::kNone) nb.push_back(row[m]);
                } else {
                    sheetNeighbours(*index, samples, i, std::size_t(k) - 1, nb, candidates, d2);
                }
                // The sample itself belongs in its own fit.
                nb.push_back(std::uint32_t(i));
                const PlaneFit fit = fitPlane(samples.points, nb);
                // Outward sign: along the neighbourhood's summed face normals,
                // which point from the samples to the dilated mask's boundary.
                openvdb::Vec3d ref(0.0);
                for (auto j : nb) ref += samples.reference[j];
                if (ref.lengthSqr() < 1e-12) ref = samples.reference[i];
                normals[i] = fit.normal.dot(ref) < 0.0 ? -fit.normal : fit.normal;
            }
        });
    samples.normals = std::move(normals);
}

}  // namespace femo::surface
