// Self-contact of a skinned envelope (libfemo/fetus/self_contact.h) on analytic shapes: two
// spheres of one fused mesh, the second skinned into the first.
#include <gtest/gtest.h>

#include <cmath>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/fetus/self_contact.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"

namespace femo::fetus {
namespace {

using openvdb::Vec3d;

constexpr double kVoxel = 0.5, kRadius = 10.0;

/// A fused pair: the union of two spheres of radius 10 mm, centres 19 mm apart on x (a neck of
/// skin between them, as a segmented limb on the trunk), at 0.5 mm voxels.
struct Fused {
    openvdb::math::Transform::Ptr xform = openvdb::math::Transform::createLinearTransform(kVoxel);
    openvdb::FloatGrid::Ptr levelSet;
    TriangleMesh mesh;
    SkinWeights weights;
    Fused() {
        const shape::ShapePtr s = shape::unite(
            {shape::sphere(Vec3d(0, 0, 0), kRadius), shape::sphere(Vec3d(19, 0, 0), kRadius)});
        levelSet = shape::levelSetOfShape(*s, kVoxel, 3.f);
        mesh = meshFromLevelSet(*levelSet);
        // Bone 0 holds the first sphere, bone 1 the second (split at the neck).
        weights.bones.resize(mesh.points.size());
        weights.weights.resize(mesh.points.size());
        for (std::size_t v = 0; v < mesh.points.size(); ++v) {
            weights.bones[v] = {std::uint8_t(mesh.points[v][0] < 9.5 ? 0 : 1), 2, 3, 4};
            weights.weights[v] = {1.f, 0.f, 0.f, 0.f};
        }
    }
};
const Fused& fused() {
    static const Fused f;
    return f;
}

/// The second sphere moved by @a shift along -x (into the first).
std::array<Eigen::Isometry3d, kBoneCount> bones(double shift) {
    std::array<Eigen::Isometry3d, kBoneCount> G;
    G.fill(Eigen::Isometry3d::Identity());
    G[1].translation() = Eigen::Vector3d(-shift, 0, 0);
    return G;
}

TriangleMesh moved(const std::array<Eigen::Isometry3d, kBoneCount>& G) {
    const Fused& f = fused();
    TriangleMesh m = f.mesh;
    for (std::size_t v = 0; v < m.points.size(); ++v) {
        const Eigen::Vector3d x(m.points[v][0], m.points[v][1], m.points[v][2]);
        const Eigen::Vector3d y = G[f.weights.dominant(v)] * x;
        m.points[v] = openvdb::Vec3s(float(y[0]), float(y[1]), float(y[2]));
    }
    return m;
}

// The second sphere driven 5 mm into the first: its skin crosses the first's, the union loses
// the lens of the overlap. Resolved: one closed surface without a crossing, the rest volume, an
// organ near the contact held inside.
TEST(SelfContact, TwoFusedSpheresPushedTogether) {
    const Fused& f = fused();
    const auto G = bones(5.0);
    const TriangleMesh posed = moved(G);
    ASSERT_GT(findSelfIntersections(posed).pairs, 0u);
    const double rest = levelSetVolume(*f.levelSet);
    // An organ in the second sphere that reaches beyond the first's skin once it moved.
    const openvdb::FloatGrid::Ptr organ =
        shape::levelSetOfShape(*shape::sphere(Vec3d(19 - 5, 0, 8.0), 3.0), kVoxel, 3.f);
    const double organVolume = levelSetVolume(*organ);
    const SelfContactResult r =
        resolveSelfContact(posed, f.mesh, f.weights, G, *f.xform, rest, {organ});
    const SelfContactReport& c = r.report;
    EXPECT_TRUE(c.resolved);
    EXPECT_EQ(findSelfIntersections(r.mesh, nullptr, 0).pairs, 0u);
    EXPECT_EQ(c.selfIntersectingPairs, 0u);
    const MeshReport m = analyzeMesh(r.mesh);
    EXPECT_TRUE(m.closed);
    EXPECT_EQ(m.components, 1);
    EXPECT_EQ(c.components, 1);
    // The lens of two unit spheres at distance d: V = pi (4 r + d)(2 r - d)^2 / 12; its two
    // caps are the skin buried in the union (2 pi r h each, h = (2 r - d) / 2).
    const double d = 14.0, h = (2 * kRadius - d) / 2;
    const double lens = M_PI * (4 * kRadius + d) * (2 * kRadius - d) * (2 * kRadius - d) / 12.0;
    // Skinned, the mesh loses 2 % at the crushed neck and counts the lens twice: something
    // to restore.
    EXPECT_GT(std::abs(c.volumeChangeSkinnedPercent), 1.0);
    EXPECT_GT(lens, 0.05 * rest);  // a large overlap
    EXPECT_NEAR(c.contactAreaResolvedMm2, 2 * 2 * M_PI * kRadius * h,
                0.15 * 4 * M_PI * kRadius * h);
    EXPECT_LT(std::abs(c.volumeChangePercent), 1.0);
    EXPECT_NEAR(levelSetVolume(*r.levelSet), rest, 0.01 * rest);
    EXPECT_NEAR(std::abs(m.volumeMm3), rest, 0.01 * rest);
    // The organ: inside the result (its interior voxels all inside), its volume untouched.
    auto acc = r.levelSet->getConstAccessor();
    std::size_t outside = 0;
    for (auto v = organ->cbeginValueOn(); v; ++v)
        if (*v < 0.f && acc.getValue(v.getCoord()) >= 0.f) ++outside;
    EXPECT_EQ(outside, 0u);
    EXPECT_GT(c.organsAddedMl, 0.0);
    EXPECT_NEAR(levelSetVolume(*organ), organVolume, 1e-9);
}

// Pulled apart instead (the neck stretched, as skin over an opened fused joint): no contact, the
// volume gained by the stretched neck is taken back where the skin left its bone's motion.
TEST(SelfContact, StretchedNeckKeepsTheVolume) {
    const Fused& f = fused();
    // A blend across the neck: weights from bone 0 to bone 1 over |x - 9.5| < 4 mm.
    SkinWeights w = f.weights;
    for (std::size_t v = 0; v < f.mesh.points.size(); ++v) {
        const double s = std::clamp((f.mesh.points[v][0] - 5.5) / 8.0, 0.0, 1.0);
        // The largest weight first (SkinWeights::dominant).
        if (s > 0.5) {
            w.bones[v] = {1, 0, 2, 3};
            w.weights[v] = {float(s), float(1 - s), 0.f, 0.f};
        } else {
            w.bones[v] = {0, 1, 2, 3};
            w.weights[v] = {float(1 - s), float(s), 0.f, 0.f};
        }
    }
    const auto G = bones(-3.0);  // 3 mm apart
    TriangleMesh posed = f.mesh;
    for (std::size_t v = 0; v < posed.points.size(); ++v) {
        const double s = w.bones[v][0] == 1 ? w.weights[v][0] : w.weights[v][1];
        posed.points[v][0] += float(3.0 * s);
    }
    const double rest = levelSetVolume(*f.levelSet);
    ASSERT_GT(enclosedVolume(posed), 1.01 * rest);
    const SelfContactResult r = resolveSelfContact(posed, f.mesh, w, G, *f.xform, rest, {});
    EXPECT_EQ(r.report.selfIntersectingPairs, 0u);
    EXPECT_TRUE(r.report.closed);
    EXPECT_LT(std::abs(r.report.volumeChangePercent), 1.0);
    EXPECT_LT(r.report.offsetMm, 0.0);  // deflated
    EXPECT_LT(r.report.contactAreaResolvedMm2, 1.0);
}

TEST(SelfContact, RefusesBadInput) {
    const Fused& f = fused();
    const auto G = bones(0.0);
    TriangleMesh other = f.mesh;
    other.triangles.pop_back();
    EXPECT_THROW(resolveSelfContact(other, f.mesh, f.weights, G, *f.xform, 1.0, {}), InvalidInput);
    SkinWeights few = f.weights;
    few.bones.pop_back();
    few.weights.pop_back();
    EXPECT_THROW(resolveSelfContact(f.mesh, f.mesh, few, G, *f.xform, 1.0, {}), InvalidInput);
    EXPECT_THROW(resolveSelfContact(f.mesh, f.mesh, f.weights, G, *f.xform, 0.0, {}), InvalidInput);
    SelfContactOptions o;
    o.maxOffsetMm = 0;
    EXPECT_THROW(resolveSelfContact(f.mesh, f.mesh, f.weights, G, *f.xform, 1.0, {}, o),
                 InvalidInput);
}

}  // namespace
}  // namespace femo::fetus
