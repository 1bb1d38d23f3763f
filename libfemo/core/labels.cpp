#include "labels.h"

#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <vector>

#include "error.h"
#include "metadata.h"
#include "progress.h"

namespace femo {

std::map<int, std::int64_t> labelVoxelCounts(const openvdb::Int32Grid& labels) {
    tbb::combinable<std::map<int, std::int64_t>> partial;
    openvdb::tree::LeafManager<const openvdb::Int32Tree> leaves(labels.tree());
    tbb::parallel_for(leaves.leafRange(), [&](const auto& range) {
        auto& counts = partial.local();
        for (auto leaf = range.begin(); leaf; ++leaf) {
            for (auto it = leaf->cbeginValueOn(); it; ++it) {
                if (*it != 0) ++counts[*it];
            }
        }
    });
    std::map<int, std::int64_t> counts;
    partial.combine_each([&](const auto& m) {
        for (const auto& [k, v] : m) counts[k] += v;
    });
    // Active tiles (rare in label maps, but legal): count their voxels.
    auto tile = labels.tree().cbeginValueOn();
    tile.setMaxDepth(openvdb::Int32Tree::ValueOnCIter::LEAF_DEPTH - 1);  // tiles only
    for (auto& it = tile; it; ++it) {
        if (*it != 0) counts[*it] += static_cast<std::int64_t>(it.getVoxelCount());
    }
    return counts;
}

openvdb::BoolGrid::Ptr labelMask(const openvdb::Int32Grid& labels, int label) {
    return labelMask(labels, std::set<int>{label});
}

openvdb::BoolGrid::Ptr labelMask(const openvdb::Int32Grid& labels, const std::set<int>& set) {
    // The labels' active topology, then every voxel and tile whose label is outside the set
    // switched off: leaves in parallel, the (few) tiles serially.
    auto tree = std::make_shared<openvdb::BoolTree>(labels.tree(), false, openvdb::TopologyCopy());
    auto in = [&](int v) { return set.count(v) > 0; };
    {
        openvdb::tree::LeafManager<openvdb::BoolTree> leaves(*tree);
        leaves.foreach ([&](openvdb::BoolTree::LeafNodeType& leaf, std::size_t) {
            const auto* src = labels.tree().probeConstLeaf(leaf.origin());
            for (auto it = leaf.beginValueOn(); it; ++it) {
                if (!in(src ? src->getValue(it.pos()) : labels.tree().getValue(it.getCoord())))
                    it.setValueOff();
            }
        });
    }
    for (auto it = tree->beginValueOn(); it; ++it) {
        if (it.isVoxelValue()) continue;
        if (!in(labels.tree().getValue(it.getCoord()))) it.setValueOff();
    }
    openvdb::tools::pruneInactive(*tree);
    auto mask = openvdb::BoolGrid::create(tree);
    mask->setTransform(labels.transform().copy());
    mask->setName("mask");
    return mask;
}

openvdb::FloatGrid::Ptr labelLevelSet(const openvdb::Int32Grid& labels, int label, double voxelMm,
                                      float halfWidthVoxels,
                                      openvdb::util::NullInterrupter* interrupter) {
    auto mask = labelMask(labels, label);
    if (mask->activeVoxelCount() == 0) {
        throw InvalidInput(Subject::none(), "label " + std::to_string(label) + " is absent");
    }
    const auto& xf = labels.transform();
    if (voxelMm <= 0.0) {
        const auto vs = xf.voxelSize();
        voxelMm = std::min({vs[0], vs[1], vs[2]});
    }
    // Boundary faces of the voxel boxes, as quads in world space: a face is emitted where a
    // label voxel meets a non-label voxel. Corners are shared through a coordinate hash so the
    // quad mesh is watertight, and meshToVolume's flood fill gets the sign right.
    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec4I> quads;
    std::unordered_map<std::uint64_t, std::uint32_t> corner;
    auto cornerIndex = [&](const openvdb::Coord& c) {
        // Corner (i,j,k) is the point (i-0.5, j-0.5, k-0.5) in index space.
        const std::uint64_t key = (static_cast<std::uint64_t>(c.x() + (1 << 20)) << 42) |
                                  (static_cast<std::uint64_t>(c.y() + (1 << 20)) << 21) |
                                  static_cast<std::uint64_t>(c.z() + (1 << 20));
        auto [it, inserted] = corner.try_emplace(key, static_cast<std::uint32_t>(points.size()));
        if (inserted) {
            points.emplace_back(
                xf.indexToWorld(openvdb::Vec3d(c.x() - 0.5, c.y() - 0.5, c.z() - 0.5)));
        }
        return it->second;
    };
    auto acc = mask->getConstAccessor();
    std::int64_t done = 0;
    const std::int64_t total = static_cast<std::int64_t>(mask->activeVoxelCount());
    if (interrupter) interrupter->start("label level set");
    for (auto it = mask->cbeginValueOn(); it; ++it) {
        openvdb::CoordBBox box;
        it.getBoundingBox(box);
        for (auto ijkIt = box.begin(); ijkIt; ++ijkIt) {
            const openvdb::Coord ijk = *ijkIt;
            if ((++done & 0xffff) == 0)
                checkInterrupt(interrupter, static_cast<int>(100 * done / total));
            for (int axis = 0; axis < 3; ++axis) {
                for (int side = -1; side <= 1; side += 2) {
                    openvdb::Coord n = ijk;
                    n[axis] += side;
                    if (acc.isValueOn(n)) continue;
                    // The face lies on the plane index[axis] = ijk[axis] + side/2.
                    const int plane = side > 0 ? ijk[axis] + 1 : ijk[axis];
                    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
                    openvdb::Coord c0 = ijk, c1, c2, c3;
                    c0[axis] = plane;
                    c1 = c0;
                    c1[u] += 1;
                    c2 = c1;
                    c2[v] += 1;
                    c3 = c0;
                    c3[v] += 1;
                    // Orientation does not matter to meshToVolume's sign (it flood-fills).
                    quads.emplace_back(cornerIndex(c0), cornerIndex(c1), cornerIndex(c2),
                                       cornerIndex(c3));
                }
            }
        }
    }
    if (interrupter) interrupter->end();
    auto isoXform = openvdb::math::Transform::createLinearTransform(voxelMm);
    std::vector<openvdb::Vec3I> noTriangles;
    const float hw = std::max(halfWidthVoxels, 3.0f);
    auto grid = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(*isoXform, points, noTriangles,
                                                                   quads, hw);
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    return grid;
}

openvdb::GridPtrVec tissueLevelSets(const openvdb::Int32Grid& labels, const TissueTable& tissues,
                                    double voxelMm, float halfWidthVoxels,
                                    openvdb::util::NullInterrupter* interrupter) {
    openvdb::GridPtrVec grids;
    for (const auto& [id, count] : labelVoxelCounts(labels)) {
        auto grid = labelLevelSet(labels, id, voxelMm, halfWidthVoxels, interrupter);
        grid->setName(tissues.nameOf(id));
        stampTissueMetadata(*grid, id, tissues.priorityOf(id));
        grids.push_back(grid);
    }
    return grids;
}

double levelSetVolume(const openvdb::FloatGrid& levelSet) {
    const double dx = levelSet.voxelSize()[0];
    const double voxelVol = dx * dx * dx;
    // Inside voxels count fully; band voxels within half a voxel of the surface count by the
    // linear partial-volume estimate  f = clamp(0.5 - phi/dx, 0, 1); interior tiles count whole.
    // Per-leaf sums added in leaf order: the result does not depend on how TBB split the work
    // (a per-thread combinable changed the last digits from run to run, and phantom.json with
    // them).
    openvdb::tree::LeafManager<const openvdb::FloatTree> leaves(levelSet.tree());
    std::vector<double> perLeaf(leaves.leafCount(), 0.0);
    tbb::parallel_for(leaves.leafRange(), [&](const auto& range) {
        for (auto leaf = range.begin(); leaf; ++leaf) {
            double sum = 0.0;
            for (auto it = leaf->cbeginValueAll(); it; ++it)
                sum += std::clamp(0.5 - static_cast<double>(*it) / dx, 0.0, 1.0);
            perLeaf[leaf.pos()] = sum;
        }
    });
    double inside = 0.0;
    for (double v : perLeaf) inside += v;
    // Tiles (and the background of the inside) carry -background: count inactive inside tiles.
    auto tile = levelSet.tree().cbeginValueAll();
    tile.setMaxDepth(openvdb::FloatTree::ValueAllCIter::LEAF_DEPTH - 1);  // tiles only
    for (auto& it = tile; it; ++it) {
        if (*it < 0) inside += static_cast<double>(it.getVoxelCount());
    }
    return inside * voxelVol;
}

}  // namespace femo
