#include "libfemo/sim/corotational_hex.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <Eigen/CholmodSupport>
#include <Eigen/IterativeLinearSolvers>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <optional>
#include <sstream>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/text.h"
#include "libfemo/sim/krylov.h"
#include "libfemo/sim/newton.h"
#include "libfemo/sim/polar_decomposition.h"
#include "libfemo/sim/sparse_cholesky.h"  // useSerialBlas

namespace femo::sim {

namespace {

using Mat3 = Eigen::Matrix3d;
using Vec24 = Eigen::Matrix<double, 24, 1>;

/// Natural coordinate (+-1) of node a along axis k (Hughes 3.5: xi_a in {-1, 1}^3).
double naturalCorner(int a, int k) {
    return kHexCorner[a][k] ? 1.0 : -1.0;
}

/// Gradients dN_a/dX of the 8 trilinear shape functions N_a = 1/8 prod_k (1 + xi_k xi_ak) at
/// natural point @a xi of the hexahedron @a corners, and det J (Hughes 3.5, J = dX/dxi).
double shapeGradients(const std::array<openvdb::Vec3d, 8>& corners, const openvdb::Vec3d& xi,
                      std::array<openvdb::Vec3d, 8>& grad) {
    Eigen::Matrix<double, 8, 3> dNdxi;
    for (int a = 0; a < 8; ++a) {
        const double s0 = naturalCorner(a, 0), s1 = naturalCorner(a, 1), s2 = naturalCorner(a, 2);
        dNdxi(a, 0) = 0.125 * s0 * (1 + s1 * xi[1]) * (1 + s2 * xi[2]);
        dNdxi(a, 1) = 0.125 * s1 * (1 + s0 * xi[0]) * (1 + s2 * xi[2]);
        dNdxi(a, 2) = 0.125 * s2 * (1 + s0 * xi[0]) * (1 + s1 * xi[1]);
    }
    Mat3 J = Mat3::Zero();  // J_ij = dX_i / dxi_j
    for (int a = 0; a < 8; ++a)
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) J(i, j) += corners[a][i] * dNdxi(a, j);
    const double det = J.determinant();
    if (!(det > 0.0)) return det;
    const Mat3 Jinv = J.inverse();
    for (int a = 0; a < 8; ++a) {
        const Eigen::RowVector3d g = dNdxi.row(a) * Jinv;  // dN/dX = dN/dxi J^-1
        grad[a] = openvdb::Vec3d(g[0], g[1], g[2]);
    }
    return det;
}

/// The 2x2x2 Gauss points (+-1/sqrt 3, weights 1), then the centre as a ninth point.
openvdb::Vec3d gaussPoint(int g) {
    if (g == 8) return openvdb::Vec3d(0.0);
    const double c = 1.0 / std::sqrt(3.0);
    return openvdb::Vec3d(naturalCorner(g, 0) * c, naturalCorner(g, 1) * c,
                          naturalCorner(g, 2) * c);
}

std::string cellName(const openvdb::Coord& c) {
    std::ostringstream s;
    s << "(" << c[0] << ", " << c[1] << ", " << c[2] << ")";
    return s.str();
}

double maxNorm(const std::vector<openvdb::Vec3d>& a, const std::vector<openvdb::Vec3d>* b) {
    double m = 0.0;
    for (std::size_t i = 0; i < a.size(); ++i)
        m = std::max(m, (b ? a[i] - (*b)[i] : a[i]).length());
    return m;
}

}  // namespace

HexStiffness hexStiffness(const std::array<openvdb::Vec3d, 8>& corners, double youngKPa,
                          double poisson) {
    if (!(youngKPa > 0.0) || !std::isfinite(youngKPa))
        throw InvalidInput(Subject::none(), "Young's modulus must be positive (got " +
                                                formatNumber(youngKPa) + " kPa)");
    if (!(poisson > -1.0 && poisson < 0.5))
        throw InvalidInput(Subject::none(), "Poisson ratio must be in (-1, 0.5) (got " +
                                                formatNumber(poisson) + ")");
    // Isotropic elasticity in Voigt form, engineering shear strains (Hughes 2.7):
    // sigma = D eps, eps = (exx, eyy, ezz, gxy, gyz, gzx).
    const double lambda = youngKPa * poisson / ((1 + poisson) * (1 - 2 * poisson));
    const double mu = youngKPa / (2 * (1 + poisson));
    Eigen::Matrix<double, 6, 6> D = Eigen::Matrix<double, 6, 6>::Zero();
    D.topLeftCorner<3, 3>().setConstant(lambda);
    for (int i = 0; i < 3; ++i) D(i, i) += 2 * mu;
    for (int i = 3; i < 6; ++i) D(i, i) = mu;

    HexStiffness K = HexStiffness::Zero();
    for (int g = 0; g < 8; ++g) {
        std::array<openvdb::Vec3d, 8> dN;
        const double detJ = shapeGradients(corners, gaussPoint(g), dN);
        if (!(detJ > 0.0))
            throw InvalidInput(Subject::none(),
                               "hexahedron has a non-positive Jacobian at a Gauss point");
        Eigen::Matrix<double, 6, 24> B = Eigen::Matrix<double, 6, 24>::Zero();
        for (int a = 0; a < 8; ++a) {
            const double x = dN[a][0], y = dN[a][1], z = dN[a][2];
            B(0, 3 * a) = x;
            B(1, 3 * a + 1) = y;
            B(2, 3 * a + 2) = z;
            B(3, 3 * a) = y, B(3, 3 * a + 1) = x;
            B(4, 3 * a + 1) = z, B(4, 3 * a + 2) = y;
            B(5, 3 * a) = z, B(5, 3 * a + 2) = x;
        }
        K.noalias() += B.transpose() * D * B * detJ;  // Gauss weights are 1
    }
    return 0.5 * (K + K.transpose());  // exact symmetry
}

/// The factorisation of the free-dof system (one of the two direct solvers).
struct CorotationalSolver::Factor {
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower> ldlt;
    Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower> cholmod;
    bool analysed = false;  ///< symbolic analysis of the current pattern done
    bool valid = false;     ///< holds a numeric factorisation (reusable under the chord method)
    std::unique_ptr<LatticeMultigrid> multigrid;  ///< MultigridCG's hierarchy of the pattern
    std::uint64_t multigridAt = 0;                ///< the assembly its operators are of
    int freshIterations = 0;       ///< CG iterations of the first solve on refreshed coarse levels
    int lastIterations = 0;        ///< CG iterations of the last solve
    Eigen::VectorXd lastResponse;  ///< linearResponse()'s last solution (its next start)
};

/// Per-element state at given positions.
struct CorotationalSolver::Workspace {
    std::vector<Mat3> R;     ///< element rotations
    std::vector<double> f;   ///< element elastic forces, 24 per element
    std::vector<double> kv;  ///< element R K R^T v, 24 per element (when v is given)
    double minDet = 0.0;
    std::int64_t worst = -1;  ///< element with the smallest det F
};

CorotationalSolver::~CorotationalSolver() = default;
CorotationalSolver::CorotationalSolver(CorotationalSolver&&) noexcept = default;
CorotationalSolver& CorotationalSolver::operator=(CorotationalSolver&&) noexcept = default;

CorotationalSolver::CorotationalSolver(HexLattice lattice, const CorotationalOptions& options)
    : lattice_(std::move(lattice)), options_(options) {
    if (lattice_.empty()) throw InvalidInput(Subject::none(), "the lattice has no element");
    const auto& o = options_;
    if (!(o.timeStep > 0.0) || !std::isfinite(o.timeStep))
        throw InvalidInput(Subject::none(), "time step must be positive");
    if (!(o.massDensity > 0.0))
        throw InvalidInput(Subject::none(), "mass density must be positive");
    if (!(o.damping >= 0.0) || !(o.stiffnessDamping >= 0.0))
        throw InvalidInput(Subject::none(), "damping coefficients must not be negative");
    if (o.maxIterations < 1 || o.linearMaxIterations < 1 || o.refreshIterations < 1)
        throw InvalidInput(Subject::none(), "iteration limits must be at least 1");
    if (!(o.tolerance > 0.0) || !(o.linearTolerance > 0.0))
        throw InvalidInput(Subject::none(), "tolerances must be positive");
    if (!(o.minJacobian >= 0.0 && o.minJacobian < 1.0))
        throw InvalidInput(Subject::none(), "minJacobian must be in [0, 1)");
    if (!(o.chordContraction >= 0.0 && o.chordContraction < 1.0))
        throw InvalidInput(Subject::none(), "chordContraction must be in [0, 1)");

    const double h = lattice_.cellMm();
    std::array<openvdb::Vec3d, 8> cube;
    for (int a = 0; a < 8; ++a)
        cube[a] = h * openvdb::Vec3d(kHexCorner[a][0], kHexCorner[a][1], kHexCorner[a][2]);
    k0_ = hexStiffness(cube, o.youngKPa, o.poisson);  // every cell is this cube, translated
    for (int g = 0; g < 9; ++g) shapeGradients(cube, gaussPoint(g), grad_[std::size_t(g)]);

    const std::size_t nn = lattice_.nodeCount(), ne = lattice_.elementCount();
    scale_.assign(ne, 1.0);
    x_ = lattice_.restPositions();
    v_.assign(nn, openvdb::Vec3d(0.0));
    target_ = x_;
    // Lumped mass: each element's rho h^3 split equally on its 8 nodes (kg/m^3 -> kg/mm^3).
    mass_.assign(nn, 0.0);
    const double nodeShare = o.massDensity * 1e-9 * h * h * h / 8.0;
    for (const auto& el : lattice_.elements())
        for (const std::int32_t n : el) mass_[std::size_t(n)] += nodeShare;

    adjacency_ = NodeAdjacency(lattice_.elements(), nn);
}

namespace {
/// Throw InvalidInput unless @a values holds @a count finite vectors.
void requireNodeVectors(const char* what, const std::vector<openvdb::Vec3d>& values,
                        std::size_t count) {
    if (values.size() != count)
        throw InvalidInput(Subject::object(what), std::to_string(values.size()) + " values for " +
                                                      std::to_string(count) + " nodes");
    for (const auto& p : values)
        if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
            throw InvalidInput(Subject::object(what), "non-finite value");
}
}  // namespace

void CorotationalSolver::setPositions(const std::vector<openvdb::Vec3d>& positions) {
    requireNodeVectors("setPositions", positions, x_.size());
    x_ = positions;
    evaluated_.reset();
    tangentFresh_ = false;
}

void CorotationalSolver::setStiffnessScales(std::vector<double> scales) {
    if (scales.size() != scale_.size())
        throw InvalidInput(Subject::none(), "setStiffnessScales: " + std::to_string(scales.size()) +
                                                " scales for " + std::to_string(scale_.size()) +
                                                " elements");
    for (const double s : scales)
        if (!(s > 0.0) || !std::isfinite(s))
            throw InvalidInput(Subject::none(), "stiffness scales must be positive and finite");
    scale_ = std::move(scales);
    if (factor_) factor_->valid = false;  // the values changed, not the pattern
    evaluated_.reset();
    tangentFresh_ = false;
}

void CorotationalSolver::prescribe(std::size_t n, const openvdb::Vec3d& position,
                                   std::uint8_t mask) {
    if (n >= x_.size())
        throw InvalidInput(Subject::none(), "node " + std::to_string(n) + " is not in the lattice");
    if (!std::isfinite(position[0]) || !std::isfinite(position[1]) || !std::isfinite(position[2]))
        throw InvalidInput(Subject::none(), "prescribe: non-finite position");
    const std::uint8_t old = lattice_.fixedMask(n);
    for (int k = 0; k < 3; ++k)
        if (mask >> k & 1) target_[n][k] = position[k];
    lattice_.setFixed(n, std::uint8_t(old | mask));
    if (lattice_.fixedMask(n) != old) pattern_.reset();
}

std::vector<openvdb::Vec3d> CorotationalSolver::gravity(const openvdb::Vec3d& g) const {
    std::vector<openvdb::Vec3d> f(mass_.size());
    for (std::size_t i = 0; i < f.size(); ++i) f[i] = mass_[i] * g;
    return f;
}

std::unique_ptr<SparsePattern> CorotationalSolver::makePattern(
    const std::vector<std::uint8_t>& fixed) const {
    DofMap dofs(fixed);
    if (dofs.freeCount() == 0)
        throw InvalidInput(Subject::none(), "every node is fixed: nothing to solve");
    return std::make_unique<SparsePattern>(adjacency_, std::move(dofs));
}

void CorotationalSolver::evaluate(const std::vector<openvdb::Vec3d>& x,
                                  const std::vector<openvdb::Vec3d>* v, Workspace& w) const {
    const std::size_t ne = lattice_.elementCount();
    w.R.resize(ne);
    w.f.resize(24 * ne);
    if (v) w.kv.resize(24 * ne);
    const auto& rest = lattice_.restPositions();
    using Best = std::pair<double, std::int64_t>;
    const Best best = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, ne, 256),
        Best(std::numeric_limits<double>::infinity(), -1),
        [&](const tbb::blocked_range<std::size_t>& r, Best acc) {
            for (std::size_t e = r.begin(); e != r.end(); ++e) {
                const auto& el = lattice_.element(e);
                // Deformation gradients F = sum_a x_a (dN_a/dX)^T at the Gauss points and centre.
                Mat3 F[9];
                for (int g = 0; g < 9; ++g) {
                    F[g].setZero();
                    for (int a = 0; a < 8; ++a) {
                        const openvdb::Vec3d& p = x[std::size_t(el[a])];
                        const openvdb::Vec3d& d = grad_[std::size_t(g)][std::size_t(a)];
                        for (int i = 0; i < 3; ++i)
                            for (int j = 0; j < 3; ++j) F[g](i, j) += p[i] * d[j];
                    }
                    double det = F[g].determinant();
                    if (std::isnan(det)) det = -std::numeric_limits<double>::infinity();
                    if (det < acc.first) acc = Best(det, std::int64_t(e));
                }
                const Mat3 R = options_.corotational ? polarRotation(F[8]) : Mat3::Identity();
                w.R[e] = R;
                // Corotational force f = -R K (R^T x - x0) (Müller & Gross 2004, eq. 9).
                Vec24 u, ul;
                for (int a = 0; a < 8; ++a) {
                    const openvdb::Vec3d& p = x[std::size_t(el[a])];
                    const openvdb::Vec3d& p0 = rest[std::size_t(el[a])];
                    const Eigen::Vector3d q = R.transpose() * Eigen::Vector3d(p[0], p[1], p[2]);
                    for (int i = 0; i < 3; ++i) u[3 * a + i] = q[i] - p0[i];
                }
                ul.noalias() = k0_ * u;
                const double s = scale_[e];
                for (int a = 0; a < 8; ++a) {
                    const Eigen::Vector3d fa = -s * (R * ul.segment<3>(3 * a));
                    for (int i = 0; i < 3; ++i) w.f[24 * e + 3 * a + i] = fa[i];
                }
                if (v) {
                    for (int a = 0; a < 8; ++a) {
                        const openvdb::Vec3d& q = (*v)[std::size_t(el[a])];
                        u.segment<3>(3 * a) = R.transpose() * Eigen::Vector3d(q[0], q[1], q[2]);
                    }
                    ul.noalias() = k0_ * u;
                    for (int a = 0; a < 8; ++a) {
                        const Eigen::Vector3d ka = s * (R * ul.segment<3>(3 * a));
                        for (int i = 0; i < 3; ++i) w.kv[24 * e + 3 * a + i] = ka[i];
                    }
                }
            }
            return acc;
        },
        [](const Best& a, const Best& b) { return b.first < a.first ? b : a; });
    w.minDet = best.first;
    w.worst = best.second;
    if (w.worst >= 0 && !(w.minDet > options_.minJacobian)) {
        std::ostringstream msg;
        msg << "element " << w.worst << " (cell "
            << cellName(lattice_.elementCell(std::size_t(w.worst)))
            << ") is inverted or crushed: det F = " << w.minDet << " at a Gauss point (limit "
            << options_.minJacobian << ")";
        throw TopologyError(Subject::none(), msg.str());
    }
}

bool CorotationalSolver::takeEvaluation(Workspace& w) {
    if (!evaluated_ || evaluatedAt_ != x_) return false;
    w = std::move(*evaluated_);
    evaluated_.reset();
    return true;
}

void CorotationalSolver::keepEvaluation(Workspace&& w) {
    evaluated_ = std::make_unique<Workspace>(std::move(w));
    evaluatedAt_ = x_;
}

bool CorotationalSolver::holdsFactor() const {
    return options_.linearSolver != LinearSolverKind::ConjugateGradient && factor_ &&
           factor_->valid;
}

void CorotationalSolver::assemble(SparsePattern& p, const Workspace& w, double cM, double cK,
                                  const std::vector<double>* known,
                                  Eigen::VectorXd* coupling) const {
    ++assemblies_;
    // A_{m n} = sum_e s_e R_e K_{b a} R_e^T, b = m's local index, a = n's.
    p.assemble(
        adjacency_,
        [&](std::size_t e, int b, int a, Mat3& G) {
            const Mat3& R = w.R[e];
            G.noalias() += cK * scale_[e] * (R * k0_.block<3, 3>(3 * b, 3 * a) * R.transpose());
        },
        [&](std::size_t n, Mat3& G) {
            if (cM != 0.0) G.diagonal().array() += cM * mass_[n];
        },
        known, coupling);
}

bool CorotationalSolver::iterative() const {
    return options_.linearSolver == LinearSolverKind::ConjugateGradient ||
           options_.linearSolver == LinearSolverKind::CholmodCG ||
           options_.linearSolver == LinearSolverKind::MultigridCG;
}

void CorotationalSolver::factorise(const Eigen::SparseMatrix<double>& A, StepReport& report) {
    if (!factor_) factor_ = std::make_unique<Factor>();
    Factor& f = *factor_;
    const bool ldlt = options_.linearSolver == LinearSolverKind::SimplicialLDLT;
    f.valid = false;
    if (!f.analysed) {  // ordering + elimination tree, kept while the pattern is
        if (ldlt) {
            f.ldlt.analyzePattern(A);
        } else {
            useSerialBlas();
            // METIS nested dissection: less fill on the body lattices than CHOLMOD's default
            // choice (AMD first).
            auto& cc = f.cholmod.cholmod();
            cc.nmethods = 1;
            cc.method[0].ordering = CHOLMOD_METIS;
            f.cholmod.analyzePattern(A);
            if (f.cholmod.info() != Eigen::Success) {  // a CHOLMOD built without METIS
                cc.nmethods = 0;
                f.cholmod.analyzePattern(A);
            }
        }
        if ((ldlt ? f.ldlt.info() : f.cholmod.info()) != Eigen::Success)
            throw SolverError(Subject::none(), "sparse Cholesky analysis failed");
        f.analysed = true;
    }
    if (ldlt) {
        f.ldlt.factorize(A);
        if (f.ldlt.info() != Eigen::Success)
            throw SolverError(
                Subject::none(),
                "LDLT factorisation failed (is the lattice held against rigid motion?)");
        // A is symmetric positive definite once the rigid modes are held: a pivot that is not
        // clearly positive means a singular system (too few fixed components).
        const Eigen::VectorXd& d = f.ldlt.vectorD();
        const double dmax = d.cwiseAbs().maxCoeff();
        if (!(d.minCoeff() > 1e-12 * dmax))
            throw SolverError(
                Subject::none(),
                "singular stiffness system (is the lattice held against rigid motion?)");
    } else {
        f.cholmod.factorize(A);  // fails unless A is positive definite
        if (f.cholmod.info() != Eigen::Success)
            throw SolverError(Subject::none(),
                              "CHOLMOD factorisation failed: the stiffness is not positive "
                              "definite (is the lattice held against rigid motion?)");
    }
    f.valid = true;
    ++report.factorisations;
}

Eigen::VectorXd CorotationalSolver::solve(const Eigen::SparseMatrix<double>& A,
                                          const Eigen::VectorXd& b, bool refactor, double tolerance,
                                          StepReport& report, const Eigen::VectorXd* guess) {
    // An iterative solver starts from the guess (a direct one has no use for it).
    Eigen::VectorXd x = guess && guess->size() == b.size() ? *guess : Eigen::VectorXd();
    const double bn = b.norm();
    if (bn == 0.0) return Eigen::VectorXd::Zero(b.size());
    // A is the factorised matrix only when it is factorised here (under the chord method the
    // caller does not assemble the tangent it will not factorise).
    bool factorised = false;
    switch (options_.linearSolver) {
        case LinearSolverKind::SimplicialLDLT:
        case LinearSolverKind::Cholmod: {
            if (refactor || !holdsFactor()) {
                factorise(A, report);
                factorised = true;
            }
            const Factor& f = *factor_;
            const bool ldlt = options_.linearSolver == LinearSolverKind::SimplicialLDLT;
            x = ldlt ? Eigen::VectorXd(f.ldlt.solve(b)) : Eigen::VectorXd(f.cholmod.solve(b));
            if ((ldlt ? f.ldlt.info() : f.cholmod.info()) != Eigen::Success)
                throw SolverError(Subject::none(), "sparse Cholesky solve failed");
            break;
        }
        case LinearSolverKind::CholmodCG: {
            if (!holdsFactor()) factorise(A, report);
            const auto& cholmod = factor_->cholmod;
            const Preconditioner byFactor = [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) {
                z = cholmod.solve(r);
                if (cholmod.info() != Eigen::Success)
                    throw SolverError(Subject::none(), "sparse Cholesky solve failed");
            };
            CgReport cg = conjugateGradient(A, b, byFactor, tolerance, options_.refreshIterations,
                                            x, "lattice stiffness system");
            report.linearIterations += cg.iterations;
            if (!cg.converged) {  // the held factor is too far from this tangent: refresh it
                factorise(A, report);
                cg = conjugateGradient(A, b, byFactor, tolerance, options_.linearMaxIterations, x,
                                       "lattice stiffness system");
                report.linearIterations += cg.iterations;
                if (!cg.converged)
                    throw SolverError(Subject::none(),
                                      "conjugate gradients on a fresh factor did not "
                                      "converge (residual " +
                                          formatNumber(cg.relativeResidual) + ")");
            }
            report.linearResidual = std::max(report.linearResidual, cg.relativeResidual);
            break;
        }
        case LinearSolverKind::MultigridCG: {
            if (!factor_) factor_ = std::make_unique<Factor>();
            Factor& f = *factor_;
            if (!f.multigrid)
                f.multigrid = std::make_unique<LatticeMultigrid>(
                    lattice_, pattern_->dofs().indices(), pattern_->size(), options_.multigrid);
            // The coarse levels are rebuilt only when CG needs more iterations than it did on
            // a fresh hierarchy (MultigridOptions::refreshExtraIterations); the finest
            // smoother follows every tangent.
            const bool refreshCoarse =
                !f.valid ||
                f.lastIterations > f.freshIterations + options_.multigrid.refreshExtraIterations;
            if (f.multigridAt != assemblies_ || refreshCoarse) {
                f.multigrid->setOperator(A, refreshCoarse);
                f.multigridAt = assemblies_;
                f.valid = true;
            }
            const LatticeMultigrid& mg = *f.multigrid;
            const CgReport cg = conjugateGradient(
                A, b, [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) { mg.apply(r, z); },
                tolerance, options_.linearMaxIterations, x, "lattice stiffness system");
            report.linearIterations += cg.iterations;
            f.lastIterations = cg.iterations;
            if (refreshCoarse) f.freshIterations = cg.iterations;
            if (!cg.converged)
                throw SolverError(Subject::none(),
                                  "multigrid conjugate gradients did not converge in " +
                                      std::to_string(cg.iterations) + " iterations (residual " +
                                      formatNumber(cg.relativeResidual) + ")");
            report.linearResidual = std::max(report.linearResidual, cg.relativeResidual);
            break;
        }
        case LinearSolverKind::ConjugateGradient: {
            Eigen::ConjugateGradient<Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper> cg;
            cg.setMaxIterations(options_.linearMaxIterations);
            cg.setTolerance(tolerance);
            cg.compute(A);
            if (cg.info() != Eigen::Success)
                throw SolverError(Subject::none(), "conjugate gradients setup failed");
            x = cg.solve(b);
            report.linearIterations += int(cg.iterations());
            if (cg.info() != Eigen::Success)
                throw SolverError(Subject::none(), "conjugate gradients did not converge in " +
                                                       std::to_string(cg.iterations()) +
                                                       " iterations (residual " +
                                                       formatNumber(cg.error()) + ")");
            factorised = true;
            break;
        }
    }
    if (!x.allFinite())
        throw SolverError(Subject::none(), "linear solve produced non-finite values");
    if (factorised)
        report.linearResidual = std::max(report.linearResidual, (A * x - b).norm() / bn);
    return x;
}

namespace {
/// Internal forces gathered per node from the element forces (or R K R^T v when @a kv).
void gatherNodes(const NodeAdjacency& adj, const std::vector<double>& elementValues,
                 std::vector<openvdb::Vec3d>& out) {
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, out.size(), 512),
        [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t n = r.begin(); n != r.end(); ++n) {
                openvdb::Vec3d s(0.0);
                for (std::int32_t i = adj.incidenceBegin(n); i < adj.incidenceEnd(n); ++i) {
                    const double* f =
                        &elementValues[24 * adj.element(i) + 3 * std::size_t(adj.local(i))];
                    s += openvdb::Vec3d(f[0], f[1], f[2]);
                }
                out[n] = s;
            }
        });
}
}  // namespace

std::vector<openvdb::Vec3d> CorotationalSolver::linearResponse(
    const std::vector<openvdb::Vec3d>& forces) {
    requireNodeVectors("linearResponse: forces", forces, x_.size());
    if (!pattern_) {
        pattern_ = makePattern(lattice_.fixedMasks());
        factor_.reset();
    }
    SparsePattern& p = *pattern_;
    Workspace w;
    if (!takeEvaluation(w)) evaluate(x_, nullptr, w);  // throws on an inverted element
    const bool refactor = options_.chordContraction == 0.0;
    if (refactor || iterative() || !holdsFactor()) {
        assemble(p, w, 0.0, 1.0, nullptr, nullptr);
        tangentFresh_ = true;  // the next step's first iteration is at these positions
    }
    keepEvaluation(std::move(w));
    Eigen::VectorXd b;
    p.dofs().gather(forces, b);
    StepReport report;
    // The response to a load much like the last one starts from the last response.
    if (!factor_) factor_ = std::make_unique<Factor>();
    const Eigen::VectorXd u =
        solve(p.matrix(), b, refactor, options_.linearTolerance, report, &factor_->lastResponse);
    factor_->lastResponse = u;
    std::vector<openvdb::Vec3d> out(x_.size(), openvdb::Vec3d(0.0));
    p.dofs().scatter(u, out);
    return out;
}

std::vector<openvdb::Vec3d> CorotationalSolver::internalForces() const {
    Workspace w;
    evaluate(x_, nullptr, w);
    std::vector<openvdb::Vec3d> f(x_.size());
    gatherNodes(adjacency_, w.f, f);
    return f;
}

Eigen::SparseMatrix<double> CorotationalSolver::stiffnessMatrix() const {
    Workspace w;
    evaluate(x_, nullptr, w);
    // Every dof free: the same assembly on a pattern with no fixed component.
    const auto p = makePattern(std::vector<std::uint8_t>(x_.size(), 0));
    assemble(*p, w, 0.0, 1.0, nullptr, nullptr);
    return p->matrix();
}

StepReport CorotationalSolver::step(const std::vector<openvdb::Vec3d>& externalForces,
                                    openvdb::util::NullInterrupter* interrupter) {
    if (!externalForces.empty())
        requireNodeVectors("step: external forces", externalForces, x_.size());
    const auto x0 = x_, v0 = v_;
    try {
        return stepImpl(externalForces.empty()
                            ? std::vector<openvdb::Vec3d>(x_.size(), openvdb::Vec3d(0.0))
                            : externalForces,
                        interrupter);
    } catch (...) {
        x_ = x0;
        v_ = v0;
        throw;
    }
}

namespace {
constexpr int kMaxHalvings = 8;  ///< line-search halvings per Newton iteration
}  // namespace

StepReport CorotationalSolver::stepImpl(const std::vector<openvdb::Vec3d>& fext,
                                        openvdb::util::NullInterrupter* interrupter) {
    const auto start = std::chrono::steady_clock::now();
    if (!pattern_) {
        pattern_ = makePattern(lattice_.fixedMasks());
        factor_.reset();
        tangentFresh_ = false;
    }
    const bool tangentWasFresh = tangentFresh_;
    tangentFresh_ = false;
    SparsePattern& p = *pattern_;
    const DofMap& dofs = p.dofs();
    const std::size_t nn = x_.size();
    const double dt = options_.timeStep;
    StepReport report;
    Workspace w;
    std::vector<openvdb::Vec3d> fint(nn), kv(nn);
    std::vector<double> known(3 * nn, 0.0);
    Eigen::VectorXd r(p.size()), coupling;
    const auto xStart = x_;

    // Free-dof residual f_ext + f_int (+ extra) into r; returns its norm.
    const auto residual = [&](const std::vector<openvdb::Vec3d>* extra, double extraScale) {
        gatherNodes(adjacency_, w.f, fint);
        if (extra) gatherNodes(adjacency_, w.kv, kv);
        for (std::size_t n = 0; n < nn; ++n)
            for (int k = 0; k < 3; ++k) {
                const std::int32_t c = dofs.index(n, k);
                if (c < 0) continue;
                double val = fext[n][k] + fint[n][k];
                if (extra) val += extraScale * kv[n][k];
                r[c] = val;
            }
        return r.norm();
    };
    if (options_.method == Integration::QuasiStatic) {
        double fRef = dofs.freeNorm(fext), rnPrev = 0.0;
        // w holds the state at x_ when `fresh`: from linearResponse() or the last step at the
        // same positions, or from the line search's accepted trial.
        bool fresh = takeEvaluation(w);
        // p's matrix already holds the tangent at x_ when linearResponse() assembled it there.
        bool tangentHeld = fresh && tangentWasFresh;
        for (;;) {
            checkInterrupt(interrupter);
            if (!fresh) evaluate(x_, nullptr, w);
            fresh = false;
            const double rn = residual(nullptr, 0.0);
            bool moving = false;
            for (std::size_t n = 0; n < nn; ++n)
                for (int k = 0; k < 3; ++k) {
                    const bool held = dofs.index(n, k) < 0;
                    known[3 * n + std::size_t(k)] = held ? target_[n][k] - x_[n][k] : 0.0;
                    moving |= held && known[3 * n + std::size_t(k)] != 0.0;
                }
            fRef = std::max(fRef, rn);
            report.residualNorm = rn;
            report.minJacobian = w.minDet;
            if (!moving && newtonConverged(rn, fRef, options_.tolerance)) break;
            if (report.iterations == options_.maxIterations) {
                report.converged = false;
                break;
            }
            // Chord method: refactorise only when the last iteration contracted too little. The
            // tangent is assembled only for a factorisation (or CG), or for the coupling of
            // prescribed motion.
            const bool refactor =
                options_.chordContraction == 0.0 ||
                (report.iterations > 0 && rn > options_.chordContraction * rnPrev);
            rnPrev = rn;
            if (!moving && tangentHeld)
                coupling.setZero(p.size());
            else if (refactor || moving || iterative() || !holdsFactor())
                assemble(p, w, 0.0, 1.0, &known, &coupling);
            else
                coupling.setZero(p.size());
            tangentHeld = false;
            const Eigen::VectorXd b = r - coupling;
            fRef = std::max(fRef, b.norm());
            // Inexact Newton: a correction solved only as far as the Newton stop needs;
            // ConjugateGradient keeps its own fixed tolerance.
            const double forcing =
                options_.linearSolver == LinearSolverKind::CholmodCG ||
                        options_.linearSolver == LinearSolverKind::MultigridCG
                    ? inexactNewtonForcing(options_.tolerance, fRef, rn, options_.linearTolerance)
                    : options_.linearTolerance;
            const Eigen::VectorXd dx = solve(p.matrix(), b, refactor, forcing, report);
            // Backtracking line search on |r| (Nocedal & Wright, "Numerical Optimization",
            // sec. 3.1): the step is halved while it inverts an element or increases the
            // residual, which the neglected derivative of R can make a full step do at large
            // rotations. Not with prescribed motion, whose first step may raise |r|.
            const std::vector<openvdb::Vec3d> xOld = x_;
            if (!options_.lineSearch || moving) {
                dofs.advance(xOld, 1.0, dx, target_, x_);
            } else {
                // The last halving's step is taken even if it raises |r|; if it inverts an
                // element, that element's TopologyError is the step's.
                std::exception_ptr inverted;
                const LineSearchResult search = backtrack(
                    [&](double alpha) -> std::optional<double> {
                        dofs.advance(xOld, alpha, dx, target_, x_);
                        try {
                            evaluate(x_, nullptr, w);
                        } catch (const TopologyError&) {
                            inverted = std::current_exception();
                            return std::nullopt;
                        }
                        return residual(nullptr, 0.0);
                    },
                    rn, LineSearchOptions{kMaxHalvings, true});
                report.lineSearchHalvings += search.halvings;
                if (!search.admissible) std::rethrow_exception(inverted);
                fresh = true;  // evaluated at the accepted x_
            }
            ++report.iterations;
        }
        if (!std::isfinite(report.residualNorm))
            throw SolverError(Subject::none(), "non-finite residual");
        std::fill(v_.begin(), v_.end(), openvdb::Vec3d(0.0));
        keepEvaluation(std::move(w));  // both exits of the loop evaluated w at x_
    } else {
        // Linearised backward Euler (Baraff & Witkin 1998, eq. 6) with Rayleigh damping
        // C = alpha M + beta K: (M + dt C + dt^2 K) dv = dt (f_ext + f_int - C v - dt K v).
        const double alpha = options_.damping, beta = options_.stiffnessDamping;
        checkInterrupt(interrupter);
        evaluate(x_, &v_, w);
        residual(&v_, -(beta + dt));
        for (std::size_t n = 0; n < nn; ++n)
            for (int k = 0; k < 3; ++k) {
                const std::int32_t c = dofs.index(n, k);
                if (c >= 0)
                    r[c] = dt * (r[c] - alpha * mass_[n] * v_[n][k]);
                else
                    known[3 * n + std::size_t(k)] = (target_[n][k] - x_[n][k]) / dt - v_[n][k];
            }
        assemble(p, w, 1.0 + dt * alpha, dt * beta + dt * dt, &known, &coupling);
        const Eigen::VectorXd dv =
            solve(p.matrix(), r - coupling, true, options_.linearTolerance, report);
        report.iterations = 1;
        for (std::size_t n = 0; n < nn; ++n)
            for (int k = 0; k < 3; ++k) {
                const std::int32_t c = dofs.index(n, k);
                v_[n][k] += c >= 0 ? dv[c] : known[3 * n + std::size_t(k)];
                x_[n][k] = c >= 0 ? x_[n][k] + dt * v_[n][k] : target_[n][k];
            }
        checkInterrupt(interrupter);
        evaluate(x_, nullptr, w);  // the new state: inverted elements, residual
        report.residualNorm = residual(nullptr, 0.0);
        report.minJacobian = w.minDet;
    }
    report.maxDisplacement = maxNorm(x_, &lattice_.restPositions());
    report.maxStep = maxNorm(x_, &xStart);
    report.maxVelocity = maxNorm(v_, nullptr);
    report.seconds = secondsSince(start);
    return report;
}

std::vector<openvdb::Vec3d> solveQuasiStatic(const HexLattice& lattice,
                                             const std::vector<openvdb::Vec3d>& externalForces,
                                             const CorotationalOptions& options,
                                             StepReport* report) {
    CorotationalOptions o = options;
    o.method = Integration::QuasiStatic;
    CorotationalSolver solver(lattice, o);
    const StepReport r = solver.step(externalForces);
    if (report) *report = r;
    if (!r.converged)
        throw SolverError(Subject::none(), "quasi-static Newton iterations did not converge in " +
                                               std::to_string(r.iterations) +
                                               " iterations (residual " +
                                               formatNumber(r.residualNorm) + " mN)");
    return solver.positions();
}

}  // namespace femo::sim
