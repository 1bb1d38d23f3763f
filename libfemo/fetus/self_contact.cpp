#include "libfemo/fetus/self_contact.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/FastSweeping.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <set>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/core/progress.h"

namespace femo::fetus {

namespace {

using openvdb::Vec3d;
using Clock = std::chrono::steady_clock;

/// Area-weighted vertex normals (unit) and lumped vertex areas (a third of each incident face).
void vertexNormals(const TriangleMesh& m, std::vector<Vec3d>& normals, std::vector<double>& areas) {
    const std::size_t nv = m.points.size();
    normals.assign(nv, Vec3d(0.0));
    areas.assign(nv, 0.0);
    for (const auto& t : m.triangles) {
        const Vec3d a(m.points[t[0]]), b(m.points[t[1]]), c(m.points[t[2]]);
        const Vec3d n = (b - a).cross(c - a);  // twice the area, outward for an outward winding
        const double third = n.length() / 6.0;
        for (int k = 0; k < 3; ++k) {
            normals[t[k]] += n;
            areas[t[k]] += third;
        }
    }
    tbb::parallel_for(std::size_t(0), nv, [&](std::size_t v) {
        const double len = normals[v].length();
        normals[v] = len > 0.0 ? normals[v] / len : Vec3d(0.0);
    });
}

/// @a base moved along @a dir by @a t * @a w per vertex.
TriangleMesh offsetMesh(const TriangleMesh& base, const std::vector<Vec3d>& dir,
                        const std::vector<double>& w, double t) {
    TriangleMesh out;
    out.triangles = base.triangles;
    out.points.resize(base.points.size());
    tbb::parallel_for(std::size_t(0), base.points.size(), [&](std::size_t v) {
        out.points[v] = openvdb::Vec3s(Vec3d(base.points[v]) + (t * w[v]) * dir[v]);
    });
    return out;
}

/// The area of the faces of @a mesh whose centroid lies deeper than @a depth inside @a phi.
double buriedArea(const TriangleMesh& mesh, const openvdb::FloatGrid& phi, double depth) {
    // Deterministic: the sum's grouping must not depend on the thread count (the report's bytes).
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<std::size_t>(0, mesh.triangles.size(), 8192), 0.0,
        [&](const tbb::blocked_range<std::size_t>& r, double sum) {
            const auto acc = phi.getConstAccessor();
            for (std::size_t f = r.begin(); f != r.end(); ++f) {
                const auto& t = mesh.triangles[f];
                const Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
                const Vec3d centroid = (a + b + c) / 3.0;
                if (openvdb::tools::BoxSampler::sample(acc, phi.worldToIndex(centroid)) < -depth)
                    sum += 0.5 * (b - a).cross(c - a).length();
            }
            return sum;
        },
        std::plus<>());
}

/// @brief Removes from @a mesh (extracted from @a phi) the components that enclose less than
/// @a minVolumeMm3 besides the largest: specks of inside that the mesh-to-volume sign leaves
/// where the offset skin folded inside out. Their voxels in @a phi (the negative ones reached
/// from the speck's vertices without leaving it: at most @a maxVoxels) are set outside (+one
/// voxel: no partial volume, no zero crossing). @return the components removed
std::size_t removeSpecks(TriangleMesh& mesh, openvdb::FloatGrid& phi, double minVolumeMm3,
                         std::size_t maxVoxels) {
    const std::size_t nv = mesh.points.size();
    std::vector<std::uint32_t> parent(nv);
    for (std::size_t v = 0; v < nv; ++v) parent[v] = std::uint32_t(v);
    const auto find = [&](std::uint32_t a) {
        while (parent[a] != a) a = parent[a] = parent[parent[a]];
        return a;
    };
    for (const auto& t : mesh.triangles) {
        const std::uint32_t a = find(t[0]), b = find(t[1]), c = find(t[2]);
        parent[b] = a;
        parent[find(c)] = a;
    }
    std::vector<double> volume(nv, 0.0);
    for (const auto& t : mesh.triangles) {
        const Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
        volume[find(t[0])] += a.dot(b.cross(c)) / 6.0;  // divergence theorem, per component
    }
    std::uint32_t largest = 0;
    for (std::size_t v = 0; v < nv; ++v)
        if (std::abs(volume[v]) > std::abs(volume[largest])) largest = std::uint32_t(v);
    std::vector<std::uint8_t> speck(nv, 0);
    std::size_t removed = 0;
    for (std::size_t v = 0; v < nv; ++v)
        if (parent[v] == v && v != largest && std::abs(volume[v]) < minVolumeMm3) {
            speck[v] = 1;
            ++removed;
        }
    if (removed == 0) return 0;
    // Their voxels: a flood over the negative voxels from the corners of their vertices' cells.
    auto acc = phi.getAccessor();
    const float out = float(phi.voxelSize()[0]);
    std::vector<openvdb::Coord> seeds;
    for (std::size_t v = 0; v < nv; ++v) {
        if (!speck[find(std::uint32_t(v))]) continue;
        const openvdb::Coord c = openvdb::Coord::floor(phi.worldToIndex(Vec3d(mesh.points[v])));
        for (int k = 0; k < 8; ++k) seeds.push_back(c.offsetBy(k & 1, (k >> 1) & 1, (k >> 2) & 1));
    }
    std::sort(seeds.begin(), seeds.end());
    seeds.erase(std::unique(seeds.begin(), seeds.end()), seeds.end());
    std::vector<openvdb::Coord> region, stack;
    std::set<openvdb::Coord> seen;
    for (const openvdb::Coord& s : seeds) {
        if (seen.count(s) || !(acc.getValue(s) < 0.f)) continue;
        region.clear();
        stack = {s};
        seen.insert(s);
        bool island = true;
        while (!stack.empty() && island) {
            const openvdb::Coord c = stack.back();
            stack.pop_back();
            if (!acc.isValueOn(c) || region.size() > maxVoxels) island = false;
            region.push_back(c);
            for (int axis = 0; axis < 3 && island; ++axis)
                for (int sign : {-1, 1}) {
                    openvdb::Coord n = c;
                    n[axis] += sign;
                    if (acc.getValue(n) < 0.f && seen.insert(n).second) stack.push_back(n);
                }
        }
        if (island)
            for (const openvdb::Coord& c : region) acc.setValue(c, out);
    }
    // The mesh without them.
    std::vector<std::uint32_t> remap(nv, std::uint32_t(-1));
    TriangleMesh kept;
    for (std::size_t v = 0; v < nv; ++v)
        if (!speck[find(std::uint32_t(v))]) {
            remap[v] = std::uint32_t(kept.points.size());
            kept.points.push_back(mesh.points[v]);
        }
    for (const auto& t : mesh.triangles)
        if (remap[t[0]] != std::uint32_t(-1))
            kept.triangles.emplace_back(remap[t[0]], remap[t[1]], remap[t[2]]);
    mesh = std::move(kept);
    return removed;
}

void validate(const TriangleMesh& posed, const TriangleMesh& rest, const SkinWeights& weights,
              const openvdb::math::Transform& xform, double restVolumeMm3,
              const SelfContactOptions& o) {
    if (posed.points.size() != rest.points.size() || posed.triangles != rest.triangles)
        throw InvalidInput(Subject::object("posed envelope"),
                           "the skinned mesh's faces differ from the rest mesh's");
    if (weights.size() != rest.points.size())
        throw InvalidInput(Subject::object("skin weights"),
                           "one weight set per vertex is needed (" +
                               std::to_string(weights.size()) + " for " +
                               std::to_string(rest.points.size()) + " vertices)");
    if (posed.triangles.empty())
        throw InvalidInput(Subject::object("posed envelope"), "the mesh has no faces");
    if (!xform.isLinear() || !xform.hasUniformScale())
        throw InvalidInput(Subject::object("posed envelope"),
                           "the voxels must be uniform on a linear transform");
    if (!(restVolumeMm3 > 0))
        throw InvalidInput(Subject::parameter("restVolumeMm3"), "must be positive");
    if (!(o.distortionScaleMm > 0))
        throw InvalidInput(Subject::parameter("distortionScaleMm"), "must be positive");
    if (!(o.weightFloor >= 0 && o.weightFloor <= 1))
        throw InvalidInput(Subject::parameter("weightFloor"), "must be in [0, 1]");
    if (!(o.maxOffsetMm > 0))
        throw InvalidInput(Subject::parameter("maxOffsetMm"), "must be positive");
    if (o.newtonSteps < 1) throw InvalidInput(Subject::parameter("newtonSteps"), "must be >= 1");
}

}  // namespace

SelfContactResult resolveSelfContact(const TriangleMesh& posed, const TriangleMesh& rest,
                                     const SkinWeights& weights,
                                     const std::array<Eigen::Isometry3d, kBoneCount>& G,
                                     const openvdb::math::Transform& xform, double restVolumeMm3,
                                     const std::vector<openvdb::FloatGrid::ConstPtr>& inside,
                                     const SelfContactOptions& options,
                                     openvdb::util::NullInterrupter* interrupter) {
    const auto t0 = Clock::now();
    validate(posed, rest, weights, xform, restVolumeMm3, options);
    SelfContactResult out;
    SelfContactReport& rep = out.report;
    const double voxel = xform.voxelSize()[0];
    rep.volumeRestMl = restVolumeMm3 / 1000.0;

    // 1. The weight of each vertex by its departure from its dominant bone's rigid motion, and
    // the normal offset t that restores the mesh's volume (Newton on V(t), secant slope).
    std::vector<Vec3d> normals;
    std::vector<double> areas;
    vertexNormals(posed, normals, areas);
    std::vector<double> w(posed.points.size());
    const double s2 = options.distortionScaleMm * options.distortionScaleMm,
                 f = options.weightFloor;
    tbb::parallel_for(std::size_t(0), posed.points.size(), [&](std::size_t v) {
        const Eigen::Vector3d x(rest.points[v][0], rest.points[v][1], rest.points[v][2]);
        const Eigen::Vector3d rigid = G[weights.dominant(v)] * x;
        const Eigen::Vector3d y(posed.points[v][0], posed.points[v][1], posed.points[v][2]);
        const double d2 = (y - rigid).squaredNorm();
        w[v] = f + (1.0 - f) * d2 / (d2 + s2);
    });
    double slope = 0.0, wMax = 0.0;
    for (std::size_t v = 0; v < w.size(); ++v) {
        slope += areas[v] * w[v];  // dV/dt at t = 0: the surface integral of the normal speed
        wMax = std::max(wMax, w[v]);
    }
    const double tBound = options.maxOffsetMm / std::max(wMax, 1e-9);
    const double vSkinned = enclosedVolume(posed);
    rep.volumeSkinnedMl = vSkinned / 1000.0;
    rep.volumeChangeSkinnedPercent = 100.0 * (vSkinned - restVolumeMm3) / restVolumeMm3;
    double t = 0.0, vt = vSkinned, tPrev = 0.0, vPrev = vSkinned;
    TriangleMesh moved = posed;
    for (int it = 0; it < options.newtonSteps; ++it) {
        if (std::abs(vt - restVolumeMm3) <= 1e-5 * restVolumeMm3) break;
        double next = t + (restVolumeMm3 - vt) / slope;
        next = std::clamp(next, -tBound, tBound);
        if (next == t) break;
        tPrev = t, vPrev = vt;
        t = next;
        moved = offsetMesh(posed, normals, w, t);
        vt = enclosedVolume(moved);
        if (t != tPrev && std::abs(vt - vPrev) > 0) slope = (vt - vPrev) / (t - tPrev);
        checkInterrupt(interrupter);
    }
    rep.offsetMm = t;
    rep.maxOffsetMm = std::abs(t) * wMax;

    // 2. The union that the offset skin encloses (sign by the exterior flood fill), the organs in.
    openvdb::FloatGrid::Ptr phi = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(
        xform, moved.points, moved.triangles, 3.f);
    checkInterrupt(interrupter);
    rep.contactAreaResolvedMm2 = buriedArea(moved, *phi, 0.5 * voxel);
    const double vUnion = levelSetVolume(*phi);
    std::vector<openvdb::FloatGrid::Ptr> organs;
    for (const auto& g : inside)
        if (g)
            organs.push_back(g->transform() == xform
                                 ? g->deepCopy()
                                 : openvdb::tools::levelSetRebuild(*g, 0.f, 3.f, 3.f, &xform));
    const auto uniteOrgans = [&](openvdb::FloatGrid& into) {
        for (const auto& organ : organs) openvdb::tools::csgUnion(into, *organ->deepCopy());
    };
    openvdb::FloatGrid::Ptr withOrgans = phi->deepCopy();
    uniteOrgans(*withOrgans);
    const double vWithOrgans = levelSetVolume(*withOrgans);
    withOrgans.reset();
    rep.organsAddedMl = (vWithOrgans - vUnion) / 1000.0;
    checkInterrupt(interrupter);

    // 3. The exact volume: a uniform offset delta = (V - V_rest) / A of the skin, within a voxel
    // (the organs' part barely changes with it); then the organs united with it.
    double area = 0.0;
    for (double a : areas) area += a;
    const double delta = std::clamp((vWithOrgans - restVolumeMm3) / area, -voxel, voxel);
    rep.uniformOffsetMm = delta;
    if (delta != 0.0) {
        const float d = float(delta);
        for (auto it = phi->tree().beginValueOn(); it; ++it) it.setValue(*it + d);
    }
    uniteOrgans(*phi);

    rep.unionSeconds = std::chrono::duration<double>(Clock::now() - t0).count();
    // 4. Cavities closed: a pocket of the outside enclosed by the posed skin (a hand on the face,
    // a voxel-sized void between two sheets) is inside, as the exterior flood fill has it.
    {
        const openvdb::BoolGrid::Ptr enclosed = openvdb::tools::extractEnclosedRegion(*phi, 0.f);
        openvdb::tree::LeafManager<openvdb::FloatTree> leaves(phi->tree());
        leaves.foreach ([&](openvdb::FloatTree::LeafNodeType& leaf, std::size_t) {
            auto acc = enclosed->getConstAccessor();
            for (auto v = leaf.beginValueOn(); v; ++v)
                if (*v > 0.f && acc.isValueOn(v.getCoord())) v.setValue(-*v);
        });
    }
    // 5. A signed distance again (Zhao's fast sweeping from the zero crossings, OpenVDB's
    // sdfToSdf): behind a buried sheet the values were the small distances to that sheet.
    out.levelSet = openvdb::tools::sdfToSdf(*phi, 0.f, 1);
    {
        const float bg = phi->background();
        for (auto v = out.levelSet->tree().beginValueOn(); v; ++v)
            if (std::abs(*v) >= bg) {
                v.setValue(*v < 0.f ? -bg : bg);
                v.setValueOff();
            }
        openvdb::tools::pruneLevelSet(out.levelSet->tree());
        out.levelSet->setGridClass(openvdb::GRID_LEVEL_SET);
    }
    // The sweep moves the zero crossing by a fraction of a voxel: the organs again, so that
    // none of their voxels falls outside.
    uniteOrgans(*out.levelSet);
    out.mesh = meshFromLevelSet(*out.levelSet);
    checkInterrupt(interrupter);
    rep.specksRemoved = removeSpecks(out.mesh, *out.levelSet, options.speckVolumeMm3, 4096);
    rep.volumeMl = levelSetVolume(*out.levelSet) / 1000.0;
    rep.volumeChangePercent = 100.0 * (rep.volumeMl * 1000.0 - restVolumeMm3) / restVolumeMm3;
    rep.meshSeconds = std::chrono::duration<double>(Clock::now() - t0).count() - rep.unionSeconds;
    const MeshReport m = analyzeMesh(out.mesh);
    rep.meshVolumeChangePercent = 100.0 * (m.volumeMm3 - restVolumeMm3) / restVolumeMm3;
    rep.vertices = m.vertices;
    rep.faces = m.faces;
    rep.closed = m.closed;
    rep.components = m.components;
    rep.selfIntersectingPairs = findSelfIntersections(out.mesh, nullptr, 1000).pairs;
    rep.resolved = true;
    rep.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    rep.checkSeconds = rep.seconds - rep.unionSeconds - rep.meshSeconds;
    return out;
}

}  // namespace femo::fetus
