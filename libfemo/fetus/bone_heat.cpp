#include "libfemo/fetus/bone_heat.h"

#include <openvdb/math/Ray.h>
#include <openvdb/tools/RayIntersector.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <numeric>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/point_index.h"
#include "libfemo/core/progress.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/sim/sparse_cholesky.h"

namespace femo::fetus {

namespace {
using Clock = std::chrono::steady_clock;
/// The bone-heat solve on @a mesh itself (steps 1-5 of boneHeatWeights()).
SkinWeights solveBoneHeat(const TriangleMesh& mesh, const Armature& armature,
                          const openvdb::FloatGrid* levelSet, const BoneHeatOptions& options,
                          BoneHeatReport& rep, openvdb::util::NullInterrupter* interrupter);
}  // namespace

SkinWeights interpolateWeights(const std::vector<openvdb::Vec3s>& sourcePoints,
                               const SkinWeights& source,
                               const std::vector<openvdb::Vec3s>& targets, const Armature& armature,
                               int neighbours, const std::array<bool, kBoneCount>* allowed) {
    if (sourcePoints.size() != source.size() || sourcePoints.empty())
        throw InvalidInput(Subject::object("skin weights"), "no source weights to interpolate");
    const int k = std::clamp(neighbours, 1, 32);
    std::vector<openvdb::Vec3d> sites(sourcePoints.begin(), sourcePoints.end());
    const PointIndex index(sites);
    SkinWeights out;
    out.bones.resize(targets.size());
    out.weights.resize(targets.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, targets.size(), 2048), [&](const auto& r) {
        std::vector<std::uint32_t> idx;
        std::vector<double> d2;
        for (std::size_t v = r.begin(); v != r.end(); ++v) {
            index.knn(openvdb::Vec3d(targets[v]), std::size_t(k), idx, d2);
            const std::size_t found = idx.size();
            std::array<double, kBoneCount> w{};
            for (std::size_t n = 0; n < found; ++n) {
                // Inverse distance, with a floor so a coincident point takes its source's weights.
                const double iw = 1.0 / std::max(d2[n], 1e-8);
                for (int s = 0; s < SkinWeights::kMaxInfluences; ++s) {
                    const int j = source.bones[idx[n]][s];
                    if (source.weights[idx[n]][s] > 0.f && (!allowed || (*allowed)[j]))
                        w[j] += iw * source.weights[idx[n]][s];
                }
            }
            std::array<std::pair<double, int>, kBoneCount> order;
            for (int j = 0; j < kBoneCount; ++j) order[j] = {-w[j], j};
            std::partial_sort(order.begin(), order.begin() + SkinWeights::kMaxInfluences,
                              order.end());
            double kept = 0;
            for (int s = 0; s < SkinWeights::kMaxInfluences; ++s) kept += -order[s].first;
            auto& bo = out.bones[v];
            auto& wo = out.weights[v];
            bo.fill(0);
            wo.fill(0.f);
            if (!(kept > 0)) {
                int best = 0;
                double bestD = 1e300;
                for (int j = 0; j < kBoneCount; ++j) {
                    if (allowed && !(*allowed)[j]) continue;
                    const double d = distanceToSegment(toEigen(targets[v]), armature.bones[j].joint,
                                                       armature.bones[j].end);
                    if (d < bestD) bestD = d, best = j;
                }
                bo[0] = std::uint8_t(best);
                wo[0] = 1.f;
                continue;
            }
            for (int s = 0; s < SkinWeights::kMaxInfluences; ++s) {
                bo[s] = std::uint8_t(order[s].second);
                wo[s] = float(-order[s].first / kept);
            }
        }
    });
    return out;
}

float SkinWeights::weight(std::size_t v, int j) const {
    for (int k = 0; k < kMaxInfluences; ++k)
        if (weights[v][k] > 0.f && bones[v][k] == j) return weights[v][k];
    return 0.f;
}

double distanceToSegment(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                         const Eigen::Vector3d& b, Eigen::Vector3d* closest) {
    const Eigen::Vector3d ab = b - a;
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    const Eigen::Vector3d q = a + t * ab;
    if (closest) *closest = q;
    return (p - q).norm();
}

void cotangentLaplacian(const TriangleMesh& mesh, Eigen::SparseMatrix<double>& C,
                        Eigen::VectorXd& areas) {
    const std::size_t n = mesh.points.size();
    areas = Eigen::VectorXd::Zero(Eigen::Index(n));
    std::vector<Eigen::Triplet<double>> t;
    t.reserve(mesh.triangles.size() * 12);
    for (const auto& tri : mesh.triangles) {
        const Eigen::Vector3d p[3] = {toEigen(mesh.points[tri[0]]), toEigen(mesh.points[tri[1]]),
                                      toEigen(mesh.points[tri[2]])};
        const double area2 = (p[1] - p[0]).cross(p[2] - p[0]).norm();
        // A zero-area face has no cotangents; it contributes nothing to the Dirichlet energy.
        if (!(area2 > 1e-10)) continue;
        for (int k = 0; k < 3; ++k) {
            const int i = int(tri[(k + 1) % 3]), j = int(tri[(k + 2) % 3]);
            const Eigen::Vector3d u = p[(k + 1) % 3] - p[k], v = p[(k + 2) % 3] - p[k];
            const double w = 0.5 * u.dot(v) / area2;  // (cot of the angle at k) / 2
            t.emplace_back(i, j, w);
            t.emplace_back(j, i, w);
            t.emplace_back(i, i, -w);
            t.emplace_back(j, j, -w);
            areas[tri[k]] += area2 / 6.0;  // a third of the triangle's area
        }
    }
    C.resize(Eigen::Index(n), Eigen::Index(n));
    C.setFromTriplets(t.begin(), t.end());
}

std::vector<int> vertexComponents(const TriangleMesh& mesh, int* count) {
    std::vector<int> parent(mesh.points.size());
    std::iota(parent.begin(), parent.end(), 0);
    const auto find = [&](int x) {
        while (parent[x] != x) x = parent[x] = parent[parent[x]];
        return x;
    };
    for (const auto& tri : mesh.triangles)
        for (int k = 1; k < 3; ++k) {
            const int a = find(int(tri[0])), b = find(int(tri[k]));
            if (a != b) parent[std::max(a, b)] = std::min(a, b);
        }
    std::vector<int> id(parent.size(), -1), comp(parent.size());
    int next = 0;
    for (std::size_t v = 0; v < parent.size(); ++v) {
        const int r = find(int(v));
        if (id[r] < 0) id[r] = next++;
        comp[v] = id[r];
    }
    if (count) *count = next;
    return comp;
}

SkinWeights boneHeatWeights(const TriangleMesh& mesh, const Armature& armature,
                            const openvdb::FloatGrid* levelSet, const BoneHeatOptions& options,
                            BoneHeatReport* report, openvdb::util::NullInterrupter* interrupter) {
    if (mesh.empty()) throw InvalidInput(Subject::object("fetal envelope"), "the mesh is empty");
    if (!(options.solveVoxelMm >= 0))
        throw InvalidInput(Subject::parameter("solveVoxelMm"), "must be >= 0");
    BoneHeatReport rep;
    SkinWeights out;
    if (levelSet && options.solveVoxelMm > levelSet->voxelSize()[0] * 1.01) {
        // Solve on the envelope rebuilt at the coarser voxel, then interpolate.
        auto t0 = Clock::now();
        const openvdb::FloatGrid::Ptr coarse =
            shape::resampledLevelSet(*levelSet, options.solveVoxelMm);
        const TriangleMesh solveMesh = meshFromLevelSet(*coarse);
        rep.remeshSeconds = secondsSince(t0);
        if (solveMesh.empty())
            throw InvalidInput(Subject::object("fetal envelope"), "empty at the solve voxel");
        const SkinWeights coarseWeights =
            solveBoneHeat(solveMesh, armature, coarse.get(), options, rep, interrupter);
        t0 = Clock::now();
        out = interpolateWeights(solveMesh.points, coarseWeights, mesh.points, armature, 4);
        rep.transferSeconds = secondsSince(t0);
        rep.vertices = mesh.points.size();
        int components = 0;
        vertexComponents(mesh, &components);
        rep.components = std::size_t(components);
    } else {
        out = solveBoneHeat(mesh, armature, levelSet, options, rep, interrupter);
    }
    if (report) *report = rep;
    return out;
}

namespace {
SkinWeights solveBoneHeat(const TriangleMesh& mesh, const Armature& armature,
                          const openvdb::FloatGrid* levelSet, const BoneHeatOptions& options,
                          BoneHeatReport& rep, openvdb::util::NullInterrupter* interrupter) {
    if (mesh.empty()) throw InvalidInput(Subject::object("fetal envelope"), "the mesh is empty");
    if (options.visibility && !levelSet)
        throw InvalidInput(Subject::object("levelSet"),
                           "the visibility test needs the mesh's level set");
    if (levelSet) requireLevelSet(*levelSet, Subject::object("fetal envelope"));
    if (options.maxInfluences < 1 || options.maxInfluences > SkinWeights::kMaxInfluences)
        throw InvalidInput(Subject::parameter("maxInfluences"), "must be 1 to 4");
    if (!(options.heat > 0)) throw InvalidInput(Subject::parameter("heat"), "must be positive");
    if (!(options.pruneBelow >= 0 && options.pruneBelow < 0.5f))
        throw InvalidInput(Subject::parameter("pruneBelow"), "must lie in [0, 0.5)");
    const std::size_t n = mesh.points.size();
    rep.vertices = n;
    rep.solveVertices = n;

    // 1. The nearest visible bone of every vertex: distances to the 21 segments, the nearest few
    // tested by a ray from the bone's closest point to the vertex, stopped one voxel short of
    // the vertex (which lies on the zero crossing itself).
    auto t0 = Clock::now();
    std::vector<int> nearestBone(n);
    std::vector<double> nearestDist(n);
    std::vector<char> sawBone(n, 0);
    const int candidates = std::clamp(options.visibilityCandidates, 1, kBoneCount);
    const double voxel = levelSet ? levelSet->voxelSize()[0] : 0.0;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4096), [&](const auto& range) {
        using Intersector = openvdb::tools::LevelSetRayIntersector<openvdb::FloatGrid>;
        std::unique_ptr<Intersector> intersector;
        if (options.visibility) intersector = std::make_unique<Intersector>(*levelSet);
        std::array<std::pair<double, int>, kBoneCount> order;
        std::array<Eigen::Vector3d, kBoneCount> closest;
        for (std::size_t v = range.begin(); v != range.end(); ++v) {
            const Eigen::Vector3d p = toEigen(mesh.points[v]);
            for (int j = 0; j < kBoneCount; ++j)
                order[j] = {distanceToSegment(p, armature.bones[j].joint, armature.bones[j].end,
                                              &closest[j]),
                            j};
            std::partial_sort(order.begin(), order.begin() + candidates, order.end());
            nearestBone[v] = order[0].second;
            nearestDist[v] = order[0].first;
            if (!options.visibility) {
                sawBone[v] = 1;
                continue;
            }
            for (int c = 0; c < candidates; ++c) {
                const auto [d, j] = order[c];
                if (d <= 1.5 * voxel) {  // the bone touches the skin here: visible
                    nearestBone[v] = j, nearestDist[v] = d, sawBone[v] = 1;
                    break;
                }
                const Eigen::Vector3d dir = (p - closest[j]) / d;
                const openvdb::math::Ray<double> ray(
                    openvdb::Vec3d(closest[j][0], closest[j][1], closest[j][2]),
                    openvdb::Vec3d(dir[0], dir[1], dir[2]), 0.0, d - voxel);
                double hit = 0;
                if (!intersector->intersectsWS(ray, hit)) {
                    nearestBone[v] = j, nearestDist[v] = d, sawBone[v] = 1;
                    break;
                }
            }
        }
    });
    rep.visibilitySeconds = secondsSince(t0);
    checkInterrupt(interrupter);

    // 2. Components; a component where no vertex sees a bone takes the nearest bone everywhere
    // (already the fallback of each of its vertices).
    int components = 0;
    const std::vector<int> comp = vertexComponents(mesh, &components);
    rep.components = std::size_t(components);
    std::vector<char> componentSees(std::size_t(components), 0);
    for (std::size_t v = 0; v < n; ++v) {
        if (sawBone[v])
            componentSees[comp[v]] = 1;
        else
            ++rep.verticesSeeingNoBone;
    }
    rep.componentsSeeingNoBone =
        std::size_t(std::count(componentSees.begin(), componentSees.end(), 0));

    // 3. The system, symmetric through the lumped areas A: (-C + A H) w_j = A H p_j.
    t0 = Clock::now();
    Eigen::SparseMatrix<double> C;
    Eigen::VectorXd areas;
    cotangentLaplacian(mesh, C, areas);
    const double meanArea = std::max(areas.sum() / double(n), 1e-12);
    Eigen::VectorXd ah = Eigen::VectorXd::Zero(Eigen::Index(n));
    for (std::size_t v = 0; v < n; ++v) {
        // A vertex on a bone (d ~ 0) is held to it; the floor keeps H finite. An isolated
        // vertex (no face) gets the mean area so its row still holds it to its bone.
        const double d = std::max(nearestDist[v], 1e-3);
        const double a = areas[Eigen::Index(v)] > 0 ? areas[Eigen::Index(v)] : meanArea;
        ah[Eigen::Index(v)] = a * options.heat / (d * d);
    }
    Eigen::SparseMatrix<double> heat{Eigen::Index(n), Eigen::Index(n)};
    {
        std::vector<Eigen::Triplet<double>> d;
        d.reserve(n);
        for (std::size_t v = 0; v < n; ++v)
            d.emplace_back(Eigen::Index(v), Eigen::Index(v), ah[Eigen::Index(v)]);
        heat.setFromTriplets(d.begin(), d.end());
    }
    const Eigen::SparseMatrix<double> A = heat - C;
    Eigen::MatrixXd B = Eigen::MatrixXd::Zero(Eigen::Index(n), kBoneCount);
    for (std::size_t v = 0; v < n; ++v) B(Eigen::Index(v), nearestBone[v]) = ah[Eigen::Index(v)];
    rep.laplacianSeconds = secondsSince(t0);
    checkInterrupt(interrupter);

    // 4. One factorisation (block diagonal over the components: each solved on its own), all
    // 21 right-hand sides from it.
    t0 = Clock::now();
    sim::SparseCholesky chol;
    chol.factorize(A, "bone-heat system");
    rep.backend = chol.backend();
    rep.factorSeconds = secondsSince(t0);
    checkInterrupt(interrupter);
    t0 = Clock::now();
    const Eigen::MatrixXd W = chol.solve(B);
    rep.solveSeconds = secondsSince(t0);

    // 5. Clamp to [0, 1], keep the largest, prune the small, renormalise.
    SkinWeights out;
    out.bones.resize(n);
    out.weights.resize(n);
    const int keep = options.maxInfluences;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4096), [&](const auto& range) {
        std::array<std::pair<double, int>, kBoneCount> w;
        for (std::size_t v = range.begin(); v != range.end(); ++v) {
            for (int j = 0; j < kBoneCount; ++j)
                w[j] = {-std::clamp(W(Eigen::Index(v), j), 0.0, 1.0), j};  // descending
            std::partial_sort(w.begin(), w.begin() + keep, w.end());
            double sum = 0;
            int used = 0;
            for (int k = 0; k < keep; ++k)
                if (-w[k].first >= options.pruneBelow && -w[k].first > 0)
                    sum += -w[k].first, ++used;
            auto& bo = out.bones[v];
            auto& wo = out.weights[v];
            bo.fill(0);
            wo.fill(0.f);
            if (used == 0) {  // every weight pruned: the nearest bone alone
                bo[0] = std::uint8_t(nearestBone[v]);
                wo[0] = 1.f;
                continue;
            }
            for (int k = 0; k < used; ++k) {
                bo[k] = std::uint8_t(w[k].second);
                wo[k] = float(-w[k].first / sum);
            }
        }
    });
    return out;
}
}  // namespace

}  // namespace femo::fetus
