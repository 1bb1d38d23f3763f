#include "libfemo/surface/poisson.h"

#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/PoissonSolver.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/Sparse>
#include <cmath>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/text.h"
#include "libfemo/core/transform.h"
#include "libfemo/surface/normals.h"

namespace femo::surface {

namespace {
/// Trilinear stencil of a continuous index position: 8 voxels and weights.
struct Stencil {
    openvdb::Coord base;
    double w[8];
    Stencil(const openvdb::Vec3d& u) {
        base = openvdb::Coord::floor(u);
        const openvdb::Vec3d t = u - base.asVec3d();
        for (int c = 0; c < 8; ++c) {
            w[c] = ((c & 4) ? t[0] : 1 - t[0]) * ((c & 2) ? t[1] : 1 - t[1]) *
                   ((c & 1) ? t[2] : 1 - t[2]);
        }
    }
    openvdb::Coord corner(int c) const {
        return base + openvdb::Coord((c >> 2) & 1, (c >> 1) & 1, c & 1);
    }
};
}  // namespace

openvdb::FloatGrid::Ptr screenedPoisson(const PointSamples& samples, const PoissonOptions& options,
                                        PoissonStats* stats,
                                        openvdb::util::NullInterrupter* interrupter) {
    if (samples.empty())
        throw InvalidInput(Subject::none(), "no samples for the Poisson reconstruction");
    if (!(options.voxelMm > 0.0))
        throw InvalidInput(Subject::parameter("voxelMm"), "must be positive");
    const double D = options.voxelMm;
    auto xform = femo::makeIsotropicTransform(D);

    // Domain: sample voxels dilated by the band.
    openvdb::BoolTree domain(false);
    {
        openvdb::tree::ValueAccessor<openvdb::BoolTree> acc(domain);
        for (const auto& p : samples.points)
            acc.setValueOn(openvdb::Coord::floor(xform->worldToIndex(p)), true);
    }
    openvdb::tools::dilateActiveValues(domain, std::max(options.bandVoxels, 2),
                                       openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
    checkInterrupt(interrupter);
    auto indexTree = openvdb::tools::poisson::createIndexTree(domain);
    const std::size_t n = domain.activeVoxelCount();
    using IdxTree = openvdb::BoolTree::ValueConverter<openvdb::tools::poisson::VIndex>::Type;
    openvdb::tree::ValueAccessor<const IdxTree> idx(*indexTree);
    auto indexOf = [&](const openvdb::Coord& c) -> long {
        openvdb::tools::poisson::VIndex v;
        return idx.probeValue(c, v) ? long(v) : -1L;
    };

    std::vector<Eigen::Triplet<double>> triplets;
    triplets.reserve(n * 7 + samples.size() * 64);
    Eigen::VectorXd b = Eigen::VectorXd::Zero(long(n));
    std::vector<openvdb::Coord> coordOf(n);
    for (auto it = indexTree->cbeginValueOn(); it; ++it) coordOf[std::size_t(*it)] = it.getCoord();

    // Laplacian: E1 = sum_f D (chi_j - chi_i - D V_f)^2 over faces inside the domain.
    for (std::size_t i = 0; i < n; ++i) {
        for (int a = 0; a < 3; ++a) {
            openvdb::Coord cj = coordOf[i];
            cj[a] += 1;
            const long j = indexOf(cj);
            if (j < 0) continue;
            triplets.emplace_back(long(i), long(i), D);
            triplets.emplace_back(j, j, D);
            triplets.emplace_back(long(i), j, -D);
            triplets.emplace_back(j, long(i), -D);
        }
    }
    // Divergence term: each sample's -a n / D^3 splatted on the staggered faces (face a of voxel
    // i sits at i + e_a / 2); the face's b contribution is +D^2 V at j, -D^2 V at i.
    double totalArea = 0.0;
    for (std::size_t s = 0; s < samples.size(); ++s) {
        const openvdb::Vec3d u = xform->worldToIndex(samples.points[s]);
        const double area = samples.areas.empty() ? 1.0 : samples.areas[s];
        totalArea += area;
        const openvdb::Vec3d V = -area * samples.normals[s] / (D * D * D);
        for (int a = 0; a < 3; ++a) {
            openvdb::Vec3d ua = u;
            ua[a] -= 0.5;
            const Stencil st(ua);
            for (int c = 0; c < 8; ++c) {
                const openvdb::Coord ci = st.corner(c);
                openvdb::Coord cj = ci;
                cj[a] += 1;
                const long i = indexOf(ci), j = indexOf(cj);
                if (i < 0 || j < 0) continue;
                const double val = D * D * st.w[c] * V[a];
                b[j] += val;
                b[i] -= val;
            }
        }
        // Screening: (alpha a / D) (B.chi - 1/2)^2.
        const Stencil st(u);
        const double alpha = options.screening * area / D;
        long id[8];
        for (int c = 0; c < 8; ++c) id[c] = indexOf(st.corner(c));
        for (int c = 0; c < 8; ++c) {
            if (id[c] < 0) continue;
            b[id[c]] += alpha * 0.5 * st.w[c];
            for (int e = 0; e < 8; ++e) {
                if (id[e] < 0) continue;
                triplets.emplace_back(id[c], id[e], alpha * st.w[c] * st.w[e]);
            }
        }
    }
    checkInterrupt(interrupter);
    const long N = static_cast<long>(n);
    Eigen::SparseMatrix<double> A(N, N);
    A.setFromTriplets(triplets.begin(), triplets.end());
    triplets.clear();
    triplets.shrink_to_fit();

    // Initial guess: the tangent-plane indicator of the nearest sample, ramped over 2 voxels.
    Eigen::VectorXd x(N);
    {
        PointIndex index(samples.points);
        std::vector<std::uint32_t> nb;
        std::vector<double> d2;
        for (std::size_t i = 0; i < n; ++i) {
            const openvdb::Vec3d q = xform->indexToWorld(coordOf[i]);
            index.knn(q, 1, nb, d2);
            const double sd = samples.normals[nb[0]].dot(q - samples.points[nb[0]]);
            x[long(i)] = std::clamp(0.5 - sd / (4.0 * D), 0.0, 1.0);
        }
    }
    Eigen::ConjugateGradient<Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper> cg;
    cg.setTolerance(options.tolerance);
    cg.setMaxIterations(options.maxIterations);
    cg.compute(A);
    if (cg.info() != Eigen::Success)
        throw SolverError(Subject::none(), "Poisson system setup failed");
    x = cg.solveWithGuess(b, x);
    if (cg.info() != Eigen::Success && !(cg.error() < 1e-3)) {
        throw SolverError(Subject::none(),
                          "Poisson conjugate gradients did not converge (residual " +
                              formatNumber(cg.error()) + ")");
    }
    if (stats) {
        stats->unknowns = n;
        stats->iterations = int(cg.iterations());
        stats->residual = cg.error();
    }
    checkInterrupt(interrupter);

    // g = 1/2 - chi: negative inside; contour g = 0 and convert to a level set at output voxel.
    auto g = openvdb::FloatGrid::create(0.5f);
    g->setTransform(xform);
    {
        auto acc = g->getAccessor();
        for (std::size_t i = 0; i < n; ++i) acc.setValue(coordOf[i], float(0.5 - x[long(i)]));
    }
    openvdb::tools::signedFloodFill(g->tree());
    const TriangleMesh mesh = femo::meshFromLevelSet(*g, 0.0);
    if (mesh.empty()) throw SolverError(Subject::none(), "Poisson indicator has no 1/2 crossing");
    (void)totalArea;
    return femo::levelSetFromMesh(mesh, options.outputVoxelMm, options.halfWidthVoxels);
}

}  // namespace femo::surface
