#include "libfemo/sim/krylov.h"

#include <Eigen/Cholesky>
#include <cmath>
#include <string>

#include "libfemo/core/error.h"

namespace femo::sim {

double deterministicDot(const Eigen::VectorXd& u, const Eigen::VectorXd& v) {
    return deterministicSum(std::size_t(u.size()),
                            [&](std::size_t i) { return u[Eigen::Index(i)] * v[Eigen::Index(i)]; });
}

CgReport conjugateGradient(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& b,
                           const Preconditioner& precondition, double tolerance, int maxIterations,
                           Eigen::VectorXd& x, const char* what) {
    const Eigen::Index n = A.rows();
    CgReport rep;
    Eigen::VectorXd r(n), z(n), p(n), Ap(n);
    const double bNorm = std::sqrt(deterministicDot(b, b));
    if (x.size() != n) x = Eigen::VectorXd::Zero(n);
    if (bNorm == 0.0) {
        x.setZero();
        rep.converged = true;
        return rep;
    }
    if (x.isZero(0.0)) {
        r = b;
    } else {
        symmetricMultiply(A, x, Ap);
        r = b - Ap;
    }
    const double r0 = std::sqrt(deterministicDot(r, r));
    rep.relativeResidual = r0 / bNorm;
    if (r0 <= tolerance * bNorm) {
        rep.converged = true;
        return rep;
    }
    precondition(r, z);
    p = z;
    double rz = deterministicDot(r, z);
    for (int it = 1; it <= maxIterations; ++it) {
        symmetricMultiply(A, p, Ap);
        const double pAp = deterministicDot(p, Ap);
        if (!(pAp > 0.0) || !std::isfinite(pAp))
            throw SolverError(Subject::object(what),
                              "the system is not positive definite (conjugate gradients broke "
                              "down)");
        const double alpha = rz / pAp;
        tbb::parallel_for(Eigen::Index(0), n, [&](Eigen::Index i) {
            x[i] += alpha * p[i];
            r[i] -= alpha * Ap[i];
        });
        rep.iterations = it;
        const double rNorm = std::sqrt(deterministicDot(r, r));
        rep.relativeResidual = rNorm / bNorm;
        if (rNorm <= tolerance * bNorm) {
            rep.converged = true;
            return rep;
        }
        precondition(r, z);
        const double rzNext = deterministicDot(r, z);
        const double beta = rzNext / rz;
        rz = rzNext;
        tbb::parallel_for(Eigen::Index(0), n, [&](Eigen::Index i) { p[i] = z[i] + beta * p[i]; });
    }
    return rep;
}

BlockJacobi::BlockJacobi(const Eigen::SparseMatrix<double>& A, const char* what) {
    if (A.rows() % 3 != 0)
        throw SolverError(Subject::object(what), "block-Jacobi needs unknowns in threes (" +
                                                     std::to_string(A.rows()) + " unknowns)");
    blockStart_.resize(std::size_t(A.rows() / 3) + 1);
    for (std::size_t b = 0; b < blockStart_.size(); ++b) blockStart_[b] = std::int32_t(3 * b);
    factor(A, what);
}

BlockJacobi::BlockJacobi(const Eigen::SparseMatrix<double>& A, std::vector<std::int32_t> blockStart,
                         const char* what)
    : blockStart_(std::move(blockStart)) {
    factor(A, what);
}

void BlockJacobi::factor(const Eigen::SparseMatrix<double>& A, const char* what) {
    const std::size_t blocks = blockStart_.size() - 1;
    inverse_.resize(blocks);
    std::vector<std::uint8_t> singular(blocks, 0);
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        const int first = blockStart_[b], size = blockStart_[b + 1] - first;
        // Unused rows of a smaller block are the identity's, which leave the used ones alone.
        Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
        for (int j = 0; j < size; ++j) {
            const int c = first + j;
            for (int k = A.outerIndexPtr()[c]; k < A.outerIndexPtr()[c + 1]; ++k) {
                const int r = A.innerIndexPtr()[k];
                if (r >= first && r < first + size) D(r - first, j) = A.valuePtr()[k];
            }
        }
        const Eigen::LLT<Eigen::Matrix3d> llt(D);
        if (llt.info() != Eigen::Success)
            singular[b] = 1;
        else
            inverse_[b] = llt.solve(Eigen::Matrix3d::Identity());
    });
    for (std::size_t b = 0; b < blocks; ++b)
        if (singular[b])
            throw SolverError(Subject::object(what),
                              "a node's diagonal block is not positive definite (node " +
                                  std::to_string(b) + ")");
}

void BlockJacobi::apply(const Eigen::VectorXd& r, Eigen::VectorXd& z) const {
    z.resize(r.size());
    tbb::parallel_for(std::size_t(0), inverse_.size(), [&](std::size_t b) {
        const int first = blockStart_[b], size = blockStart_[b + 1] - first;
        if (size == 3) {
            z.segment<3>(first) = inverse_[b] * r.segment<3>(first);
            return;
        }
        Eigen::Vector3d v = Eigen::Vector3d::Zero();
        for (int j = 0; j < size; ++j) v[j] = r[first + j];
        const Eigen::Vector3d w = inverse_[b] * v;
        for (int j = 0; j < size; ++j) z[first + j] = w[j];
    });
}

}  // namespace femo::sim
