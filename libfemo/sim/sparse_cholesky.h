/// @file sparse_cholesky.h
/// @brief A sparse symmetric positive definite factorisation cached for many right-hand sides
/// (geometry-central's solver-class shape): CHOLMOD's supernodal Cholesky when the matrix is
/// large, Eigen's simplicial LDL^T otherwise. CHOLMOD's headers stay inside this file's .cpp.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <memory>
#include <string>

namespace femo::sim {

/// @brief Runs the BLAS under CHOLMOD's supernodal factorisation on one thread (OpenBLAS,
/// looked up at run time: it is loaded only through CHOLMOD; other BLAS are left as they are).
/// Threaded OpenBLAS factorises dense fronts in blocks that depend on its thread count, so the
/// last digits of a solution would depend on it; serial BLAS makes every FEM result independent
/// of the thread count. Called by every CHOLMOD factorisation in femo; idempotent.
void useSerialBlas();

/// @brief Factorise once, solve many times. Every factorisation and solve is checked.
class SparseCholesky {
  public:
    SparseCholesky();
    ~SparseCholesky();
    SparseCholesky(const SparseCholesky&) = delete;
    SparseCholesky& operator=(const SparseCholesky&) = delete;

    /// @brief Factorise the symmetric positive definite @a A (its lower triangle is read).
    /// @param what names the system in errors (e.g. "bone-heat system")
    /// @throw femo::SolverError if @a A is not square, not finite or not positive definite
    void factorize(const Eigen::SparseMatrix<double>& A, const std::string& what);

    /// @brief X = A^-1 B, column by column from the cached factor.
    /// @throw femo::SolverError before factorize(), on a size mismatch or a non-finite result
    Eigen::MatrixXd solve(const Eigen::MatrixXd& B) const;

    /// Rows of the factorised matrix (0 before factorize()).
    Eigen::Index rows() const { return rows_; }
    /// "cholmod" or "ldlt": which factorisation is held.
    const char* backend() const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
    Eigen::Index rows_ = 0;
    std::string what_;
};

}  // namespace femo::sim
