#include "libfemo/sim/fem_assembly.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "libfemo/core/error.h"

namespace femo::sim {

DofMap::DofMap(std::vector<std::uint8_t> fixedMasks) : masks_(std::move(fixedMasks)) {
    const std::size_t nn = masks_.size();
    index_.assign(3 * nn, -1);
    std::int32_t next = 0;
    for (std::size_t n = 0; n < nn; ++n) {
        for (int k = 0; k < 3; ++k)
            if (!(masks_[n] >> k & 1)) index_[3 * n + std::size_t(k)] = next++;
        freeNodes_ += freeComponents(n) > 0;
    }
    freeCount_ = Eigen::Index(next);
}

void DofMap::gather(const std::vector<openvdb::Vec3d>& values, Eigen::VectorXd& out) const {
    out.resize(freeCount_);
    for (std::size_t n = 0; n < masks_.size(); ++n)
        for (int k = 0; k < 3; ++k)
            if (const std::int32_t c = index(n, k); c >= 0) out[c] = values[n][k];
}

void DofMap::scatter(const Eigen::VectorXd& values, std::vector<openvdb::Vec3d>& out) const {
    for (std::size_t n = 0; n < masks_.size(); ++n)
        for (int k = 0; k < 3; ++k)
            if (const std::int32_t c = index(n, k); c >= 0) out[n][k] = values[c];
}

void DofMap::advance(const std::vector<openvdb::Vec3d>& from, double alpha,
                     const Eigen::VectorXd& dx, const std::vector<openvdb::Vec3d>& held,
                     std::vector<openvdb::Vec3d>& out) const {
    out.resize(masks_.size());
    for (std::size_t n = 0; n < masks_.size(); ++n)
        for (int k = 0; k < 3; ++k) {
            const std::int32_t c = index(n, k);
            out[n][k] = c >= 0 ? from[n][k] + alpha * dx[c] : held[n][k];
        }
}

double DofMap::freeNorm(const std::vector<openvdb::Vec3d>& values) const {
    double s = 0.0;
    for (std::size_t n = 0; n < masks_.size(); ++n)
        for (int k = 0; k < 3; ++k)
            if (index(n, k) >= 0) s += values[n][k] * values[n][k];
    return std::sqrt(s);
}

template <std::size_t N>
NodeAdjacency::NodeAdjacency(const std::vector<std::array<std::int32_t, N>>& elements,
                             std::size_t nodeCount)
    : nodesPerElement_(int(N)) {
    static_assert(N >= 1 && N <= 255, "local indices are bytes");
    const std::size_t nn = nodeCount, ne = elements.size();
    for (std::size_t e = 0; e < ne; ++e)
        for (const std::int32_t v : elements[e])
            if (v < 0 || std::size_t(v) >= nn)
                throw InvalidInput(Subject::none(), "element " + std::to_string(e) +
                                                        " names node " + std::to_string(v) +
                                                        " of " + std::to_string(nn));
    // Incidences, by a counting sort on the node: ascending element order per node.
    incStart_.assign(nn + 1, 0);
    for (const auto& el : elements)
        for (const std::int32_t v : el) ++incStart_[std::size_t(v) + 1];
    for (std::size_t n = 0; n < nn; ++n) incStart_[n + 1] += incStart_[n];
    incElem_.resize(N * ne);
    incLocal_.resize(N * ne);
    {
        std::vector<std::int32_t> fill(incStart_.begin(), incStart_.end() - 1);
        for (std::size_t e = 0; e < ne; ++e)
            for (std::size_t a = 0; a < N; ++a) {
                const std::size_t v = std::size_t(elements[e][a]);
                incElem_[std::size_t(fill[v])] = std::int32_t(e);
                incLocal_[std::size_t(fill[v]++)] = std::uint8_t(a);
            }
    }
    // Neighbour lists: the sorted union of the incident elements' nodes, counted in one parallel
    // pass and written in a second (each node's list rebuilt then: cheaper than keeping one
    // vector per node).
    const auto neighbours = [&](std::size_t n, std::vector<std::int32_t>& list) {
        list.clear();
        for (std::int32_t i = incStart_[n]; i < incStart_[n + 1]; ++i)
            for (const std::int32_t m : elements[std::size_t(incElem_[std::size_t(i)])])
                list.push_back(m);
        std::sort(list.begin(), list.end());
        list.erase(std::unique(list.begin(), list.end()), list.end());
    };
    nbrStart_.assign(nn + 1, 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nn, 1024),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          std::vector<std::int32_t> list;
                          for (std::size_t n = r.begin(); n != r.end(); ++n) {
                              neighbours(n, list);
                              nbrStart_[n + 1] = std::int32_t(list.size());
                          }
                      });
    for (std::size_t n = 0; n < nn; ++n) {
        maxNeighbours_ = std::max(maxNeighbours_, nbrStart_[n + 1]);
        nbrStart_[n + 1] += nbrStart_[n];
    }
    if (maxNeighbours_ > std::numeric_limits<std::uint16_t>::max())
        throw InvalidInput(Subject::none(), "a node has " + std::to_string(maxNeighbours_) +
                                                " neighbours (at most 65535)");
    nbr_.resize(std::size_t(nbrStart_[nn]));
    slot_.resize(N * incElem_.size());
    selfSlot_.resize(nn);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nn, 1024),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          std::vector<std::int32_t> list;
                          for (std::size_t n = r.begin(); n != r.end(); ++n) {
                              neighbours(n, list);
                              std::copy(list.begin(), list.end(), nbr_.begin() + nbrStart_[n]);
                              const auto slotOf = [&](std::int32_t m) {
                                  return std::uint16_t(
                                      std::lower_bound(list.begin(), list.end(), m) - list.begin());
                              };
                              selfSlot_[n] = slotOf(std::int32_t(n));
                              for (std::int32_t i = incStart_[n]; i < incStart_[n + 1]; ++i) {
                                  const auto& el = elements[std::size_t(incElem_[std::size_t(i)])];
                                  for (std::size_t b = 0; b < N; ++b)
                                      slot_[N * std::size_t(i) + b] = slotOf(el[b]);
                              }
                          }
                      });
}

template NodeAdjacency::NodeAdjacency(const std::vector<std::array<std::int32_t, 4>>&, std::size_t);
template NodeAdjacency::NodeAdjacency(const std::vector<std::array<std::int32_t, 8>>&, std::size_t);

SparsePattern::SparsePattern(const NodeAdjacency& adjacency, DofMap dofs) : dofs_(std::move(dofs)) {
    const std::size_t nn = dofs_.nodeCount();
    if (adjacency.nodeCount() != nn)
        throw InvalidInput(Subject::none(), "the dof map has " + std::to_string(nn) +
                                                " nodes, the adjacency " +
                                                std::to_string(adjacency.nodeCount()));
    base_.assign(nn, 0);
    rows_.assign(nn, 0);
    std::int64_t nnz = 0;
    for (std::size_t n = 0; n < nn; ++n) {
        std::int32_t rows = 0;
        for (std::int32_t k = adjacency.neighbourBegin(n); k < adjacency.neighbourEnd(n); ++k)
            rows += dofs_.freeComponents(adjacency.neighbour(k));
        rows_[n] = rows;
        base_[n] = nnz;
        nnz += std::int64_t(rows) * dofs_.freeComponents(n);
    }
    if (nnz >= std::numeric_limits<int>::max())
        throw InvalidInput(Subject::none(), "mesh too large for a 32-bit sparse matrix");
    const Eigen::Index nFree = dofs_.freeCount();
    A_.resize(nFree, nFree);
    A_.resizeNonZeros(Eigen::Index(nnz));
    int* outer = A_.outerIndexPtr();
    int* inner = A_.innerIndexPtr();
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, nn, 1024),
        [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t n = r.begin(); n != r.end(); ++n) {
                int jj = 0;
                for (int j = 0; j < 3; ++j) {
                    const std::int32_t c = dofs_.index(n, j);
                    if (c < 0) continue;
                    std::int64_t at = base_[n] + std::int64_t(jj++) * rows_[n];
                    outer[c] = int(at);
                    for (std::int32_t k = adjacency.neighbourBegin(n);
                         k < adjacency.neighbourEnd(n); ++k)
                        for (int i = 0; i < 3; ++i)
                            if (const std::int32_t row = dofs_.index(adjacency.neighbour(k), i);
                                row >= 0)
                                inner[at++] = row;
                }
            }
        });
    outer[nFree] = int(nnz);
    std::fill(A_.valuePtr(), A_.valuePtr() + nnz, 0.0);
}

}  // namespace femo::sim
