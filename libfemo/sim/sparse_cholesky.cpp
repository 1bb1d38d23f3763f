#include "libfemo/sim/sparse_cholesky.h"

#include <dlfcn.h>

#include <Eigen/CholmodSupport>
#include <Eigen/SparseCholesky>
#include <cmath>
#include <mutex>

#include "libfemo/core/error.h"

namespace femo::sim {

namespace {
/// Below this size Eigen's simplicial LDL^T is as fast as CHOLMOD and needs no BLAS threads.
constexpr Eigen::Index kCholmodFromRows = 20000;
}  // namespace

void useSerialBlas() {
    static std::once_flag once;
    std::call_once(once, [] {
        using SetThreads = void (*)(int);
        if (auto set =
                reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
            set(1);
    });
}

struct SparseCholesky::Impl {
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower> ldlt;
    Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower> cholmod;
    bool useCholmod = false;
    bool valid = false;
};

SparseCholesky::SparseCholesky() : impl_(std::make_unique<Impl>()) {}
SparseCholesky::~SparseCholesky() = default;

const char* SparseCholesky::backend() const {
    return impl_->useCholmod ? "cholmod" : "ldlt";
}

void SparseCholesky::factorize(const Eigen::SparseMatrix<double>& A, const std::string& what) {
    what_ = what;
    Impl& f = *impl_;
    f.valid = false;
    rows_ = 0;
    if (A.rows() != A.cols() || A.rows() == 0)
        throw SolverError(Subject::object(what), "the system matrix is empty or not square");
    for (Eigen::Index k = 0; k < A.nonZeros(); ++k)
        if (!std::isfinite(A.valuePtr()[k]))
            throw SolverError(Subject::object(what), "the system matrix holds non-finite values");
    f.useCholmod = A.rows() >= kCholmodFromRows;
    if (f.useCholmod) {
        useSerialBlas();
        // METIS nested dissection orders surface and volume meshes with less fill than AMD;
        // a CHOLMOD built without METIS fails the analysis, and then its default is used.
        auto& cc = f.cholmod.cholmod();
        cc.nmethods = 1;
        cc.method[0].ordering = CHOLMOD_METIS;
        f.cholmod.analyzePattern(A);
        if (f.cholmod.info() != Eigen::Success) {
            cc.nmethods = 0;
            f.cholmod.analyzePattern(A);
        }
        if (f.cholmod.info() != Eigen::Success)
            throw SolverError(Subject::object(what), "sparse Cholesky analysis failed");
        f.cholmod.factorize(A);
        if (f.cholmod.info() != Eigen::Success)
            throw SolverError(Subject::object(what),
                              "Cholesky factorisation failed: not positive definite");
    } else {
        f.ldlt.compute(A);
        if (f.ldlt.info() != Eigen::Success)
            throw SolverError(Subject::object(what), "LDL^T factorisation failed");
        // Positive definite means every pivot clearly positive; a tiny or negative one is a
        // singular system (a component with nothing to hold it).
        const Eigen::VectorXd& d = f.ldlt.vectorD();
        if (!(d.minCoeff() > 1e-12 * d.cwiseAbs().maxCoeff()))
            throw SolverError(Subject::object(what),
                              "singular or indefinite system (a pivot is not positive)");
    }
    f.valid = true;
    rows_ = A.rows();
}

Eigen::MatrixXd SparseCholesky::solve(const Eigen::MatrixXd& B) const {
    const Impl& f = *impl_;
    if (!f.valid)
        throw SolverError(Subject::object(what_), "solve before a successful factorisation");
    if (B.rows() != rows_)
        throw SolverError(Subject::object(what_), "right-hand side of the wrong size");
    Eigen::MatrixXd X;
    if (f.useCholmod) {
        X = f.cholmod.solve(B);
        if (f.cholmod.info() != Eigen::Success)
            throw SolverError(Subject::object(what_), "Cholesky solve failed");
    } else {
        X = f.ldlt.solve(B);
        if (f.ldlt.info() != Eigen::Success)
            throw SolverError(Subject::object(what_), "LDL^T solve failed");
    }
    if (!X.allFinite())
        throw SolverError(Subject::object(what_), "the solve produced non-finite values");
    return X;
}

}  // namespace femo::sim
