// femo::sim: the sparse hexahedral lattice and its FFD, the corotational hexahedral FEM.
// Every property is checked against an exact answer (analytic linear elasticity, rigid motions,
// affine maps, exact ball/box intersections), and the invariance test also shows that a plain
// linear element fails it.
#include <gtest/gtest.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <Eigen/Dense>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <tuple>

#include "libfemo/core/error.h"
#include "libfemo/sim/corotational_hex.h"
#include "libfemo/sim/ffd_pullback.h"
#include "libfemo/sim/hex_lattice.h"
#include "libfemo/sim/krylov.h"
#include "libfemo/sim/multigrid.h"
#include "tests/test_support.h"

using namespace femo;
using namespace femo::sim;
using openvdb::Vec3d;

namespace {
/// A full block of nx x ny x nz cells of edge h from @a origin.
HexLattice block(int nx, int ny, int nz, double h, const Vec3d& origin = Vec3d(0.0)) {
    const openvdb::BBoxd region(origin, origin + h * Vec3d(nx, ny, nz));
    return HexLattice::fromPredicate(
        region, [](const openvdb::BBoxd&) { return true; }, h);
}

/// A cantilever of nx x ny x nz 10 mm cells held at x = 0, a load @a fz (mN, along z) on every
/// node of its free end.
struct Cantilever {
    HexLattice L;
    std::vector<Vec3d> f;
};
Cantilever cantilever(int nx, int ny, int nz, double fz) {
    Cantilever c{block(nx, ny, nz, 10.0), {}};
    c.L.fixWhere([](const Vec3d& p) { return p[0] < 1e-9; });
    c.f.assign(c.L.nodeCount(), Vec3d(0.0));
    for (std::size_t n = 0; n < c.L.nodeCount(); ++n)
        if (c.L.restPositions()[n][0] > 10.0 * nx - 1.0) c.f[n] = Vec3d(0.0, 0.0, fz);
    return c;
}

/// Rotation matrix of @a degrees about @a axis (Rodrigues).
Eigen::Matrix3d rotation(const Vec3d& axis, double degrees) {
    const Vec3d u = axis.unit();
    return Eigen::AngleAxisd(degrees * M_PI / 180.0, Eigen::Vector3d(u[0], u[1], u[2]))
        .toRotationMatrix();
}

Vec3d apply(const Eigen::Matrix3d& M, const Vec3d& p) {
    const Eigen::Vector3d q = M * Eigen::Vector3d(p[0], p[1], p[2]);
    return Vec3d(q[0], q[1], q[2]);
}

double maxLength(const std::vector<Vec3d>& a) {
    double m = 0.0;
    for (const auto& v : a) m = std::max(m, v.length());
    return m;
}

bool near(double a, double b) {
    return std::abs(a - b) < 1e-9;
}

/// Consistent nodal forces of a uniform traction @a sigma (kPa, along +x) on the x = xMax face:
/// sigma h^2 / 4 to each node of each element face on it (bilinear face shape functions).
std::vector<Vec3d> tractionOnMaxX(const HexLattice& L, double xMax, double sigma) {
    std::vector<Vec3d> f(L.nodeCount(), Vec3d(0.0));
    const double h = L.cellMm();
    for (std::size_t e = 0; e < L.elementCount(); ++e) {
        if (!near(L.cellBox(e).max()[0], xMax)) continue;
        for (int a = 0; a < 8; ++a)
            if (kHexCorner[a][0] == 1) f[std::size_t(L.element(e)[a])][0] += sigma * h * h / 4.0;
    }
    return f;
}

/// The patch test's supports: x = x0 face held in x, the origin node fully, the node at
/// (x0, y0, z1) in y (removes the rotation about x).
void supportPatch(HexLattice& L, const Vec3d& o, double zTop) {
    L.fixWhere([&](const Vec3d& p) { return near(p[0], o[0]); }, kFixX);
    L.fixWhere([&](const Vec3d& p) { return (p - o).length() < 1e-9; }, kFixAll);
    L.fixWhere([&](const Vec3d& p) { return (p - (o + Vec3d(0, 0, zTop))).length() < 1e-9; },
               kFixY);
}

/// Largest deviation from the uniaxial solution u = (s x, -nu s y, -nu s z) (relative coords),
/// relative to the largest exact displacement.
double uniaxialError(const HexLattice& L, const std::vector<Vec3d>& x, const Vec3d& o,
                     double strain, double nu) {
    double err = 0.0, ref = 0.0;
    for (std::size_t n = 0; n < L.nodeCount(); ++n) {
        const Vec3d X = L.restPositions()[n] - o;
        const Vec3d exact(strain * X[0], -nu * strain * X[1], -nu * strain * X[2]);
        err = std::max(err, (x[n] - L.restPositions()[n] - exact).length());
        ref = std::max(ref, exact.length());
    }
    return err / ref;
}
}  // namespace

TEST(Sim, HexStiffnessIsSymmetricPsdWithSixRigidModes) {
    std::array<Vec3d, 8> cube;
    for (int a = 0; a < 8; ++a)
        cube[a] = 10.0 * Vec3d(kHexCorner[a][0], kHexCorner[a][1], kHexCorner[a][2]);
    const HexStiffness K = hexStiffness(cube, 10.0, 0.45);
    EXPECT_LE((K - K.transpose()).cwiseAbs().maxCoeff(), 1e-12 * K.cwiseAbs().maxCoeff());
    Eigen::SelfAdjointEigenSolver<HexStiffness> eig(K);
    ASSERT_EQ(eig.info(), Eigen::Success);
    const auto& ev = eig.eigenvalues();  // ascending
    const double top = ev[23];
    for (int i = 0; i < 6; ++i) EXPECT_LE(std::abs(ev[i]), 1e-10 * top) << i;
    EXPECT_GT(ev[6], 1e-3 * top);  // full 2x2x2 integration: no hourglass mode
    // The null space is the rigid motions: translations and infinitesimal rotations w x X.
    for (int m = 0; m < 6; ++m) {
        Eigen::Matrix<double, 24, 1> u;
        for (int a = 0; a < 8; ++a) {
            const Vec3d X = cube[a] - Vec3d(3, 4, 5);
            const Vec3d d =
                m < 3 ? Vec3d(m == 0, m == 1, m == 2) : Vec3d(m == 3, m == 4, m == 5).cross(X);
            for (int i = 0; i < 3; ++i) u[3 * a + i] = d[i];
        }
        EXPECT_LE((K * u).norm(), 1e-10 * top * u.norm()) << m;
    }
    // Energy of an affine field u = G X: trilinear elements represent it exactly, so
    // u^T K u / 2 = V (lambda tr(eps)^2 / 2 + mu eps:eps), eps = sym G (shear included), on the
    // cube and on a parallelepiped (an affine image of it: a non-diagonal Jacobian).
    const double E = 7.0, nu = 0.3, lambda = E * nu / ((1 + nu) * (1 - 2 * nu)),
                 mu = E / (2 * (1 + nu));
    Eigen::Matrix3d G, S;
    G << 0.01, 0.03, -0.02, 0.005, -0.015, 0.025, 0.04, -0.01, 0.02;
    S << 1.0, 0.3, 0.1, 0.0, 1.2, -0.2, 0.1, 0.0, 0.9;
    for (const bool sheared : {false, true}) {
        std::array<Vec3d, 8> hex = cube;
        if (sheared)
            for (auto& p : hex) p = apply(S, p);
        const HexStiffness Ks = hexStiffness(hex, E, nu);
        Eigen::Matrix<double, 24, 1> u;
        for (int a = 0; a < 8; ++a) {
            const Vec3d d = apply(G, hex[a]);
            for (int i = 0; i < 3; ++i) u[3 * a + i] = d[i];
        }
        const Eigen::Matrix3d eps = 0.5 * (G + G.transpose());
        const double V = 1000.0 * (sheared ? S.determinant() : 1.0);
        const double exact =
            V * (0.5 * lambda * eps.trace() * eps.trace() + mu * (eps.array() * eps.array()).sum());
        EXPECT_NEAR(0.5 * u.dot(Ks * u), exact, 1e-10 * exact)
            << (sheared ? "parallelepiped" : "cube");
    }
    EXPECT_THROW(hexStiffness(cube, 10.0, 0.5), InvalidInput);
    EXPECT_THROW(hexStiffness(cube, -1.0, 0.3), InvalidInput);
}

class SimPatch : public ::testing::TestWithParam<LinearSolverKind> {};

TEST_P(SimPatch, UniformTractionGivesTheAnalyticUniaxialSolution) {
    const Vec3d o(20, -10, 5);
    const double h = 10, E = 10.0, nu = 0.3, sigma = 0.05;  // strain 5e-3
    HexLattice L = block(3, 2, 2, h, o);
    ASSERT_EQ(L.elementCount(), 12u);
    ASSERT_EQ(L.nodeCount(), 36u);
    supportPatch(L, o, 2 * h);
    CorotationalOptions opt;
    opt.youngKPa = E;
    opt.poisson = nu;
    opt.tolerance = 1e-12;
    opt.linearSolver = GetParam();
    opt.linearTolerance = 1e-13;
    const auto f = tractionOnMaxX(L, o[0] + 3 * h, sigma);
    StepReport report;
    const auto x = solveQuasiStatic(L, f, opt, &report);
    EXPECT_TRUE(report.converged);
    EXPECT_LE(report.iterations, 3);
    EXPECT_LE(uniaxialError(L, x, o, sigma / E, nu), 1e-6);
    EXPECT_NEAR(report.maxDisplacement, (sigma / E) * Vec3d(3 * h, nu * 2 * h, nu * 2 * h).length(),
                1e-6);

    // The same load through backward Euler with damping settles on the same solution.
    opt.method = Integration::BackwardEuler;
    opt.damping = 20.0;
    opt.timeStep = 0.02;
    CorotationalSolver be(L, opt);
    StepReport r;
    for (int i = 0; i < 400 && (i < 2 || r.maxStep > 1e-13); ++i) r = be.step(f);
    EXPECT_LE(uniaxialError(L, be.positions(), o, sigma / E, nu), 1e-6);
    EXPECT_LE(r.residualNorm, 1e-8);
}

INSTANTIATE_TEST_SUITE_P(Sim, SimPatch,
                         ::testing::Values(LinearSolverKind::SimplicialLDLT,
                                           LinearSolverKind::Cholmod,
                                           LinearSolverKind::ConjugateGradient,
                                           LinearSolverKind::CholmodCG,
                                           LinearSolverKind::MultigridCG),
                         [](const auto& info) {
                             switch (info.param) {
                                 case LinearSolverKind::SimplicialLDLT:
                                     return "LDLT";
                                 case LinearSolverKind::Cholmod:
                                     return "CHOLMOD";
                                 case LinearSolverKind::CholmodCG:
                                     return "CholmodCG";
                                 case LinearSolverKind::MultigridCG:
                                     return "Multigrid";
                                 default:
                                     return "CG";
                             }
                         });

TEST(Sim, PrescribedStretchGivesUniformStrain) {
    const Vec3d o(0.0);
    const double h = 10, nu = 0.25, delta = 0.6;  // 2 % stretch of a 30 mm block
    HexLattice L = block(3, 2, 2, h, o);
    supportPatch(L, o, 2 * h);
    CorotationalOptions opt;
    opt.poisson = nu;
    opt.tolerance = 1e-12;
    CorotationalSolver s(L, opt);
    EXPECT_LE(s.step({}).maxDisplacement, 1e-12);  // nothing moves before a prescription
    // The far face moves by delta along x and stays free to contract in y and z.
    for (std::size_t n = 0; n < L.nodeCount(); ++n)
        if (near(L.restPositions()[n][0], 3 * h))
            s.prescribe(n, L.restPositions()[n] + Vec3d(delta, 0, 0), kFixX);
    const StepReport r = s.step({});
    EXPECT_TRUE(r.converged);
    EXPECT_LE(uniaxialError(L, s.positions(), o, delta / (3 * h), nu), 1e-6);

    // Every node but one prescribed to a rigid translation: the free one follows it.
    CorotationalSolver s3(block(1, 1, 1, h), opt);
    const Vec3d shift(1.5, -2.0, 0.5);
    for (std::size_t n = 0; n + 1 < s3.nodeCount(); ++n)
        s3.prescribe(n, s3.lattice().restPositions()[n] + shift);
    const StepReport r3 = s3.step({});
    const std::size_t last = s3.nodeCount() - 1;
    EXPECT_LE((s3.positions()[last] - (s3.lattice().restPositions()[last] + shift)).length(), 1e-9);
    EXPECT_NEAR(r3.maxDisplacement, shift.length(), 1e-9);
    EXPECT_THROW(s3.prescribe(99, Vec3d(0.0)), InvalidInput);
}

TEST(Sim, CorotationalElementsAreInvariantUnderRigidRotation) {
    const double h = 10;
    const HexLattice L = block(3, 2, 2, h, Vec3d(-5, 3, 1));
    const Eigen::Matrix3d Q = rotation(Vec3d(1, 2, 3), 40.0);
    const Vec3d t(7, -3, 11), c(10, 13, 11);
    std::vector<Vec3d> moved(L.nodeCount());
    for (std::size_t n = 0; n < moved.size(); ++n)
        moved[n] = c + t + apply(Q, L.restPositions()[n] - c);

    for (const bool corotational : {true, false}) {
        CorotationalOptions opt;
        opt.method = Integration::BackwardEuler;
        opt.corotational = corotational;
        CorotationalSolver s(L, opt);
        s.setPositions(moved);
        const double f = maxLength(s.internalForces());
        const StepReport r = s.step({});
        if (corotational) {
            EXPECT_LE(f, 1e-9) << "corotational internal force of a rigid rotation";
            EXPECT_LE(r.maxStep, 1e-9);
            EXPECT_LE(r.maxVelocity, 1e-9);
            // The tangent stiffness annihilates the rigid motions of the rotated configuration.
            const Eigen::SparseMatrix<double> K = s.stiffnessMatrix();
            const Eigen::MatrixXd Kd(K);
            Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Kd);
            const auto& ev = eig.eigenvalues();
            for (int i = 0; i < 6; ++i) EXPECT_LE(std::abs(ev[i]), 1e-9 * ev[ev.size() - 1]);
            EXPECT_GT(ev[6], 1e-4 * ev[ev.size() - 1]);
        } else {
            // A linear element reads the rotation as strain: large spurious forces and motion.
            EXPECT_GT(f, 10.0) << "the test can fail: linear elements are not invariant";
            EXPECT_GT(r.maxStep, 1e-3);
        }
    }
}

TEST(Sim, AssembledStiffnessOfOneFreeElementHasSixZeroEigenvalues) {
    const HexLattice L = block(1, 1, 1, 10.0, Vec3d(1, 2, 3));
    CorotationalSolver s(L);
    std::vector<Vec3d> x(L.nodeCount());
    const Eigen::Matrix3d Q = rotation(Vec3d(-1, 0.5, 2), 70.0);
    for (std::size_t n = 0; n < x.size(); ++n) x[n] = apply(Q, L.restPositions()[n]);
    s.setPositions(x);
    const Eigen::MatrixXd K(s.stiffnessMatrix());
    ASSERT_EQ(K.rows(), 24);
    EXPECT_LE((K - K.transpose()).cwiseAbs().maxCoeff(), 1e-12 * K.cwiseAbs().maxCoeff());
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(K);
    const auto& ev = eig.eigenvalues();
    int zeros = 0;
    for (int i = 0; i < 24; ++i) {
        EXPECT_GE(ev[i], -1e-10 * ev[23]);
        zeros += std::abs(ev[i]) <= 1e-10 * ev[23];
    }
    EXPECT_EQ(zeros, 6);
}

TEST(Sim, PerElementStiffnessScaleMakesAStiffRegion) {
    // Two cells in series along x, nu = 0: each is in uniform uniaxial stress, so
    // u(x) = sigma x / E in the soft cell and grows 100 times slower in the stiff one.
    const double h = 10, E = 5.0, sigma = 0.02;
    HexLattice L = block(2, 1, 1, h);
    supportPatch(L, Vec3d(0.0), h);
    CorotationalOptions opt;
    opt.youngKPa = E;
    opt.poisson = 0.0;
    opt.tolerance = 1e-12;
    CorotationalSolver s(L, opt);
    std::vector<double> scale(2, 1.0);
    scale[std::size_t(L.findElement(openvdb::Coord(1, 0, 0)))] = 100.0;
    s.setStiffnessScales(scale);
    s.step(tractionOnMaxX(L, 2 * h, sigma));
    for (std::size_t n = 0; n < L.nodeCount(); ++n) {
        const double X = L.restPositions()[n][0];
        const double exact = X <= h ? sigma * X / E : sigma * h / E + sigma * (X - h) / (100 * E);
        EXPECT_NEAR(s.positions()[n][0] - X, exact, 1e-9 * sigma * h / E) << n;
    }
    EXPECT_THROW(s.setStiffnessScales({1.0, 0.0}), InvalidInput);
}

TEST(Sim, BackwardEulerStepOfAFreeBodyUnderGravity) {
    // Gravity is proportional to the lumped mass: a free lattice falls rigidly and one step
    // gives (1 + dt alpha) dv = dt g exactly (no strain, K dv = 0 for a uniform dv).
    HexLattice L = HexLattice::fromPredicate(
        openvdb::BBoxd(Vec3d(0.0), Vec3d(30, 20, 20)),
        [](const openvdb::BBoxd& b) { return b.min()[0] < 15 || b.min()[2] < 5; }, 10.0);
    CorotationalOptions opt;
    opt.method = Integration::BackwardEuler;
    opt.timeStep = 0.005;
    opt.damping = 3.0;
    CorotationalSolver s(L, opt);
    const Vec3d g(0, 0, -9810);  // mm/s^2
    double total = 0.0;
    for (const double m : s.nodeMasses()) total += m;
    EXPECT_NEAR(total, 1000.0 * 1e-9 * 1000.0 * double(L.elementCount()), 1e-12);  // kg
    const StepReport r = s.step(s.gravity(g));
    const Vec3d dv = g * opt.timeStep / (1.0 + opt.timeStep * opt.damping);
    for (std::size_t n = 0; n < L.nodeCount(); ++n) {
        EXPECT_LE((s.velocities()[n] - dv).length(), 1e-9 * dv.length());
        EXPECT_LE((s.positions()[n] - L.restPositions()[n] - opt.timeStep * dv).length(), 1e-9);
    }
    EXPECT_NEAR(r.maxVelocity, dv.length(), 1e-9);
}

TEST(Sim, QuasiStaticWithoutSupportsIsASolverError) {
    CorotationalSolver s(block(2, 1, 1, 10.0));
    std::vector<Vec3d> f(s.nodeCount(), Vec3d(0.0));
    f[0] = Vec3d(1, 0, 0);
    EXPECT_THROW(s.step(f), SolverError);
    for (const auto& p : s.positions()) EXPECT_TRUE(std::isfinite(p[0]));  // state restored
}

TEST(Sim, InvertedOrCrushedElementsAreReported) {
    const HexLattice L = block(2, 1, 1, 10.0);
    CorotationalOptions opt;
    opt.method = Integration::BackwardEuler;
    {
        CorotationalSolver s(L, opt);
        auto x = L.restPositions();
        // Push node (2,1,1) of the second cell through its bottom face.
        const auto n = std::size_t(L.findNode(openvdb::Coord(2, 1, 1)));
        x[n] = Vec3d(15, 5, -8);
        s.setPositions(x);
        try {
            s.step({});
            FAIL() << "no TopologyError";
        } catch (const TopologyError& e) {
            EXPECT_NE(std::string(e.what()).find("element 1 (cell (1, 0, 0))"), std::string::npos)
                << e.what();
        }
        EXPECT_EQ(s.positions(), x);  // left as before the step
        EXPECT_THROW(s.internalForces(), TopologyError);
    }
    {
        // Flattened to 0.5 % of its height: det F = 0.005, below the 0.01 limit.
        CorotationalSolver s(L, opt);
        auto x = L.restPositions();
        for (auto& p : x) p[2] *= 0.005;
        s.setPositions(x);
        EXPECT_THROW(s.step({}), TopologyError);
    }
    {
        // Quasi-static: a huge load on the top of a clamped cell drives it through itself; the
        // new state is checked and the step is refused.
        HexLattice one = block(1, 1, 1, 10.0);
        one.fixWhere([](const Vec3d& p) { return p[2] < 1e-9; });
        CorotationalSolver s(one, {});
        std::vector<Vec3d> f(one.nodeCount(), Vec3d(0.0));
        for (std::size_t n = 0; n < one.nodeCount(); ++n)
            if (one.restPositions()[n][2] > 5) f[n] = Vec3d(0, 0, -1e5);
        EXPECT_THROW(s.step(f), TopologyError);
        EXPECT_EQ(s.positions(), one.restPositions());
    }
}

TEST(Sim, FfdReproducesAffineMapsAndLeavesOutsidePointsAlone) {
    // A sparse lattice (a checkerboard-like subset of a 5 x 4 x 3 block), offset origin.
    const Vec3d o(-12.5, 4.0, 7.25);
    const double h = 8.0;
    const HexLattice L = HexLattice::fromPredicate(
        openvdb::BBoxd(o, o + h * Vec3d(5, 4, 3)),
        [&](const openvdb::BBoxd& b) {
            const openvdb::Coord c = openvdb::Coord::floor((b.getCenter() - o) / h);
            return (c[0] + 2 * c[1] + c[2]) % 3 != 0;
        },
        h);
    ASSERT_GT(L.elementCount(), 0u);
    ASSERT_LT(L.elementCount(), 60u);
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> ux(o[0] - 5, o[0] + 5 * h + 5),
        uy(o[1] - 5, o[1] + 4 * h + 5), uz(o[2] - 5, o[2] + 3 * h + 5);
    std::vector<Vec3d> pts(4000);
    for (auto& p : pts) p = Vec3d(ux(rng), uy(rng), uz(rng));
    // A point on a face between an element and an empty cell, and one at a lattice node.
    const std::size_t e0 = 0;
    pts.push_back(L.cellBox(e0).min() + Vec3d(0.3 * h, 0.6 * h, 0.0));
    pts.push_back(L.cellBox(e0).max());
    const Embedding emb = embed(L, pts);
    ASSERT_EQ(emb.size(), pts.size());

    Eigen::Matrix3d A;
    A << 1.1, 0.2, -0.1, 0.05, 0.9, 0.3, -0.2, 0.1, 1.2;
    const Vec3d t(3, -4, 5);
    std::vector<Vec3d> nodes(L.nodeCount());
    for (std::size_t n = 0; n < nodes.size(); ++n) nodes[n] = apply(A, L.restPositions()[n]) + t;
    const auto moved = deform(emb, nodes);

    std::size_t inside = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
        const openvdb::Coord cell = openvdb::Coord::floor((pts[i] - o) / h);
        if (emb.element[i] < 0) {
            EXPECT_EQ(moved[i], pts[i]);  // stays put exactly
            EXPECT_LT(L.findElement(cell), 0) << "a point inside an element was not embedded";
            continue;
        }
        ++inside;
        const openvdb::BBoxd box = L.cellBox(std::size_t(emb.element[i]));
        for (int k = 0; k < 3; ++k) {
            EXPECT_GE(pts[i][k], box.min()[k] - 1e-9);
            EXPECT_LE(pts[i][k], box.max()[k] + 1e-9);
        }
        double sum = 0.0;
        for (const double w : emb.weights[i]) {
            EXPECT_GE(w, 0.0);
            EXPECT_LE(w, 1.0);
            sum += w;
        }
        EXPECT_NEAR(sum, 1.0, 1e-12);
        EXPECT_LE((moved[i] - (apply(A, pts[i]) + t)).length(), 1e-9) << i;
    }
    EXPECT_EQ(emb.outside, pts.size() - inside);
    EXPECT_GT(inside, 500u);
    EXPECT_GT(emb.outside, 500u);
    EXPECT_GE(emb.element[pts.size() - 2], 0);  // the face point
    EXPECT_GE(emb.element[pts.size() - 1], 0);  // the node
    EXPECT_THROW(deform(emb, std::vector<Vec3d>(3)), InvalidInput);
}

TEST(Sim, SparseLatticeFromALevelSetSphere) {
    const double R = 45.0, h = 10.0;
    const Vec3d c(3.0, -2.0, 5.0);
    const auto sphere = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(R), openvdb::Vec3f(float(c[0]), float(c[1]), float(c[2])), 1.0f, 3.0f);
    const Vec3d lo(-57, -62, -55);
    const int n = 12;
    const HexLattice L =
        HexLattice::fromLevelSet(*sphere, openvdb::BBoxd(lo, lo + h * Vec3d(n)), h);

    // Exact: a cell holds matter iff its closest point to the centre is within R.
    std::size_t surely = 0, maybe = 0;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j)
            for (int k = 0; k < n; ++k) {
                const Vec3d b0 = lo + h * Vec3d(i, j, k), b1 = b0 + Vec3d(h);
                Vec3d d;
                for (int a = 0; a < 3; ++a) d[a] = std::max({b0[a] - c[a], 0.0, c[a] - b1[a]});
                const double dist = d.length();
                const bool kept = L.findElement(openvdb::Coord(i, j, k)) >= 0;
                if (dist < R - 1.0) {
                    EXPECT_TRUE(kept)
                        << i << " " << j << " " << k << " reaches " << R - dist << " mm inside";
                    ++surely;
                } else if (dist > R + 1.0) {
                    EXPECT_FALSE(kept)
                        << i << " " << j << " " << k << " is " << dist - R << " mm outside";
                } else {
                    ++maybe;
                }
            }
    EXPECT_GE(L.elementCount(), surely);
    EXPECT_LE(L.elementCount(), surely + maybe);
    // Volume bounds: the ball of radius R - h sqrt 3 is covered by whole kept cells, and every
    // kept cell lies in the ball of radius R + h sqrt 3.
    const double v = 4.0 / 3.0 * M_PI / (h * h * h);
    EXPECT_GE(double(L.elementCount()), v * std::pow(R - h * std::sqrt(3.0), 3));
    EXPECT_LE(double(L.elementCount()), v * std::pow(R + h * std::sqrt(3.0), 3));
    EXPECT_LT(L.elementCount(), std::size_t(n * n * n));

    // Node sharing: one node per lattice position, exactly the corners of the kept cells.
    std::set<std::tuple<long, long, long>> positions, corners;
    for (const auto& p : L.restPositions())
        positions.emplace(std::lround(p[0] * 1000), std::lround(p[1] * 1000),
                          std::lround(p[2] * 1000));
    EXPECT_EQ(positions.size(), L.nodeCount());
    for (std::size_t e = 0; e < L.elementCount(); ++e)
        for (int a = 0; a < 8; ++a) {
            const Vec3d p = L.cellBox(e).min() +
                            h * Vec3d(kHexCorner[a][0], kHexCorner[a][1], kHexCorner[a][2]);
            EXPECT_EQ(L.restPositions()[std::size_t(L.element(e)[a])], p);
            corners.emplace(std::lround(p[0] * 1000), std::lround(p[1] * 1000),
                            std::lround(p[2] * 1000));
        }
    EXPECT_EQ(corners.size(), L.nodeCount());

    // Over the level set's own bounds: the same cells up to the origin of the lattice.
    const HexLattice L2 = HexLattice::fromLevelSet(*sphere, h);
    EXPECT_GE(L2.elementCount(), std::size_t(v * std::pow(R - h * std::sqrt(3.0), 3)));
    openvdb::FloatGrid fog;
    EXPECT_THROW(HexLattice::fromLevelSet(fog, h), InvalidInput);
}

TEST(Sim, WriteVtuParsesAsXmlWithTheRightCounts) {
    test::ScratchDir dir("sim-vtu");
    const HexLattice L = HexLattice::fromPredicate(
        openvdb::BBoxd(Vec3d(0.0), Vec3d(30, 20, 20)),
        [](const openvdb::BBoxd& b) { return b.min()[0] < 15 || b.min()[2] < 5; }, 10.0);
    std::vector<Vec3d> x = L.restPositions();
    for (std::size_t n = 0; n < x.size(); ++n) x[n] += Vec3d(0.5 * double(n), 0.25, -1.0);
    const std::string path = dir.file("lattice.vtu");
    writeVtu(path, L, x);
    EXPECT_THROW(writeVtu(dir.file("bad.vtu"), L, std::vector<Vec3d>(2)), InvalidInput);
    std::size_t files = 0;
    for ([[maybe_unused]] const auto& f : std::filesystem::directory_iterator(dir.path())) ++files;
    EXPECT_EQ(files, 1u) << "a temporary file was left behind";

    const std::string script = dir.file("check.py"), out = dir.file("out.txt");
    {
        std::ofstream py(script);
        py << "import sys, xml.etree.ElementTree as ET\n"
              "root = ET.parse(sys.argv[1]).getroot()\n"
              "piece = root.find('UnstructuredGrid/Piece')\n"
              "arr = {a.get('Name'): a.text.split() for a in piece.iter('DataArray')}\n"
              "pts = piece.find('Points/DataArray').text.split()\n"
              "disp = [float(v) for v in arr['displacement']]\n"
              "print(root.get('type'), piece.get('NumberOfPoints'), piece.get('NumberOfCells'),\n"
              "      len(pts) // 3, len(disp) // 3, len(arr['connectivity']), "
              "len(arr['offsets']),\n"
              "      set(arr['types']) == {'12'}, max(int(v) for v in arr['connectivity']),\n"
              "      '%.6f' % disp[3 * 5], len(arr['fixed']), len(arr['element']))\n";
    }
    const std::string cmd = "python3 " + script + " " + path + " > " + out + " 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    std::ifstream in(out);
    std::stringstream s;
    s << in.rdbuf();
    const std::size_t nn = L.nodeCount(), ne = L.elementCount();
    std::ostringstream want;
    want << "UnstructuredGrid " << nn << " " << ne << " " << nn << " " << nn << " " << 8 * ne << " "
         << ne << " True " << nn - 1 << " 2.500000 " << nn << " " << ne << "\n";
    EXPECT_EQ(s.str(), want.str());
}

// Multigrid CG on a body-sized lattice (10 mm cells over a 400 x 300 x 600 mm box, its lower
// half full: 36000 elements, 118k dofs) against the analytic column under its own weight. With
// nu = 0, the base held and the sides free, the displacement is u_z(z) = -rho g (H z - z^2 / 2)
// / E, which trilinear elements with lumped loads reproduce at the nodes (the 1-D bar's nodal
// exactness, Hughes sec. 1.10); F is symmetric, so the corotational R is I and the element is
// linear. A direct factorisation of this system takes minutes here; the V-cycle needs no fill.
TEST(Sim, MultigridSolvesABodySizedColumnUnderItsWeight) {
    const openvdb::BBoxd box(Vec3d(0.0), Vec3d(400, 300, 600));
    HexLattice L = HexLattice::fromPredicate(
        box, [](const openvdb::BBoxd& b) { return b.getCenter()[2] < 300; }, 10.0);
    L.fixWhere([](const Vec3d& p) { return p[2] < 1e-9; });
    ASSERT_EQ(L.elementCount(), 36000u);
    CorotationalOptions opt;
    opt.youngKPa = 1000.0;  // strain 3e-3 at the base: small
    opt.poisson = 0.0;
    opt.linearSolver = LinearSolverKind::MultigridCG;
    opt.linearTolerance = 1e-11;
    opt.tolerance = 1e-10;
    CorotationalSolver s(L, opt);
    const double g = 9810.0, rho = opt.massDensity * 1e-9, H = 300.0;  // mm/s^2, kg/mm^3, mm
    const StepReport r = s.step(s.gravity(Vec3d(0, 0, -g)));
    EXPECT_TRUE(r.converged) << r.iterations << " Newton iterations, residual " << r.residualNorm;
    EXPECT_EQ(r.factorisations, 0);
    // Iterations per Newton solve stay small on 118k dofs (Jacobi CG needs hundreds).
    EXPECT_LE(r.linearIterations, 40 * r.iterations);
    double worst = 0.0, largest = 0.0;
    for (std::size_t n = 0; n < L.nodeCount(); ++n) {
        const double z = L.restPositions()[n][2];
        // rho g in kg/mm^2/s^2 over E in kPa = mN/mm^2 = kg/(mm s^2) gives 1/mm.
        const double uz = -rho * g * (H * z - 0.5 * z * z) / opt.youngKPa;
        const Vec3d u = s.positions()[n] - L.restPositions()[n];
        worst = std::max(worst, (u - Vec3d(0, 0, uz)).length());
        largest = std::max(largest, std::abs(uz));
    }
    EXPECT_NEAR(largest, 0.5 * rho * g * H * H / opt.youngKPa, 1e-12);
    EXPECT_GT(largest, 0.4);
    EXPECT_LT(worst, 1e-6 * largest);
}

// The iterative solvers reach the direct solver's equilibrium on a large deformation (the issue
// asks 0.1 mm; they agree to the tolerances' order).
TEST(Sim, IterativeSolversReachTheDirectEquilibrium) {
    const auto [L, f] = cantilever(12, 4, 4, -2.0);
    CorotationalOptions direct;
    direct.linearSolver = LinearSolverKind::Cholmod;
    direct.maxIterations = 60;
    direct.tolerance = 1e-10;
    StepReport rd;
    const auto xd = solveQuasiStatic(L, f, direct, &rd);
    double tip = 0.0;
    for (std::size_t n = 0; n < xd.size(); ++n)
        tip = std::max(tip, (xd[n] - L.restPositions()[n]).length());
    EXPECT_GT(tip, 10.0);  // rotations of several degrees: the tangent changes along the way
    for (const LinearSolverKind kind :
         {LinearSolverKind::MultigridCG, LinearSolverKind::CholmodCG}) {
        CorotationalOptions o = direct;
        o.linearSolver = kind;
        o.linearTolerance = 1e-8;
        StepReport ri;
        const auto xi = solveQuasiStatic(L, f, o, &ri);
        double diff = 0.0;
        for (std::size_t n = 0; n < xd.size(); ++n) diff = std::max(diff, (xd[n] - xi[n]).length());
        EXPECT_LT(diff, 1e-4) << int(kind);
        EXPECT_GT(ri.linearIterations, 0);
        if (kind == LinearSolverKind::MultigridCG) {
            EXPECT_EQ(ri.factorisations, 0);
        } else {
            EXPECT_LT(ri.factorisations, rd.factorisations);
        }
    }
}

namespace {
/// The rows and columns of the free dofs of @a L in @a K (all dofs, node-major), and the
/// free-dof numbering the solver uses.
Eigen::SparseMatrix<double> freeBlock(const HexLattice& L, const Eigen::SparseMatrix<double>& K,
                                      std::vector<std::int32_t>& freeIndex) {
    freeIndex.assign(3 * L.nodeCount(), -1);
    int count = 0;
    for (std::size_t n = 0; n < L.nodeCount(); ++n)
        for (int k = 0; k < 3; ++k)
            if (!(L.fixedMask(n) >> k & 1)) freeIndex[3 * n + k] = count++;
    std::vector<Eigen::Triplet<double>> t;
    for (int c = 0; c < K.outerSize(); ++c)
        for (Eigen::SparseMatrix<double>::InnerIterator it(K, c); it; ++it)
            if (freeIndex[it.row()] >= 0 && freeIndex[c] >= 0)
                t.emplace_back(freeIndex[it.row()], freeIndex[c], it.value());
    Eigen::SparseMatrix<double> A(count, count);
    A.setFromTriplets(t.begin(), t.end());
    return A;
}

struct Iterations {
    int multigrid = 0, jacobi = 0, levels = 0;
};

/// CG iterations to 1e-8 on the stiffness of an n^3 block held at its base under a smooth
/// load, with the V-cycle and with block Jacobi.
Iterations iterationsOnACube(int n) {
    HexLattice L = block(n, n, n, 40.0 / n);
    L.fixWhere([](const Vec3d& p) { return p[2] < 1e-9; });
    CorotationalOptions o;
    CorotationalSolver s(L, o);
    std::vector<std::int32_t> freeIndex;
    const Eigen::SparseMatrix<double> A = freeBlock(L, s.stiffnessMatrix(), freeIndex);
    Eigen::VectorXd b(A.rows());
    for (Eigen::Index i = 0; i < b.size(); ++i) b[i] = std::sin(0.37 * double(i)) + 0.5;
    MultigridOptions mo;
    mo.coarsestDofs = 200;  // several levels on both sizes
    LatticeMultigrid mg(L, freeIndex, A.rows(), mo);
    mg.setOperator(A);
    Iterations it;
    it.levels = mg.levels();
    Eigen::VectorXd x;
    const CgReport rm = conjugateGradient(
        A, b, [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) { mg.apply(r, z); }, 1e-8, 500, x,
        "test");
    EXPECT_TRUE(rm.converged);
    Eigen::VectorXd check;
    symmetricMultiply(A, x, check);
    EXPECT_LT((check - b).norm(), 1e-7 * b.norm());
    it.multigrid = rm.iterations;
    const BlockJacobi jacobi(A, "test");
    x.resize(0);
    const CgReport rj = conjugateGradient(
        A, b, [&](const Eigen::VectorXd& r, Eigen::VectorXd& z) { jacobi.apply(r, z); }, 1e-8, 5000,
        x, "test");
    EXPECT_TRUE(rj.converged);
    it.jacobi = rj.iterations;
    return it;
}
}  // namespace

// The V-cycle's iterations do not grow with the lattice (the point of multigrid) while block
// Jacobi's grow with its width; and the cycle is a symmetric positive definite operator, which
// CG needs of a preconditioner.
TEST(Multigrid, IterationsDoNotGrowWithTheLattice) {
    const Iterations coarse = iterationsOnACube(8), fine = iterationsOnACube(16);
    EXPECT_GT(fine.levels, coarse.levels);
    EXPECT_LE(fine.multigrid, coarse.multigrid + 3);
    EXPECT_LE(fine.multigrid, 25);
    EXPECT_GT(double(fine.jacobi), 1.5 * double(coarse.jacobi));
}

TEST(Multigrid, CycleIsSymmetricAndPositive) {
    HexLattice L = block(10, 6, 5, 10.0);
    L.fixWhere([](const Vec3d& p) { return p[0] < 1e-9; });
    L.fixWhere([](const Vec3d& p) { return p[0] > 99.0; }, kFixY);  // a partly held face
    CorotationalSolver s(L, CorotationalOptions{});
    std::vector<std::int32_t> freeIndex;
    const Eigen::SparseMatrix<double> A = freeBlock(L, s.stiffnessMatrix(), freeIndex);
    MultigridOptions mo;
    mo.coarsestDofs = 100;
    LatticeMultigrid mg(L, freeIndex, A.rows(), mo);
    mg.setOperator(A);
    ASSERT_GE(mg.levels(), 3);
    std::mt19937 rng(7);
    std::normal_distribution<double> normal;
    for (int trial = 0; trial < 3; ++trial) {
        Eigen::VectorXd u(A.rows()), v(A.rows()), Mu, Mv;
        for (Eigen::Index i = 0; i < u.size(); ++i) u[i] = normal(rng), v[i] = normal(rng);
        mg.apply(u, Mu);
        mg.apply(v, Mv);
        EXPECT_NEAR(v.dot(Mu), u.dot(Mv), 1e-9 * std::abs(v.dot(Mu)) + 1e-15);
        EXPECT_GT(u.dot(Mu), 0.0);
    }
    // One level (nothing coarsened) is the coarsest level's exact solve.
    MultigridOptions one;
    one.coarsestDofs = A.rows();
    LatticeMultigrid exact(L, freeIndex, A.rows(), one);
    exact.setOperator(A);
    EXPECT_EQ(exact.levels(), 1);
    Eigen::VectorXd b = Eigen::VectorXd::Ones(A.rows()), x, Ax;
    exact.apply(b, x);
    symmetricMultiply(A, x, Ax);
    EXPECT_LT((Ax - b).norm(), 1e-6 * b.norm());
}

TEST(Krylov, ConjugateGradientsMatchADirectSolve) {
    // A random sparse SPD matrix: a diagonally dominant symmetric band.
    const int n = 300;
    std::vector<Eigen::Triplet<double>> t;
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    for (int i = 0; i < n; ++i) {
        t.emplace_back(i, i, 8.0 + unit(rng));
        for (int d : {1, 3, 7})
            if (i + d < n) {
                const double v = unit(rng);
                t.emplace_back(i, i + d, v);
                t.emplace_back(i + d, i, v);
            }
    }
    Eigen::SparseMatrix<double> A(n, n);
    A.setFromTriplets(t.begin(), t.end());
    Eigen::VectorXd b(n);
    for (int i = 0; i < n; ++i) b[i] = unit(rng);
    const Eigen::VectorXd exact = Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>>(A).solve(b);
    Eigen::VectorXd x;
    const CgReport r = conjugateGradient(
        A, b, [](const Eigen::VectorXd& v, Eigen::VectorXd& z) { z = v; }, 1e-12, 1000, x, "test");
    EXPECT_TRUE(r.converged);
    EXPECT_LT((x - exact).norm(), 1e-10 * exact.norm());
    // Started at the solution, nothing is left to do; with too few iterations it says so.
    Eigen::VectorXd start = exact;
    EXPECT_EQ(conjugateGradient(
                  A, b, [](const Eigen::VectorXd& v, Eigen::VectorXd& z) { z = v; }, 1e-8, 1000,
                  start, "test")
                  .iterations,
              0);
    Eigen::VectorXd y;
    EXPECT_FALSE(
        conjugateGradient(
            A, b, [](const Eigen::VectorXd& v, Eigen::VectorXd& z) { z = v; }, 1e-12, 2, y, "test")
            .converged);
    // An indefinite matrix is a SolverError, not a wrong answer.
    Eigen::SparseMatrix<double> negative = -A;
    Eigen::VectorXd w;
    EXPECT_THROW(conjugateGradient(
                     negative, b, [](const Eigen::VectorXd& v, Eigen::VectorXd& z) { z = v; }, 1e-8,
                     100, w, "test"),
                 SolverError);
}

TEST(Krylov, BlockJacobiIsExactOnABlockDiagonalMatrix) {
    std::vector<Eigen::Triplet<double>> t;
    for (int b = 0; b < 50; ++b) {
        const Eigen::Matrix3d M =
            Eigen::Matrix3d::Identity() * (2.0 + b % 5) + Eigen::Matrix3d::Constant(0.3 + 0.01 * b);
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) t.emplace_back(3 * b + i, 3 * b + j, M(i, j));
    }
    Eigen::SparseMatrix<double> A(150, 150);
    A.setFromTriplets(t.begin(), t.end());
    const BlockJacobi jacobi(A, "test");
    const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(150, -1.0, 2.0);
    Eigen::VectorXd x;
    const CgReport r = conjugateGradient(
        A, b, [&](const Eigen::VectorXd& v, Eigen::VectorXd& z) { jacobi.apply(v, z); }, 1e-12, 10,
        x, "test");
    EXPECT_EQ(r.iterations, 1);
    Eigen::VectorXd Ax;
    symmetricMultiply(A, x, Ax);
    EXPECT_LT((Ax - b).norm(), 1e-12 * b.norm());
}

// The node-block product gives the bytes of the compressed-row one, also when the rows of a block
// have different columns (a node with a held component) and for blocks of one to three rows.
TEST(Krylov, BlockRowProductMatchesTheCompressedRowProduct) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    std::vector<std::int32_t> blockStart{0};
    while (blockStart.back() < 200) blockStart.push_back(blockStart.back() + 1 + int(rng() % 3));
    const int n = blockStart.back();
    std::vector<Eigen::Triplet<double>> t;
    for (int i = 0; i < n; ++i) {
        t.emplace_back(i, i, 4.0 + unit(rng));
        for (int j = i + 1; j < n; ++j)
            if (rng() % 17 == 0) {
                const double v = unit(rng);
                t.emplace_back(i, j, v);
                t.emplace_back(j, i, v);
            }
    }
    Eigen::SparseMatrix<double> A(n, n);
    A.setFromTriplets(t.begin(), t.end());
    Eigen::VectorXd x(n);
    for (int i = 0; i < n; ++i) x[i] = unit(rng);
    Eigen::VectorXd expected, got;
    symmetricMultiply(A, x, expected);
    BlockRowMatrix<double> blocks;
    blocks.assign(A, blockStart, "test");
    blocks.multiply(x, got);
    ASSERT_EQ(got.size(), n);
    for (int i = 0; i < n; ++i) EXPECT_EQ(got[i], expected[i]) << "row " << i;
    // Single precision: the products of the rounded values, summed in double.
    std::vector<float> single(std::size_t(A.nonZeros()));
    for (std::size_t k = 0; k < single.size(); ++k) single[k] = float(A.valuePtr()[k]);
    multiplyRows(A.outerIndexPtr(), A.innerIndexPtr(), single.data(), n, x, expected);
    BlockRowMatrix<float> singleBlocks;
    singleBlocks.assign(A, blockStart, "test");
    singleBlocks.multiply(x, got);
    for (int i = 0; i < n; ++i) EXPECT_EQ(got[i], expected[i]) << "row " << i;
    // Blocks that do not cover the rows are refused.
    std::vector<std::int32_t> short_(blockStart.begin(), blockStart.end() - 1);
    EXPECT_THROW(blocks.assign(A, short_, "test"), femo::SolverError);
}

// The chord method (factorisation reused) and the line search reach the same equilibrium as
// full Newton, and linearResponse() solves the tangent system of the current state.
TEST(Sim, ChordMethodAndLinearResponseAgreeWithFullNewton) {
    const auto [L, f] = cantilever(6, 3, 3, -6.0);  // tip ~10 mm
    CorotationalOptions full;
    full.linearSolver = LinearSolverKind::Cholmod;
    full.maxIterations = 60;
    full.tolerance = 1e-10;
    CorotationalOptions chord = full;
    chord.chordContraction = 0.9;
    StepReport rf, rc;
    const auto xf = solveQuasiStatic(L, f, full, &rf);
    const auto xc = solveQuasiStatic(L, f, chord, &rc);
    double diff = 0.0, tip = 0.0;
    for (std::size_t n = 0; n < xf.size(); ++n) {
        diff = std::max(diff, (xf[n] - xc[n]).length());
        tip = std::max(tip, (xf[n] - L.restPositions()[n]).length());
    }
    EXPECT_GT(tip, 5.0);  // a large deformation (~ a sixth of the length): rotations matter
    EXPECT_LT(diff, 1e-6 * tip);
    EXPECT_LT(rc.factorisations, rc.iterations);  // the chord method reused factorisations
    EXPECT_EQ(rf.factorisations, rf.iterations);

    // linearResponse at rest = K^-1 f over the free dofs.
    CorotationalSolver solver(L, full);
    const auto u = solver.linearResponse(f);
    const Eigen::SparseMatrix<double> K = solver.stiffnessMatrix();
    Eigen::VectorXd uv(3 * L.nodeCount()), fv(3 * L.nodeCount());
    for (std::size_t n = 0; n < L.nodeCount(); ++n)
        for (int k = 0; k < 3; ++k) {
            uv[3 * n + k] = u[n][k];
            fv[3 * n + k] = f[n][k];
        }
    const Eigen::VectorXd r = K * uv - fv;
    double worst = 0.0;
    for (std::size_t n = 0; n < L.nodeCount(); ++n)
        for (int k = 0; k < 3; ++k) {
            if (L.fixedMask(n) >> k & 1) {
                EXPECT_EQ(u[n][k], 0.0);
            } else {
                worst = std::max(worst, std::abs(r[3 * n + k]));
            }
        }
    EXPECT_LT(worst, 1e-8 * fv.norm());
    EXPECT_EQ(solver.positions(), L.restPositions());  // the state is unchanged
}

// The element state kept between linearResponse() and step() (and from one step to the next)
// is the state a fresh evaluation gives: the same sequence with the cache dropped before every
// call (setPositions to the same positions) gives bit-identical positions.
TEST(Sim, KeptEvaluationGivesTheSameStepsAsAFreshOne) {
    const auto [L, f] = cantilever(6, 3, 3, -2.0);
    CorotationalOptions o;
    o.linearSolver = LinearSolverKind::Cholmod;
    o.maxIterations = 2;
    o.chordContraction = 0.9;
    CorotationalSolver kept(L, o), fresh(L, o);
    int factorisations = 0;
    for (int k = 1; k <= 4; ++k) {
        std::vector<Vec3d> fk(f.size());
        for (std::size_t n = 0; n < f.size(); ++n) fk[n] = double(k) * f[n];
        const auto uk = kept.linearResponse(fk);
        fresh.setPositions(fresh.positions());
        const auto uf = fresh.linearResponse(fk);
        EXPECT_EQ(uk, uf) << "response " << k;
        const StepReport rk = kept.step(fk);
        fresh.setPositions(fresh.positions());
        const StepReport rf = fresh.step(fk);
        EXPECT_EQ(kept.positions(), fresh.positions()) << "step " << k;
        EXPECT_EQ(rk.iterations, rf.iterations);
        EXPECT_EQ(rk.residualNorm, rf.residualNorm);
        factorisations += rk.factorisations;
    }
    double moved = 0.0;
    for (std::size_t n = 0; n < L.nodeCount(); ++n)
        moved = std::max(moved, (kept.positions()[n] - L.restPositions()[n]).length());
    EXPECT_GT(moved, 1.0);
    EXPECT_LT(factorisations, 8);  // the chord method reused a factorisation
}

// TrilinearMap::invert is the inverse of the trilinear shape-function map (Hughes 3.5) on a
// distorted hexahedron, and refuses points outside it.
TEST(Sim, TrilinearMapInvertsTheShapeFunctionMap) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> jitter(-2.0, 2.0), unit(0.0, 1.0);
    for (int trial = 0; trial < 20; ++trial) {
        std::array<Vec3d, 8> x;
        for (int a = 0; a < 8; ++a)
            x[a] =
                Vec3d(10.0 * kHexCorner[a][0] + jitter(rng), 10.0 * kHexCorner[a][1] + jitter(rng),
                      10.0 * kHexCorner[a][2] + jitter(rng));
        const TrilinearMap map(x);
        const auto forward = [&](const Vec3d& xi) {
            Vec3d p(0.0);
            for (int a = 0; a < 8; ++a) {
                double n = 1.0;
                for (int k = 0; k < 3; ++k) n *= kHexCorner[a][k] ? xi[k] : 1.0 - xi[k];
                p += n * x[a];
            }
            return p;
        };
        for (int k = 0; k < 10; ++k) {
            const Vec3d truth(unit(rng), unit(rng), unit(rng));
            Vec3d xi(0.5);
            ASSERT_TRUE(map.invert(forward(truth), xi)) << trial;
            EXPECT_LT((xi - truth).length(), 1e-9);
        }
        Vec3d xi(0.5);
        EXPECT_FALSE(map.invert(forward(Vec3d(1.3, 0.5, 0.5)), xi));
        xi = Vec3d(0.5);
        EXPECT_FALSE(map.invert(forward(Vec3d(0.5, -0.2, 0.5)), xi));
    }
}

// The pulled-back level set of a sphere under an affine lattice map (which the trilinear FFD
// reproduces exactly) has its zero set on the mapped sphere, the ellipsoid, and the
// incremental PulledBackLevelSet agrees with the one-shot pull-back.
TEST(Sim, PullBackOfASphereUnderAnAffineMapIsTheEllipsoid) {
    const double r = 40.0, voxel = 1.0;
    auto sphere = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(r), openvdb::Vec3f(0.0f), float(voxel), 3.0f);
    const HexLattice L = HexLattice::fromLevelSet(*sphere, 10.0);
    // x -> A x + t with a stretch along x and a shear, a map the FFD reproduces exactly.
    Eigen::Matrix3d A;
    A << 1.25, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.05, 0.9;
    const Vec3d t(3.0, -2.0, 1.0);
    std::vector<Vec3d> moved(L.nodeCount());
    for (std::size_t n = 0; n < L.nodeCount(); ++n) moved[n] = apply(A, L.restPositions()[n]) + t;
    PullBackReport rep;
    const auto pulled = pullBackLevelSet(*sphere, L, moved, {}, &rep);
    EXPECT_EQ(rep.movedElements, L.elementCount());
    const Eigen::Matrix3d Ainv = A.inverse();
    // Every active voxel's value is the rest distance at its pre-image A^-1 (x - t).
    double worst = 0.0;
    std::size_t checked = 0;
    for (auto v = pulled->cbeginValueOn(); v; ++v) {
        const Vec3d x = pulled->indexToWorld(v.getCoord());
        const Vec3d X = apply(Ainv, x - t);
        if (X.length() > r + 2.0 || X.length() < r - 2.0) continue;  // inside the rest band
        worst = std::max(worst, std::abs(double(*v) - (X.length() - r)));
        ++checked;
    }
    EXPECT_GT(checked, 10000u);
    EXPECT_LT(worst, 0.05 * voxel);  // trilinear sampling of the rest level set
    // Signs far from the surface: centre inside, a point beyond the ellipsoid outside.
    const auto acc = pulled->getConstAccessor();
    EXPECT_LT(acc.getValue(openvdb::Coord::round(pulled->worldToIndex(t))), 0.0f);
    EXPECT_GT(
        acc.getValue(openvdb::Coord::round(pulled->worldToIndex(apply(A, Vec3d(r + 8, 0, 0)) + t))),
        0.0f);
    // Inside the rest sphere's image but outside the rest sphere: negative (the old band moved).
    EXPECT_LT(
        acc.getValue(openvdb::Coord::round(pulled->worldToIndex(apply(A, Vec3d(r - 5, 0, 0)) + t))),
        0.0f);

    // The incremental object, moved in two steps, ends within its tolerance of the one-shot.
    PullBackOptions po;
    po.movedToleranceMm = 0.05;
    PulledBackLevelSet inc(sphere, L, po);
    std::vector<Vec3d> half(L.nodeCount());
    for (std::size_t n = 0; n < L.nodeCount(); ++n)
        half[n] = 0.5 * (L.restPositions()[n] + moved[n]);
    EXPECT_GT(inc.update(half).deepElements, 0u);  // the interior takes the short cut
    inc.update(moved);
    // Signs everywhere, the deep interior included: inside the ellipsoid (pre-image within
    // the sphere, clear of the band) negative, outside positive.
    std::size_t wrong = 0, tested = 0;
    const auto iacc = inc.grid()->getConstAccessor();
    for (int i = -70; i <= 70; i += 2)
        for (int j = -60; j <= 60; j += 2)
            for (int k = -60; k <= 60; k += 2) {
                const Vec3d x(i, j, k);
                const double R = apply(Ainv, x - t).length();
                if (std::abs(R - r) < 2.0) continue;
                const float v = iacc.getValue(openvdb::Coord::round(inc.grid()->worldToIndex(x)));
                wrong += (R < r) != (v < 0.0f);
                ++tested;
            }
    EXPECT_GT(tested, 50000u);
    EXPECT_EQ(wrong, 0u);
    double diff = 0.0;  // over the band of the images (rest band voxels of empty cells, which
                        // no element maps, may be cleared by one and kept by the other)
    for (auto v = pulled->cbeginValueOn(); v; ++v)
        if (std::abs(*v) < 2.0f)
            diff = std::max(diff, double(std::abs(*v - inc.grid()->tree().getValue(v.getCoord()))));
    EXPECT_LT(diff, 1e-4);
    EXPECT_EQ(inc.update(moved).movedElements, 0u);  // nothing moved since
}

// A motion of part of the lattice, there and part of the way back: the incremental level set
// (which clears and refills the elements it mapped before from their kept images) agrees with
// the one-shot pull-back of each state.
TEST(Sim, IncrementalPullBackOfALocalMotionMatchesTheOneShot) {
    const double r = 30.0;
    auto sphere = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(r), openvdb::Vec3f(0.0f), 1.0f, 3.0f);
    const HexLattice L = HexLattice::fromLevelSet(*sphere, 8.0);
    // A smooth outward bulge of the x > 0 side, zero (and so no motion) for x <= 0.
    const auto bulge = [&](double amount) {
        std::vector<Vec3d> p(L.nodeCount());
        for (std::size_t n = 0; n < L.nodeCount(); ++n) {
            const Vec3d X = L.restPositions()[n];
            const double w = X[0] > 0.0 ? amount * X[0] / (r + 10.0) : 0.0;
            p[n] = X + Vec3d(w * 6.0, w * 0.1 * X[1], 0.0);
        }
        return p;
    };
    PullBackOptions po;
    po.movedToleranceMm = 0.0;  // every moved element is remapped: the states are exact
    PulledBackLevelSet inc(sphere, L, po);
    for (const double amount : {0.5, 1.0, 0.7}) {
        const auto positions = bulge(amount);
        const PullBackReport rep = inc.update(positions);
        EXPECT_GT(rep.movedElements, 0u);
        EXPECT_LT(rep.movedElements, L.elementCount());  // a local motion
        const auto oneShot = pullBackLevelSet(*sphere, L, positions, po);
        double diff = 0.0;
        std::size_t compared = 0;
        // Within a voxel of the surface: at the band's outer rim, a rest voxel outside every
        // cell that an image covered before a contraction is kept by the one-shot and cleared
        // by the incremental pull-back.
        for (auto v = oneShot->cbeginValueOn(); v; ++v)
            if (std::abs(*v) < 1.0f) {
                diff = std::max(diff,
                                double(std::abs(*v - inc.grid()->tree().getValue(v.getCoord()))));
                ++compared;
            }
        EXPECT_GT(compared, 10000u);
        EXPECT_LT(diff, 1e-4) << "bulge " << amount;
    }
}
