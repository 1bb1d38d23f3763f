#include "libfemo/sim/corotational_tet.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <Eigen/Dense>
#include <Eigen/SparseCore>
#include <algorithm>
#include <chrono>
#include <cmath>

#include "libfemo/core/error.h"
#include "libfemo/core/progress.h"
#include "libfemo/sim/fem_assembly.h"
#include "libfemo/sim/krylov.h"
#include "libfemo/sim/newton.h"
#include "libfemo/sim/polar_decomposition.h"
#include "libfemo/sim/sparse_cholesky.h"

namespace femo::sim {

using Eigen::Matrix3d;
using Eigen::Vector3d;
using openvdb::Vec3d;

namespace {

inline Vector3d toE(const Vec3d& v) {
    return {v[0], v[1], v[2]};
}

/// Per element: the shape-function gradients and the rest volume.
struct Element {
    std::array<Vector3d, 4> grad;
    double volume = 0.0;
};

/// The deformation gradient F = Ds Dm^-1 = sum_a x_a g_a^T of element @a t at @a x.
Matrix3d deformationGradient(const std::array<std::int32_t, 4>& t, const Element& el,
                             const std::vector<Vec3d>& x) {
    Matrix3d F = Matrix3d::Zero();
    for (int a = 0; a < 4; ++a) F += toE(x[std::size_t(t[a])]) * el.grad[a].transpose();
    return F;
}

/// The unrotated block K_ab of an element (Zienkiewicz & Taylor 6.2).
inline Matrix3d stiffnessBlock(const Element& el, int a, int b, double lambda, double mu) {
    const Vector3d &ga = el.grad[a], &gb = el.grad[b];
    return el.volume * (lambda * ga * gb.transpose() + mu * gb * ga.transpose() +
                        mu * ga.dot(gb) * Matrix3d::Identity());
}

/// Block-Jacobi preconditioned conjugate gradients (krylov.h) on the tangent; throws unless
/// |b - A x| <= tol |b| within maxIterations.
Eigen::VectorXd blockJacobiCg(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& b,
                              double tol, int maxIterations, int* iterations) {
    constexpr const char* kWhat = "fat settling system";
    const BlockJacobi jacobi(A, kWhat);
    Eigen::VectorXd x;
    const CgReport rep = conjugateGradient(
        A, b, [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) { jacobi.apply(r, z); }, tol,
        maxIterations, x, kWhat);
    *iterations = rep.iterations;
    if (!rep.converged)
        throw SolverError(Subject::object(kWhat), "conjugate gradients did not converge in " +
                                                      std::to_string(maxIterations) +
                                                      " iterations");
    return x;
}

}  // namespace

std::vector<Vec3d> settleUnderLoad(const TetMesh& mesh, const std::vector<std::uint8_t>& fixed,
                                   const Vec3d& g, const TetFemOptions& o, TetFemReport* report,
                                   openvdb::util::NullInterrupter* interrupter) {
    const auto t0 = std::chrono::steady_clock::now();
    if (!(o.youngKPa > 0.0)) throw InvalidInput(Subject::parameter("youngKPa"), "must be positive");
    if (!(o.poisson > -1.0 && o.poisson < 0.5))
        throw InvalidInput(Subject::parameter("poisson"), "must be in (-1, 0.5)");
    if (!(o.densityKgM3 > 0.0))
        throw InvalidInput(Subject::parameter("densityKgM3"), "must be positive");
    if (o.maxIterations < 1)
        throw InvalidInput(Subject::parameter("maxIterations"), "must be >= 1");
    const std::size_t nn = mesh.points.size(), ne = mesh.tets.size();
    if (fixed.size() != nn)
        throw InvalidInput(Subject::object("fixed"), std::to_string(fixed.size()) + " flags for " +
                                                         std::to_string(nn) + " nodes");
    if (ne == 0) throw InvalidInput(Subject::object("mesh"), "the tetrahedral mesh is empty");
    const double E = o.youngKPa, nu = o.poisson;
    const double lambda = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), mu = E / (2.0 * (1.0 + nu));

    // Elements at rest.
    std::vector<Element> el(ne);
    std::vector<std::uint8_t> badRest(ne, 0);
    tbb::parallel_for(std::size_t(0), ne, [&](std::size_t e) {
        const auto& t = mesh.tets[e];
        Matrix3d Dm;
        for (int k = 0; k < 3; ++k)
            Dm.col(k) = toE(mesh.points[std::size_t(t[k + 1])] - mesh.points[std::size_t(t[0])]);
        const double det = Dm.determinant();
        if (!(det > 0.0)) {
            badRest[e] = 1;
            return;
        }
        const Matrix3d G = Dm.inverse();  // rows: the gradients of N_1..N_3
        Vector3d sum = Vector3d::Zero();
        for (int a = 1; a < 4; ++a) {
            el[e].grad[a] = G.row(a - 1).transpose();
            sum += el[e].grad[a];
        }
        el[e].grad[0] = -sum;
        el[e].volume = det / 6.0;
    });
    for (std::size_t e = 0; e < ne; ++e)
        if (badRest[e])
            throw InvalidInput(Subject::object("mesh"),
                               "element " + std::to_string(e) + " is inverted at rest");

    // Free dofs in node order (a fixed node holds all three components); lumped masses; the
    // load; the tangent's pattern.
    const NodeAdjacency adj(mesh.tets, nn);
    std::vector<std::uint8_t> masks(nn);
    for (std::size_t i = 0; i < nn; ++i) masks[i] = fixed[i] ? std::uint8_t(7) : std::uint8_t(0);
    DofMap freeDofs(std::move(masks));
    if (freeDofs.freeCount() == 0)
        throw InvalidInput(Subject::object("fixed"), "every node is fixed: nothing can settle");
    SparsePattern pattern(adj, std::move(freeDofs));
    const DofMap& dofs = pattern.dofs();
    std::vector<Vec3d> load(nn);
    {
        std::vector<double> mass(nn, 0.0);
        const double rho = o.densityKgM3 * 1e-9;  // kg/mm^3
        for (std::size_t e = 0; e < ne; ++e)
            for (const auto v : mesh.tets[e]) mass[std::size_t(v)] += 0.25 * rho * el[e].volume;
        for (std::size_t i = 0; i < nn; ++i) load[i] = mass[i] * g;
    }
    Eigen::VectorXd fext;
    dofs.gather(load, fext);
    const double fextNorm = fext.norm();
    Eigen::SparseMatrix<double>& A = pattern.matrix();

    std::vector<Vec3d> x = mesh.points;
    std::vector<Matrix3d> R(ne, Matrix3d::Identity());
    const auto minJacobianAt = [&](const std::vector<Vec3d>& pos) {
        return tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, ne, 4096), 1e300,
            [&](const tbb::blocked_range<std::size_t>& r, double m) {
                for (std::size_t e = r.begin(); e != r.end(); ++e)
                    m = std::min(m, deformationGradient(mesh.tets[e], el[e], pos).determinant());
                return m;
            },
            [](double a, double b) { return std::min(a, b); });
    };
    // f_ext + f_int over the free dofs at x (and the rotations R of x).
    const auto residual = [&](const std::vector<Vec3d>& pos) {
        tbb::parallel_for(std::size_t(0), ne, [&](std::size_t e) {
            R[e] = polarRotation(deformationGradient(mesh.tets[e], el[e], pos));
        });
        Eigen::VectorXd r = fext;
        tbb::parallel_for(std::size_t(0), nn, [&](std::size_t i) {
            if (fixed[i]) return;
            Vector3d f = Vector3d::Zero();
            for (auto k = adj.incidenceBegin(i); k < adj.incidenceEnd(i); ++k) {
                const std::size_t e = adj.element(k);
                const int a = adj.local(k);
                const auto& t = mesh.tets[e];
                for (int b = 0; b < 4; ++b) {
                    const auto v = std::size_t(t[b]);
                    const Vector3d u = R[e].transpose() * toE(pos[v]) - toE(mesh.points[v]);
                    f -= R[e] * (stiffnessBlock(el[e], a, b, lambda, mu) * u);
                }
            }
            for (int a = 0; a < 3; ++a) r[dofs.index(i, a)] += f[a];
        });
        return r;
    };
    // The tangent sum_e R K R^T into A's values.
    const auto assemble = [&]() {
        pattern.assemble(
            adj,
            [&](std::size_t e, int b, int a, Matrix3d& G) {
                G += Matrix3d(R[e] * stiffnessBlock(el[e], b, a, lambda, mu) * R[e].transpose());
            },
            [](std::size_t, Matrix3d&) {}, nullptr, nullptr);
    };

    TetFemReport rep;
    rep.freeNodes = dofs.freeNodeCount();
    SparseCholesky chol;
    Eigen::VectorXd r = residual(x);
    double rNorm = r.norm();
    std::vector<Vec3d> trial(x);
    for (int it = 0; it < o.maxIterations; ++it) {
        checkInterrupt(interrupter);
        if (newtonConverged(rNorm, fextNorm, o.tolerance)) {
            rep.converged = true;
            break;
        }
        // Newton: the tangent at the current state, solved for the residual.
        assemble();
        Eigen::VectorXd dx;
        if (o.linearSolver == TetLinearSolver::Cholesky) {
            chol.factorize(A, "fat settling system");
            ++rep.factorisations;
            dx = chol.solve(r);
        } else {
            const double eta =
                inexactNewtonForcing(o.tolerance, fextNorm, rNorm, o.linearTolerance);
            int cg = 0;
            dx = blockJacobiCg(A, r, eta, o.linearMaxIterations, &cg);
            rep.linearIterations += cg;
        }
        ++rep.iterations;
        // Halve the step while it inverts an element (the hex solver's line search without its
        // test on the residual norm).
        LineSearchOptions search;
        search.requireDecrease = false;
        const LineSearchResult step = backtrack(
            [&](double alpha) -> std::optional<double> {
                dofs.advance(x, alpha, dx, x, trial);
                if (minJacobianAt(trial) > o.minJacobian) return 0.0;
                return std::nullopt;
            },
            0.0, search);
        rep.lineSearchHalvings += step.halvings;
        if (!step.admissible)
            throw TopologyError(Subject::object("fat settling"),
                                "every step inverts an element (the load is "
                                "too large for the layer's stiffness)");
        x.swap(trial);
        r = residual(x);
        rNorm = r.norm();
    }
    if (!rep.converged && newtonConverged(rNorm, fextNorm, o.tolerance)) rep.converged = true;
    rep.residualRatio = fextNorm > 0.0 ? rNorm / fextNorm : 0.0;
    double sum = 0.0, vRest = 0.0, vNow = 0.0;
    for (std::size_t i = 0; i < nn; ++i) {
        const double d = (x[i] - mesh.points[i]).length();
        rep.maxDisplacementMm = std::max(rep.maxDisplacementMm, d);
        if (!fixed[i]) sum += d;
    }
    rep.meanDisplacementMm = sum / double(rep.freeNodes);
    for (std::size_t e = 0; e < ne; ++e) {
        const auto& t = mesh.tets[e];
        vRest += el[e].volume;
        vNow += tetVolume(x[std::size_t(t[0])], x[std::size_t(t[1])], x[std::size_t(t[2])],
                          x[std::size_t(t[3])]);
    }
    rep.volumeChangePercent = 100.0 * (vNow - vRest) / vRest;
    rep.minJacobian = minJacobianAt(x);
    rep.seconds = secondsSince(t0);
    if (report) *report = rep;
    return x;
}

}  // namespace femo::sim
