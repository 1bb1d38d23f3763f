#include "libfemo/fetus/reposition.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/FastSweeping.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <openvdb/tools/ValueTransformer.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <Eigen/Dense>
#include <chrono>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/text.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"

namespace femo::fetus {

namespace {

using Clock = std::chrono::steady_clock;
constexpr int kFetalBody = 20, kFluid = 12, kCord = 13, kPlacenta = 11, kWall = 10,
              kSecondFetus = 40;
constexpr int kAxialBones = 5;  // pelvis, abdomen, thorax, neck, head: kBones[0..4]

openvdb::FloatGrid::Ptr levelSetOf(const openvdb::GridPtrVec& grids, int tissue) {
    for (const auto& g : grids)
        if (tissueIdOf(*g) == tissue)
            if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g); f && isLevelSet(*f)) return f;
    return nullptr;
}

/// Trilinear samples and central-difference gradients of a level set in world space; one per
/// thread (the accessor caches).
struct Probe {
    const openvdb::FloatGrid* grid;
    openvdb::FloatGrid::ConstAccessor acc;
    double h;
    explicit Probe(const openvdb::FloatGrid& g)
        : grid(&g), acc(g.getConstAccessor()), h(0.5 * g.voxelSize()[0]) {}
    double operator()(const Eigen::Vector3d& p) {
        const openvdb::Vec3d i = grid->worldToIndex(toVdb(p));
        return openvdb::tools::BoxSampler::sample(acc, i);
    }
    Eigen::Vector3d gradient(const Eigen::Vector3d& p) {
        Eigen::Vector3d g;
        for (int k = 0; k < 3; ++k) {
            Eigen::Vector3d a = p, b = p;
            a[k] += h;
            b[k] -= h;
            g[k] = ((*this)(a) - (*this)(b)) / (2 * h);
        }
        return g;
    }
};

/// The same grid on @a xform's voxels (level sets of one UFU share a transform; a user's may not).
openvdb::FloatGrid::Ptr onTransform(const openvdb::FloatGrid::Ptr& g,
                                    const openvdb::math::Transform& xform) {
    if (g->transform() == xform) return g;
    return openvdb::tools::levelSetRebuild(*g, 0.f, 3.f, 3.f, &xform);
}

openvdb::FloatGrid::Ptr widened(const openvdb::FloatGrid& g, double v, double outsideMm,
                                double insideMm) {
    return shape::widenedLevelSet(g, v, outsideMm, insideMm);
}

/// A level set copy that keeps @a like's name, class and metadata.
openvdb::FloatGrid::Ptr stampedLike(openvdb::FloatGrid::Ptr g, const openvdb::GridBase& like) {
    g->setName(like.getName());
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    for (auto it = like.beginMeta(); it != like.endMeta(); ++it)
        g->insertMeta(it->first, *it->second);
    g->insertMeta(meta::kSource, openvdb::StringMetadata("femo pose"));
    return g;
}

/// Weights of organ points on the axial bones (reposition.h, "Organs"): inverse distance to
/// each bone segment to the fourth power (Shepard 1968), the largest four kept, normalised.
SkinWeights axialBoneWeights(const std::vector<openvdb::Vec3s>& points, const Armature& arm) {
    SkinWeights out;
    out.bones.resize(points.size());
    out.weights.resize(points.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 4096), [&](const auto& r) {
        for (std::size_t v = r.begin(); v != r.end(); ++v) {
            std::array<std::pair<double, int>, kAxialBones> w;
            for (int j = 0; j < kAxialBones; ++j) {
                const double d = std::max(
                    distanceToSegment(toEigen(points[v]), arm.bones[j].joint, arm.bones[j].end),
                    1e-3);
                w[j] = {-1.0 / (d * d * d * d), j};  // sorted ascending: largest first
            }
            std::sort(w.begin(), w.end());
            double kept = 0;
            for (int s = 0; s < SkinWeights::kMaxInfluences; ++s) kept -= w[s].first;
            for (int s = 0; s < SkinWeights::kMaxInfluences; ++s) {
                out.bones[v][s] = std::uint8_t(w[s].second);
                out.weights[v][s] = float(-w[s].first / kept);
            }
        }
    });
    return out;
}

/// Voxels of @a organ (interior) that lie outside @a envelope: count.
std::int64_t voxelsOutside(const openvdb::FloatGrid& organ, const openvdb::FloatGrid& envelope) {
    using Range = openvdb::tree::IteratorRange<openvdb::FloatGrid::TreeType::LeafCIter>;
    return tbb::parallel_reduce(
        Range(organ.tree().cbeginLeaf()), std::int64_t(0),
        [&](Range& r, std::int64_t n) {
            auto acc = envelope.getConstAccessor();
            for (; r; ++r)
                for (auto v = r.iterator()->cbeginValueOn(); v; ++v) {
                    if (!(*v < 0.f)) continue;
                    const openvdb::Vec3d w = organ.indexToWorld(v.getCoord());
                    if (openvdb::tools::BoxSampler::sample(acc, envelope.worldToIndex(w)) > 0.0)
                        ++n;
                }
            return n;
        },
        std::plus<>());
}

/// Interior voxel positions of a level set (world mm) and their values.
void interiorVoxels(const openvdb::FloatGrid& g, std::vector<Eigen::Vector3d>& pts) {
    for (auto v = g.cbeginValueOn(); v; ++v)
        if (*v < 0.f) pts.push_back(toEigen(g.indexToWorld(v.getCoord())));
}

}  // namespace

double leastClearance(const std::vector<openvdb::Vec3s>& points, const openvdb::FloatGrid& levelSet,
                      openvdb::Vec3d* where) {
    struct Best {
        double phi = -1e300;
        std::size_t at = 0;
    };
    const Best b = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, points.size(), 8192), Best{},
        [&](const auto& r, Best best) {
            Probe probe(levelSet);
            for (std::size_t v = r.begin(); v != r.end(); ++v) {
                const double phi = probe(toEigen(points[v]));
                if (phi > best.phi || (phi == best.phi && v < best.at)) best = {phi, v};
            }
            return best;
        },
        [](const Best& a, const Best& c) {
            return (a.phi > c.phi || (a.phi == c.phi && a.at < c.at)) ? a : c;
        });
    if (where && !points.empty()) *where = openvdb::Vec3d(points[b.at]);
    return -b.phi;
}

Eigen::Vector3d uterusAxis(const openvdb::FloatGrid& cavity, const io::Landmarks& landmarks) {
    std::vector<Eigen::Vector3d> pts;
    interiorVoxels(cavity, pts);
    if (pts.size() < 10)
        throw InvalidInput(Subject::object("amniotic cavity"), "empty: no uterus axis");
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : pts) c += p;
    c /= double(pts.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : pts) cov += (p - c) * (p - c).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    if (eig.info() != Eigen::Success)
        throw SolverError(Subject::object("amniotic cavity"), "principal axes failed");
    Eigen::Vector3d u = eig.eigenvectors().col(2);  // largest eigenvalue last
    Eigen::Vector3d away(0, 0, 1);
    if (landmarks.has("femoral_head_left") && landmarks.has("femoral_head_right"))
        away = c - 0.5 * (toEigen(landmarks.at("femoral_head_left")) +
                          toEigen(landmarks.at("femoral_head_right")));
    return u.dot(away) < 0 ? Eigen::Vector3d(-u) : u;
}

Eigen::Isometry3d fitInside(const std::vector<openvdb::Vec3s>& points,
                            const openvdb::FloatGrid& cavity, double clearanceMm, int iterations,
                            double maxTranslationMm, double maxRotationDeg, double* least) {
    const double maxRotationRad = maxRotationDeg * M_PI / 180.0;
    // A subsample of at most ~30k points drives the fit; the caller checks all of them.
    const std::size_t stride = std::max<std::size_t>(1, points.size() / 30000);
    std::vector<Eigen::Vector3d> p;
    for (std::size_t v = 0; v < points.size(); v += stride) p.push_back(toEigen(points[v]));
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    const auto energyAt = [&](const Eigen::Isometry3d& X, Eigen::Matrix<double, 6, 6>* JtJ,
                              Eigen::Matrix<double, 6, 1>* Jtr, const Eigen::Vector3d& pivot) {
        struct Acc {
            double e = 0;
            Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
            Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
        };
        // Deterministic: floating sums in a fixed order whatever the thread count (the fit's
        // last digits otherwise moved the cord's path by centimetres between runs).
        const Acc a = tbb::parallel_deterministic_reduce(
            tbb::blocked_range<std::size_t>(0, p.size(), 2048), Acc{},
            [&](const auto& r, Acc acc) {
                Probe probe(cavity);
                for (std::size_t k = r.begin(); k != r.end(); ++k) {
                    const Eigen::Vector3d x = X * p[k];
                    const double res = probe(x) + clearanceMm;
                    if (res <= 0) continue;
                    acc.e += res * res;
                    if (!JtJ) continue;
                    const Eigen::Vector3d g = probe.gradient(x);
                    // d phi / d(omega, t) of x -> R(omega)(x - pivot) + pivot + t.
                    Eigen::Matrix<double, 6, 1> j;
                    j << (x - pivot).cross(g), g;
                    acc.A += j * j.transpose();
                    acc.b += j * res;
                }
                return acc;
            },
            [](Acc x, const Acc& y) {
                x.e += y.e;
                x.A += y.A;
                x.b += y.b;
                return x;
            });
        if (JtJ) *JtJ = a.A, *Jtr = a.b;
        return a.e;
    };
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto& x : p) centroid += x;
    centroid /= double(std::max<std::size_t>(1, p.size()));
    double mu = 1e-3;
    for (int it = 0; it < iterations; ++it) {
        const Eigen::Vector3d pivot = T * centroid;
        Eigen::Matrix<double, 6, 6> A;
        Eigen::Matrix<double, 6, 1> b;
        const double e = energyAt(T, &A, &b, pivot);
        if (e == 0) break;
        // Levenberg-Marquardt: (J^T J + mu diag) delta = -J^T r, mu adapted on success.
        bool improved = false;
        for (int tries = 0; tries < 8 && !improved; ++tries) {
            Eigen::Matrix<double, 6, 6> M = A;
            M.diagonal() += mu * (A.diagonal().array() + 1e-9).matrix();
            const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(M);
            if (ldlt.info() != Eigen::Success)
                throw SolverError(Subject::object("cavity fit"), "step failed");
            const Eigen::Matrix<double, 6, 1> d = -ldlt.solve(b);
            Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
            const double angle = d.head<3>().norm();
            if (angle > 0)
                step.linear() = Eigen::AngleAxisd(angle, d.head<3>() / angle).toRotationMatrix();
            step.translation() = pivot - step.linear() * pivot + d.tail<3>();
            const Eigen::Isometry3d next = step * T;
            // A small correction only: a step beyond the reach is refused like a worse one
            // (a large rotation would undo the pose, e.g. turn a transverse lie back).
            const bool inReach = Eigen::AngleAxisd(next.linear()).angle() <= maxRotationRad &&
                                 (next * centroid - centroid).norm() <= maxTranslationMm;
            if (inReach && energyAt(next, nullptr, nullptr, pivot) < e) {
                T = next;
                mu = std::max(1e-6, mu * 0.3);
                improved = true;
            } else {
                mu *= 10;
            }
        }
        if (!improved) break;
    }
    if (least) {
        std::vector<openvdb::Vec3s> moved(points.size());
        for (std::size_t v = 0; v < points.size(); ++v) {
            const Eigen::Vector3d x = T * toEigen(points[v]);
            moved[v] = openvdb::Vec3s(float(x[0]), float(x[1]), float(x[2]));
        }
        *least = leastClearance(moved, cavity);
    }
    return T;
}

namespace {

/// The report's bones and weights: each bone's dominant vertices and largest weight, and the
/// bone-heat figures.
void reportWeights(const RepositionResult& res, const BoneHeatReport& heat,
                   const RepositionOptions& options, RepositionReport& rep) {
    const Armature& arm = res.armature;
    std::array<double, kBoneCount> maxW{};
    std::array<std::size_t, kBoneCount> dominant{};
    for (std::size_t v = 0; v < res.weights.size(); ++v)
        for (int s = 0; s < SkinWeights::kMaxInfluences; ++s) {
            const int j = res.weights.bones[v][s];
            maxW[j] = std::max(maxW[j], double(res.weights.weights[v][s]));
            if (s == 0) ++dominant[j];
        }
    for (int j = 0; j < kBoneCount; ++j)
        rep.bones.push_back({.name = kBones[j].name,
                             .parent = kBones[j].parent < 0 ? "" : kBones[kBones[j].parent].name,
                             .lengthMm = arm.bones[j].length(),
                             .dominantVertices = dominant[j],
                             .maxWeight = maxW[j]});
    rep.weights = {.heat = heat,
                   .maxInfluences = options.heat.maxInfluences,
                   .pruneBelow = options.heat.pruneBelow,
                   .solveVoxelMm = options.heat.solveVoxelMm};
}

/// The cord's path from @a path (ends held): a polyline relaxed (Laplacian smoothing) away
/// from the posed fetus @a fetus (at least @a keep mm but near the umbilicus @a target) and
/// inside the cavity @a cavity (@a radius from its wall), re-spaced along its length every step.
void relaxCordPath(std::vector<Eigen::Vector3d>& path, Probe& fetus, Probe& cavity,
                   const Eigen::Vector3d& target, double radius, double keep) {
    const int n = int(path.size()) - 1;
    for (int it = 0; it < 340; ++it) {
        // The last 40 steps only project (no smoothing), so the constraints hold at the end.
        const double smoothing = it < 300 ? 0.5 : 0.0;
        std::vector<Eigen::Vector3d> next = path;
        for (int i = 1; i < n; ++i) {
            Eigen::Vector3d x = path[i] + smoothing * (0.5 * (path[i - 1] + path[i + 1]) - path[i]);
            const bool nearUmbilicus = (x - target).norm() < 3.0 * radius;
            const double df = fetus(x);
            if (!nearUmbilicus && df < keep) {
                const Eigen::Vector3d g = fetus.gradient(x);
                if (g.norm() > 1e-9) x += (keep - df) * g.normalized();
            }
            const double dc = cavity(x);
            if (dc > -radius) {
                const Eigen::Vector3d g = cavity.gradient(x);
                if (g.norm() > 1e-9) x -= (dc + radius) * g.normalized();
            }
            next[i] = x;
        }
        // Re-space by arc length so the segments stay even.
        std::vector<double> s(std::size_t(n) + 1, 0.0);
        for (int i = 1; i <= n; ++i) s[i] = s[i - 1] + (next[i] - next[i - 1]).norm();
        for (int i = 1; i < n; ++i) {
            const double want = s[n] * double(i) / n;
            int k = 1;
            while (k < n && s[k] < want) ++k;
            const double f = (want - s[k - 1]) / std::max(1e-12, s[k] - s[k - 1]);
            path[i] = next[k - 1] + f * (next[k] - next[k - 1]);
        }
    }
}

/// The state that the steps of repositionFetus() share, in the order of the steps that set it.
/// Each step is one member function; repositionFetus() calls them in order.
struct RepositionRun {
    RepositionRun(const openvdb::GridPtrVec& ufu, const io::Landmarks& landmarks,
                  const PoseRequest& request, const RepositionOptions& options,
                  openvdb::util::NullInterrupter* interrupter,
                  const openvdb::FloatGrid::Ptr& envelope)
        : ufu(ufu),
          landmarks(landmarks),
          request(request),
          options(options),
          interrupter(interrupter),
          envelope(envelope),
          xform(envelope->transform()),
          voxel(envelope->voxelSize()[0]) {
        if (const auto p = levelSetOf(ufu, kPlacenta)) placenta = onTransform(p, xform);
    }

    /// 1. Armature and weights on the envelope as segmented.
    void armatureAndWeights();
    /// 2. The cavity at the UFU's voxel, and on a coarser grid with a wide band for the fit.
    void buildCavity();
    /// 3. The pose: bones (limits), presentation, the user's root motion, IK.
    void choosePose();
    /// 4. Skin the envelope; fit it into the cavity (the correction becomes part of the root).
    void skinAndFit();
    /// 7. The posed fetus in the cavity: its clearance, where it does not fit the yielding
    /// uterus (uterus_yield.h), and the refusal of a fetus that still does not fit.
    void settleInCavity();
    /// The yielding uterus: the wall, the placenta and the cavity deformed around the posed
    /// fetus.
    void yieldToFetus();
    /// The posed envelope's level set at the UFU's voxels, and its wide-band copy.
    void posedLevelSets();
    /// 5. Envelope checks: volume, inverted faces, self-intersections.
    void checkEnvelope();
    /// 6. Posed level sets: the envelope, the organs (rigid or skinned, reposition.h).
    void poseOrgans();
    /// 6, one organ: its posed level set (in posedGrids) and mesh; its report row.
    PosedOrganReport poseOrgan(int id, const openvdb::FloatGrid::Ptr& organ,
                               const TriangleMesh& mesh);
    /// 6, the envelope's self-contact resolved with the organs inside (self_contact.h): the
    /// posed envelope's level set and mesh, and the cavity clearance of that mesh.
    void resolveContact();
    /// 6, one organ clipped to the posed envelope where it crosses it (reported).
    void clipOrgan(PosedOrganReport& o);
    /// 7. The UFU around the posed fetus: the cord re-routed, the fluid recomputed.
    void rebuildUfu();
    /// 7, the cord: re-routed from the placenta to the posed umbilicus.
    void rerouteCord(openvdb::FloatGrid::Ptr& cord, const openvdb::FloatGrid& placenta);
    /// 8. The whole UFU, posed grids in place of the originals.
    void assemble();

    // The inputs.
    const openvdb::GridPtrVec& ufu;
    const io::Landmarks& landmarks;
    const PoseRequest& request;
    const RepositionOptions& options;
    openvdb::util::NullInterrupter* interrupter;
    const openvdb::FloatGrid::Ptr envelope;
    const openvdb::math::Transform& xform;
    const double voxel;
    RepositionResult res;
    RepositionReport& rep = res.report;
    RepositionTiming& timing = rep.timing;

    // 2. The cavity.
    openvdb::FloatGrid::Ptr cavity, cavityWide;
    Eigen::Vector3d uAxis = Eigen::Vector3d::Zero();
    // 3-4. The pose, the bones' motions and the posed envelope.
    Pose pose;
    std::array<Eigen::Isometry3d, kBoneCount> G;
    TriangleMesh posed;
    // 4-6. The posed level sets.
    bool unchanged = false;
    openvdb::FloatGrid::Ptr posedEnvelope, fetusWide;
    openvdb::FloatGrid::Ptr placenta;  ///< as segmented, or yielded
    double segmentedCavityMl = 0.0;    ///< the cavity's volume as segmented
    bool mayYieldToFetus = false;      ///< not a rigid uterus, not the identity pose
    std::map<int, openvdb::FloatGrid::Ptr> posedGrids;
};

void RepositionRun::armatureAndWeights() {
    const auto t0 = Clock::now();
    res.restEnvelope = meshFromLevelSet(*envelope);
    res.armature = buildArmature(landmarks, envelope.get(), readJointLimits(options.jointLimits));
    const Armature& arm = res.armature;
    timing.mesh = secondsSince(t0);
    checkInterrupt(interrupter);
    BoneHeatReport heat;
    res.weights =
        boneHeatWeights(res.restEnvelope, arm, envelope.get(), options.heat, &heat, interrupter);
    timing.weights = heat.remeshSeconds + heat.laplacianSeconds + heat.visibilitySeconds +
                     heat.factorSeconds + heat.solveSeconds + heat.transferSeconds;
    reportWeights(res, heat, options, rep);
}

void RepositionRun::buildCavity() {
    // The cavity: fluid, fetus and cord as segmented.
    const auto t0 = Clock::now();
    // The parts share their interfaces, where the union's distance is ~0 (a seam along the
    // fetal skin): the union is rebuilt at the half-voxel iso-surface, which holds the seams
    // inside, and shifted back by the half voxel (a closing by half a voxel).
    cavity = envelope->deepCopy();
    for (int id : {kFluid, kCord})
        if (auto g = levelSetOf(ufu, id))
            openvdb::tools::csgUnion(*cavity, *onTransform(g, xform)->deepCopy());
    {
        const float half = float(0.5 * voxel);
        cavity = openvdb::tools::levelSetRebuild(*cavity, half, 3.f, 3.f, &xform);
        openvdb::tools::foreach (
            cavity->beginValueAll(),
            [half](const openvdb::FloatGrid::ValueAllIter& it) { it.setValue(*it + half); });
    }
    timing.cavityUnion = secondsSince(t0);
    segmentedCavityMl = levelSetVolume(*cavity) / 1000.0;
    cavityWide = widened(*cavity, options.cavityVoxelMm, options.maxFitTranslationMm + 5.0,
                         3.0 * options.cavityVoxelMm);
    timing.cavityWide = secondsSince(t0);
    uAxis = uterusAxis(*cavityWide, landmarks);
    timing.cavity = secondsSince(t0);
}

void RepositionRun::choosePose() {
    const Armature& arm = res.armature;
    pose = request.spec.pose;
    const std::vector<ClampedJoint> clamped = clampToLimits(arm, pose);
    if (options.strict && !clamped.empty()) {
        const auto& c = clamped.front();
        throw InvalidInput(
            Subject::object(c.bone),
            "the pose exceeds the joint limits (requested [" + formatNumber(c.requestedDeg[0]) +
                ", " + formatNumber(c.requestedDeg[1]) + ", " + formatNumber(c.requestedDeg[2]) +
                "] deg); without --strict it is clamped");
    }
    if (request.spec.absoluteRoot) {
        pose.root = *request.spec.absoluteRoot;
    } else {
        const auto requested = forwardKinematics(arm, pose);
        const Eigen::Vector3d centroid = armatureCentroid(arm, &requested);
        Eigen::Isometry3d user = Eigen::Isometry3d::Identity();
        user.linear() = request.spec.rootRotation;
        user.translation() =
            centroid - request.spec.rootRotation * centroid + request.spec.rootTranslationMm;
        pose.root = user * presentationRoot(request.spec.presentation,
                                            posedCranialAxis(arm, requested), uAxis, centroid);
    }
    if (!request.targets.empty()) rep.ik = solveIk(arm, pose, request.targets, options.ik);
    rep.jointLimitsClamped = clamped;
}

void RepositionRun::skinAndFit() {
    const auto t0 = Clock::now();
    const Armature& arm = res.armature;
    G = forwardKinematics(arm, pose);
    posed = skinMesh(res.restEnvelope, res.weights, G, options.skinning);
    // The check is on the UFU's own voxels, to within half of one (the resolution of the
    // segmentation); the fit samples the coarser wide grid and aims a quarter voxel beyond.
    // A uterus that yields gives the whole clearance; a rigid one (or the identity pose, which
    // leaves the UFU as segmented) no more than the fetus had as segmented.
    const double restClearance = leastClearance(res.restEnvelope.points, *cavity);
    const bool mayYield = !options.rigidUterus && !pose.isIdentity();
    const double wanted =
        mayYield ? options.clearanceMm : std::min(options.clearanceMm, restClearance);
    openvdb::Vec3d where;
    double finalClearance = leastClearance(posed.points, *cavity, &where);
    Eigen::Isometry3d fit = Eigen::Isometry3d::Identity();
    if (finalClearance < wanted) {  // the correction only where the pose needs it
        // The fit's own clearance (on the coarse grid) is not asked: the check below is exact.
        fit = fitInside(posed.points, *cavityWide, wanted + 0.25 * voxel, options.fitIterations,
                        options.maxFitTranslationMm, options.maxFitRotationDeg, nullptr);
        pose.root = fit * pose.root;
        G = forwardKinematics(arm, pose);
        posed = skinMesh(res.restEnvelope, res.weights, G, options.skinning);
        finalClearance = leastClearance(posed.points, *cavity, &where);
    }
    timing.skinFit = secondsSince(t0);
    const Eigen::Vector3d centroidBefore = armatureCentroid(arm, &G);  // G includes the fit
    const Eigen::Vector3d fitShift = centroidBefore - fit.inverse() * centroidBefore;
    rep.cavity = {.clearanceWantedMm = options.clearanceMm,
                  .clearanceAsSegmentedMm = restClearance,
                  .clearanceRequiredMm = wanted,
                  .leastClearanceMm = finalClearance,
                  .leastClearanceAt = where,
                  .fits = finalClearance >= wanted - 0.5 * voxel,
                  .fitRotationDeg = Eigen::AngleAxisd(fit.linear()).angle() * 180.0 / M_PI,
                  .fitCentroidShiftMm = fitShift.norm(),
                  .uterusAxis = uAxis};
    mayYieldToFetus = mayYield;
    res.pose = pose;
    res.bones = G;
}

void RepositionRun::settleInCavity() {
    // The posed fetus as the model holds it (its skin's self-contact resolved): where it does not
    // keep the clearance, the uterus yields to it.
    const double wanted = rep.cavity.clearanceRequiredMm;
    openvdb::Vec3d where;
    double c = leastClearance(posed.points, *cavity, &where);
    if (mayYieldToFetus && c < wanted - 0.5 * voxel) {
        yieldToFetus();
        c = leastClearance(posed.points, *cavity, &where);
    }
    rep.cavity.leastClearanceMm = c;
    rep.cavity.leastClearanceAt = where;
    rep.cavity.fits = c >= wanted - 0.5 * voxel;
    if (!rep.cavity.fits && !options.allowOutside) {
        const std::string why = rep.uterus.deformed
                                    ? " after the uterus yielded (its least clearance " +
                                          formatNumber(rep.uterus.leastClearanceMm) + " mm)"
                                    : "";
        throw InvalidInput(Subject::object(request.spec.name.empty() ? "pose" : request.spec.name),
                           "the posed fetus does not fit in the amniotic cavity (least "
                           "clearance " +
                               formatNumber(c) + " mm, needs " + formatNumber(wanted) + " mm)" +
                               why + "; --allow-outside keeps it");
    }
}

void RepositionRun::posedLevelSets() {
    if (!posedEnvelope)
        posedEnvelope =
            unchanged ? envelope : stampedLike(levelSetFromMesh(posed, xform, 3.f), *envelope);
    // Deep inside (the cord's path keeps away from the fetus; the uterus's load path reaches
    // as deep as the fetus pokes out of the cavity).
    if (!fetusWide) fetusWide = widened(*posedEnvelope, options.cavityVoxelMm, 10.0, 80.0);
}

void RepositionRun::yieldToFetus() {
    const auto t0 = Clock::now();
    const openvdb::FloatGrid::Ptr wall = levelSetOf(ufu, kWall);
    if (!wall) return;  // no wall to yield: the check reports the clearance as it is
    posedLevelSets();
    UterusYieldOptions yo = options.uterus;
    yo.clearanceMm = options.clearanceMm;
    UterusYieldInputs in;
    const openvdb::FloatGrid::Ptr wallHere = onTransform(wall, xform);
    in.wall = wallHere.get();
    in.placenta = placenta ? placenta.get() : nullptr;
    in.cavity = cavity.get();
    in.fetusWide = fetusWide.get();
    YieldedUterus y = yieldUterus(in, yo, interrupter);
    rep.uterus = y.report;
    if (y.report.deformed) {
        posedGrids[kWall] = stampedLike(y.wall, *wall);
        if (placenta && y.placenta) {
            placenta = stampedLike(y.placenta, *placenta);
            posedGrids[kPlacenta] = placenta;
        }
        cavity = y.cavity;
        cavityWide = widened(*cavity, options.cavityVoxelMm, options.maxFitTranslationMm + 5.0,
                             3.0 * options.cavityVoxelMm);
    }
    timing.uterus = secondsSince(t0);
}

void RepositionRun::checkEnvelope() {
    const auto t0 = Clock::now();
    const double volRest = enclosedVolume(res.restEnvelope), volPosed = enclosedVolume(posed);
    std::size_t inverted = 0;
    std::vector<std::uint8_t> moved(posed.triangles.size(), 0);
    for (std::size_t f = 0; f < posed.triangles.size(); ++f) {
        const auto& t = posed.triangles[f];
        const Eigen::Vector3d a = toEigen(res.restEnvelope.points[t[0]]),
                              b = toEigen(res.restEnvelope.points[t[1]]),
                              c = toEigen(res.restEnvelope.points[t[2]]);
        const Eigen::Vector3d a2 = toEigen(posed.points[t[0]]), b2 = toEigen(posed.points[t[1]]),
                              c2 = toEigen(posed.points[t[2]]);
        const Eigen::Vector3d n = (b - a).cross(c - a), n2 = (b2 - a2).cross(c2 - a2);
        const Eigen::Vector3d nr = G[res.weights.dominant(t[0])].linear() * n;
        if (n.norm() > 1e-12 && nr.dot(n2) < 0) ++inverted;
        // Two faces moved by one rigid motion keep their rest relation, so only pairs with a
        // face that did not move with the pelvis (the root) can cross anew: the skinned blends
        // and every bone region that turned against the trunk.
        const Eigen::Isometry3d& g = G[0];
        if ((g * a - a2).norm() + (g * b - b2).norm() + (g * c - c2).norm() > 1e-4) moved[f] = 1;
    }
    const SelfIntersectionReport si = findSelfIntersections(posed, &moved, 200000);
    const MeshReport posedTopology = analyzeMesh(posed);
    PosedEnvelopeReport& e = rep.envelope;
    e.vertices = posed.points.size();
    e.faces = posed.triangles.size();
    e.closed = posedTopology.closed;
    e.volumeRestMl = volRest / 1000.0;
    e.volumePosedMl = volPosed / 1000.0;
    e.volumeChangePercent = 100.0 * (volPosed - volRest) / volRest;
    e.invertedFaces = inverted;
    e.selfIntersections = si;
    e.skinning = options.skinning;
    timing.checks = secondsSince(t0);
}

void RepositionRun::poseOrgans() {
    const auto t0 = Clock::now();
    unchanged = pose.isIdentity();
    // A pose of the root alone moves the skin rigidly: nothing runs into itself.
    bool rigid = true;
    for (int j = 1; j < kBoneCount; ++j)
        rigid = rigid && (G[j].matrix() - G[0].matrix()).norm() < 1e-9;
    const bool resolve = !unchanged && !rigid && options.resolveSelfContact;
    if (unchanged)
        posedEnvelope = envelope;
    else if (!resolve && !posedEnvelope)  // the yielding uterus may have made it
        posedEnvelope = stampedLike(levelSetFromMesh(posed, xform, 3.f), *envelope);
    for (const auto& g : ufu) {
        const int id = tissueIdOf(*g);
        if (id <= kFetalBody || id > 28) continue;
        auto organ = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        if (!organ || !isLevelSet(*organ)) continue;
        const TriangleMesh mesh = meshFromLevelSet(*organ);
        if (mesh.empty()) continue;
        rep.organs.push_back(poseOrgan(id, organ, mesh));
        checkInterrupt(interrupter);
    }
    if (resolve) resolveContact();
    posedGrids[kFetalBody] = posedEnvelope;
    for (PosedOrganReport& o : rep.organs) clipOrgan(o);
    // The volume the model holds: the level set's (a self-overlapping skin counts once there,
    // twice in the mesh's signed volume).
    {
        const double before = levelSetVolume(*envelope), after = levelSetVolume(*posedEnvelope);
        rep.envelope.levelSetVolumeRestMl = before / 1000.0;
        rep.envelope.levelSetVolumePosedMl = after / 1000.0;
        rep.envelope.levelSetVolumeChangePercent = 100.0 * (after - before) / before;
    }
    timing.organs = secondsSince(t0) - timing.selfContact;
}

void RepositionRun::resolveContact() {
    const auto t0 = Clock::now();
    std::vector<openvdb::FloatGrid::ConstPtr> organs;
    for (const PosedOrganReport& o : rep.organs) organs.push_back(posedGrids.at(o.tissueId));
    SelfContactResult sc =
        resolveSelfContact(posed, res.restEnvelope, res.weights, G, xform,
                           levelSetVolume(*envelope), organs, options.selfContact, interrupter);
    posedEnvelope = stampedLike(sc.levelSet, *envelope);
    fetusWide = nullptr;  // the cord's path is routed around the resolved fetus
    posed = std::move(sc.mesh);
    rep.envelope.selfContact = sc.report;
    timing.selfContact = secondsSince(t0);
}

PosedOrganReport RepositionRun::poseOrgan(int id, const openvdb::FloatGrid::Ptr& organ,
                                          const TriangleMesh& mesh) {
    const SkinWeights w = axialBoneWeights(mesh.points, res.armature);
    // The bone nearest each vertex (its largest weight): an organ that spans three or more
    // bones (the spine) bends with them; a compact one moves with its own bone.
    std::array<double, kAxialBones> nearest{};
    for (std::size_t v = 0; v < w.size(); ++v) nearest[w.bones[v][0]] += 1.0;
    const int dominant = int(std::max_element(nearest.begin(), nearest.end()) - nearest.begin());
    const double share = nearest[dominant] / std::max(1.0, double(w.size()));
    int spanned = 0;
    for (double c : nearest) spanned += c >= options.spanShare * double(w.size());
    const bool rigid = spanned < 3;
    TriangleMesh moved;
    if (rigid) {
        moved.triangles = mesh.triangles;
        moved.points.resize(mesh.points.size());
        for (std::size_t v = 0; v < mesh.points.size(); ++v) {
            const Eigen::Vector3d x = G[dominant] * toEigen(mesh.points[v]);
            moved.points[v] = openvdb::Vec3s(float(x[0]), float(x[1]), float(x[2]));
        }
    } else {
        moved = skinMesh(mesh, w, G, options.skinning);
    }
    if (unchanged) {
        posedGrids[id] = organ;
    } else if (rigid) {
        // OpenVDB's row vectors: x' = [x 1] M with R^T in the upper 3x3, t in the last row.
        openvdb::Mat4d m = openvdb::Mat4d::identity();
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) m(i, j) = G[dominant].linear()(j, i);
        m.setTranslation(toVdb(Eigen::Vector3d(G[dominant].translation())));
        posedGrids[id] = stampedLike(shape::rigidlyMovedLevelSet(*organ, m), *organ);
    } else {
        posedGrids[id] = stampedLike(levelSetFromMesh(moved, organ->transform(), 3.f), *organ);
    }
    if (!unchanged && options.resolveSelfContact) {
        // The organ's level-set volume back to its segmented one (a skinned spine loses 1 %; a
        // rigid organ's resampling changes it by up to 0.2 %, the eyes): a uniform offset
        // delta = (V - V_rest) / A within a voxel (self_contact.h, step 3).
        double area = 0.0;
        for (const auto& t : moved.triangles)
            area += 0.5 * double((moved.points[t[1]] - moved.points[t[0]])
                                     .cross(moved.points[t[2]] - moved.points[t[0]])
                                     .length());
        const double h = organ->voxelSize()[0];
        const double delta = std::clamp(
            (levelSetVolume(*posedGrids[id]) - levelSetVolume(*organ)) / std::max(area, 1e-9), -h,
            h);
        const float d = float(delta);
        for (auto it = posedGrids[id]->tree().beginValueOn(); it; ++it) it.setValue(*it + d);
    }
    const double vRest = enclosedVolume(mesh), vPosed = enclosedVolume(moved);
    res.posedOrgans[id] = std::move(moved);
    return {.tissueId = id,
            .name = organ->getName(),
            .rigid = rigid,
            .bone = rigid ? kBones[dominant].name : "",
            .dominantShare = share,
            .volumeRestMl = vRest / 1000.0,
            .volumePosedMl = vPosed / 1000.0,
            .levelSetVolumeRestMl = levelSetVolume(*organ) / 1000.0};
}

void RepositionRun::clipOrgan(PosedOrganReport& o) {
    openvdb::FloatGrid::Ptr& posedOrgan = posedGrids.at(o.tissueId);
    // Where the segmented envelope is fused (a chin on the chest, a thigh on the belly) the
    // skin folds under a flexion while a rigid organ keeps its shape, and can cross it: the
    // organ is clipped to the posed envelope, and the clipped volume reported. The resolved
    // self-contact (self_contact.h) holds the organs inside the envelope: nothing to clip.
    o.voxelsCrossingEnvelope = voxelsOutside(*posedOrgan, *posedEnvelope);
    if (o.voxelsCrossingEnvelope > 0) {
        const double before = levelSetVolume(*posedOrgan);
        posedOrgan = posedOrgan->deepCopy();
        openvdb::tools::csgIntersection(
            *posedOrgan, *onTransform(posedEnvelope, posedOrgan->transform())->deepCopy());
        o.mlClippedToEnvelope = (before - levelSetVolume(*posedOrgan)) / 1000.0;
    }
    o.voxelsOutsideEnvelope = voxelsOutside(*posedOrgan, *posedEnvelope);
    o.levelSetVolumePosedMl = levelSetVolume(*posedOrgan) / 1000.0;
}

void RepositionRun::rebuildUfu() {
    const auto t0 = Clock::now();
    openvdb::FloatGrid::Ptr cord = levelSetOf(ufu, kCord), fluid = levelSetOf(ufu, kFluid);
    // The fluid's own volume as segmented: the cavity less the fetus and the cord (the fluid's
    // level set holds them, by the UFU's nesting).
    const double fluidBefore = segmentedCavityMl - levelSetVolume(*envelope) / 1000.0 -
                               (cord ? levelSetVolume(*cord) / 1000.0 : 0.0);
    if (!unchanged && cord && placenta) {
        rerouteCord(cord, *placenta);
    } else {
        rep.cord.rerouted = false;
        rep.cord.why = unchanged ? "identity pose" : "the UFU has no cord or placenta";
    }
    if (!unchanged && fluid) {
        openvdb::FloatGrid::Ptr f = cavity->deepCopy();
        openvdb::tools::csgDifference(*f, *posedEnvelope->deepCopy());
        if (cord) openvdb::tools::csgDifference(*f, *onTransform(cord, xform)->deepCopy());
        posedGrids[kFluid] = stampedLike(f, *fluid);
    }
    if (fluid) {
        rep.cavity.fluidBeforeMl = fluidBefore;
        rep.cavity.fluidAfterMl =
            unchanged ? fluidBefore : levelSetVolume(*posedGrids.at(kFluid)) / 1000.0;
    }
    timing.ufu = secondsSince(t0);
}

void RepositionRun::rerouteCord(openvdb::FloatGrid::Ptr& cord, const openvdb::FloatGrid& placenta) {
    std::vector<Eigen::Vector3d> inside;
    interiorVoxels(*cord, inside);
    if (inside.empty())
        throw InvalidInput(Subject::object(cord->getName()), "the umbilical cord is empty");
    Probe placentaProbe(placenta), fetusProbe(*envelope);
    Eigen::Vector3d insertion = inside[0], umbilicus = inside[0];
    double bestP = 1e300, bestF = 1e300;
    for (const auto& p : inside) {
        const double a = placentaProbe(p), b = fetusProbe(p);
        if (a < bestP) bestP = a, insertion = p;
        if (b < bestF) bestF = b, umbilicus = p;
    }
    // Radius of a tube from its volume and area: V = pi r^2 L, A = 2 pi r L -> r = 2V/A.
    const MeshReport cm = analyzeMesh(meshFromLevelSet(*cord));
    const double radius = std::clamp(2.0 * std::abs(cm.volumeMm3) / cm.areaMm2, voxel, 20.0);
    const Eigen::Vector3d target = G[1] * umbilicus;  // the abdomen bone carries it
    // The path: a polyline relaxed away from the posed fetus and inside the cavity.
    posedLevelSets();
    Probe fp(*fetusWide), cp(*cavityWide);
    const int n = options.cordSegments;
    std::vector<Eigen::Vector3d> path(std::size_t(n) + 1);
    for (int i = 0; i <= n; ++i) path[i] = insertion + (target - insertion) * (double(i) / n);
    relaxCordPath(path, fp, cp, target, radius, radius + options.clearanceMm);
    std::vector<shape::ShapePtr> pieces;
    double length = 0, least = 1e300;
    for (int i = 0; i < n; ++i) {
        pieces.push_back(shape::capsule(toVdb(path[i]), toVdb(path[i + 1]), radius));
        length += (path[i + 1] - path[i]).norm();
        if ((path[i] - target).norm() >= 3.0 * radius)
            least = std::min(least, fp(path[i]) - radius);
    }
    const shape::ShapePtr tube = shape::unite(pieces);
    openvdb::FloatGrid::Ptr tubeGrid =
        onTransform(shape::levelSetOfShape(*tube, voxel, 3.f, interrupter), xform)->deepCopy();
    openvdb::FloatGrid::Ptr inCavity = cavity->deepCopy();
    openvdb::tools::csgIntersection(*tubeGrid, *inCavity);
    const double cordBefore = levelSetVolume(*cord);
    cord = stampedLike(tubeGrid, *cord);
    // The relaxed path is about the shortest: a coiled cord loses length.
    rep.cord = {.rerouted = true,
                .why = "",
                .radiusMm = radius,
                .lengthMm = length,
                .placentalInsertion = insertion,
                .umbilicusRest = umbilicus,
                .umbilicusPosed = target,
                .leastClearanceToFetusMm = least,
                .volumeBeforeMl = cordBefore / 1000.0,
                .volumeAfterMl = levelSetVolume(*cord) / 1000.0};
    posedGrids[kCord] = cord;
}

void RepositionRun::assemble() {
    for (const auto& g : ufu) {
        const int id = tissueIdOf(*g);
        auto it = posedGrids.find(id);
        res.grids.push_back(it != posedGrids.end() ? openvdb::GridBase::Ptr(it->second) : g);
    }
    res.posedEnvelope = std::move(posed);
}

}  // namespace

RepositionResult repositionFetus(const openvdb::GridPtrVec& ufu, const io::Landmarks& landmarks,
                                 const PoseRequest& request, const RepositionOptions& options,
                                 openvdb::util::NullInterrupter* interrupter) {
    const auto tStart = Clock::now();
    if (!(options.clearanceMm >= 0))
        throw InvalidInput(Subject::parameter("clearanceMm"), "must be >= 0");
    if (!(options.cavityVoxelMm > 0))
        throw InvalidInput(Subject::parameter("cavityVoxelMm"), "must be positive");
    if (options.cordSegments < 4)
        throw InvalidInput(Subject::parameter("cordSegments"), "must be at least 4");
    const openvdb::FloatGrid::Ptr envelope = levelSetOf(ufu, kFetalBody);
    if (!envelope)
        throw InvalidInput(Subject::object("fetal_body"),
                           "the UFU has no fetal body level set (tissue 20)");
    if (levelSetOf(ufu, kSecondFetus))
        throw InvalidInput(Subject::object("fetal_body_2"),
                           "twins: femo pose poses a single fetus (tissue 20); "
                           "the second fetus (40-48) is not supported");
    RepositionRun run(ufu, landmarks, request, options, interrupter, envelope);
    run.armatureAndWeights();
    checkInterrupt(interrupter);
    run.buildCavity();
    checkInterrupt(interrupter);
    run.choosePose();
    checkInterrupt(interrupter);
    run.skinAndFit();
    checkInterrupt(interrupter);
    run.checkEnvelope();
    checkInterrupt(interrupter);
    run.poseOrgans();
    checkInterrupt(interrupter);
    run.settleInCavity();
    run.rebuildUfu();
    run.assemble();
    run.timing.total = secondsSince(tStart);
    run.rep.pose = run.res.pose;
    return std::move(run.res);
}

namespace {

nlohmann::json vec3Json(const Eigen::Vector3d& v) {
    return nlohmann::json::array({v[0], v[1], v[2]});
}

nlohmann::json cordJson(const CordReport& c) {
    if (!c.rerouted) return {{"rerouted", false}, {"why", c.why}};
    return {{"rerouted", true},
            {"radius_mm", c.radiusMm},
            {"length_mm", c.lengthMm},
            {"placental_insertion", vec3Json(c.placentalInsertion)},
            {"umbilicus_rest", vec3Json(c.umbilicusRest)},
            {"umbilicus_posed", vec3Json(c.umbilicusPosed)},
            {"least_clearance_to_fetus_mm", c.leastClearanceToFetusMm},
            {"volume_before_ml", c.volumeBeforeMl},
            {"volume_after_ml", c.volumeAfterMl}};
}

nlohmann::json selfContactJson(const SelfContactReport& c) {
    if (!c.resolved) return {{"resolved", false}};
    return {{"resolved", true},
            {"volume_rest_ml", c.volumeRestMl},
            {"volume_skinned_ml", c.volumeSkinnedMl},
            {"volume_change_skinned_percent", c.volumeChangeSkinnedPercent},
            {"volume_ml", c.volumeMl},
            {"volume_change_percent", c.volumeChangePercent},
            {"mesh_volume_change_percent", c.meshVolumeChangePercent},
            {"contact_area_resolved_mm2", c.contactAreaResolvedMm2},
            {"offset_mm", c.offsetMm},
            {"max_offset_mm", c.maxOffsetMm},
            {"uniform_offset_mm", c.uniformOffsetMm},
            {"organs_added_ml", c.organsAddedMl},
            {"specks_removed", c.specksRemoved},
            {"vertices", c.vertices},
            {"faces", c.faces},
            {"closed", c.closed},
            {"components", c.components},
            {"self_intersecting_pairs", c.selfIntersectingPairs},
            {"union_seconds", c.unionSeconds},
            {"mesh_seconds", c.meshSeconds},
            {"check_seconds", c.checkSeconds},
            {"seconds", c.seconds}};
}

nlohmann::json envelopeJson(const PosedEnvelopeReport& e) {
    return {{"vertices", e.vertices},
            {"faces", e.faces},
            {"closed", e.closed},
            {"volume_rest_ml", e.volumeRestMl},
            {"volume_posed_ml", e.volumePosedMl},
            {"volume_change_percent", e.volumeChangePercent},
            {"inverted_faces", e.invertedFaces},
            {"self_intersecting_pairs", e.selfIntersections.pairs},
            {"self_intersection_search_truncated", e.selfIntersections.truncated},
            {"contact_area_mm2", e.selfIntersections.intersectingAreaMm2},
            {"skinning", skinningMethodName(e.skinning)},
            {"level_set_volume_rest_ml", e.levelSetVolumeRestMl},
            {"level_set_volume_posed_ml", e.levelSetVolumePosedMl},
            {"level_set_volume_change_percent", e.levelSetVolumeChangePercent},
            {"self_contact", selfContactJson(e.selfContact)}};
}

nlohmann::json weightsJson(const WeightsReport& w) {
    const BoneHeatReport& h = w.heat;
    return {{"vertices", h.vertices},
            {"components", h.components},
            {"vertices_seeing_no_bone", h.verticesSeeingNoBone},
            {"components_seeing_no_bone", h.componentsSeeingNoBone},
            {"max_influences", w.maxInfluences},
            {"pruned_below", w.pruneBelow},
            {"solve_vertices", h.solveVertices},
            {"solve_voxel_mm", w.solveVoxelMm},
            {"solver", h.backend},
            {"remesh_seconds", h.remeshSeconds},
            {"transfer_seconds", h.transferSeconds},
            {"visibility_seconds", h.visibilitySeconds},
            {"laplacian_seconds", h.laplacianSeconds},
            {"factor_seconds", h.factorSeconds},
            {"solve_seconds", h.solveSeconds}};
}

nlohmann::json timingJson(const RepositionTiming& t) {
    return {{"mesh_seconds", t.mesh},
            {"weights_seconds", t.weights},
            {"cavity_union_seconds", t.cavityUnion},
            {"cavity_wide_seconds", t.cavityWide},
            {"cavity_seconds", t.cavity},
            {"skin_fit_seconds", t.skinFit},
            {"uterus_seconds", t.uterus},
            {"checks_seconds", t.checks},
            {"organs_seconds", t.organs},
            {"self_contact_seconds", t.selfContact},
            {"ufu_seconds", t.ufu},
            {"total_seconds", t.total}};
}

}  // namespace

nlohmann::json toJson(const RepositionReport& r) {
    nlohmann::json bones = nlohmann::json::array(), clamped = nlohmann::json::array(),
                   ik = nlohmann::json::array(), organs = nlohmann::json::array();
    for (const auto& b : r.bones)
        bones.push_back({{"name", b.name},
                         {"parent", b.parent},
                         {"length_mm", b.lengthMm},
                         {"dominant_vertices", double(b.dominantVertices)},
                         {"max_weight", b.maxWeight}});
    for (const auto& c : r.jointLimitsClamped)
        clamped.push_back({{"bone", c.bone},
                           {"requested_deg", vec3Json(c.requestedDeg)},
                           {"applied_deg", vec3Json(c.appliedDeg)}});
    for (const auto& t : r.ik)
        ik.push_back({{"effector", t.effector},
                      {"target_mm", vec3Json(t.target)},
                      {"reached_mm", vec3Json(t.reached)},
                      {"residual_mm", t.residualMm},
                      {"iterations", t.iterations}});
    for (const auto& o : r.organs)
        organs.push_back({{"tissue_id", o.tissueId},
                          {"name", o.name},
                          {"follows", o.rigid ? "rigid:" + o.bone : std::string("skinned")},
                          {"dominant_share", o.dominantShare},
                          {"volume_rest_ml", o.volumeRestMl},
                          {"volume_posed_ml", o.volumePosedMl},
                          {"voxels_crossing_envelope", o.voxelsCrossingEnvelope},
                          {"ml_clipped_to_envelope", o.mlClippedToEnvelope},
                          {"voxels_outside_envelope", o.voxelsOutsideEnvelope},
                          {"level_set_volume_rest_ml", o.levelSetVolumeRestMl},
                          {"level_set_volume_posed_ml", o.levelSetVolumePosedMl}});
    const CavityReport& c = r.cavity;
    const openvdb::Vec3d& at = c.leastClearanceAt;
    return {{"bones", bones},
            {"weights", weightsJson(r.weights)},
            {"joint_limits_clamped", clamped},
            {"ik", ik},
            {"cavity",
             {{"clearance_wanted_mm", c.clearanceWantedMm},
              {"clearance_as_segmented_mm", c.clearanceAsSegmentedMm},
              {"clearance_required_mm", c.clearanceRequiredMm},
              {"least_clearance_mm", c.leastClearanceMm},
              {"least_clearance_at", {at[0], at[1], at[2]}},
              {"fits", c.fits},
              {"fit_rotation_deg", c.fitRotationDeg},
              {"fit_centroid_shift_mm", c.fitCentroidShiftMm},
              {"uterus_axis", vec3Json(c.uterusAxis)},
              {"fluid_before_ml", c.fluidBeforeMl},
              {"fluid_after_ml", c.fluidAfterMl}}},
            {"uterus", toJson(r.uterus)},
            {"envelope", envelopeJson(r.envelope)},
            {"organs", organs},
            {"cord", cordJson(r.cord)},
            {"timing", timingJson(r.timing)},
            {"pose", poseToJson(r.pose)}};
}

}  // namespace femo::fetus
