#include "libfemo/surface/components.h"

#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cstdint>
#include <utility>

namespace femo::surface {

namespace {
using LeafT = openvdb::FloatTree::LeafNodeType;
constexpr int kDim = LeafT::DIM;  // 8

/// Components (face-connected) of @a region; those holding none of @a points get @a flip applied
/// to their voxels of @a grid. Returns how many were flipped.
template <typename FlipT>
std::size_t dropUnsampled(openvdb::FloatGrid& grid, const openvdb::BoolGrid& region,
                          const std::vector<openvdb::Vec3d>& points, FlipT flip) {
    std::vector<openvdb::BoolGrid::Ptr> parts;
    openvdb::tools::segmentActiveVoxels(region, parts);
    if (parts.size() <= 1) return 0;
    std::vector<char> keep(parts.size(), 0);
    tbb::parallel_for(std::size_t(0), parts.size(), [&](std::size_t s) {
        auto acc = parts[s]->getConstAccessor();
        const auto& xf = grid.transform();
        for (const auto& p : points) {
            if (acc.isValueOn(xf.worldToIndexCellCentered(p))) {
                keep[s] = 1;
                break;
            }
        }
    });
    std::size_t removed = 0;
    for (char k : keep) removed += k ? 0 : 1;
    if (removed == 0 || removed == parts.size()) return 0;
    auto acc = grid.getAccessor();
    for (std::size_t s = 0; s < parts.size(); ++s) {
        if (keep[s]) continue;
        parts[s]->tree().voxelizeActiveTiles();
        for (auto it = parts[s]->cbeginValueOn(); it; ++it) {
            const openvdb::Coord ijk = it.getCoord();
            acc.setValueOn(ijk, flip(acc.getValue(ijk)));
        }
    }
    return removed;
}
}  // namespace

void activateCrossings(openvdb::FloatGrid& grid) {
    // Per leaf, the signs of the leaf and a one-voxel shell around it are gathered once into a
    // 10^3 array; every cell with a corner in the leaf (min corner in [-1, 7]^3) is tested there.
    // A leaf activates its own voxels in place (only value masks change, so neighbours reading
    // values concurrently are unaffected) and collects the shell voxels that lie in tiles; shell
    // voxels in other leaves are activated by those leaves, which see the same cells.
    constexpr int P = kDim + 2;  // padded extent
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(grid.tree());
    std::vector<std::vector<openvdb::Coord>> found(leaves.leafCount());
    // Sign state of every leaf: 0 all outside, 1 all inside, 2 both. A leaf of one sign whose 26
    // neighbours (leaves or tiles) all have that sign holds no crossing: most of the band's
    // leaves, skipped without gathering their 10^3 padded signs.
    // Sorted by leaf address, so a neighbour found by probeConstLeaf is looked up directly.
    std::vector<std::pair<const LeafT*, std::uint8_t>> byAddress(leaves.leafCount());
    tbb::parallel_for(std::size_t(0), leaves.leafCount(), [&](std::size_t n) {
        const LeafT& leaf = leaves.leaf(n);
        int negatives = 0;
        for (auto it = leaf.cbeginValueAll(); it; ++it) negatives += *it < 0.f;
        byAddress[n] = {&leaf, std::uint8_t(negatives == 0 ? 0 : (negatives == 512 ? 1 : 2))};
    });
    tbb::parallel_sort(byAddress.begin(), byAddress.end());
    auto stateOf = [&](const LeafT* leaf) {
        const auto it = std::lower_bound(byAddress.begin(), byAddress.end(),
                                         std::make_pair(leaf, std::uint8_t(0)));
        return it->second;
    };
    tbb::parallel_for(
        leaves.leafRange(),
        [&](const openvdb::tree::LeafManager<openvdb::FloatTree>::LeafRange& range) {
            openvdb::tree::ValueAccessor<const openvdb::FloatTree> acc(grid.constTree());
            std::uint8_t neg[P][P][P], mark[P][P][P];
            for (auto leaf = range.begin(); leaf; ++leaf) {
                const openvdb::Coord o = leaf->origin();
                const std::uint8_t own = stateOf(&*leaf);
                if (own != 2) {
                    bool uniform = true;
                    for (int d = 0; d < 27 && uniform; ++d) {
                        if (d == 13) continue;  // the leaf itself
                        const openvdb::Coord n = o.offsetBy(
                            (d % 3 - 1) * kDim, (d / 3 % 3 - 1) * kDim, (d / 9 - 1) * kDim);
                        const LeafT* nl = acc.probeConstLeaf(n);
                        uniform = nl ? stateOf(nl) == own : (acc.getValue(n) < 0.f) == bool(own);
                    }
                    if (uniform) continue;
                }
                for (int i = 0; i < P; ++i)
                    for (int j = 0; j < P; ++j)
                        for (int k = 0; k < P; ++k) {
                            const bool inner =
                                i > 0 && j > 0 && k > 0 && i <= kDim && j <= kDim && k <= kDim;
                            const float v = inner ? leaf->getValue(LeafT::coordToOffset(
                                                        o.offsetBy(i - 1, j - 1, k - 1)))
                                                  : acc.getValue(o.offsetBy(i - 1, j - 1, k - 1));
                            neg[i][j][k] = v < 0.f;
                            mark[i][j][k] = 0;
                        }
                bool anyMark = false;
                for (int i = 0; i + 1 < P; ++i)
                    for (int j = 0; j + 1 < P; ++j)
                        for (int k = 0; k + 1 < P; ++k) {
                            const int s = neg[i][j][k] + neg[i + 1][j][k] + neg[i][j + 1][k] +
                                          neg[i + 1][j + 1][k] + neg[i][j][k + 1] +
                                          neg[i + 1][j][k + 1] + neg[i][j + 1][k + 1] +
                                          neg[i + 1][j + 1][k + 1];
                            if (s == 0 || s == 8) continue;
                            anyMark = true;
                            for (int c = 0; c < 8; ++c)
                                mark[i + (c & 1)][j + ((c >> 1) & 1)][k + ((c >> 2) & 1)] = 1;
                        }
                if (!anyMark) continue;
                auto& out = found[leaf.pos()];
                for (int i = 0; i < P; ++i)
                    for (int j = 0; j < P; ++j)
                        for (int k = 0; k < P; ++k) {
                            if (!mark[i][j][k]) continue;
                            const openvdb::Coord ijk = o.offsetBy(i - 1, j - 1, k - 1);
                            const bool inner =
                                i > 0 && j > 0 && k > 0 && i <= kDim && j <= kDim && k <= kDim;
                            if (inner)
                                leaf->getValueMask().setOn(LeafT::coordToOffset(ijk));
                            else if (!acc.probeConstLeaf(ijk))
                                out.push_back(ijk);  // a tile voxel next to the leaf
                        }
            }
        });
    auto acc = grid.getAccessor();
    // Copy the value first: getValue() returns a reference into the node, and creating the leaf
    // of a tile overwrites that slot with the child pointer before the value is read.
    for (const auto& v : found)
        for (const auto& ijk : v) {
            const float value = acc.getValue(ijk);
            acc.setValueOn(ijk, value);
        }
}

std::size_t keepSampledComponents(openvdb::FloatGrid::Ptr& grid,
                                  const std::vector<openvdb::Vec3d>& insidePoints,
                                  const std::vector<openvdb::Vec3d>& outsidePoints) {
    const float floor = 0.5f * float(grid->voxelSize()[0]);
    // Blobs: interior components (phi < 0, tiles included) holding no inside point become
    // outside (|phi|, at least half a voxel, so no zero crossing is left where they were).
    auto interior = openvdb::tools::sdfInteriorMask(*grid);
    std::size_t removed =
        dropUnsampled(*grid, *interior, insidePoints, [&](float v) { return std::max(-v, floor); });
    // Bubbles: components of the exterior (phi >= 0) that neither reach the border of a box
    // around the interior nor hold an outside point (a true cavity, like a shell's, holds the
    // outside voxels across its boundary faces) become inside.
    if (!outsidePoints.empty()) {
        if (removed) interior = openvdb::tools::sdfInteriorMask(*grid);  // blobs changed it
        // OpenVDB's enclosed region is the interior plus every cavity (a positive region sealed
        // off by the interior), so the difference is exactly the exterior components that do not
        // reach the unbounded outside; usually a few voxels, far cheaper to segment than the
        // whole exterior.
        auto cavities = openvdb::tools::extractEnclosedRegion(*grid);
        cavities->tree().topologyDifference(interior->tree());
        if (cavities->tree().activeVoxelCount() > 0) {
            std::vector<openvdb::BoolGrid::Ptr> parts;
            openvdb::tools::segmentActiveVoxels(*cavities, parts);
            auto acc = grid->getAccessor();
            const auto& xf = grid->transform();
            for (auto& part : parts) {
                const openvdb::CoordBBox pb = part->evalActiveVoxelBoundingBox();
                auto pacc = part->getConstAccessor();
                bool sampled = false;
                for (const auto& p : outsidePoints) {
                    const openvdb::Coord c = xf.worldToIndexCellCentered(p);
                    if (pb.isInside(c) && pacc.isValueOn(c)) {
                        sampled = true;
                        break;
                    }
                }
                if (sampled) continue;  // a true cavity, like a shell's
                ++removed;
                part->tree().voxelizeActiveTiles();
                for (auto it = part->cbeginValueOn(); it; ++it) {
                    const openvdb::Coord ijk = it.getCoord();
                    acc.setValueOn(ijk, std::min(-acc.getValue(ijk), -floor));
                }
            }
        }
    }
    if (removed) {
        activateCrossings(*grid);
        openvdb::tools::pruneLevelSet(grid->tree());
    }
    return removed;
}

}  // namespace femo::surface
