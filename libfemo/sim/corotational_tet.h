/// @file corotational_tet.h
/// @brief Quasi-static corotational linear elasticity on linear tetrahedra (the fat layer's
/// settling under gravity).
///
/// Element: the 4-node constant-strain tetrahedron, K_ab = V (lambda g_a g_b^T + mu g_b g_a^T +
/// mu (g_a . g_b) I), g_a the gradient of the shape function of node a (Zienkiewicz & Taylor,
/// "The Finite Element Method", vol. 1, 5th ed., sec. 6.2; lambda, mu the Lame parameters of E
/// and nu). Corotational formulation (Müller & Gross, "Interactive virtual materials", GI 2004):
/// per element R is the polar factor of the deformation gradient F = Ds Dm^-1 (Eigen SVD,
/// det R = +1), the elastic force f = -R K (R^T x - X), the tangent R K R^T. Units as
/// corotational_hex.h: mm, kPa, kg/m^3 densities, forces in mN, gravity in mm/s^2.
///
/// The equilibrium K_t dx = f_ext + f_int over the free components is solved by Newton
/// iterations (the tangent reassembled each time) with a step-halving line search against
/// inversion. Each tangent system is solved by conjugate gradients preconditioned with the
/// inverse 3 x 3 node blocks (inexact Newton: Dembo, Eisenstat & Steihaug, SIAM J. Numer. Anal.
/// 19, 1982), or by a sparse Cholesky factorisation (sim::SparseCholesky). A layer held on one
/// side is well conditioned, so CG needs a few hundred iterations where the factorisation of a
/// body-sized layer (600k unknowns) takes a minute. Every solve is checked.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <cstdint>
#include <vector>

#include "libfemo/sim/tet_mesh.h"

namespace femo::sim {

/// The linear solver of each Newton iteration.
enum class TetLinearSolver {
    ConjugateGradient,  ///< block-Jacobi PCG, TBB-parallel, deterministic
    Cholesky            ///< sim::SparseCholesky (CHOLMOD above 20k unknowns)
};

/// Options of settleUnderLoad().
struct TetFemOptions {
    double youngKPa = 3.25;      ///< Young's modulus E, kPa (> 0)
    double poisson = 0.45;       ///< Poisson ratio nu, in (-1, 0.5)
    double densityKgM3 = 911.0;  ///< mass density, kg/m^3, lumped a quarter per node
    int maxIterations = 15;      ///< Newton iterations
    double tolerance = 1e-4;     ///< stop: |residual| <= tolerance x |f_ext| (free components)
    double minJacobian = 0.05;   ///< det F at or below this = an inverted element
    TetLinearSolver linearSolver = TetLinearSolver::ConjugateGradient;
    /// CG: |b - A x| <= eta |b|, eta = 0.5 tolerance |f_ext| / |residual| clamped to
    /// [linearTolerance, 0.1] (inexact Newton).
    double linearTolerance = 1e-6;
    int linearMaxIterations = 5000;  ///< CG iterations per Newton iteration
};

/// What settleUnderLoad() did.
struct TetFemReport {
    int iterations = 0;
    int factorisations = 0;
    int linearIterations = 0;  ///< CG iterations, summed
    int lineSearchHalvings = 0;
    bool converged = false;
    double residualRatio = 0.0;        ///< final |residual| / |f_ext|
    double maxDisplacementMm = 0.0;    ///< largest |x - X| over nodes
    double meanDisplacementMm = 0.0;   ///< over free nodes
    double minJacobian = 1.0;          ///< smallest det F at the solution
    double volumeChangePercent = 0.0;  ///< total volume, solution against rest
    std::size_t freeNodes = 0;
    double seconds = 0.0;
};

/// @brief The quasi-static equilibrium of @a mesh (rest positions mesh.points) under the body
/// acceleration @a gravityMmS2 (e.g. (0, 0, -9810) standing: LPS +z is superior), nodes with
/// @a fixed[i] != 0 held at rest.
/// @return the equilibrium positions, one per node
/// @throw femo::InvalidInput for options out of range, a size mismatch, an inverted rest
/// element or no free node; femo::SolverError from a factorisation or solve (nothing fixed:
/// singular); femo::TopologyError if a step cannot avoid inverting an element (as the hex
/// solver's inverted element); femo::Interrupted
std::vector<openvdb::Vec3d> settleUnderLoad(const TetMesh& mesh,
                                            const std::vector<std::uint8_t>& fixed,
                                            const openvdb::Vec3d& gravityMmS2,
                                            const TetFemOptions& options = {},
                                            TetFemReport* report = nullptr,
                                            openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::sim
