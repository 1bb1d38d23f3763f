#include "libfemo/surface/contour.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include "libfemo/core/error.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/transform.h"
#include "libfemo/surface/normals.h"

namespace femo::surface {

namespace {
using LeafT = openvdb::FloatTree::LeafNodeType;
constexpr int kDim = LeafT::DIM;  // 8

std::uint64_t leafKey(const openvdb::Coord& origin) {
    return (std::uint64_t(std::uint32_t(origin.x() + (1 << 20)) >> 3) << 42) |
           (std::uint64_t(std::uint32_t(origin.y() + (1 << 20)) >> 3) << 21) |
           (std::uint64_t(std::uint32_t(origin.z() + (1 << 20)) >> 3));
}
openvdb::Coord keyLeaf(std::uint64_t key) {
    const int mask = (1 << 21) - 1;
    return openvdb::Coord(int(((key >> 42) & mask) << 3) - (1 << 20),
                          int(((key >> 21) & mask) << 3) - (1 << 20),
                          int((key & mask) << 3) - (1 << 20));
}
/// Activate the voxels of every cell (2 x 2 x 2 voxels) whose corners change sign, so that
/// volume-to-mesh (which visits active voxels) closes the surface everywhere. Per leaf, the signs
/// of the leaf and a one-voxel shell around it are gathered once into a 10^3 array; every cell
/// with a corner in the leaf (min corner in [-1, 7]^3) is tested there. A leaf activates its own
/// voxels in place (only value masks change, so neighbours reading values concurrently are
/// unaffected) and collects the shell voxels that lie in tiles; shell voxels in other leaves are
/// activated by those leaves, which see the same cells.
void activateCrossings(openvdb::FloatGrid& grid) {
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
}  // namespace

openvdb::FloatGrid::Ptr pssLevelSet(const PointSetSurface& surface,
                                    const std::vector<openvdb::Vec3d>& seeds,
                                    const ContourOptions& options, ContourStats* statsOut,
                                    openvdb::util::NullInterrupter* interrupter) {
    if (!(options.voxelMm > 0.0)) throw InvalidInput("", "voxel size must be positive");
    const double v = options.voxelMm;
    const float hw = std::max(options.halfWidthVoxels, 3.f);
    const double band = hw * v;
    const double exact = std::min<double>(options.exactHalfWidth, hw) * v;
    auto xform = femo::makeIsotropicTransform(v);
    auto grid = openvdb::FloatGrid::create(float(band));
    grid->setTransform(xform);
    grid->setGridClass(openvdb::GRID_LEVEL_SET);

    // 1. Candidate leaves: those whose box comes within seedRadius + band of a seed.
    const double reach = options.seedRadiusMm + band;
    std::vector<std::uint64_t> keys;
    {
        std::vector<std::vector<std::uint64_t>> perChunk((seeds.size() + 4095) / 4096);
        tbb::parallel_for(std::size_t(0), perChunk.size(), [&](std::size_t c) {
            auto& out = perChunk[c];
            const std::size_t end = std::min(seeds.size(), (c + 1) * 4096);
            // Seeds grouped by the leaf holding them; each group's bounding box, grown by the
            // reach, names the candidates (neighbouring seeds share most of theirs).
            std::vector<std::pair<std::uint64_t, openvdb::Vec3d>> bySeedLeaf;
            bySeedLeaf.reserve(end - c * 4096);
            for (std::size_t i = c * 4096; i < end; ++i) {
                const openvdb::Vec3d p = xform->worldToIndex(seeds[i]);
                bySeedLeaf.emplace_back(leafKey(openvdb::Coord::floor(p) & ~(kDim - 1)), p);
            }
            std::sort(bySeedLeaf.begin(), bySeedLeaf.end(),
                      [](const auto& a, const auto& b) { return a.first < b.first; });
            for (std::size_t g = 0; g < bySeedLeaf.size();) {
                openvdb::Vec3d pmin = bySeedLeaf[g].second, pmax = pmin;
                std::size_t e = g + 1;
                for (; e < bySeedLeaf.size() && bySeedLeaf[e].first == bySeedLeaf[g].first; ++e) {
                    pmin = openvdb::math::minComponent(pmin, bySeedLeaf[e].second);
                    pmax = openvdb::math::maxComponent(pmax, bySeedLeaf[e].second);
                }
                g = e;
                const openvdb::Coord lo =
                    openvdb::Coord::floor(pmin - openvdb::Vec3d(reach / v - 0.5)) & ~(kDim - 1);
                const openvdb::Coord hi =
                    openvdb::Coord::floor(pmax + openvdb::Vec3d(reach / v + 0.5)) & ~(kDim - 1);
                for (int x = lo.x(); x <= hi.x(); x += kDim)
                    for (int y = lo.y(); y <= hi.y(); y += kDim)
                        for (int z = lo.z(); z <= hi.z(); z += kDim)
                            out.push_back(leafKey(openvdb::Coord(x, y, z)));
            }
            std::sort(out.begin(), out.end());
            out.erase(std::unique(out.begin(), out.end()), out.end());
        });
        for (auto& c : perChunk) keys.insert(keys.end(), c.begin(), c.end());
        std::sort(keys.begin(), keys.end());
        keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
    }

    // 2. Per leaf: centre test, 3x3x3 lattice, exact evaluation in the band.
    const double h = surface.parameters().support;
    const double halfDiag = 0.5 * (kDim - 1) * std::sqrt(3.0) * v;
    const double tol = options.signToleranceMm;
    const openvdb::BoolGrid* mask = options.mask;
    const bool subsample = 2.0 * v <= options.maxNodeSpacingMm;
    // The label-map bound of f near the mask's boundary (ContourOptions::insideCentres), in the
    // mask's index space.
    constexpr double kBoundReach = 1.0;  // index units: the surface is within one of a centre
    std::vector<openvdb::Vec3d> insideIdx, outsideIdx;
    std::unique_ptr<PointIndex> insideTree, outsideTree;
    double minSpacing = 1.0;
    if (mask) {
        const openvdb::Vec3d vs = mask->transform().voxelSize();
        minSpacing = std::min({vs[0], vs[1], vs[2]});
        auto build = [&](const std::vector<openvdb::Vec3d>* world, std::vector<openvdb::Vec3d>& idx,
                         std::unique_ptr<PointIndex>& tree) {
            if (!world || world->empty()) return;
            idx.reserve(world->size());
            for (const auto& p : *world) idx.push_back(mask->transform().worldToIndex(p));
            tree = std::make_unique<PointIndex>(idx);
        };
        build(options.insideCentres, insideIdx, insideTree);
        build(options.outsideCentres, outsideIdx, outsideTree);
    }
    std::vector<LeafT*> leaves(keys.size(), nullptr);
    std::atomic<std::size_t> nEval{0}, nOut{0};
    std::atomic<bool> stop{false};
    // Polled from worker threads: serialised, the tasks stay the caller's.
    SerialInterrupter serial(interrupter, true);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const float fb = float(band) * 0.999f;  // magnitude of a mask-decided band value
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, keys.size(), 8),
        [&](const tbb::blocked_range<std::size_t>& r) {
            if (stop) return;
            if (interrupter &&
                serial.wasInterrupted(int(100.0 * double(r.begin()) / double(keys.size())))) {
                stop = true;
                return;
            }
            std::unique_ptr<openvdb::tree::ValueAccessor<const openvdb::BoolTree>> macc;
            if (mask)
                macc = std::make_unique<openvdb::tree::ValueAccessor<const openvdb::BoolTree>>(
                    mask->tree());
            // +1 outside the mask, -1 inside (nearest label voxel).
            auto maskSign = [&](const openvdb::Vec3d& world) {
                return macc->isValueOn(mask->transform().worldToIndexCellCentered(world)) ? -1.f
                                                                                          : 1.f;
            };
            SampleBlock cand, sub[8];
            std::vector<std::uint32_t> nearIdx;
            std::vector<double> nearD2;
            std::size_t evals = 0, outside = 0;
            for (std::size_t l = r.begin(); l != r.end(); ++l) {
                const openvdb::Coord origin = keyLeaf(keys[l]);
                const openvdb::Vec3d centreIdx =
                    origin.asVec3d() + openvdb::Vec3d(0.5 * (kDim - 1));
                const openvdb::Vec3d centre = xform->indexToWorld(centreIdx);
                surface.gather(centre, h + halfDiag, cand);
                if (cand.count == 0 && !mask) continue;
                const auto lc = surface.evaluate(centre, cand);
                ++evals;
                // Far from f's zero set: |f| at the centre beyond the leaf's half diagonal and
                // the band; or, outside the domain, no sample that close (the smoothed samples lie
                // on the zero set, and outside the domain there is no surface).
                bool far = lc.inDomain && std::abs(lc.value) > halfDiag + band + v;
                if (!lc.inDomain && mask) {
                    const float cx = float(centre[0]), cy = float(centre[1]), cz = float(centre[2]);
                    const float reachFar = float(halfDiag + band + v);
                    float nearest2 = std::numeric_limits<float>::max();
                    for (std::size_t i = 0; i < cand.count; ++i) {
                        const float dx = cand.px[i] - cx, dy = cand.py[i] - cy,
                                    dz = cand.pz[i] - cz;
                        nearest2 = std::min(nearest2, dx * dx + dy * dy + dz * dz);
                    }
                    far = nearest2 > reachFar * reachFar;
                }
                if (far) {
                    if (!mask) continue;
                    // One sign for the leaf if the mask agrees at its centre and corners (kept
                    // as an inactive leaf so that the flood fill sees a closed shell): f's sign,
                    // or the mask's outside the domain.
                    const float s = lc.inDomain ? (lc.value < 0 ? -1.f : 1.f) : maskSign(centre);
                    bool agree = maskSign(centre) == s;
                    for (int c = 0; c < 8 && agree; ++c) {
                        const openvdb::Vec3d idx =
                            origin.asVec3d() +
                            openvdb::Vec3d((c & 1) ? 7 : 0, (c & 2) ? 7 : 0, (c & 4) ? 7 : 0);
                        agree = maskSign(xform->indexToWorld(idx)) == s;
                    }
                    if (agree) {
                        leaves[l] = new LeafT(origin, s * float(band), false);
                        continue;
                    }
                }
                if (!lc.inDomain) ++outside;
                // Lattice at leaf-local coordinates 0, 3.5, 7 per axis.
                float lat[3][3][3];
                for (int a = 0; a < 3; ++a)
                    for (int b = 0; b < 3; ++b)
                        for (int c = 0; c < 3; ++c) {
                            const openvdb::Vec3d idx =
                                origin.asVec3d() + openvdb::Vec3d(a, b, c) * (0.5 * (kDim - 1));
                            const auto le = surface.evaluate(xform->indexToWorld(idx), cand);
                            ++evals;
                            if (!le.inDomain) ++outside;
                            lat[a][b][c] = le.inDomain ? float(le.value) : nan;
                        }
                // Sub-blocks of 4^3 voxels: candidates within h of any of their voxels.
                const double subHalfDiag = 1.5 * std::sqrt(3.0) * v;
                bool subReady[8] = {false, false, false, false, false, false, false, false};
                auto leaf = std::make_unique<LeafT>(origin, float(band), false);
                bool any = false;
                const double step = 0.5 * (kDim - 1);
                // Store value @a f (known sign) at @a off, or let the mask decide.
                auto store = [&](openvdb::Index off, float f, bool known,
                                 const openvdb::Coord& ijk) {
                    if (mask) {
                        // The voxel in the mask's index space: its cell and, for the bound
                        // below, the point itself.
                        const openvdb::Vec3d qi =
                            mask->transform().worldToIndex(xform->indexToWorld(ijk.asVec3d()));
                        const bool in = macc->isValueOn(openvdb::Coord::round(qi));
                        const float s = in ? -1.f : 1.f;
                        if (!known || ((f < 0) != in && std::abs(f) > tol)) {
                            leaf->setValueOn(off, s * fb);
                            any = true;
                            return;
                        }
                        // Where f contradicts the mask near its zero set, bound it by the
                        // label map: the surface passes within half a label-voxel diagonal of
                        // the centres of the voxels across the boundary, so inside the PSS a
                        // point must lie that close to an inside centre (and outside it, to an
                        // outside centre). f = max(f, b) with b the smooth excess distance
                        // (index units of the label map, times its smallest spacing), a CSG
                        // intersection that trims the fins the PSS extrapolates past a thin
                        // layer's rim without a blocky cut.
                        if ((f < 0) != in && (in ? outsideTree : insideTree)) {
                            (in ? outsideTree : insideTree)->knn(qi, 1, nearIdx, nearD2);
                            if (!nearD2.empty()) {
                                const float b =
                                    float(minSpacing * (std::sqrt(nearD2[0]) - kBoundReach));
                                f = in ? std::min(f, -b) : std::max(f, b);
                            }
                        }
                    } else if (!known) {
                        leaf->setValueOff(off, float(band));
                        return;
                    }
                    if (std::abs(f) < band) {
                        leaf->setValueOn(off, f);
                        any = true;
                    } else {
                        leaf->setValueOff(off, f < 0 ? -float(band) : float(band));
                    }
                };
                // Exact f at voxel (i, j, k) of the leaf, over the samples of its octant.
                auto exactAt = [&](int i, int j, int k, float& out) {
                    const int sb = (i < 4 ? 0 : 4) + (j < 4 ? 0 : 2) + (k < 4 ? 0 : 1);
                    if (!subReady[sb]) {
                        const openvdb::Vec3d sc =
                            origin.asVec3d() +
                            openvdb::Vec3d(i < 4 ? 1.5 : 5.5, j < 4 ? 1.5 : 5.5, k < 4 ? 1.5 : 5.5);
                        PointSetSurface::filter(cand, xform->indexToWorld(sc), h + subHalfDiag,
                                                sub[sb]);
                        subReady[sb] = true;
                    }
                    ++evals;
                    const auto lv = surface.evaluate(
                        xform->indexToWorld((origin + openvdb::Coord(i, j, k)).asVec3d()), sub[sb]);
                    if (!lv.inDomain) ++outside;
                    out = float(lv.value);
                    return lv.inDomain;
                };
                // f'' per axis (value per voxel^2) along the lattice's central lines, 0 where
                // the lattice left the domain.
                double curv[3] = {0.0, 0.0, 0.0};
                {
                    const float m = lat[1][1][1];
                    const float ends[3][2] = {{lat[0][1][1], lat[2][1][1]},
                                              {lat[1][0][1], lat[1][2][1]},
                                              {lat[1][1][0], lat[1][1][2]}};
                    for (int ax = 0; ax < 3; ++ax) {
                        const double d2 = (double(ends[ax][0]) - 2.0 * m + ends[ax][1]) /
                                          (0.25 * (kDim - 1) * (kDim - 1));
                        if (std::isfinite(d2)) curv[ax] = d2;
                    }
                }
                // Nodes of the subsampled evaluation: leaf coordinates 0, 2, 4, 6, 7 per axis
                // (all inside the leaf, so the octant blocks cover them); odd voxels 1, 3, 5 are
                // the mean of their two neighbours per axis.
                std::uint8_t nodeState[5][5][5] = {};  // 0 not evaluated, 1 value, 2 no value
                float nodeValue[5][5][5];
                auto node = [&](int i, int j, int k, float& out) {
                    const int a = i == 7 ? 4 : i / 2, b = j == 7 ? 4 : j / 2,
                              c = k == 7 ? 4 : k / 2;
                    std::uint8_t& st = nodeState[a][b][c];
                    if (st == 0) st = exactAt(i, j, k, nodeValue[a][b][c]) ? 1 : 2;
                    out = nodeValue[a][b][c];
                    return st == 1;
                };
                // 1: @a out holds f; -1: every node is outside the domain (so is the voxel, to
                // within the node spacing); 0: some are, evaluate the voxel itself.
                auto nodeInterpolate = [&](int i, int j, int k, float& out) {
                    const bool oi = (i & 1) && i != 7, oj = (j & 1) && j != 7,
                               ok = (k & 1) && k != 7;
                    double sum = 0.0;
                    int n = 0, missing = 0;
                    for (int di = oi ? -1 : 0; di <= (oi ? 1 : 0); di += 2)
                        for (int dj = oj ? -1 : 0; dj <= (oj ? 1 : 0); dj += 2)
                            for (int dk = ok ? -1 : 0; dk <= (ok ? 1 : 0); dk += 2) {
                                float v;
                                ++n;
                                if (!node(i + di, j + dj, k + dk, v)) {
                                    ++missing;
                                    continue;
                                }
                                sum += v;
                            }
                    if (missing) return missing == n ? -1 : 0;
                    // Linear interpolation over a span d misses d^2 f'' / 8 per interpolated
                    // axis (f convex outside a convex surface: it would shrink it); f'' per axis
                    // from the lattice's second differences (f'' varies on the scale of the
                    // surface's radius, far beyond the leaf).
                    out = float(sum / n - 0.5 * ((oi ? curv[0] : 0.0) + (oj ? curv[1] : 0.0) +
                                                 (ok ? curv[2] : 0.0)));
                    return 1;
                };
                for (int i = 0; i < kDim; ++i)
                    for (int j = 0; j < kDim; ++j)
                        for (int k = 0; k < kDim; ++k) {
                            // Trilinear interpolation in the lattice octant holding (i, j, k).
                            const int a = i < 4 ? 0 : 1, b = j < 4 ? 0 : 1, c = k < 4 ? 0 : 1;
                            const double tx = (i - a * step) / step, ty = (j - b * step) / step,
                                         tz = (k - c * step) / step;
                            double fi = 0.0;
                            bool known = true;
                            for (int da = 0; da < 2 && known; ++da)
                                for (int db = 0; db < 2 && known; ++db)
                                    for (int dc = 0; dc < 2; ++dc) {
                                        const float lv = lat[a + da][b + db][c + dc];
                                        if (std::isnan(lv)) {
                                            known = false;
                                            break;
                                        }
                                        fi += (da ? tx : 1 - tx) * (db ? ty : 1 - ty) *
                                              (dc ? tz : 1 - tz) * lv;
                                    }
                            const openvdb::Coord ijk = origin + openvdb::Coord(i, j, k);
                            const openvdb::Index off = LeafT::coordToOffset(ijk);
                            // Margin: the interpolation error of a near-distance function.
                            if (known && std::abs(fi) > exact + 0.25 * v) {
                                store(off, float(fi), true, ijk);
                                continue;
                            }
                            // Near f's zero set: exact f at this voxel, or the interpolation
                            // of exact f at the surrounding nodes.
                            int nodes = 0;
                            float fv = 0.f;
                            if (subsample) {
                                nodes = nodeInterpolate(i, j, k, fv);
                                if (nodes == 1) {
                                    store(off, fv, true, ijk);
                                    continue;
                                }
                            }
                            if (nodes == -1 || !exactAt(i, j, k, fv)) {
                                // Outside the domain: no surface here; the mask's sign, or the
                                // lattice's sign if known.
                                if (mask)
                                    store(off, 0.f, false, ijk);
                                else
                                    leaf->setValueOff(off,
                                                      known && fi < 0 ? -float(band) : float(band));
                                continue;
                            }
                            store(off, fv, true, ijk);
                        }
                if (any || mask) leaves[l] = leaf.release();
            }
            nEval += evals;
            nOut += outside;
        });
    if (stop) {
        for (auto* l : leaves) delete l;
        throw Interrupted("", "interrupted");
    }
    for (auto* l : leaves) {
        if (l) grid->tree().addLeaf(l);  // the tree takes ownership
    }
    if (options.mask) {
        // Every leaf voxel already carries its sign: flood-fill only the tiles (minLevel 1), then
        // activate both sides of every sign change, so that volume-to-mesh (which visits active
        // voxels) closes the surface everywhere.
        // Tiles hold no leaf, so no boundary face of the mask: the mask's sign at a tile's
        // centre is its sign throughout.
        {
            auto macc = options.mask->getConstAccessor();
            const auto& mx = options.mask->transform();
            auto it = grid->tree().beginValueAll();
            it.setMaxDepth(openvdb::FloatTree::ValueAllIter::LEAF_DEPTH - 1);
            for (; it; ++it) {
                openvdb::CoordBBox b;
                it.getBoundingBox(b);
                const openvdb::Vec3d c =
                    xform->indexToWorld(0.5 * (b.min().asVec3d() + b.max().asVec3d()));
                const bool inside = macc.isValueOn(mx.worldToIndexCellCentered(c));
                it.setValue(inside ? -float(band) : float(band));
            }
        }
        activateCrossings(*grid);
    } else {
        openvdb::tools::signedFloodFill(grid->tree());
    }
    openvdb::tools::pruneLevelSet(grid->tree());
    if (statsOut) {
        statsOut->leaves = keys.size();
        statsOut->evaluations = nEval;
        statsOut->outsideDomain = nOut;
        statsOut->activeVoxels = grid->activeVoxelCount();
    }
    return grid;
}

namespace {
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
