#include "libfemo/surface/pss_level_set.h"

#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>

#include "libfemo/core/error.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/transform.h"
#include "libfemo/surface/components.h"

namespace femo::surface {

namespace {
using LeafT = openvdb::FloatTree::LeafNodeType;
constexpr int kLeafDim = LeafT::DIM;  // 8
/// Index units of the label map: the surface lies within one of a boundary voxel's centre.
constexpr double kBoundReach = 1.0;

/// A leaf origin as one sortable integer (21 bits per axis, leaf units).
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
}  // namespace

/// Scratch of one chunk of leaves (one TBB task): the mask accessor, the candidate samples of a
/// leaf and of its octants, the nearest-centre buffers and the evaluation counts.
struct PssLevelSet::Worker {
    std::unique_ptr<openvdb::tree::ValueAccessor<const openvdb::BoolTree>> mask;  ///< or null
    SampleBlock candidates;  ///< samples within the support of any voxel of the leaf
    SampleBlock octants[8];  ///< those within the support of each 4^3 octant
    std::vector<std::uint32_t> nearIdx;
    std::vector<double> nearD2;
    std::size_t evaluations = 0, outsideDomain = 0;
};

/// The voxels of one leaf that is not far from f's zero set: f on a 3 x 3 x 3 lattice, its
/// trilinear interpolation where that is far enough from the zero set, exact f (or the node
/// sub-lattice's interpolation) nearer, the mask's sign where the PSS has none.
class PssLevelSet::LeafEvaluation {
  public:
    LeafEvaluation(const PssLevelSet& owner, const openvdb::Coord& origin, Worker& worker)
        : ls_(owner),
          w_(worker),
          origin_(origin),
          leaf_(std::make_unique<LeafT>(origin, float(owner.band_), false)) {}

    /// The leaf's values; null if it holds no band voxel and there is no mask.
    LeafT* run() {
        evaluateLattice();
        estimateCurvature();
        const double step = 0.5 * (kLeafDim - 1);
        for (int i = 0; i < kLeafDim; ++i)
            for (int j = 0; j < kLeafDim; ++j)
                for (int k = 0; k < kLeafDim; ++k) {
                    double fi = 0.0;
                    const bool known = interpolateLattice(i, j, k, step, fi);
                    const openvdb::Coord ijk = origin_ + openvdb::Coord(i, j, k);
                    const openvdb::Index off = LeafT::coordToOffset(ijk);
                    // Margin: the interpolation error of a near-distance function.
                    if (known && std::abs(fi) > ls_.exact_ + 0.25 * ls_.voxel_) {
                        store(off, float(fi), true, ijk);
                        continue;
                    }
                    // Near f's zero set: exact f at this voxel, or the interpolation of exact f
                    // at the surrounding nodes.
                    int nodes = 0;
                    float fv = 0.f;
                    if (ls_.subsample_) {
                        nodes = interpolateNodes(i, j, k, fv);
                        if (nodes == 1) {
                            store(off, fv, true, ijk);
                            continue;
                        }
                    }
                    if (nodes == -1 || !exactAt(i, j, k, fv)) {
                        // Outside the domain: no surface here; the mask's sign, or the lattice's
                        // sign if known.
                        if (ls_.options_.mask)
                            store(off, 0.f, false, ijk);
                        else
                            leaf_->setValueOff(
                                off, known && fi < 0 ? -float(ls_.band_) : float(ls_.band_));
                        continue;
                    }
                    store(off, fv, true, ijk);
                }
        return any_ || ls_.options_.mask ? leaf_.release() : nullptr;
    }

  private:
    /// f at leaf-local coordinates 0, 3.5, 7 per axis, NaN outside the domain.
    void evaluateLattice() {
        const float nan = std::numeric_limits<float>::quiet_NaN();
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b)
                for (int c = 0; c < 3; ++c) {
                    const openvdb::Vec3d idx =
                        origin_.asVec3d() + openvdb::Vec3d(a, b, c) * (0.5 * (kLeafDim - 1));
                    const auto le =
                        ls_.surface_.evaluate(ls_.xform_->indexToWorld(idx), w_.candidates);
                    ++w_.evaluations;
                    if (!le.inDomain) ++w_.outsideDomain;
                    lat_[a][b][c] = le.inDomain ? float(le.value) : nan;
                }
    }

    /// f'' per axis (value per voxel^2) along the lattice's central lines, 0 where the lattice
    /// left the domain.
    void estimateCurvature() {
        const float m = lat_[1][1][1];
        const float ends[3][2] = {{lat_[0][1][1], lat_[2][1][1]},
                                  {lat_[1][0][1], lat_[1][2][1]},
                                  {lat_[1][1][0], lat_[1][1][2]}};
        for (int ax = 0; ax < 3; ++ax) {
            const double d2 = (double(ends[ax][0]) - 2.0 * m + ends[ax][1]) /
                              (0.25 * (kLeafDim - 1) * (kLeafDim - 1));
            if (std::isfinite(d2)) curv_[ax] = d2;
        }
    }

    /// Trilinear interpolation of the lattice in the octant holding voxel (i, j, k) into @a fi;
    /// false if a corner of that octant left the domain.
    bool interpolateLattice(int i, int j, int k, double step, double& fi) const {
        const int a = i < 4 ? 0 : 1, b = j < 4 ? 0 : 1, c = k < 4 ? 0 : 1;
        const double tx = (i - a * step) / step, ty = (j - b * step) / step,
                     tz = (k - c * step) / step;
        fi = 0.0;
        for (int da = 0; da < 2; ++da)
            for (int db = 0; db < 2; ++db)
                for (int dc = 0; dc < 2; ++dc) {
                    const float lv = lat_[a + da][b + db][c + dc];
                    if (std::isnan(lv)) return false;
                    fi += (da ? tx : 1 - tx) * (db ? ty : 1 - ty) * (dc ? tz : 1 - tz) * lv;
                }
        return true;
    }

    /// Exact f at voxel (i, j, k) of the leaf into @a out, over the samples of its octant
    /// (gathered on first use); false outside the domain.
    bool exactAt(int i, int j, int k, float& out) {
        const int sb = (i < 4 ? 0 : 4) + (j < 4 ? 0 : 2) + (k < 4 ? 0 : 1);
        if (!octantReady_[sb]) {
            const openvdb::Vec3d sc =
                origin_.asVec3d() +
                openvdb::Vec3d(i < 4 ? 1.5 : 5.5, j < 4 ? 1.5 : 5.5, k < 4 ? 1.5 : 5.5);
            PointSetSurface::filter(w_.candidates, ls_.xform_->indexToWorld(sc),
                                    ls_.support_ + ls_.octantHalfDiag_, w_.octants[sb]);
            octantReady_[sb] = true;
        }
        ++w_.evaluations;
        const auto lv = ls_.surface_.evaluate(
            ls_.xform_->indexToWorld((origin_ + openvdb::Coord(i, j, k)).asVec3d()),
            w_.octants[sb]);
        if (!lv.inDomain) ++w_.outsideDomain;
        out = float(lv.value);
        return lv.inDomain;
    }

    /// Exact f at a node of the sub-lattice (leaf coordinates 0, 2, 4, 6, 7 per axis, all inside
    /// the leaf, so the octant blocks cover them), evaluated once; false outside the domain.
    bool node(int i, int j, int k, float& out) {
        const int a = i == 7 ? 4 : i / 2, b = j == 7 ? 4 : j / 2, c = k == 7 ? 4 : k / 2;
        std::uint8_t& st = nodeState_[a][b][c];
        if (st == 0) st = exactAt(i, j, k, nodeValue_[a][b][c]) ? 1 : 2;
        out = nodeValue_[a][b][c];
        return st == 1;
    }

    /// f at voxel (i, j, k) from the nodes around it: a node's own value, or the mean of its two
    /// neighbouring nodes per odd axis (voxels 1, 3, 5) with a curvature correction.
    /// @return 1: @a out holds f; -1: every node is outside the domain (so is the voxel, to
    /// within the node spacing); 0: some are, evaluate the voxel itself.
    int interpolateNodes(int i, int j, int k, float& out) {
        const bool oi = (i & 1) && i != 7, oj = (j & 1) && j != 7, ok = (k & 1) && k != 7;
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
        // Linear interpolation over a span d misses d^2 f'' / 8 per interpolated axis (f convex
        // outside a convex surface: it would shrink it); f'' per axis from the lattice's second
        // differences (f'' varies on the scale of the surface's radius, far beyond the leaf).
        out = float(sum / n -
                    0.5 * ((oi ? curv_[0] : 0.0) + (oj ? curv_[1] : 0.0) + (ok ? curv_[2] : 0.0)));
        return 1;
    }

    /// Store value @a f (of known sign if @a known) at @a off: active within the band, the
    /// band's value of its sign beyond it; with a mask, the mask's sign where f has none or
    /// contradicts it farther than the tolerance, and the label-map bound nearer.
    void store(openvdb::Index off, float f, bool known, const openvdb::Coord& ijk) {
        const float band = float(ls_.band_);
        if (ls_.options_.mask) {
            // The voxel in the mask's index space: its cell and, for the bound, the point itself.
            const openvdb::Vec3d qi = ls_.options_.mask->transform().worldToIndex(
                ls_.xform_->indexToWorld(ijk.asVec3d()));
            const bool in = w_.mask->isValueOn(openvdb::Coord::round(qi));
            if (!known || ((f < 0) != in && std::abs(f) > ls_.options_.signToleranceMm)) {
                const float fb = band * 0.999f;  // magnitude of a mask-decided band value
                leaf_->setValueOn(off, (in ? -1.f : 1.f) * fb);
                any_ = true;
                return;
            }
            if ((f < 0) != in) f = ls_.labelMapBound(f, in, qi, w_);
        } else if (!known) {
            leaf_->setValueOff(off, band);
            return;
        }
        if (std::abs(f) < ls_.band_) {
            leaf_->setValueOn(off, f);
            any_ = true;
        } else {
            leaf_->setValueOff(off, f < 0 ? -band : band);
        }
    }

    const PssLevelSet& ls_;
    Worker& w_;
    const openvdb::Coord origin_;
    std::unique_ptr<LeafT> leaf_;
    bool any_ = false;  ///< some voxel is active
    float lat_[3][3][3];
    double curv_[3] = {0.0, 0.0, 0.0};
    bool octantReady_[8] = {false, false, false, false, false, false, false, false};
    std::uint8_t nodeState_[5][5][5] = {};  ///< 0 not evaluated, 1 value, 2 no value
    float nodeValue_[5][5][5];
};

PssLevelSet::PssLevelSet(const PointSetSurface& surface, const PssLevelSetOptions& options,
                         openvdb::util::NullInterrupter* interrupter)
    : surface_(surface), options_(options), interrupter_(interrupter) {
    if (!(options.voxelMm > 0.0))
        throw InvalidInput(Subject::parameter("voxelMm"), "must be positive");
    voxel_ = options.voxelMm;
    const float hw = std::max(options.halfWidthVoxels, 3.f);
    band_ = hw * voxel_;
    exact_ = std::min<double>(options.exactHalfWidth, hw) * voxel_;
    xform_ = femo::makeIsotropicTransform(voxel_);
    support_ = surface.parameters().support;
    halfDiag_ = 0.5 * (kLeafDim - 1) * std::sqrt(3.0) * voxel_;
    octantHalfDiag_ = 1.5 * std::sqrt(3.0) * voxel_;
    subsample_ = 2.0 * voxel_ <= options.maxNodeSpacingMm;
    if (const openvdb::BoolGrid* mask = options.mask) {
        const openvdb::Vec3d vs = mask->transform().voxelSize();
        minSpacing_ = std::min({vs[0], vs[1], vs[2]});
        auto build = [&](const std::vector<openvdb::Vec3d>* world, std::vector<openvdb::Vec3d>& idx,
                         std::unique_ptr<PointIndex>& tree) {
            if (!world || world->empty()) return;
            idx.reserve(world->size());
            for (const auto& p : *world) idx.push_back(mask->transform().worldToIndex(p));
            tree = std::make_unique<PointIndex>(idx);
        };
        build(options.insideCentres, insideIndex_, insideTree_);
        build(options.outsideCentres, outsideIndex_, outsideTree_);
    }
}

PssLevelSet::~PssLevelSet() = default;

openvdb::FloatGrid::Ptr PssLevelSet::sample(const std::vector<openvdb::Vec3d>& seeds) {
    stats_ = {};
    auto grid = openvdb::FloatGrid::create(float(band_));
    grid->setTransform(xform_->copy());
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    const std::vector<openvdb::Coord> origins = candidateLeaves(seeds);
    for (LeafT* leaf : evaluateLeaves(origins)) {
        if (leaf) grid->tree().addLeaf(leaf);  // the tree takes ownership
    }
    signTiles(*grid);
    openvdb::tools::pruneLevelSet(grid->tree());
    stats_.leaves = origins.size();
    stats_.activeVoxels = grid->activeVoxelCount();
    return grid;
}

std::vector<openvdb::Coord> PssLevelSet::candidateLeaves(
    const std::vector<openvdb::Vec3d>& seeds) const {
    const double reach = options_.seedRadiusMm + band_;
    const double v = voxel_;
    std::vector<std::vector<std::uint64_t>> perChunk((seeds.size() + 4095) / 4096);
    tbb::parallel_for(std::size_t(0), perChunk.size(), [&](std::size_t c) {
        auto& out = perChunk[c];
        const std::size_t end = std::min(seeds.size(), (c + 1) * 4096);
        // Seeds grouped by the leaf holding them; each group's bounding box, grown by the reach,
        // names the candidates (neighbouring seeds share most of theirs).
        std::vector<std::pair<std::uint64_t, openvdb::Vec3d>> bySeedLeaf;
        bySeedLeaf.reserve(end - c * 4096);
        for (std::size_t i = c * 4096; i < end; ++i) {
            const openvdb::Vec3d p = xform_->worldToIndex(seeds[i]);
            bySeedLeaf.emplace_back(leafKey(openvdb::Coord::floor(p) & ~(kLeafDim - 1)), p);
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
                openvdb::Coord::floor(pmin - openvdb::Vec3d(reach / v - 0.5)) & ~(kLeafDim - 1);
            const openvdb::Coord hi =
                openvdb::Coord::floor(pmax + openvdb::Vec3d(reach / v + 0.5)) & ~(kLeafDim - 1);
            for (int x = lo.x(); x <= hi.x(); x += kLeafDim)
                for (int y = lo.y(); y <= hi.y(); y += kLeafDim)
                    for (int z = lo.z(); z <= hi.z(); z += kLeafDim)
                        out.push_back(leafKey(openvdb::Coord(x, y, z)));
        }
        std::sort(out.begin(), out.end());
        out.erase(std::unique(out.begin(), out.end()), out.end());
    });
    std::vector<std::uint64_t> keys;
    for (auto& c : perChunk) keys.insert(keys.end(), c.begin(), c.end());
    std::sort(keys.begin(), keys.end());
    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
    std::vector<openvdb::Coord> origins;
    origins.reserve(keys.size());
    for (std::uint64_t key : keys) origins.push_back(keyLeaf(key));
    return origins;
}

std::vector<PssLevelSet::LeafT*> PssLevelSet::evaluateLeaves(
    const std::vector<openvdb::Coord>& origins) {
    std::vector<LeafT*> leaves(origins.size(), nullptr);
    std::atomic<std::size_t> nEval{0}, nOut{0};
    std::atomic<bool> stop{false};
    // Polled from worker threads: serialised, the tasks stay the caller's.
    SerialInterrupter serial(interrupter_, true);
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, origins.size(), 8),
        [&](const tbb::blocked_range<std::size_t>& r) {
            if (stop) return;
            if (interrupter_ &&
                serial.wasInterrupted(int(100.0 * double(r.begin()) / double(origins.size())))) {
                stop = true;
                return;
            }
            Worker worker;
            if (options_.mask)
                worker.mask =
                    std::make_unique<openvdb::tree::ValueAccessor<const openvdb::BoolTree>>(
                        options_.mask->tree());
            for (std::size_t l = r.begin(); l != r.end(); ++l)
                leaves[l] = evaluateLeaf(origins[l], worker);
            nEval += worker.evaluations;
            nOut += worker.outsideDomain;
        });
    if (stop) {
        for (auto* l : leaves) delete l;
        throw Interrupted("", "interrupted");
    }
    stats_.evaluations = nEval;
    stats_.outsideDomain = nOut;
    return leaves;
}

PssLevelSet::LeafT* PssLevelSet::evaluateLeaf(const openvdb::Coord& origin, Worker& worker) const {
    const openvdb::Vec3d centreIdx = origin.asVec3d() + openvdb::Vec3d(0.5 * (kLeafDim - 1));
    const openvdb::Vec3d centre = xform_->indexToWorld(centreIdx);
    surface_.gather(centre, support_ + halfDiag_, worker.candidates);
    if (worker.candidates.count == 0 && !options_.mask) return nullptr;
    const auto atCentre = surface_.evaluate(centre, worker.candidates);
    ++worker.evaluations;
    if (isFar(centre, atCentre, worker)) {
        if (!options_.mask) return nullptr;
        if (LeafT* uniform = uniformLeaf(origin, centre, atCentre, worker)) return uniform;
    }
    if (!atCentre.inDomain) ++worker.outsideDomain;
    return LeafEvaluation(*this, origin, worker).run();
}

bool PssLevelSet::isFar(const openvdb::Vec3d& centre, const PointSetSurface::Local& atCentre,
                        const Worker& worker) const {
    if (atCentre.inDomain) return std::abs(atCentre.value) > halfDiag_ + band_ + voxel_;
    if (!options_.mask) return false;
    const SampleBlock& cand = worker.candidates;
    const float cx = float(centre[0]), cy = float(centre[1]), cz = float(centre[2]);
    const float reachFar = float(halfDiag_ + band_ + voxel_);
    float nearest2 = std::numeric_limits<float>::max();
    for (std::size_t i = 0; i < cand.count; ++i) {
        const float dx = cand.px[i] - cx, dy = cand.py[i] - cy, dz = cand.pz[i] - cz;
        nearest2 = std::min(nearest2, dx * dx + dy * dy + dz * dz);
    }
    return nearest2 > reachFar * reachFar;
}

PssLevelSet::LeafT* PssLevelSet::uniformLeaf(const openvdb::Coord& origin,
                                             const openvdb::Vec3d& centre,
                                             const PointSetSurface::Local& atCentre,
                                             Worker& worker) const {
    const float s =
        atCentre.inDomain ? (atCentre.value < 0 ? -1.f : 1.f) : maskSign(centre, worker);
    bool agree = maskSign(centre, worker) == s;
    for (int c = 0; c < 8 && agree; ++c) {
        const openvdb::Vec3d idx =
            origin.asVec3d() + openvdb::Vec3d((c & 1) ? 7 : 0, (c & 2) ? 7 : 0, (c & 4) ? 7 : 0);
        agree = maskSign(xform_->indexToWorld(idx), worker) == s;
    }
    return agree ? new LeafT(origin, s * float(band_), false) : nullptr;
}

float PssLevelSet::maskSign(const openvdb::Vec3d& world, Worker& worker) const {
    return worker.mask->isValueOn(options_.mask->transform().worldToIndexCellCentered(world)) ? -1.f
                                                                                              : 1.f;
}

float PssLevelSet::labelMapBound(float f, bool inside, const openvdb::Vec3d& maskIndex,
                                 Worker& worker) const {
    // The surface passes within half a label-voxel diagonal of the centres of the voxels across
    // the boundary, so inside the PSS a point must lie that close to an inside centre (and
    // outside it, to an outside centre). f = max(f, b) with b the smooth excess distance (index
    // units of the label map, times its smallest spacing), a CSG intersection that trims the fins
    // the PSS extrapolates past a thin layer's rim without a blocky cut.
    const PointIndex* centres = inside ? outsideTree_.get() : insideTree_.get();
    if (!centres) return f;
    centres->knn(maskIndex, 1, worker.nearIdx, worker.nearD2);
    if (worker.nearD2.empty()) return f;
    const float b = float(minSpacing_ * (std::sqrt(worker.nearD2[0]) - kBoundReach));
    return inside ? std::min(f, -b) : std::max(f, b);
}

void PssLevelSet::signTiles(openvdb::FloatGrid& grid) const {
    if (!options_.mask) {
        openvdb::tools::signedFloodFill(grid.tree());
        return;
    }
    // Tiles hold no leaf, so no boundary face of the mask: the mask's sign at a tile's centre is
    // its sign throughout (minLevel 1: only the tiles).
    auto macc = options_.mask->getConstAccessor();
    const auto& mx = options_.mask->transform();
    auto it = grid.tree().beginValueAll();
    it.setMaxDepth(openvdb::FloatTree::ValueAllIter::LEAF_DEPTH - 1);
    for (; it; ++it) {
        openvdb::CoordBBox b;
        it.getBoundingBox(b);
        const openvdb::Vec3d c =
            xform_->indexToWorld(0.5 * (b.min().asVec3d() + b.max().asVec3d()));
        const bool inside = macc.isValueOn(mx.worldToIndexCellCentered(c));
        it.setValue(inside ? -float(band_) : float(band_));
    }
    activateCrossings(grid);
}

openvdb::FloatGrid::Ptr pssLevelSet(const PointSetSurface& surface,
                                    const std::vector<openvdb::Vec3d>& seeds,
                                    const PssLevelSetOptions& options, PssLevelSetStats* stats,
                                    openvdb::util::NullInterrupter* interrupter) {
    PssLevelSet levelSet(surface, options, interrupter);
    auto grid = levelSet.sample(seeds);
    if (stats) *stats = levelSet.stats();
    return grid;
}

}  // namespace femo::surface
