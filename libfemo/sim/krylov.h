/// @file krylov.h
/// @brief Preconditioned conjugate gradients for the FEM systems of femo::sim, TBB-parallel and
/// deterministic (the same bytes for any thread count), with the preconditioners they use.
///
/// Every matrix here is symmetric and stored whole (both triangles) in Eigen's column-major
/// format, so column c is also row c: a product y = A x is one independent dot product per row.
#pragma once

#include <tbb/parallel_for.h>

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

namespace femo::sim {

/// @brief Sum of term(i), i in [0, n): fixed chunks summed in parallel, then added in order, so
/// the result does not depend on the thread count.
template <typename Term>
double deterministicSum(std::size_t n, const Term& term) {
    constexpr std::size_t kChunk = 8192;
    const std::size_t chunks = (n + kChunk - 1) / kChunk;
    std::vector<double> part(chunks, 0.0);
    tbb::parallel_for(std::size_t(0), chunks, [&](std::size_t c) {
        double sum = 0.0;
        const std::size_t end = std::min(n, (c + 1) * kChunk);
        for (std::size_t i = c * kChunk; i < end; ++i) sum += term(i);
        part[c] = sum;
    });
    double sum = 0.0;
    for (const double v : part) sum += v;
    return sum;
}

/// u . v by deterministicSum.
double deterministicDot(const Eigen::VectorXd& u, const Eigen::VectorXd& v);

/// @brief y = M x for a compressed-row matrix given by its arrays (@a rows rows; row r holds
/// values[k] at columns inner[k], k in [outer[r], outer[r + 1])), one row per task, sums in
/// double whatever the values' type.
template <typename Value>
void multiplyRows(const int* outer, const int* inner, const Value* values, Eigen::Index rows,
                  const Eigen::VectorXd& x, Eigen::VectorXd& y) {
    y.resize(rows);
    tbb::parallel_for(Eigen::Index(0), rows, [&](Eigen::Index r) {
        double sum = 0.0;
        for (int k = outer[r]; k < outer[r + 1]; ++k) sum += double(values[k]) * x[inner[k]];
        y[r] = sum;
    });
}

/// @brief y = A x for a symmetric @a A stored whole (column-major: column c is row c).
inline void symmetricMultiply(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& x,
                              Eigen::VectorXd& y) {
    multiplyRows(A.outerIndexPtr(), A.innerIndexPtr(), A.valuePtr(), A.cols(), x, y);
}

/// @brief A symmetric matrix (stored whole) with its rows grouped in node blocks of one to three
/// rows, each block storing the union of its rows' columns once and its values interleaved
/// (column j of the block's rows side by side). y = M x then reads each column index and x entry
/// once for the block's rows and keeps one independent sum per row: an FEM tangent's rows of one
/// node share their columns, so this streams about a third of the indices of a compressed-row
/// product and hides the latency of the sums. Each row's sum runs over its columns in increasing
/// order, with zeros where a row lacks a column of the union: the same bytes as multiplyRows().
template <typename Value>
class BlockRowMatrix {
  public:
    BlockRowMatrix() = default;
    /// @brief Rebuild from @a A (column-major, both triangles, so column c is row c); block b
    /// holds rows [blockStart[b], blockStart[b + 1]), at most three, consecutive and covering
    /// every row. Reuses the storage of an earlier build.
    /// @throw femo::SolverError naming @a what when the blocks do not cover A's rows in order
    void assign(const Eigen::SparseMatrix<double>& A, const std::vector<std::int32_t>& blockStart,
                const char* what);
    /// y = M x, sums in double whatever the values' type.
    void multiply(const Eigen::VectorXd& x, Eigen::VectorXd& y) const;
    Eigen::Index rows() const { return rows_; }

  private:
    Eigen::Index rows_ = 0;
    std::vector<std::int32_t> blockStart_;
    std::vector<std::int64_t> columnStart_;  ///< block b's columns: [start[b], start[b + 1])
    std::vector<std::int32_t> columns_;
    std::vector<std::int64_t> valueStart_;  ///< block b's values: rows x columns from here
    std::vector<Value> values_;
};

/// z = M^-1 r: a preconditioner's action.
using Preconditioner = std::function<void(const Eigen::VectorXd& r, Eigen::VectorXd& z)>;

/// What one conjugate-gradient solve did.
struct CgReport {
    int iterations = 0;
    double relativeResidual = 0.0;  ///< |b - A x| / |b| of the recurrence at the end
    bool converged = false;         ///< relativeResidual <= tolerance
};

/// @brief Preconditioned conjugate gradients (Hestenes & Stiefel 1952; Saad, "Iterative Methods
/// for Sparse Linear Systems", 2nd ed., alg. 9.1) on the symmetric positive definite @a A.
/// @param x the initial guess on entry (resized to zero when its size differs), the solution on
/// return
/// @param tolerance stop when |b - A x| <= tolerance |b|
/// @param what names the system in errors
/// @return the report; not converged after @a maxIterations is reported, not thrown
/// @throw femo::SolverError when p^T A p is not positive or not finite (A is not positive
/// definite, or the preconditioner is not)
CgReport conjugateGradient(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& b,
                           const Preconditioner& precondition, double tolerance, int maxIterations,
                           Eigen::VectorXd& x, const char* what);

/// @brief The inverse diagonal blocks of a matrix whose unknowns come in node blocks of one to
/// three (the free displacement components of a node), as a preconditioner.
class BlockJacobi {
  public:
    BlockJacobi() = default;
    /// Blocks of three unknowns each.
    /// @throw femo::SolverError naming @a what when a block is not positive definite or the
    /// size is not a multiple of 3
    BlockJacobi(const Eigen::SparseMatrix<double>& A, const char* what);
    /// Block b holds the unknowns [blockStart[b], blockStart[b + 1]), at most three.
    /// @throw femo::SolverError naming @a what when a block is not positive definite
    BlockJacobi(const Eigen::SparseMatrix<double>& A, std::vector<std::int32_t> blockStart,
                const char* what);
    /// z = D^-1 r block by block.
    void apply(const Eigen::VectorXd& r, Eigen::VectorXd& z) const;

  private:
    void factor(const Eigen::SparseMatrix<double>& A, const char* what);
    std::vector<std::int32_t> blockStart_;
    std::vector<Eigen::Matrix3d> inverse_;
};

}  // namespace femo::sim
