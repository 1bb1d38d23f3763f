/// @file fem_assembly.h
/// @brief The bookkeeping the finite-element solvers share (corotational_hex.h on the hexahedral
/// lattice, corotational_tet.h on tetrahedra): the numbering of the free node components
/// (DofMap), which nodes share an element (NodeAdjacency) and the compressed pattern of the
/// free-component matrix with the scatter of element blocks into it (SparsePattern).
///
/// Every matrix here is symmetric, stored whole (both triangles) in Eigen's column-major format,
/// dofs node-major (node n's components x, y, z in that order), so krylov.h's products,
/// conjugateGradient, BlockJacobi and sparse_cholesky.h take it as it is.
#pragma once

#include <openvdb/openvdb.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace femo::sim {

/// @brief The free components of a mesh's nodes, numbered node-major: a node's free components
/// (bit k of its mask clear = axis k free) take the next indices, a fixed component none.
class DofMap {
  public:
    DofMap() = default;
    /// @param fixedMasks per node, FixedAxes bits (hex_lattice.h): bit k set fixes axis k
    explicit DofMap(std::vector<std::uint8_t> fixedMasks);

    std::size_t nodeCount() const { return masks_.size(); }
    /// The number of free components (the systems' size); 0 when everything is fixed.
    Eigen::Index freeCount() const { return freeCount_; }
    /// The nodes with at least one free component.
    std::size_t freeNodeCount() const { return freeNodes_; }
    /// Free index of component @a axis of node @a node, or -1 if it is fixed.
    std::int32_t index(std::size_t node, int axis) const {
        return index_[3 * node + std::size_t(axis)];
    }
    /// Per dof 3 n + axis: its free index or -1.
    const std::vector<std::int32_t>& indices() const { return index_; }
    std::uint8_t mask(std::size_t node) const { return masks_[node]; }
    const std::vector<std::uint8_t>& masks() const { return masks_; }
    /// How many of node @a node's components are free (0 to 3).
    int freeComponents(std::size_t node) const {
        return 3 - std::popcount(unsigned(masks_[node] & 7u));
    }

    /// @brief The free components of @a values (one per node) into @a out (resized to
    /// freeCount()).
    void gather(const std::vector<openvdb::Vec3d>& values, Eigen::VectorXd& out) const;
    /// @brief @a values (freeCount()) into the free components of @a out (one per node); the
    /// fixed components are left as they are.
    void scatter(const Eigen::VectorXd& values, std::vector<openvdb::Vec3d>& out) const;
    /// @brief A Newton or line-search step: out = from + alpha dx on the free components, the
    /// fixed ones taken from @a held (their prescribed positions). @a out may be @a held.
    void advance(const std::vector<openvdb::Vec3d>& from, double alpha, const Eigen::VectorXd& dx,
                 const std::vector<openvdb::Vec3d>& held, std::vector<openvdb::Vec3d>& out) const;
    /// The Euclidean norm of @a values (one per node) over the free components.
    double freeNorm(const std::vector<openvdb::Vec3d>& values) const;

  private:
    std::vector<std::uint8_t> masks_;
    std::vector<std::int32_t> index_;
    Eigen::Index freeCount_ = 0;
    std::size_t freeNodes_ = 0;
};

/// @brief Which elements hold each node and which nodes share an element with it, for elements of
/// any fixed node count (8-node hexahedra, 4-node tetrahedra), in compressed-row arrays.
///
/// A node's incidences, (element, local index) pairs, are in ascending element order, and its
/// neighbours (itself included) ascending; so every sum over incidences below is in one order
/// whatever the thread count.
class NodeAdjacency {
  public:
    NodeAdjacency() = default;
    /// @brief The adjacency of @a nodeCount nodes under @a elements (node indices in
    /// [0, nodeCount)). Instantiated for N = 4 and 8.
    /// @throw femo::InvalidInput for a node index out of range or a node with more than 65 535
    /// neighbours
    template <std::size_t N>
    NodeAdjacency(const std::vector<std::array<std::int32_t, N>>& elements, std::size_t nodeCount);

    std::size_t nodeCount() const { return incStart_.empty() ? 0 : incStart_.size() - 1; }
    int nodesPerElement() const { return nodesPerElement_; }
    /// Incidences of node @a n: [incidenceBegin(n), incidenceEnd(n)).
    std::int32_t incidenceBegin(std::size_t n) const { return incStart_[n]; }
    std::int32_t incidenceEnd(std::size_t n) const { return incStart_[n + 1]; }
    /// The element of incidence @a i.
    std::size_t element(std::int32_t i) const { return std::size_t(incElem_[std::size_t(i)]); }
    /// The local index (0 to N - 1) of the incidence's node in its element.
    int local(std::int32_t i) const { return incLocal_[std::size_t(i)]; }
    /// Neighbours of node @a n (sorted, @a n included): [neighbourBegin(n), neighbourEnd(n)).
    std::int32_t neighbourBegin(std::size_t n) const { return nbrStart_[n]; }
    std::int32_t neighbourEnd(std::size_t n) const { return nbrStart_[n + 1]; }
    std::size_t neighbour(std::int32_t k) const { return std::size_t(nbr_[std::size_t(k)]); }
    /// The neighbour slot (offset in its node's neighbour list) of local node @a b of incidence
    /// @a i's element.
    int slot(std::int32_t i, int b) const {
        return slot_[std::size_t(nodesPerElement_) * std::size_t(i) + std::size_t(b)];
    }
    /// The neighbour slot of node @a n itself.
    int selfSlot(std::size_t n) const { return selfSlot_[n]; }
    /// The largest neighbour count of a node.
    int maxNeighbours() const { return maxNeighbours_; }

  private:
    int nodesPerElement_ = 0, maxNeighbours_ = 0;
    std::vector<std::int32_t> incStart_, incElem_, nbrStart_, nbr_;
    std::vector<std::uint8_t> incLocal_;
    std::vector<std::uint16_t> slot_, selfSlot_;
};

extern template NodeAdjacency::NodeAdjacency(const std::vector<std::array<std::int32_t, 4>>&,
                                             std::size_t);
extern template NodeAdjacency::NodeAdjacency(const std::vector<std::array<std::int32_t, 8>>&,
                                             std::size_t);

/// @brief The pattern of the free-component matrix of a mesh: column (n, j) for each free
/// component j of node n, its rows the free components of n's neighbours, ascending. The
/// columns of one node hold the same rows, so node n's values are rows(n) x freeComponents(n)
/// consecutive entries from base(n).
class SparsePattern {
  public:
    /// @throw femo::InvalidInput if the matrix has 2^31 entries or more (Eigen's int indices)
    SparsePattern(const NodeAdjacency& adjacency, DofMap dofs);

    const DofMap& dofs() const { return dofs_; }
    Eigen::Index size() const { return dofs_.freeCount(); }
    /// The matrix: the pattern, its values those of the last assemble() (zero before).
    Eigen::SparseMatrix<double>& matrix() { return A_; }
    const Eigen::SparseMatrix<double>& matrix() const { return A_; }

    /// @brief Assemble the matrix sum_e of the element blocks into matrix()'s values, one
    /// parallel task per node writing the columns of that node's free components (so no two
    /// tasks touch one value). Node n's column blocks are summed over its incidences in
    /// ascending element order, so the values do not depend on the thread count.
    /// @param adjacency the adjacency the pattern was built from
    /// @param addElementBlock (e, b, a, G): G += the 3 x 3 block A_{m n} of element e, m its local
    /// node b (the row node), n its local node a (the column node)
    /// @param addNodeBlock (n, G): G += a node's own term on the diagonal block A_{n n} (e.g. a
    /// lumped mass); after the element blocks
    /// @param known per dof 3 m + axis, a fixed component's known value, or null: with it,
    /// coupling[c] = sum over the fixed components (m, i) of A_{(m, i), c} known[3 m + i] (the
    /// elimination of prescribed motion); without it, the blocks of entirely fixed neighbours
    /// are not computed
    /// @param coupling resized to size() and written when @a known is given
    template <typename ElementBlock, typename NodeBlock>
    void assemble(const NodeAdjacency& adjacency, const ElementBlock& addElementBlock,
                  const NodeBlock& addNodeBlock, const std::vector<double>* known,
                  Eigen::VectorXd* coupling);

  private:
    DofMap dofs_;
    std::vector<std::int64_t> base_;  ///< per node: offset of its first column's values
    std::vector<std::int32_t> rows_;  ///< per node: entries per column
    Eigen::SparseMatrix<double> A_;
};

template <typename ElementBlock, typename NodeBlock>
void SparsePattern::assemble(const NodeAdjacency& adjacency, const ElementBlock& addElementBlock,
                             const NodeBlock& addNodeBlock, const std::vector<double>* known,
                             Eigen::VectorXd* coupling) {
    using Mat3 = Eigen::Matrix3d;
    if (known) coupling->setZero(size());
    double* values = A_.valuePtr();
    const int perElement = adjacency.nodesPerElement();
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, dofs_.nodeCount(), 128),
        [&](const tbb::blocked_range<std::size_t>& r) {
            std::vector<Mat3> G(std::size_t(adjacency.maxNeighbours()));
            for (std::size_t n = r.begin(); n != r.end(); ++n) {
                if (dofs_.freeComponents(n) == 0) continue;
                const std::int32_t nb0 = adjacency.neighbourBegin(n),
                                   nbCount = adjacency.neighbourEnd(n) - nb0;
                if (nbCount == 0) continue;  // in no element: no entry
                for (int k = 0; k < nbCount; ++k) G[std::size_t(k)].setZero();
                for (std::int32_t i = adjacency.incidenceBegin(n); i < adjacency.incidenceEnd(n);
                     ++i) {
                    const std::size_t e = adjacency.element(i);
                    const int a = adjacency.local(i);
                    for (int b = 0; b < perElement; ++b) {
                        const int k = adjacency.slot(i, b);
                        if (!known && dofs_.freeComponents(adjacency.neighbour(nb0 + k)) == 0)
                            continue;
                        addElementBlock(e, b, a, G[std::size_t(k)]);
                    }
                }
                addNodeBlock(n, G[std::size_t(adjacency.selfSlot(n))]);
                int jj = 0;
                for (int j = 0; j < 3; ++j) {
                    const std::int32_t c = dofs_.index(n, j);
                    if (c < 0) continue;
                    std::int64_t at = base_[n] + std::int64_t(jj++) * rows_[n];
                    double couple = 0.0;
                    for (int k = 0; k < nbCount; ++k) {
                        const std::size_t m = adjacency.neighbour(nb0 + k);
                        const std::uint8_t fixedM = dofs_.mask(m);
                        const Mat3& Gk = G[std::size_t(k)];
                        for (int i = 0; i < 3; ++i) {
                            if (!(fixedM >> i & 1))
                                values[at++] = Gk(i, j);
                            else if (known)
                                couple += Gk(i, j) * (*known)[3 * m + std::size_t(i)];
                        }
                    }
                    if (known) (*coupling)[c] = couple;
                }
            }
        });
}

}  // namespace femo::sim
