#include "libfemo/shape/level_set.h"

#include <openvdb/tools/FastSweeping.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/transform.h"

namespace femo::shape {

using openvdb::Coord;

namespace {

struct BandCollector {
    const Shape& shape;
    double h, band, lip;
    // collect leaf origins (multiples of 8) whose 8^3 block may hold narrow-band voxels
    void descend(const Coord& o, int dim, std::vector<Coord>& out) const {
        const double half = 0.5 * (dim - 1) * h;
        const Vec3d c((o.x() + 0.5 * (dim - 1)) * h, (o.y() + 0.5 * (dim - 1)) * h,
                      (o.z() + 0.5 * (dim - 1)) * h);
        const double r = half * std::sqrt(3.0);
        const double d = shape.distance(c);
        if (std::abs(d) > lip * r + band) return;
        if (dim == 8) {
            out.push_back(o);
            return;
        }
        const int hd = dim / 2;
        for (int k = 0; k < 2; ++k) {
            for (int j = 0; j < 2; ++j) {
                for (int i = 0; i < 2; ++i) descend(o + Coord(i * hd, j * hd, k * hd), hd, out);
            }
        }
    }
    std::vector<Coord> collect() const {
        const BBoxd b = shape.bounds();
        const double pad = band + 2.0 * h;
        Coord lo, hi;
        for (int k = 0; k < 3; ++k) {
            lo[k] = static_cast<int>(std::floor((b.min()[k] - pad) / h));
            hi[k] = static_cast<int>(std::ceil((b.max()[k] + pad) / h));
        }
        const int top = 64;  // top-level block, voxels
        auto floorDiv = [](int a, int m) { return (a >= 0 ? a / m : -((-a + m - 1) / m)) * m; };
        std::vector<Coord> tops;
        for (int z = floorDiv(lo.z(), top); z <= hi.z(); z += top) {
            for (int y = floorDiv(lo.y(), top); y <= hi.y(); y += top) {
                for (int x = floorDiv(lo.x(), top); x <= hi.x(); x += top)
                    tops.emplace_back(x, y, z);
            }
        }
        std::vector<std::vector<Coord>> parts(tops.size());
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, tops.size()),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                              for (std::size_t i = r.begin(); i < r.end(); ++i)
                                  descend(tops[i], top, parts[i]);
                          });
        std::vector<Coord> all;
        for (auto& p : parts) all.insert(all.end(), p.begin(), p.end());
        return all;
    }
};

}  // namespace

std::int64_t narrowBandBlocks(const Shape& shape, double voxelMm, float halfWidthVoxels) {
    BandCollector bc{shape, voxelMm, halfWidthVoxels * voxelMm, shape.lipschitz()};
    return static_cast<std::int64_t>(bc.collect().size());
}

openvdb::FloatGrid::Ptr levelSetOfShape(const Shape& shape, double h, float halfWidthVoxels,
                                        openvdb::util::NullInterrupter* interrupter) {
    const double band = halfWidthVoxels * h;
    BandCollector bc{shape, h, band, shape.lipschitz()};
    const std::vector<Coord> blocks = bc.collect();
    using LeafT = openvdb::FloatTree::LeafNodeType;
    auto grid = openvdb::FloatGrid::create(static_cast<float>(band));
    grid->setTransform(makeIsotropicTransform(h));
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    const std::size_t chunk = 4096;
    for (std::size_t start = 0; start < blocks.size(); start += chunk) {
        checkInterrupt(interrupter,
                       static_cast<int>(100.0 * start / std::max<std::size_t>(1, blocks.size())));
        const std::size_t end = std::min(blocks.size(), start + chunk);
        std::vector<LeafT*> leaves(end - start, nullptr);
        tbb::parallel_for(
            tbb::blocked_range<std::size_t>(start, end),
            [&](const tbb::blocked_range<std::size_t>& r) {
                for (std::size_t b = r.begin(); b < r.end(); ++b) {
                    const Coord o = blocks[b];
                    auto* leaf = new LeafT(o, static_cast<float>(band), false);
                    for (int i = 0; i < 8; ++i) {
                        for (int j = 0; j < 8; ++j) {
                            for (int k = 0; k < 8; ++k) {
                                const Coord ijk = o + Coord(i, j, k);
                                const double v =
                                    shape.distance(Vec3d(ijk.x() * h, ijk.y() * h, ijk.z() * h));
                                if (std::abs(v) < band) {
                                    leaf->setValueOn(ijk, static_cast<float>(v));
                                } else {
                                    leaf->setValueOff(ijk,
                                                      static_cast<float>(v < 0 ? -band : band));
                                }
                            }
                        }
                    }
                    if (leaf->isEmpty()) {
                        delete leaf;
                    } else {
                        leaves[b - start] = leaf;
                    }
                }
            });
        for (auto* leaf : leaves) {
            if (leaf) grid->tree().addLeaf(leaf);
        }
    }
    openvdb::tools::signedFloodFill(grid->tree());
    return grid;
}

openvdb::FloatGrid::Ptr resampledLevelSet(const openvdb::FloatGrid& fine, double voxelMm) {
    auto xf = openvdb::math::Transform::createLinearTransform(voxelMm);
    const float bg = std::max(fine.background(), float(1.5 * voxelMm));
    auto out = openvdb::FloatGrid::create(bg);
    out->setTransform(xf);
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    {
        auto acc = out->getAccessor();
        for (auto v = fine.cbeginValueOn(); v; ++v) {
            if (!v.isVoxelValue()) continue;
            acc.setValueOn(openvdb::Coord::round(xf->worldToIndex(fine.indexToWorld(v.getCoord()))),
                           0.0f);
        }
    }
    // Finer voxels than the input's: each input voxel marks one of several, so the band is
    // dilated to close it (else the flood fill below leaks through the gaps).
    const double ratio = fine.voxelSize()[0] / voxelMm;
    if (ratio > 1.0 + 1e-9) {
        openvdb::tools::dilateActiveValues(out->tree(), int(std::ceil(ratio)),
                                           openvdb::tools::NN_FACE_EDGE_VERTEX);
        out->tree().voxelizeActiveTiles();  // the dilation collapses full leaves into tiles
    }
    tbb::parallel_for(
        openvdb::tree::IteratorRange<openvdb::FloatTree::LeafIter>(out->tree().beginLeaf()),
        [&](auto& range) {
            // GridSampler keeps a pointer to the accessor: a named one.
            const openvdb::FloatGrid::ConstAccessor acc = fine.getConstAccessor();
            openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor,
                                        openvdb::tools::BoxSampler>
                sampler(acc, fine.transform());
            for (; range; ++range)
                for (auto v = range.iterator()->beginValueOn(); v; ++v) {
                    const float d = float(sampler.wsSample(xf->indexToWorld(v.getCoord())));
                    v.setValue(std::clamp(d, -bg, bg));
                }
        });
    openvdb::tools::signedFloodFill(out->tree());
    out->insertMeta(fine);
    out->setName(fine.getName());
    return out;
}

openvdb::FloatGrid::Ptr rigidlyMovedLevelSet(const openvdb::FloatGrid& g,
                                             const openvdb::Mat4d& motion) {
    if (g.getGridClass() != openvdb::GRID_LEVEL_SET)
        throw InvalidInput(Subject::object(g.getName()), "not a level set");
    // Row vectors: OpenVDB's Mat4d maps p as p * M, the rotation in the upper 3x3.
    const openvdb::Mat3d r = motion.getMat3();
    if (!(r * r.transpose()).eq(openvdb::Mat3d::identity(), 1e-6) || !(r.det() > 0.0))
        throw InvalidInput(Subject::object(g.getName()), "the motion is not rigid");
    const openvdb::Mat4d inverse = motion.inverse();
    const openvdb::math::Transform& xf = g.transform();
    const float bg = g.background();
    openvdb::FloatGrid::Ptr out = openvdb::FloatGrid::create(bg);
    out->setTransform(xf.copy());
    {
        auto acc = out->getAccessor();
        for (auto v = g.cbeginValueOn(); v; ++v) {
            if (!v.isVoxelValue()) continue;
            const Vec3d q = motion.transform(g.indexToWorld(v.getCoord()));
            acc.setValueOn(openvdb::Coord::round(xf.worldToIndex(q)), 0.0f);
        }
    }
    // A rotated lattice's images leave gaps between them: one voxel closes them.
    openvdb::tools::dilateActiveValues(out->tree(), 1, openvdb::tools::NN_FACE_EDGE_VERTEX);
    out->tree().voxelizeActiveTiles();
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(out->tree());
    leaves.foreach ([&](openvdb::FloatTree::LeafNodeType& leaf, std::size_t) {
        const openvdb::FloatGrid::ConstAccessor acc = g.getConstAccessor();
        openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler>
            sampler(acc, xf);
        for (auto v = leaf.beginValueOn(); v; ++v) {
            const Vec3d p = inverse.transform(xf.indexToWorld(v.getCoord()));
            v.setValue(std::clamp(float(sampler.wsSample(p)), -bg, bg));
        }
    });
    openvdb::tools::signedFloodFill(out->tree());
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    out->insertMeta(g);
    out->setName(g.getName());
    return out;
}

openvdb::FloatGrid::Ptr widenedLevelSet(const openvdb::FloatGrid& g, double voxelMm,
                                        double outsideMm, double insideMm) {
    // The band resampled (trilinear) and widened by sweeping: levelSetRebuild would mesh the
    // fine grid first, several times slower on a 0.5 mm UFU.
    openvdb::FloatGrid::Ptr out = resampledLevelSet(g, voxelMm);
    if (outsideMm > 3 * voxelMm)
        out = openvdb::tools::dilateSdf(
            *out, int(std::ceil(outsideMm / voxelMm)) - 3, openvdb::tools::NN_FACE_EDGE, 1,
            openvdb::tools::FastSweepingDomain::SWEEP_GREATER_THAN_ISOVALUE);
    if (insideMm > 3 * voxelMm)
        out = openvdb::tools::dilateSdf(
            *out, int(std::ceil(insideMm / voxelMm)) - 3, openvdb::tools::NN_FACE_EDGE, 1,
            openvdb::tools::FastSweepingDomain::SWEEP_LESS_THAN_ISOVALUE);
    // The sweeping leaves the inactive values at +background: the interior is signed again.
    openvdb::tools::signedFloodFill(out->tree());
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    return out;
}

}  // namespace femo::shape
