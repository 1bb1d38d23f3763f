/// @file corotational_hex.h
/// @brief Corotational linear-elastic hexahedral FEM on a HexLattice (as SOFA's
/// HexahedronFEMForceField with method="polar" over a SparseGridTopology), with an implicit
/// time step (linearised backward Euler) or quasi-static Newton iterations.
///
/// Elements: 8-node trilinear hexahedra, 2x2x2 Gauss integration, isotropic linear elasticity
/// (Hughes, "The Finite Element Method", sections 3.5 and 2.7: K = sum_g B^T D B det J w_g).
/// Corotational formulation (Müller & Gross 2004, "Interactive virtual materials"; Nesme, Payan &
/// Faure 2005, "Efficient, physically plausible finite elements"): per element the rotation R is
/// the polar factor of the deformation gradient F at the element centre (Eigen SVD,
/// F = U S V^T, R = U V^T with det R = +1), the elastic force is f = -R K (R^T x - x0) and the
/// tangent stiffness is R K R^T (the derivative of R is neglected, as in both papers).
///
/// Units: lengths mm, time s, mass kg, hence forces in mN (kg mm / s^2) and stresses in kPa
/// (mN / mm^2 = 1e-3 N/mm^2): Young's modulus is given in kPa, external forces in mN, mass
/// density in kg/m^3 (converted internally to kg/mm^3), velocities in mm/s.
///
/// Constraints are applied by elimination: a fixed displacement component is removed from the
/// linear systems and its known increment moves to the right-hand side (no penalty parameter).
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <Eigen/Core>
#include <Eigen/Sparse>
#include <array>
#include <memory>
#include <vector>

#include "libfemo/sim/fem_assembly.h"
#include "libfemo/sim/hex_lattice.h"
#include "libfemo/sim/multigrid.h"

namespace femo::sim {

/// Linear element stiffness matrix of an 8-node hexahedron, 24 x 24, dofs (node, axis) node-major.
using HexStiffness = Eigen::Matrix<double, 24, 24>;

/// @brief Stiffness matrix of a trilinear hexahedron with rest corners @a corners (standard order,
/// mm), Young's modulus @a youngKPa and Poisson ratio @a poisson, by 2x2x2 Gauss integration
/// (Hughes 3.5). Units: mN/mm.
/// @throw femo::InvalidInput for E <= 0, nu outside (-1, 0.5), or a corner set whose Jacobian
/// is not positive at a Gauss point
HexStiffness hexStiffness(const std::array<openvdb::Vec3d, 8>& corners, double youngKPa,
                          double poisson);

/// Time integration of CorotationalSolver::step().
enum class Integration {
    QuasiStatic,   ///< Newton iterations on K dx = f_ext + f_int (inertia and damping ignored)
    BackwardEuler  ///< one linearised backward-Euler step (Baraff & Witkin 1998)
};

/// Linear solver of every step's system. Eigen's simplicial LDL^T is exact and the default for
/// small lattices, but its column-by-column factorisation is slow on 3-D lattices: 36000 cells
/// (118k dofs) did not factorise in 27 minutes here. CHOLMOD's supernodal Cholesky (dense BLAS-3
/// blocks, METIS/AMD orderings) factorises body-scale lattices in seconds; CG needs no
/// factorisation but many iterations on stiff, nearly incompressible lattices.
enum class LinearSolverKind {
    SimplicialLDLT,     ///< Eigen's sparse LDL^T (symbolic analysis cached)
    Cholmod,            ///< CHOLMOD supernodal LL^T through Eigen::CholmodSupernodalLLT
    ConjugateGradient,  ///< Eigen's CG with a Jacobi preconditioner
    /// Conjugate gradients (krylov.h) on the current tangent, preconditioned by a CHOLMOD
    /// factorisation of an earlier one: the factor is refreshed only when CG stalls (more than
    /// refreshIterations iterations), so a whole insertion factorises about once.
    CholmodCG,
    /// Conjugate gradients preconditioned by a geometric multigrid V-cycle on the lattice's
    /// levels (multigrid.h): no factorisation of the fine system, a cost linear in the nodes.
    MultigridCG
};

/// Options of the corotational solver (units in the file comment).
struct CorotationalOptions {
    double youngKPa = 10.0;         ///< Young's modulus E, kPa (soft tissue: 1-100 kPa)
    double poisson = 0.45;          ///< Poisson ratio nu, in (-1, 0.5)
    double massDensity = 1000.0;    ///< uniform density, kg/m^3, lumped equally on element nodes
    double timeStep = 0.01;         ///< dt, s (BackwardEuler; prescribed motion under both)
    double damping = 1.0;           ///< Rayleigh mass damping alpha, 1/s (C = alpha M + beta K)
    double stiffnessDamping = 0.0;  ///< Rayleigh stiffness damping beta, s
    Integration method = Integration::QuasiStatic;
    LinearSolverKind linearSolver = LinearSolverKind::SimplicialLDLT;
    int maxIterations = 20;          ///< Newton iterations per QuasiStatic step
    double tolerance = 1e-8;         ///< Newton stop: |r| <= tolerance * reference force (see step)
    int linearMaxIterations = 2000;  ///< CG iterations per solve
    /// CG relative residual |A x - b| / |b|. ConjugateGradient solves every system to it;
    /// CholmodCG solves linearResponse() to it and each Newton correction only as far as the
    /// Newton stop needs (inexact Newton, Eisenstat & Walker 1996), never looser than 0.1.
    double linearTolerance = 1e-10;
    /// CholmodCG: CG iterations on a held factor before it is refreshed at the current tangent.
    int refreshIterations = 8;
    /// MultigridCG: the hierarchy's options.
    MultigridOptions multigrid;
    double minJacobian = 0.01;  ///< det F at or below this at a Gauss point = inverted element
    bool corotational = true;   ///< false: plain small-strain linear elements (R = I), to compare
    /// QuasiStatic with a factorising solver: keep the factorisation of an earlier tangent (from
    /// this step or an earlier one) while each Newton iteration still divides the residual by at
    /// least 1 / chordContraction, refactorising otherwise: the chord method (Kelley, "Iterative
    /// Methods for Linear and Nonlinear Equations", SIAM 1995, sec. 5.4). The residual is always
    /// the exact corotational one, so the solution is the same; only the convergence rate
    /// changes. 0 = refactorise every iteration (full Newton). In [0, 1).
    double chordContraction = 0.0;
    /// QuasiStatic: halve a Newton step (up to 8 times) while it inverts an element or raises
    /// the residual norm (backtracking line search).
    bool lineSearch = true;
};

/// What one step did.
struct StepReport {
    int iterations = 0;            ///< Newton iterations (1 for BackwardEuler)
    bool converged = true;         ///< QuasiStatic: the residual met the tolerance
    double residualNorm = 0.0;     ///< |f_ext + f_int| over free dofs at the new state, mN
                                   ///< (QuasiStatic: the Newton residual; BackwardEuler: the
                                   ///< out-of-balance force the inertia carries)
    double linearResidual = 0.0;   ///< largest |A x - b| / |b| of the step's solves with a
                                   ///< fresh factorisation (CG: every solve)
    int linearIterations = 0;      ///< CG iterations, summed (0 for LDLT)
    int factorisations = 0;        ///< numeric factorisations done (direct solvers)
    int lineSearchHalvings = 0;    ///< Newton steps halved by the line search, summed
    double maxDisplacement = 0.0;  ///< largest |x - x_rest| over nodes, mm
    double maxStep = 0.0;          ///< largest node motion during the step, mm
    double maxVelocity = 0.0;      ///< largest |v|, mm/s (0 after a QuasiStatic step)
    double minJacobian = 0.0;      ///< smallest det F over all Gauss points at the new state
    double seconds = 0.0;          ///< wall time of the step
};

/// @brief Corotational hexahedral FEM on a HexLattice. Holds the state (positions,
/// velocities), the per-element stiffness scales, the constraints and the cached symbolic
/// factorisation of the system's sparsity pattern.
///
/// Fixed nodes come from the lattice's fixed masks (prescribe() adds to them here); fixed
/// components stay at their target position, which is the position they had when fixed, or
/// the one given to prescribe().
class CorotationalSolver {
  public:
    /// @throw femo::InvalidInput for an empty lattice or out-of-range options
    explicit CorotationalSolver(HexLattice lattice, const CorotationalOptions& options = {});
    ~CorotationalSolver();
    CorotationalSolver(CorotationalSolver&&) noexcept;
    CorotationalSolver& operator=(CorotationalSolver&&) noexcept;

    const HexLattice& lattice() const { return lattice_; }
    const CorotationalOptions& options() const { return options_; }
    std::size_t nodeCount() const { return lattice_.nodeCount(); }

    /// Current node positions, mm.
    const std::vector<openvdb::Vec3d>& positions() const { return x_; }
    /// Current node velocities, mm/s.
    const std::vector<openvdb::Vec3d>& velocities() const { return v_; }
    /// Lumped node masses, kg.
    const std::vector<double>& nodeMasses() const { return mass_; }
    /// @brief Replace the state (e.g. a rigidly moved lattice); fixed targets are unchanged.
    /// @throw femo::InvalidInput on a size mismatch or a non-finite value
    void setPositions(const std::vector<openvdb::Vec3d>& positions);

    /// @brief Young's modulus scale of every element (1 = options.youngKPa; a "stiff region"
    /// takes a large scale).
    /// @throw femo::InvalidInput on a size mismatch or a scale that is not positive
    void setStiffnessScales(std::vector<double> scales);

    /// @brief Dirichlet motion: the components @a mask (FixedAxes) of node @a n become fixed and
    /// move to those of @a position during the next step (and stay there).
    /// @throw femo::InvalidInput for a node out of range or a non-finite position
    void prescribe(std::size_t n, const openvdb::Vec3d& position, std::uint8_t mask = kFixAll);

    /// @brief One step under @a externalForces (one per node, mN; empty = none).
    /// QuasiStatic: Newton iterations on K_t dx = f_ext + f_int over the free dofs until
    /// |f_ext + f_int| <= tolerance * F_ref, where F_ref is the largest of |f_ext| and the
    /// residuals and right-hand sides met in this step (converged = false after maxIterations).
    /// BackwardEuler: (M (1 + dt alpha) + (dt beta + dt^2) K) dv
    ///   = dt (f_ext + f_int - alpha M v - (beta + dt) K v), then v += dv, x += dt v.
    /// QuasiStatic leaves the velocities at zero. On any exception the state is left as it was
    /// before the step.
    /// @throw femo::TopologyError naming the element when det F <= minJacobian at a Gauss point
    /// (before or after the step: the element is inverted or crushed); femo::SolverError when
    /// a factorisation or solve fails (a singular system: nothing fixed under QuasiStatic) or
    /// produces non-finite values; femo::InvalidInput for a wrong force count; femo::Interrupted
    StepReport step(const std::vector<openvdb::Vec3d>& externalForces,
                    openvdb::util::NullInterrupter* interrupter = nullptr);

    /// @brief The linear response u of the current state to @a forces (mN per node): the solution
    /// of K_t u = forces over the free dofs, K_t the tangent at the current positions (fixed
    /// components 0), with the solver of the options (under the chord method the factorisation
    /// in use, possibly of an earlier tangent). The state is not changed.
    /// @throw as step()
    std::vector<openvdb::Vec3d> linearResponse(const std::vector<openvdb::Vec3d>& forces);

    /// @brief Elastic forces f_int at the current positions, one per node, mN.
    /// @throw femo::TopologyError for an inverted element
    std::vector<openvdb::Vec3d> internalForces() const;
    /// @brief Assembled tangent stiffness sum_e R K_e R^T at the current positions, all 3n dofs
    /// (node-major), constraints ignored, mN/mm.
    /// @throw femo::TopologyError for an inverted element
    Eigen::SparseMatrix<double> stiffnessMatrix() const;
    /// @brief Gravity as external forces: m_i @a g per node (mN for g in mm/s^2, e.g.
    /// (0, 0, -9810)).
    std::vector<openvdb::Vec3d> gravity(const openvdb::Vec3d& g) const;

  private:
    struct Workspace;
    struct Factor;
    /// @throw femo::InvalidInput when @a fixed holds every component
    std::unique_ptr<SparsePattern> makePattern(const std::vector<std::uint8_t>& fixed) const;
    void evaluate(const std::vector<openvdb::Vec3d>& x, const std::vector<openvdb::Vec3d>* v,
                  Workspace& w) const;
    /// Moves the kept evaluation into @a w if it was made at the current positions.
    bool takeEvaluation(Workspace& w);
    /// Keeps @a w, evaluated at the current positions, for the next step or response.
    void keepEvaluation(Workspace&& w);
    /// A direct solver's factorisation is held (reusable under the chord method).
    bool holdsFactor() const;
    /// cM M + cK K_t into @a p's values; with @a known (per dof, the fixed components' known
    /// increments) their coupling into @a coupling (see SparsePattern::assemble).
    void assemble(SparsePattern& p, const Workspace& w, double cM, double cK,
                  const std::vector<double>* known, Eigen::VectorXd* coupling) const;
    Eigen::VectorXd solve(const Eigen::SparseMatrix<double>& A, const Eigen::VectorXd& b,
                          bool refactor, double tolerance, StepReport& report,
                          const Eigen::VectorXd* guess = nullptr);
    /// Numeric factorisation of @a A into factor_ (CHOLMOD or LDLT), its analysis cached.
    void factorise(const Eigen::SparseMatrix<double>& A, StepReport& report);
    /// The solver works on the current tangent each iteration (CG or CG on a held factor).
    bool iterative() const;
    StepReport stepImpl(const std::vector<openvdb::Vec3d>& fext,
                        openvdb::util::NullInterrupter* interrupter);

    HexLattice lattice_;
    CorotationalOptions options_;
    HexStiffness k0_;  ///< stiffness of a cell at E = options.youngKPa
    std::array<std::array<openvdb::Vec3d, 8>, 9> grad_{};  ///< dN_a/dX at 8 Gauss points + centre
    std::vector<double> scale_, mass_;
    std::vector<openvdb::Vec3d> x_, v_, target_;
    NodeAdjacency adjacency_;
    std::unique_ptr<SparsePattern> pattern_;  ///< free-dof pattern, rebuilt on constraint change
    std::unique_ptr<Factor> factor_;        ///< the factorisation (LDLT or CHOLMOD) of the pattern
    mutable std::uint64_t assemblies_ = 0;  ///< tangents assembled (the multigrid follows them)
    bool tangentFresh_ = false;  ///< pattern_->A is the tangent at the kept evaluation's positions
    // The element state at evaluatedAt_ (linearResponse() and a step's last Newton iterate are
    // at the positions the next step starts from): evaluating costs an SVD per element.
    std::unique_ptr<Workspace> evaluated_;
    std::vector<openvdb::Vec3d> evaluatedAt_;
};

/// @brief One-call quasi-static solve: the equilibrium positions of @a lattice (its fixed masks
/// held at rest) under @a externalForces (mN per node).
/// @throw as CorotationalSolver::step; femo::SolverError if Newton does not converge
std::vector<openvdb::Vec3d> solveQuasiStatic(const HexLattice& lattice,
                                             const std::vector<openvdb::Vec3d>& externalForces,
                                             const CorotationalOptions& options = {},
                                             StepReport* report = nullptr);

}  // namespace femo::sim
