// femo::sim's shared solver pieces (fem_assembly.h, newton.h): the free-dof numbering, the
// node adjacency and sparse pattern against a dense assembly, and the backtracking line search.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <array>
#include <bit>
#include <cmath>
#include <optional>
#include <random>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/sim/fem_assembly.h"
#include "libfemo/sim/newton.h"

using namespace femo;
using namespace femo::sim;
using openvdb::Vec3d;

namespace {

/// Random symmetric 3N x 3N element matrices, one per element (the values need no physics: the
/// pattern's scatter must place any blocks where a dense assembly adds them).
template <std::size_t N>
std::vector<Eigen::MatrixXd> randomElementMatrices(std::size_t count, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    std::vector<Eigen::MatrixXd> K(count);
    for (auto& k : K) {
        k = Eigen::MatrixXd::NullaryExpr(3 * N, 3 * N,
                                         [&](Eigen::Index, Eigen::Index) { return unit(rng); });
        k = (k + k.transpose()).eval();
    }
    return K;
}

/// The pattern's matrix and coupling against the dense sum over elements restricted to the free
/// components, for the elements of @a elements on @a nodes nodes with fixed masks @a masks.
template <std::size_t N>
void expectPatternMatchesDenseAssembly(const std::vector<std::array<std::int32_t, N>>& elements,
                                       std::size_t nodes, const std::vector<std::uint8_t>& masks) {
    const std::vector<Eigen::MatrixXd> K = randomElementMatrices<N>(elements.size(), 11);
    // A lumped term on the nodes of an element (a node in none has no entry at all).
    std::vector<double> lumped(nodes, 0.0);
    for (const auto& el : elements)
        for (const auto n : el) lumped[std::size_t(n)] = 1.0 + double(n);
    Eigen::MatrixXd dense = Eigen::MatrixXd::Zero(3 * Eigen::Index(nodes), 3 * Eigen::Index(nodes));
    for (std::size_t e = 0; e < elements.size(); ++e)
        for (std::size_t b = 0; b < N; ++b)
            for (std::size_t a = 0; a < N; ++a)
                dense.block<3, 3>(3 * elements[e][b], 3 * elements[e][a]) +=
                    K[e].block<3, 3>(3 * Eigen::Index(b), 3 * Eigen::Index(a));
    for (std::size_t n = 0; n < nodes; ++n)
        dense.block<3, 3>(3 * Eigen::Index(n), 3 * Eigen::Index(n)).diagonal().array() += lumped[n];

    const NodeAdjacency adj(elements, nodes);
    SparsePattern pattern(adj, DofMap(masks));
    const DofMap& dofs = pattern.dofs();
    std::vector<double> known(3 * nodes, 0.0);
    for (std::size_t d = 0; d < known.size(); ++d)
        if (dofs.indices()[d] < 0) known[d] = 0.5 + 0.25 * double(d);
    Eigen::VectorXd coupling;
    const auto element = [&](std::size_t e, int b, int a, Eigen::Matrix3d& G) {
        G += K[e].block<3, 3>(3 * b, 3 * a);
    };
    const auto node = [&](std::size_t n, Eigen::Matrix3d& G) { G.diagonal().array() += lumped[n]; };
    pattern.assemble(adj, element, node, &known, &coupling);

    // The dense matrix's free rows and columns, and the fixed columns times the known values.
    const Eigen::Index nFree = dofs.freeCount();
    Eigen::MatrixXd expected(nFree, nFree);
    Eigen::VectorXd expectedCoupling = Eigen::VectorXd::Zero(nFree);
    for (Eigen::Index r = 0; r < dense.rows(); ++r)
        for (Eigen::Index c = 0; c < dense.cols(); ++c) {
            const std::int32_t fr = dofs.indices()[std::size_t(r)],
                               fc = dofs.indices()[std::size_t(c)];
            if (fr >= 0 && fc >= 0) expected(fr, fc) = dense(r, c);
            if (fr < 0 && fc >= 0) expectedCoupling[fc] += dense(r, c) * known[std::size_t(r)];
        }
    const Eigen::MatrixXd got = pattern.matrix().toDense();
    EXPECT_LT((got - expected).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((coupling - expectedCoupling).cwiseAbs().maxCoeff(), 1e-12);
    // The stored entries are exactly the free pairs of nodes that share an element, each column's
    // rows ascending.
    const auto& A = pattern.matrix();
    for (Eigen::Index c = 0; c < A.cols(); ++c)
        for (int k = A.outerIndexPtr()[c] + 1; k < A.outerIndexPtr()[c + 1]; ++k)
            EXPECT_LT(A.innerIndexPtr()[k - 1], A.innerIndexPtr()[k]);
    Eigen::Index coupled = 0;
    Eigen::MatrixXi share = Eigen::MatrixXi::Zero(Eigen::Index(nodes), Eigen::Index(nodes));
    for (const auto& el : elements)
        for (const auto m : el)
            for (const auto n : el) share(m, n) = 1;
    for (std::size_t m = 0; m < nodes; ++m)
        for (std::size_t n = 0; n < nodes; ++n)
            if (share(Eigen::Index(m), Eigen::Index(n)))
                coupled += dofs.freeComponents(m) * dofs.freeComponents(n);
    EXPECT_EQ(A.nonZeros(), coupled);

    // Without known values, the same matrix (fixed neighbours' blocks skipped).
    pattern.assemble(adj, element, node, nullptr, nullptr);
    EXPECT_LT((pattern.matrix().toDense() - expected).cwiseAbs().maxCoeff(), 1e-12);
}

}  // namespace

TEST(SimAssembly, DofMapNumbersTheFreeComponentsNodeMajor) {
    std::mt19937 rng(5);
    std::vector<std::uint8_t> masks(200);
    for (auto& m : masks) m = std::uint8_t(rng() % 8);
    masks[7] = 7;
    masks[8] = 0;
    const DofMap dofs(masks);
    // Each free component takes the next index in (node, axis) order; a fixed one none.
    std::int32_t next = 0;
    std::size_t freeNodes = 0;
    for (std::size_t n = 0; n < masks.size(); ++n) {
        for (int k = 0; k < 3; ++k) {
            if (masks[n] >> k & 1) {
                EXPECT_EQ(dofs.index(n, k), -1);
            } else {
                EXPECT_EQ(dofs.index(n, k), next++);
            }
        }
        EXPECT_EQ(dofs.freeComponents(n), 3 - std::popcount(unsigned(masks[n])));
        freeNodes += masks[n] != 7;
    }
    EXPECT_EQ(dofs.freeCount(), next);
    EXPECT_EQ(dofs.freeNodeCount(), freeNodes);

    // gather and scatter are inverse on the free components; scatter leaves the fixed ones.
    std::vector<Vec3d> v(masks.size());
    for (std::size_t n = 0; n < v.size(); ++n) v[n] = Vec3d(double(n), -double(n), 0.5 * double(n));
    Eigen::VectorXd packed;
    dofs.gather(v, packed);
    ASSERT_EQ(packed.size(), dofs.freeCount());
    std::vector<Vec3d> back(masks.size(), Vec3d(-1.0));
    dofs.scatter(packed, back);
    double squares = 0.0;
    for (std::size_t n = 0; n < v.size(); ++n)
        for (int k = 0; k < 3; ++k) {
            const bool free = dofs.index(n, k) >= 0;
            EXPECT_EQ(back[n][k], free ? v[n][k] : -1.0);
            if (free) squares += v[n][k] * v[n][k];
        }
    EXPECT_DOUBLE_EQ(dofs.freeNorm(v), std::sqrt(squares));
    EXPECT_DOUBLE_EQ(dofs.freeNorm(v), packed.norm());
    // advance: free components stepped, fixed ones held.
    std::vector<Vec3d> held(masks.size(), Vec3d(9.0)), out;
    dofs.advance(v, 0.5, packed, held, out);
    for (std::size_t n = 0; n < v.size(); ++n)
        for (int k = 0; k < 3; ++k)
            EXPECT_EQ(out[n][k], dofs.index(n, k) >= 0 ? 1.5 * v[n][k] : 9.0);
    // Everything fixed: no free component.
    EXPECT_EQ(DofMap(std::vector<std::uint8_t>(4, 7)).freeCount(), 0);
}

TEST(SimAssembly, TetPatternMatchesADenseAssembly) {
    // Three tetrahedra around the edge (0, 1), a fourth on a face; node 5 fully held, node 2
    // held along y, node 6 unused by any element.
    const std::vector<std::array<std::int32_t, 4>> tets = {
        {0, 1, 2, 3}, {0, 1, 3, 4}, {0, 1, 4, 5}, {2, 3, 1, 7}};
    std::vector<std::uint8_t> masks(8, 0);
    masks[5] = 7;
    masks[2] = 2;
    expectPatternMatchesDenseAssembly(tets, 8, masks);

    const NodeAdjacency adj(tets, 8);
    EXPECT_EQ(adj.nodesPerElement(), 4);
    EXPECT_EQ(adj.incidenceEnd(6) - adj.incidenceBegin(6), 0);
    EXPECT_EQ(adj.neighbourEnd(6) - adj.neighbourBegin(6), 0);
    EXPECT_EQ(adj.maxNeighbours(), 7);  // node 1 shares an element with all but node 6
    for (std::size_t n = 0; n < 8; ++n) {
        for (auto i = adj.incidenceBegin(n); i < adj.incidenceEnd(n); ++i) {
            EXPECT_EQ(std::size_t(tets[adj.element(i)][std::size_t(adj.local(i))]), n);
            for (int b = 0; b < 4; ++b)
                EXPECT_EQ(adj.neighbour(adj.neighbourBegin(n) + adj.slot(i, b)),
                          std::size_t(tets[adj.element(i)][std::size_t(b)]));
        }
        if (adj.neighbourEnd(n) > adj.neighbourBegin(n)) {
            EXPECT_EQ(adj.neighbour(adj.neighbourBegin(n) + adj.selfSlot(n)), n);
        }
    }
    EXPECT_THROW(NodeAdjacency(tets, 7), InvalidInput);
}

TEST(SimAssembly, HexPatternMatchesADenseAssembly) {
    // Two hexahedra sharing a face (12 nodes), the x = 0 face held along x, one corner held.
    const std::vector<std::array<std::int32_t, 8>> hexes = {{0, 1, 2, 3, 4, 5, 6, 7},
                                                            {1, 8, 3, 9, 5, 10, 7, 11}};
    std::vector<std::uint8_t> masks(12, 0);
    for (const int n : {0, 2, 4, 6}) masks[std::size_t(n)] = 1;
    masks[11] = 7;
    expectPatternMatchesDenseAssembly(hexes, 12, masks);
}

TEST(SimNewton, LineSearchReducesTheEnergyOfAQuadratic) {
    // E(x) = 1/2 x^T A x - b^T x; the Newton step from x0 reaches the minimum, three times it
    // raises E (E along x0 + t d is E0 - c t + c t^2 / 2, lower only for t in (0, 2)).
    Eigen::Matrix3d A;
    A << 4, 1, 0, 1, 3, 1, 0, 1, 2;
    const Eigen::Vector3d b(1, -2, 3), x0(2, 2, 2);
    const auto energy = [&](const Eigen::Vector3d& x) { return 0.5 * x.dot(A * x) - b.dot(x); };
    const Eigen::Vector3d newton = A.ldlt().solve(b - A * x0);
    const Eigen::Vector3d dx = 3.0 * newton;
    const double e0 = energy(x0);
    Eigen::Vector3d x;
    int trials = 0;
    const auto trial = [&](double alpha) -> std::optional<double> {
        ++trials;
        x = x0 + alpha * dx;
        return energy(x);
    };
    const LineSearchResult r = backtrack(trial, e0);
    EXPECT_TRUE(r.admissible);
    EXPECT_TRUE(r.decreased);
    EXPECT_EQ(r.halvings, 1);
    EXPECT_EQ(r.step, 0.5);
    EXPECT_EQ(trials, 2);
    EXPECT_LT(energy(x), e0);
    EXPECT_TRUE(x.isApprox(x0 + 1.5 * newton));  // the state is the accepted trial's

    // The Newton step itself is taken whole.
    EXPECT_EQ(
        backtrack(
            [&](double alpha) -> std::optional<double> { return energy(x0 + alpha * newton); }, e0)
            .halvings,
        0);
    // Inadmissible beyond alpha = 0.2: the first admissible step, 1/8, even without a decrease
    // test; never admissible: admissible = false after maxHalvings.
    LineSearchOptions any;
    any.requireDecrease = false;
    const auto bounded = [&](double alpha) -> std::optional<double> {
        if (alpha > 0.2) return std::nullopt;
        return energy(x0 + alpha * dx);
    };
    const LineSearchResult capped = backtrack(bounded, e0, any);
    EXPECT_TRUE(capped.admissible);
    EXPECT_EQ(capped.step, 0.125);
    EXPECT_EQ(capped.halvings, 3);
    LineSearchOptions three;
    three.maxHalvings = 3;
    trials = 0;
    const LineSearchResult never = backtrack(
        [&](double) -> std::optional<double> {
            ++trials;
            return std::nullopt;
        },
        e0, three);
    EXPECT_FALSE(never.admissible);
    EXPECT_EQ(never.halvings, 3);
    EXPECT_EQ(trials, 4);
    // A step that never lowers the merit is taken after the last halving, said not decreased.
    const LineSearchResult rising =
        backtrack([&](double) -> std::optional<double> { return e0 + 1.0; }, e0, three);
    EXPECT_TRUE(rising.admissible);
    EXPECT_FALSE(rising.decreased);
    EXPECT_EQ(rising.step, 0.125);
}

TEST(SimNewton, ConvergenceTestAndForcingTerm) {
    EXPECT_TRUE(newtonConverged(1e-5, 1.0, 1e-4));
    EXPECT_FALSE(newtonConverged(1e-3, 1.0, 1e-4));
    EXPECT_TRUE(newtonConverged(1.0, 0.0, 1e-4));  // no load: nothing to reach
    // eta = 0.5 tol ref / |r|, within [floor, 0.1].
    EXPECT_DOUBLE_EQ(inexactNewtonForcing(1e-4, 1.0, 1e-2, 1e-6), 5e-3);
    EXPECT_DOUBLE_EQ(inexactNewtonForcing(1e-4, 1.0, 1e-6, 1e-6), 0.1);
    EXPECT_DOUBLE_EQ(inexactNewtonForcing(1e-4, 1.0, 1e3, 1e-6), 1e-6);
    EXPECT_DOUBLE_EQ(inexactNewtonForcing(1e-4, 1.0, 0.0, 1e-6), 0.1);
}
