#include "libfemo/sim/krylov.h"

#include <tbb/blocked_range.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <limits>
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

template <typename Value>
void BlockRowMatrix<Value>::assign(const Eigen::SparseMatrix<double>& A,
                                   const std::vector<std::int32_t>& blockStart, const char* what) {
    const std::size_t blocks = blockStart.empty() ? 0 : blockStart.size() - 1;
    bool ordered = !blockStart.empty() && blockStart.front() == 0 &&
                   blockStart.back() == std::int32_t(A.rows()) && A.rows() == A.cols();
    for (std::size_t b = 0; ordered && b < blocks; ++b) {
        const int size = blockStart[b + 1] - blockStart[b];
        ordered = size >= 1 && size <= 3;
    }
    if (!ordered)
        throw SolverError(Subject::object(what),
                          "node blocks that do not cover the matrix's rows in order");
    rows_ = A.rows();
    blockStart_ = blockStart;
    const int* outer = A.outerIndexPtr();
    const int* inner = A.innerIndexPtr();
    const double* value = A.valuePtr();
    // The union of a block's (sorted) columns, walked in increasing order; visit(column, row
    // of the block or -1 with no entry, the entry's position) for each (column, row).
    const auto merge = [&](std::size_t b, const auto& visit) {
        const int first = blockStart_[b], size = blockStart_[b + 1] - first;
        int at[3] = {0, 0, 0}, end[3] = {0, 0, 0};
        for (int i = 0; i < size; ++i) {
            at[i] = outer[first + i];
            end[i] = outer[first + i + 1];
        }
        for (;;) {
            int column = std::numeric_limits<int>::max();
            for (int i = 0; i < size; ++i)
                if (at[i] < end[i]) column = std::min(column, inner[at[i]]);
            if (column == std::numeric_limits<int>::max()) return;
            visit(column);
            for (int i = 0; i < size; ++i)
                if (at[i] < end[i] && inner[at[i]] == column) ++at[i];
        }
    };
    columnStart_.assign(blocks + 1, 0);
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        std::int64_t count = 0;
        merge(b, [&](int) { ++count; });
        columnStart_[b + 1] = count;
    });
    valueStart_.assign(blocks + 1, 0);
    for (std::size_t b = 0; b < blocks; ++b) {
        const std::int64_t count = columnStart_[b + 1];
        columnStart_[b + 1] = columnStart_[b] + count;
        valueStart_[b + 1] = valueStart_[b] + (blockStart_[b + 1] - blockStart_[b]) * count;
    }
    columns_.resize(std::size_t(columnStart_[blocks]));
    values_.resize(std::size_t(valueStart_[blocks]));
    tbb::parallel_for(std::size_t(0), blocks, [&](std::size_t b) {
        const int first = blockStart_[b], size = blockStart_[b + 1] - first;
        int at[3] = {0, 0, 0};
        for (int i = 0; i < size; ++i) at[i] = outer[first + i];
        std::int64_t j = 0;
        merge(b, [&](int column) {
            columns_[std::size_t(columnStart_[b] + j)] = column;
            Value* v = &values_[std::size_t(valueStart_[b] + size * j)];
            for (int i = 0; i < size; ++i) {
                const bool has = at[i] < outer[first + i + 1] && inner[at[i]] == column;
                v[i] = has ? Value(value[at[i]++]) : Value(0);
            }
            ++j;
        });
    });
}

template <typename Value>
void BlockRowMatrix<Value>::multiply(const Eigen::VectorXd& x, Eigen::VectorXd& y) const {
    y.resize(rows_);
    const std::size_t blocks = blockStart_.empty() ? 0 : blockStart_.size() - 1;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks, 64),
                      [&](const tbb::blocked_range<std::size_t>& range) {
                          for (std::size_t b = range.begin(); b < range.end(); ++b) {
                              const int first = blockStart_[b], size = blockStart_[b + 1] - first;
                              const std::int32_t* column = &columns_[std::size_t(columnStart_[b])];
                              const Value* v = &values_[std::size_t(valueStart_[b])];
                              const std::int64_t n = columnStart_[b + 1] - columnStart_[b];
                              if (size == 3) {
                                  double s0 = 0.0, s1 = 0.0, s2 = 0.0;
                                  for (std::int64_t j = 0; j < n; ++j, v += 3) {
                                      const double xj = x[column[j]];
                                      s0 += double(v[0]) * xj;
                                      s1 += double(v[1]) * xj;
                                      s2 += double(v[2]) * xj;
                                  }
                                  y[first] = s0;
                                  y[first + 1] = s1;
                                  y[first + 2] = s2;
                                  continue;
                              }
                              double s[3] = {0.0, 0.0, 0.0};
                              for (std::int64_t j = 0; j < n; ++j, v += size) {
                                  const double xj = x[column[j]];
                                  for (int i = 0; i < size; ++i) s[i] += double(v[i]) * xj;
                              }
                              for (int i = 0; i < size; ++i) y[first + i] = s[i];
                          }
                      });
}

template class BlockRowMatrix<float>;
template class BlockRowMatrix<double>;

}  // namespace femo::sim
