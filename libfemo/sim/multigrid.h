/// @file multigrid.h
/// @brief Geometric multigrid on a sparse hexahedral lattice, as the preconditioner of conjugate
/// gradients for the corotational FEM (CorotationalSolver's MultigridCG).
///
/// Levels: the lattice's nodes are level 0; level l + 1 has a node at every coordinate floor(c/2)
/// and ceil(c/2) (per axis) of a level-l node c, as the VDB tree's next level halves its
/// coordinates. The prolongation P_l is trilinear interpolation (weight 1 where a fine coordinate
/// is even, 1/2 to each neighbour where it is odd, per axis), component by component, which
/// reproduces the rigid motions and every affine field exactly. Coarse operators are Galerkin
/// products A_{l+1} = P_l^T A_l P_l (Trottenberg, Oosterlee & Schüller, "Multigrid", 2001, sec.
/// 2.3.2 and 7.7), so no coarse discretisation is needed and constraints carry down as the rows
/// P_l drops (a fixed fine dof is not in P_l's rows). Smoother: Chebyshev polynomials in the
/// block-Jacobi-preconditioned operator (Adams, Brezina, Hu & Tuminaro, "Parallel multigrid
/// smoothing: polynomial versus Gauss-Seidel", J. Comput. Phys. 188, 2003), on the interval
/// [lambda_max / smoothingRange, 1.1 lambda_max] with lambda_max from a few power iterations.
/// Coarsest level: a sparse Cholesky factorisation. The V-cycle uses the same smoother before
/// and after the coarse correction, so it is a symmetric positive definite preconditioner.
/// Cost: every level is a constant fraction of the one above, so a cycle is linear in the nodes.
#pragma once

#include <openvdb/openvdb.h>

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <cstdint>
#include <memory>
#include <vector>

#include "libfemo/sim/hex_lattice.h"

namespace femo::sim {

/// Options of LatticeMultigrid (defaults for corotational soft tissue, nu = 0.45).
struct MultigridOptions {
    int maxLevels = 8;         ///< levels including the finest (>= 2)
    long coarsestDofs = 3000;  ///< stop coarsening once a level has at most this many dofs
    /// Smoothing steps (polynomial degree) before and after the coarse correction: 2 costs the
    /// fewest matrix products per digit on the body lattices (the 30 WG insertion at 10 mm: degree
    /// 3 needs 8 CG iterations at 7 products, degree 2 11 at 5, degree 1 20 at 3, for 1e-6).
    int chebyshevDegree = 2;
    double smoothingRange = 20.0;  ///< lambda_max / lambda_min of the smoothed interval
    int powerIterations = 12;      ///< estimate of lambda_max(D^-1 A) on a new level (3 after)
    /// CorotationalSolver: rebuild the coarse levels when CG needs more than this many
    /// iterations over its count on a freshly built hierarchy.
    int refreshExtraIterations = 2;
};

/// @brief The multigrid hierarchy of a lattice and a free-dof numbering, and its V-cycle.
class LatticeMultigrid {
  public:
    /// @param freeIndex per dof (3 n + axis) of @a lattice: its unknown, or -1 when held
    /// @param freeCount number of unknowns
    /// @throw femo::InvalidInput for a size mismatch or options out of range
    LatticeMultigrid(const HexLattice& lattice, const std::vector<std::int32_t>& freeIndex,
                     Eigen::Index freeCount, const MultigridOptions& options = {});
    ~LatticeMultigrid();
    LatticeMultigrid(const LatticeMultigrid&) = delete;
    LatticeMultigrid& operator=(const LatticeMultigrid&) = delete;

    /// @brief Take a new finest operator (symmetric, stored whole, column-major): the Galerkin
    /// coarse operators, the smoothers' blocks and bounds, and the coarsest factorisation.
    /// @throw femo::SolverError when a level is not positive definite
    /// @param coarse false: keep the coarse operators and the coarsest factor of the previous
    /// call (a stale coarse space is still a good one while the fine operator changes slowly:
    /// only the finest level's smoother follows @a A)
    void setOperator(const Eigen::SparseMatrix<double>& A, bool coarse = true);

    /// @brief One V-cycle from zero, z ~ A^-1 r (needs setOperator()). The cycle works in the
    /// levels' own scratch vectors: one call at a time per hierarchy (each call is parallel).
    /// @throw femo::SolverError before setOperator()
    void apply(const Eigen::VectorXd& r, Eigen::VectorXd& z) const;

    /// Levels, finest first.
    int levels() const;
    /// Unknowns of level @a l.
    Eigen::Index dofs(int l) const;

  private:
    struct Level;
    std::vector<std::unique_ptr<Level>> levels_;
    MultigridOptions options_;
    void cycle(std::size_t l, const Eigen::VectorXd& b, Eigen::VectorXd& x) const;
};

}  // namespace femo::sim
