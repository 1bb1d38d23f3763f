#include "libfemo/sim/multigrid.h"

#include <tbb/parallel_for.h>

#include <Eigen/Cholesky>
#include <Eigen/SparseCore>
#include <cmath>
#include <string>
#include <unordered_map>

#include "libfemo/core/error.h"
#include "libfemo/sim/krylov.h"
#include "libfemo/sim/sparse_cholesky.h"

namespace femo::sim {

namespace {

using RowMatrix = Eigen::SparseMatrix<double, Eigen::RowMajor>;

/// Safety factor on the power-iteration estimate of lambda_max, which approaches it from below
/// (Adams et al. 2003 use 1.1; the interval's top must not fall under the spectrum's).
constexpr double kLambdaSafety = 1.1;

std::uint64_t coordKey(const openvdb::Coord& c) {
    constexpr std::int64_t kBias = std::int64_t(1) << 20;
    return (std::uint64_t(c[0] + kBias) << 42) | (std::uint64_t(c[1] + kBias) << 21) |
           std::uint64_t(c[2] + kBias);
}

/// y = M x for a row-major sparse matrix.
void rowMultiply(const RowMatrix& M, const Eigen::VectorXd& x, Eigen::VectorXd& y) {
    multiplyRows(M.outerIndexPtr(), M.innerIndexPtr(), M.valuePtr(), M.rows(), x, y);
}

}  // namespace

/// One level: its nodes and unknowns, the prolongation from the next level, its operator, the
/// smoother's block inverses and eigenvalue bound (or the factor, on the coarsest level).
struct LatticeMultigrid::Level {
    std::vector<openvdb::Coord> coords;    ///< lattice coordinate of each node of the level
    std::vector<std::int32_t> freeIndex;   ///< per dof (3 node + axis): unknown or -1
    std::vector<std::int32_t> blockStart;  ///< unknowns of node-block b: [start[b], start[b+1])
    Eigen::Index unknowns = 0;
    RowMatrix P, Pt;  ///< from the next level's unknowns, and its transpose
    const Eigen::SparseMatrix<double>* A = nullptr;  ///< the operator (the finest is the caller's)
    Eigen::SparseMatrix<double> owned;               ///< a coarse level's Galerkin operator
    BlockJacobi jacobi;                              ///< the smoother's inverse node blocks
    Eigen::VectorXd eigenvector;                     ///< last power iterate (warm start)
    double lambdaMax = 0.0;
    std::unique_ptr<SparseCholesky> factor;  ///< coarsest level only
    /// A in single precision and node blocks, for the smoother's products: its values only
    /// shape the preconditioner (CG's own products use A), and half-size values and shared
    /// column indices cut the memory traffic of a product by about a half.
    BlockRowMatrix<float> single;
    mutable Eigen::VectorXd r, z, d, Ax, rc, xc, correction;  ///< scratch of cycle()

    /// y = A x with the single-precision copy (sums in double).
    void multiplySingle(const Eigen::VectorXd& x, Eigen::VectorXd& y) const;

    void estimateLambda(int iterations);
    void precondition(const Eigen::VectorXd& r, Eigen::VectorXd& z) const;
    enum class Start { Zero, Given };
    void chebyshev(const Eigen::VectorXd& b, Eigen::VectorXd& x, Start start, int degree,
                   double range) const;
};

void LatticeMultigrid::Level::multiplySingle(const Eigen::VectorXd& x, Eigen::VectorXd& y) const {
    single.multiply(x, y);
}

void LatticeMultigrid::Level::precondition(const Eigen::VectorXd& r, Eigen::VectorXd& z) const {
    jacobi.apply(r, z);
}

void LatticeMultigrid::Level::estimateLambda(int iterations) {
    // Power iterations on D^-1 A from the last eigenvector (or a fixed, non-smooth start: the
    // largest eigenvalues belong to the most oscillatory modes).
    if (eigenvector.size() != unknowns) {
        eigenvector.resize(unknowns);
        for (Eigen::Index i = 0; i < unknowns; ++i) eigenvector[i] = 1.0 + double((i * 7919) % 13);
    }
    Eigen::VectorXd Av, w;
    double lambda = 0.0;
    for (int it = 0; it < iterations; ++it) {
        const double norm = std::sqrt(deterministicDot(eigenvector, eigenvector));
        eigenvector /= norm;
        multiplySingle(eigenvector, Av);
        precondition(Av, w);
        lambda = std::sqrt(deterministicDot(w, w));
        eigenvector.swap(w);
    }
    lambdaMax = kLambdaSafety * lambda;
}

void LatticeMultigrid::Level::chebyshev(const Eigen::VectorXd& b, Eigen::VectorXd& x, Start start,
                                        int degree, double range) const {
    // The three-term Chebyshev iteration for D^-1 A x = D^-1 b on [lambdaMax / range,
    // lambdaMax] (Saad, "Iterative Methods for Sparse Linear Systems", 2nd ed., alg. 12.1).
    const double lmin = lambdaMax / range, theta = 0.5 * (lambdaMax + lmin),
                 delta = 0.5 * (lambdaMax - lmin);
    const double sigma = theta / delta;
    double rho = 1.0 / sigma;
    if (start == Start::Zero) {
        r = b;
    } else {
        multiplySingle(x, Ax);
        r = b - Ax;
    }
    precondition(r, z);
    d = z / theta;
    for (int k = 1;; ++k) {
        x += d;
        if (k == degree) break;
        multiplySingle(d, Ax);
        r -= Ax;
        precondition(r, z);
        const double rhoNext = 1.0 / (2.0 * sigma - rho);
        const double a = rhoNext * rho, c = 2.0 * rhoNext / delta;
        tbb::parallel_for(Eigen::Index(0), unknowns,
                          [&](Eigen::Index i) { d[i] = a * d[i] + c * z[i]; });
        rho = rhoNext;
    }
}

LatticeMultigrid::~LatticeMultigrid() = default;

LatticeMultigrid::LatticeMultigrid(const HexLattice& lattice,
                                   const std::vector<std::int32_t>& freeIndex,
                                   Eigen::Index freeCount, const MultigridOptions& options)
    : options_(options) {
    if (freeIndex.size() != 3 * lattice.nodeCount())
        throw InvalidInput(Subject::object("multigrid"),
                           std::to_string(freeIndex.size()) + " dof indices for " +
                               std::to_string(lattice.nodeCount()) + " nodes");
    if (options.maxLevels < 2 || options.chebyshevDegree < 1 || options.powerIterations < 1 ||
        !(options.smoothingRange > 1.0) || options.coarsestDofs < 1 ||
        options.refreshExtraIterations < 0)
        throw InvalidInput(Subject::none(), "multigrid options out of range");
    auto finest = std::make_unique<Level>();
    finest->coords.resize(lattice.nodeCount());
    for (std::size_t n = 0; n < lattice.nodeCount(); ++n) finest->coords[n] = lattice.nodeCoord(n);
    finest->freeIndex = freeIndex;
    finest->unknowns = freeCount;
    levels_.push_back(std::move(finest));

    while (int(levels_.size()) < options.maxLevels &&
           levels_.back()->unknowns > options.coarsestDofs) {
        Level& fine = *levels_.back();
        const std::size_t fineNodes = fine.coords.size();
        // The coarse nodes: the parents of every node with a free component, in first-seen
        // order; a coarse component is an unknown when a free fine component refers to it.
        std::unordered_map<std::uint64_t, std::int32_t> index;
        std::vector<openvdb::Coord> coarseCoords;
        std::vector<std::uint8_t> coarseAxes;
        struct Parent {
            std::int32_t node;
            double weight;
        };
        std::vector<std::array<Parent, 8>> parents(fineNodes);
        std::vector<std::uint8_t> parentCount(fineNodes, 0);
        for (std::size_t n = 0; n < fineNodes; ++n) {
            std::uint8_t axes = 0;
            for (int k = 0; k < 3; ++k)
                if (fine.freeIndex[3 * n + std::size_t(k)] >= 0) axes |= std::uint8_t(1 << k);
            if (!axes) continue;
            const openvdb::Coord& c = fine.coords[n];
            int lo[3], count[3];
            for (int k = 0; k < 3; ++k) {
                lo[k] = c[k] >> 1;  // floor(c / 2), also for negative c
                count[k] = (c[k] & 1) ? 2 : 1;
            }
            for (int i = 0; i < count[0]; ++i)
                for (int j = 0; j < count[1]; ++j)
                    for (int l = 0; l < count[2]; ++l) {
                        const openvdb::Coord p(lo[0] + i, lo[1] + j, lo[2] + l);
                        auto [it, added] =
                            index.try_emplace(coordKey(p), std::int32_t(coarseCoords.size()));
                        if (added) {
                            coarseCoords.push_back(p);
                            coarseAxes.push_back(0);
                        }
                        coarseAxes[std::size_t(it->second)] |= axes;
                        const double w = (count[0] == 2 ? 0.5 : 1.0) * (count[1] == 2 ? 0.5 : 1.0) *
                                         (count[2] == 2 ? 0.5 : 1.0);
                        parents[n][parentCount[n]++] = Parent{it->second, w};
                    }
        }
        auto coarse = std::make_unique<Level>();
        coarse->coords = std::move(coarseCoords);
        coarse->freeIndex.assign(3 * coarse->coords.size(), -1);
        for (std::size_t m = 0; m < coarse->coords.size(); ++m)
            for (int k = 0; k < 3; ++k)
                if (coarseAxes[m] >> k & 1)
                    coarse->freeIndex[3 * m + std::size_t(k)] = std::int32_t(coarse->unknowns++);
        if (double(coarse->unknowns) > 0.7 * double(fine.unknowns)) break;  // no longer coarsening
        std::vector<Eigen::Triplet<double>> entries;
        entries.reserve(std::size_t(fine.unknowns) * 8);
        for (std::size_t n = 0; n < fineNodes; ++n)
            for (int k = 0; k < 3; ++k) {
                const std::int32_t row = fine.freeIndex[3 * n + std::size_t(k)];
                if (row < 0) continue;
                for (int q = 0; q < parentCount[n]; ++q) {
                    const Parent& p = parents[n][std::size_t(q)];
                    entries.emplace_back(
                        row, coarse->freeIndex[3 * std::size_t(p.node) + std::size_t(k)], p.weight);
                }
            }
        fine.P.resize(fine.unknowns, coarse->unknowns);
        fine.P.setFromTriplets(entries.begin(), entries.end());
        fine.Pt = RowMatrix(fine.P.transpose());
        levels_.push_back(std::move(coarse));
    }
    // Node blocks of every level (a node's unknowns are consecutive: numbering is node-major).
    for (auto& level : levels_) {
        level->blockStart.clear();
        for (std::size_t n = 0; n < level->coords.size(); ++n) {
            const std::int32_t first = level->freeIndex[3 * n],
                               second = level->freeIndex[3 * n + 1],
                               third = level->freeIndex[3 * n + 2];
            const std::int32_t start = first >= 0 ? first : second >= 0 ? second : third;
            if (start >= 0) level->blockStart.push_back(start);
        }
        level->blockStart.push_back(std::int32_t(level->unknowns));
    }
}

int LatticeMultigrid::levels() const {
    return int(levels_.size());
}

Eigen::Index LatticeMultigrid::dofs(int l) const {
    return levels_[std::size_t(l)]->unknowns;
}

void LatticeMultigrid::setOperator(const Eigen::SparseMatrix<double>& A, bool coarse) {
    constexpr const char* kWhat = "multigrid hierarchy";
    if (A.rows() != levels_.front()->unknowns || A.cols() != A.rows())
        throw SolverError(Subject::object(kWhat),
                          "the operator does not match the lattice's unknowns");
    if (levels_.size() > 1 && !levels_.back()->factor) coarse = true;  // none to keep yet
    levels_.front()->A = &A;
    for (std::size_t l = 0; l < (coarse ? levels_.size() : 1); ++l) {
        Level& level = *levels_[l];
        if (l > 0) {
            const Level& fine = *levels_[l - 1];
            const Eigen::SparseMatrix<double> AP = (*fine.A) * fine.P;
            level.owned = Eigen::SparseMatrix<double>(fine.Pt * AP);
            level.A = &level.owned;
        }
        if (l + 1 == levels_.size()) {
            // A coarse unknown can be a combination that P maps to zero (two coarse nodes seen
            // only through one fine midpoint): A_c is then semi-definite along it, a direction
            // the fine correction P x_c never sees. A relative shift of the diagonal makes the
            // factorisation definite without changing P x_c.
            Eigen::SparseMatrix<double> shifted = *level.A;
            for (Eigen::Index c = 0; c < shifted.cols(); ++c) shifted.coeffRef(c, c) *= 1.0 + 1e-10;
            level.factor = std::make_unique<SparseCholesky>();
            level.factor->factorize(shifted, kWhat);
        } else {
            level.single.assign(*level.A, level.blockStart, kWhat);
            level.jacobi = BlockJacobi(*level.A, level.blockStart, kWhat);
            level.estimateLambda(level.lambdaMax > 0.0 ? 3 : options_.powerIterations);
        }
    }
}

void LatticeMultigrid::cycle(std::size_t l, const Eigen::VectorXd& b, Eigen::VectorXd& x) const {
    const Level& level = *levels_[l];
    if (l + 1 == levels_.size()) {
        x = level.factor->solve(b);
        return;
    }
    x.setZero(level.unknowns);
    level.chebyshev(b, x, Level::Start::Zero, options_.chebyshevDegree, options_.smoothingRange);
    level.multiplySingle(x, level.Ax);
    level.r = b - level.Ax;
    rowMultiply(level.Pt, level.r, level.rc);
    cycle(l + 1, level.rc, level.xc);
    rowMultiply(level.P, level.xc, level.correction);
    x += level.correction;
    level.chebyshev(b, x, Level::Start::Given, options_.chebyshevDegree, options_.smoothingRange);
}

void LatticeMultigrid::apply(const Eigen::VectorXd& r, Eigen::VectorXd& z) const {
    if (!levels_.front()->A)
        throw SolverError(Subject::object("multigrid hierarchy"), "no operator set");
    cycle(0, r, z);
}

}  // namespace femo::sim
