// Sampling a phantom: the label map of its acquisition and the truth level set of each tissue.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "libfemo/phantom/phantom.h"
#include "libfemo/shape/level_set.h"

namespace femo::phantom {

using namespace femo::shape;
using openvdb::Coord;

openvdb::Int32Grid::Ptr sampleLabels(const Phantom& ph,
                                     openvdb::util::NullInterrupter* interrupter) {
    const ImageGeometry& g = ph.geometry;
    auto grid = openvdb::Int32Grid::create(0);
    grid->setName("labels");
    grid->setTransform(makeTransform(g));
    grid->setGridClass(openvdb::GRID_UNKNOWN);
    stampCommonMetadata(*grid);
    grid->insertMeta(meta::kImageSize,
                     openvdb::Vec3IMetadata(openvdb::Vec3i(g.size[0], g.size[1], g.size[2])));
    grid->insertMeta(meta::kSource, openvdb::StringMetadata("femo phantom"));

    const int nb[3] = {(g.size[0] + 7) / 8, (g.size[1] + 7) / 8, (g.size[2] + 7) / 8};
    const double halfDiag =
        0.5 * std::sqrt(std::pow(7 * g.spacing[0], 2) + std::pow(7 * g.spacing[1], 2) +
                        std::pow(7 * g.spacing[2], 2));
    const std::size_t nTissue = ph.tissues.size();
    std::vector<BBoxd> boxes(nTissue);
    for (std::size_t t = 0; t < nTissue; ++t) boxes[t] = ph.tissues[t].shape->bounds();
    using LeafT = openvdb::Int32Tree::LeafNodeType;

    if (interrupter) interrupter->start("sampling labels");
    for (int bz = 0; bz < nb[2]; ++bz) {
        checkInterrupt(interrupter, static_cast<int>(100.0 * bz / nb[2]));
        std::vector<LeafT*> leaves(static_cast<std::size_t>(nb[0]) * nb[1], nullptr);
        tbb::parallel_for(
            tbb::blocked_range<std::size_t>(0, leaves.size()),
            [&](const tbb::blocked_range<std::size_t>& r) {
                std::vector<int> cand;
                for (std::size_t b = r.begin(); b < r.end(); ++b) {
                    const int bx = static_cast<int>(b % nb[0]), by = static_cast<int>(b / nb[0]);
                    const Coord o(bx * 8, by * 8, bz * 8);
                    const Vec3d c = g.indexToWorld(Vec3d(o.x() + 3.5, o.y() + 3.5, o.z() + 3.5));
                    cand.clear();
                    int fill = 0;
                    for (std::size_t t = 0; t < nTissue; ++t) {
                        if (distanceToBox(boxes[t], c) > halfDiag) continue;
                        const Shape& s = *ph.tissues[t].shape;
                        const double d = s.distance(c), L = s.lipschitz();
                        if (d > L * halfDiag) continue;
                        if (d < -L * halfDiag) {
                            fill = ph.tissues[t].id;
                            break;
                        }
                        cand.push_back(static_cast<int>(t));
                    }
                    if (cand.empty() && fill == 0) continue;
                    auto* leaf = new LeafT(o, 0, false);
                    for (int i = 0; i < 8; ++i) {
                        for (int j = 0; j < 8; ++j) {
                            for (int k = 0; k < 8; ++k) {
                                const Coord ijk(o.x() + i, o.y() + j, o.z() + k);
                                if (ijk.x() >= g.size[0] || ijk.y() >= g.size[1] ||
                                    ijk.z() >= g.size[2])
                                    continue;
                                int label = fill;
                                if (!cand.empty()) {
                                    const Vec3d p =
                                        g.indexToWorld(Vec3d(ijk.x(), ijk.y(), ijk.z()));
                                    for (int t : cand) {
                                        if (distanceToBox(boxes[t], p) > 0.0) continue;
                                        if (ph.tissues[t].shape->distance(p) < 0.0) {
                                            label = ph.tissues[t].id;
                                            break;
                                        }
                                    }
                                }
                                if (label != 0) leaf->setValueOn(ijk, label);
                            }
                        }
                    }
                    if (leaf->isEmpty()) {
                        delete leaf;
                    } else {
                        leaves[b] = leaf;
                    }
                }
            });
        for (auto* leaf : leaves) {
            if (leaf) grid->tree().addLeaf(leaf);
        }
    }
    if (interrupter) interrupter->end();
    return grid;
}

openvdb::GridPtrVec truthLevelSets(const Phantom& ph, std::vector<TruthInfo>* info,
                                   openvdb::util::NullInterrupter* interrupter) {
    const PhantomOptions& o = ph.options;
    openvdb::GridPtrVec grids;
    if (interrupter) interrupter->start("truth level sets");
    for (std::size_t t = 0; t < ph.tissues.size(); ++t) {
        checkInterrupt(interrupter, static_cast<int>(100.0 * t / ph.tissues.size()));
        const TissueShape& ts = ph.tissues[t];
        if (!o.truthIds.empty() &&
            std::find(o.truthIds.begin(), o.truthIds.end(), ts.id) == o.truthIds.end())
            continue;
        const BBoxd b = ts.shape->bounds();
        std::vector<ShapePtr> higher;
        for (std::size_t u = 0; u < t; ++u) {
            const BBoxd ub = ph.tissues[u].shape->bounds();
            if (ub.hasOverlap(b)) higher.push_back(ph.tissues[u].shape);
        }
        bool clipped = false;
        for (int c = 0; c < 8; ++c) {
            const Vec3d corner((c & 1) ? b.max()[0] : b.min()[0], (c & 2) ? b.max()[1] : b.min()[1],
                               (c & 4) ? b.max()[2] : b.min()[2]);
            if (ph.fieldOfView->distance(corner) > 0.0) clipped = true;
        }
        auto region = intersect({subtract(ts.shape, higher), ph.fieldOfView});
        double h = o.truthVoxelMm;
        while (h * 2.0 <= o.truthMaxVoxelMm + 1e-9 &&
               narrowBandBlocks(*region, h, o.truthHalfWidthVoxels) * 512 > o.truthMaxBandVoxels) {
            h *= 2.0;
        }
        auto grid = levelSetOfShape(*region, h, o.truthHalfWidthVoxels, nullptr);
        if (grid->activeVoxelCount() == 0) continue;  // hidden by higher tissues or outside
        grid->setName(ts.name);
        stampTissueMetadata(*grid, ts.id, ts.priority);
        grid->insertMeta(meta::kSource, openvdb::StringMetadata("femo phantom analytic truth"));
        grid->insertMeta(meta::kVoxelMm, openvdb::DoubleMetadata(h));
        if (info) {
            TruthInfo ti;
            ti.id = ts.id;
            ti.name = ts.name;
            ti.voxelMm = h;
            ti.volumeMl = levelSetVolume(*grid) / 1000.0;
            ti.activeVoxels = static_cast<std::int64_t>(grid->activeVoxelCount());
            ti.clippedByFov = clipped;
            info->push_back(ti);
        }
        grids.push_back(grid);
    }
    if (interrupter) interrupter->end();
    return grids;
}

}  // namespace femo::phantom
