// Anti-staircase rasterization of level sets into labeled grids (see rasterize.h).
//
// Outline
//  1. Each level set's narrow band is widened if needed so that |phi| at a voxel centre tells
//     whether the surface crosses the voxel: band >= r + v/10 (r = voxel half diagonal) and
//     >= 2 h. Beyond the band the stored values are clamped to +-band; clamping only shrinks
//     |phi| where all eight trilinear neighbours lie on one side of the surface, and a stencil
//     that straddles the surface lies within sqrt(3) h < band of it (unclamped), so a voxel the
//     surface crosses always has |phi(centre)| < r. (Widening costs a dilation and a
//     renormalisation; most inputs have band 3 h and need none at 0.5-1 mm.)
//  2. Per tissue, the output leaves (8^3) and top blocks (128^3) its narrow band touches are
//     marked from its own leaf nodes: a pass over its band, proportional to its surface area.
//  3. Top blocks are processed in parallel. A block or leaf that no band touches is uniform:
//     its label follows from the sign of each level set at one point, and it becomes a tile.
//     Touched leaves are evaluated voxel by voxel (trilinear signed distance at the centre);
//     boundary voxels (some |phi| < r) are supersampled for fractions and depth.
//  4. Thin structures: the depth of a tissue's visible region at a point is
//     min(-phi_t, phi_h over higher-priority h) (the distance to the region's boundary);
//     where its maximum over a voxel's 3x3x3 neighbourhood stays below half a voxel, the
//     tissue is thinner than one voxel (its inscribed ball is smaller than a voxel).
#include "libfemo/raster/rasterize.h"

#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetTracker.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <map>
#include <mutex>
#include <numeric>
#include <set>
#include <sstream>
#include <tuple>
#include <unordered_map>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/text.h"
#include "libfemo/io/json_io.h"

namespace femo::raster {

namespace {

using openvdb::Coord;
using openvdb::CoordBBox;
using openvdb::FloatGrid;
using openvdb::FloatTree;
using openvdb::Int32Tree;
using openvdb::MaskTree;
using openvdb::Vec3d;
using FloatConstAcc = openvdb::tree::ValueAccessor<const FloatTree>;
using Int32ConstAcc = openvdb::tree::ValueAccessor<const Int32Tree>;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kLeafLog2 = 3;  // 8^3 output leaves
constexpr int kTopLog2 = 7;   // 128^3 output blocks (InternalNode1 of Tree4<.,5,4,3>)
constexpr int kLeafDim = 1 << kLeafLog2;
constexpr int kTopDim = 1 << kTopLog2;

/// A model tissue ready for sampling.
struct Prepared {
    int id = 0;
    int priority = 0;
    int uid = 0;    // index into the unique-id list (0 = outside)
    int order = 0;  // rank in (priority desc, id asc)
    FloatGrid::ConstPtr grid;
    float background = 0.f;
    // Affine map output index -> level-set index: ls = i0 + p.x ex + p.y ey + p.z ez.
    Vec3d i0, ex, ey, ez;
    CoordBBox outBox;  // output voxels the level set's active region can reach
    std::shared_ptr<MaskTree> leafMask =
        std::make_shared<MaskTree>();  // output leaves (coord >> 3) its narrow band touches
    std::set<Coord> topBlocks;         // output top blocks (coord >> 7) its band touches

    Vec3d toLs(const Vec3d& p) const { return i0 + ex * p.x() + ey * p.y() + ez * p.z(); }
};

/// Output-index bbox (voxels whose cells intersect) of a level-set index box.
CoordBBox outputBoxOf(const Prepared& t, const CoordBBox& lsBox, const openvdb::math::Transform& ls,
                      const ImageGeometry& g) {
    Vec3d lo(kInf), hi(-kInf);
    for (int c = 0; c < 8; ++c) {
        const Vec3d corner((c & 1) ? lsBox.max().x() + 1.0 : lsBox.min().x() - 1.0,
                           (c & 2) ? lsBox.max().y() + 1.0 : lsBox.min().y() - 1.0,
                           (c & 4) ? lsBox.max().z() + 1.0 : lsBox.min().z() - 1.0);
        const Vec3d p = g.worldToIndex(ls.indexToWorld(corner));
        lo = openvdb::math::minComponent(lo, p);
        hi = openvdb::math::maxComponent(hi, p);
    }
    (void)t;
    // Voxel i's cell spans [i - 0.5, i + 0.5].
    return CoordBBox(Coord(int(std::floor(lo.x() + 0.5)), int(std::floor(lo.y() + 0.5)),
                           int(std::floor(lo.z() + 0.5))),
                     Coord(int(std::ceil(hi.x() - 0.5)), int(std::ceil(hi.y() - 0.5)),
                           int(std::ceil(hi.z() - 0.5))));
}

/// A tissue as seen by one block: inside everywhere, or crossed by its band.
class LocalField;
struct Slot {
    const Prepared* t = nullptr;
    bool mixed = false;
    FloatGrid::ConstAccessor* acc = nullptr;
    const LocalField* field = nullptr;  // the leaf's signed distances (mixed slots of a leaf)
};

/// Signed distances of one level set around one output leaf. Copied from the level set's
/// leaves into a dense block when that block is small (a few times the leaf's samples), so a
/// trilinear sample costs eight array reads instead of eight tree look-ups; otherwise sampled
/// through the cached accessor. Both give exactly openvdb::tools::BoxSampler's value.
class LocalField {
  public:
    /// Prepare for the output leaf at @a origin (sample points within its voxels' cells).
    void load(const Prepared& t, FloatGrid::ConstAccessor& acc, const Coord& origin) {
        t_ = &t;
        acc_ = &acc;
        Vec3d lo(kInf), hi(-kInf);
        for (int c = 0; c < 8; ++c) {
            const Vec3d p(origin.x() + ((c & 1) ? kLeafDim - 0.5 : -0.5),
                          origin.y() + ((c & 2) ? kLeafDim - 0.5 : -0.5),
                          origin.z() + ((c & 4) ? kLeafDim - 0.5 : -0.5));
            const Vec3d q = t.toLs(p);
            lo = openvdb::math::minComponent(lo, q);
            hi = openvdb::math::maxComponent(hi, q);
        }
        constexpr double eps = 1e-6;  // rounding of the affine map
        lo_ = Coord(int(std::floor(lo.x() - eps)), int(std::floor(lo.y() - eps)),
                    int(std::floor(lo.z() - eps)));
        const Coord top(int(std::floor(hi.x() + eps)) + 1, int(std::floor(hi.y() + eps)) + 1,
                        int(std::floor(hi.z() + eps)) + 1);
        nx_ = top.x() - lo_.x() + 1;
        ny_ = top.y() - lo_.y() + 1;
        nz_ = top.z() - lo_.z() + 1;
        const std::int64_t volume = std::int64_t(nx_) * ny_ * nz_;
        dense_ = volume <= kMaxDense;
        minValue_ = -std::numeric_limits<float>::max();
        maxValue_ = std::numeric_limits<float>::max();
        if (!dense_) return;
        values_.resize(std::size_t(volume));
        using Leaf = FloatTree::LeafNodeType;
        for (int bx = lo_.x() & ~7; bx <= top.x(); bx += 8)
            for (int by = lo_.y() & ~7; by <= top.y(); by += 8)
                for (int bz = lo_.z() & ~7; bz <= top.z(); bz += 8) {
                    const Coord b(bx, by, bz);
                    const int x0 = std::max(bx, lo_.x()), x1 = std::min(bx + 7, top.x());
                    const int y0 = std::max(by, lo_.y()), y1 = std::min(by + 7, top.y());
                    const int z0 = std::max(bz, lo_.z()), z1 = std::min(bz + 7, top.z());
                    const int run = z1 - z0 + 1;
                    const Leaf* leaf = acc.probeConstLeaf(b);
                    if (leaf) {
                        const float* data = leaf->buffer().data();
                        for (int x = x0; x <= x1; ++x)
                            for (int y = y0; y <= y1; ++y) {
                                const float* src =
                                    data + (((x & 7) << 6) | ((y & 7) << 3) | (z0 & 7));
                                std::copy(src, src + run, &values_[index(x, y, z0)]);
                            }
                    } else {
                        const float v = acc.getValue(b);  // tile or background
                        for (int x = x0; x <= x1; ++x)
                            for (int y = y0; y <= y1; ++y) {
                                float* dst = &values_[index(x, y, z0)];
                                std::fill(dst, dst + run, v);
                            }
                    }
                }
        const auto mm = std::minmax_element(values_.begin(), values_.end());
        minValue_ = *mm.first;
        maxValue_ = *mm.second;
    }

    /// Dense block: whether it was used; the smallest and largest value in it (every sample
    /// lies between them). Not dense: -max and +max.
    bool dense() const { return dense_; }
    float minValue() const { return minValue_; }
    float maxValue() const { return maxValue_; }

    /// Trilinear signed distance at output index position @a p (BoxSampler's arithmetic).
    [[gnu::always_inline]] inline float sample(const Vec3d& p) const {
        const Vec3d q = t_->toLs(p);
        if (!dense_) return openvdb::tools::BoxSampler::sample(*acc_, q);
        const int ix = int(std::floor(q.x())), iy = int(std::floor(q.y())),
                  iz = int(std::floor(q.z()));
        const Vec3d uvw = q - Vec3d(ix, iy, iz);
        const float* v = &values_[index(ix, iy, iz)];
        const std::size_t dz = 1, dy = std::size_t(nz_), dx = std::size_t(nz_) * ny_;
        auto lerp = [](float a, float b, double w) {
            const auto temp = (b - a) * w;
            return static_cast<float>(a + float(temp));
        };
        return lerp(lerp(lerp(v[0], v[dz], uvw[2]), lerp(v[dy], v[dy + dz], uvw[2]), uvw[1]),
                    lerp(lerp(v[dx], v[dx + dz], uvw[2]), lerp(v[dx + dy], v[dx + dy + dz], uvw[2]),
                         uvw[1]),
                    uvw[0]);
    }

  private:
    static constexpr std::int64_t kMaxDense = 32 * 32 * 32;
    std::size_t index(int x, int y, int z) const {
        return (std::size_t(x - lo_.x()) * ny_ + std::size_t(y - lo_.y())) * nz_ +
               std::size_t(z - lo_.z());
    }
    const Prepared* t_ = nullptr;
    FloatGrid::ConstAccessor* acc_ = nullptr;
    std::vector<float> values_;
    Coord lo_;
    int nx_ = 0, ny_ = 0, nz_ = 0;
    bool dense_ = false;
    float minValue_ = 0.f, maxValue_ = 0.f;
};

/// One output leaf's values before they enter a tree: a tile if uniform, else a leaf.
template <typename T>
struct LeafBuffer {
    T values[512];
    openvdb::util::NodeMask<3> on;
    bool touched = false;
    void reset(T background) {
        std::fill(values, values + 512, background);
        on.setOff();
        touched = false;
    }
    void set(int offset, T v) {
        values[offset] = v;
        on.setOn(offset);
        touched = true;
    }
    template <typename TreeT>
    void emit(TreeT& tree, const Coord& origin, T background) const {
        if (!touched || on.isOff()) return;
        if (on.isOn()) {
            bool uniform = true;
            for (int i = 1; i < 512 && uniform; ++i) uniform = values[i] == values[0];
            if (uniform) {
                tree.addTile(1, origin, values[0], true);
                return;
            }
        }
        auto* leaf = new typename TreeT::LeafNodeType(origin, background, false);
        for (auto it = on.beginOn(); it; ++it) leaf->setValueOn(it.pos(), values[it.pos()]);
        tree.addLeaf(leaf);
    }
};

/// Per-thread output trees and tallies.
struct ThreadState {
    Int32Tree labels{0};
    std::vector<FloatTree::Ptr> fraction;  // per uid
    std::vector<FloatTree::Ptr> depth;     // per uid
    std::vector<std::int64_t> counts;      // label voxels per uid
    std::vector<double> fractionSum;       // per uid, voxel units
    std::map<std::pair<int, int>, std::int64_t> overlaps;
    std::int64_t boundary = 0, supersampled = 0;
    // Scratch of processLeaf: one field per slot, the leaf's values before they enter the trees.
    std::vector<LocalField> fields;
    LeafBuffer<std::int32_t> labelBuf;
    std::vector<LeafBuffer<float>> fractionBuf, depthBuf;  // per uid
};

class Rasterizer {
  public:
    Rasterizer(const Model& model, const RasterOptions& options,
               openvdb::util::NullInterrupter* interrupter)
        : options_(options), interrupter_(interrupter) {
        result_.geometry = rasterGeometry(model, options, &result_.warnings);
        geometry_ = result_.geometry;
        v_ = options.voxelMm;
        r_ = 0.5 * std::sqrt(3.0) * v_;
        // Fractions use supersampling^3 subsamples; the thin-structure depth alone uses at
        // most thinSupersampling^3 (its error bound is reported with it).
        S_ = options.fractions ? options.supersampling
                               : std::min(options.supersampling, options.thinSupersampling);
        needSub_ = options.fractions || options.thinStructures;
        // processLeaf looks closer where |phi| < r (label) or < r + v/2 (thin-structure depth).
        farOutside_ = options.thinStructures ? r_ + 0.5 * v_ : r_;
        imageBox_ = CoordBBox(Coord(0), geometry_.size - Coord(1));
        prepare(model);
    }

    RasterResult run();

  private:
    void prepare(const Model& model);
    void processTop(const Coord& topOrigin, ThreadState& st,
                    std::vector<FloatGrid::ConstAccessor>& accs);
    void processLeaf(const Coord& origin, const std::vector<Slot>& slots, ThreadState& st);
    void uniformFill(const Coord& origin, int dim, const std::vector<Slot>& slots, ThreadState& st);
    int resolve(const double* phi, const std::vector<Slot>& slots, int n) const;
    double insideSign(const Prepared& t, FloatGrid::ConstAccessor& acc, const Vec3d& p) const;
    void initThread(ThreadState& st) const;
    void thinPass();
    void tick();

    RasterOptions options_;
    openvdb::util::NullInterrupter* interrupter_;
    RasterResult result_;
    ImageGeometry geometry_;
    CoordBBox imageBox_;
    double v_ = 1.0, r_ = 0.0;
    double farOutside_ = 0.0;  // signed distance beyond which a voxel outside needs no look
    int S_ = 4;
    bool needSub_ = true;
    std::vector<Prepared> tissues_;  // sorted by (priority desc, id asc)
    std::vector<int> uidIds_;        // uid -> tissue id (uid 0 = outside)
    std::vector<std::string> uidNames_;
    std::vector<int> uidPriority_;
    std::vector<FloatTree::Ptr> depth_;  // merged depth trees per uid
    std::atomic<bool> stop_{false};
    std::atomic<std::int64_t> done_{0};
    std::int64_t total_ = 1;
    std::mutex interruptMutex_;
};

void Rasterizer::prepare(const Model& model) {
    std::set<int> ids;
    for (const auto& mt : model.tissues()) ids.insert(mt.id);
    uidIds_ = {0};
    uidNames_ = {"outside"};
    uidPriority_ = {0};
    std::map<int, int> uidOf;
    for (int id : ids) {
        uidOf[id] = static_cast<int>(uidIds_.size());
        uidIds_.push_back(id);
        const auto it = std::find_if(model.tissues().begin(), model.tissues().end(),
                                     [&](const ModelTissue& m) { return m.id == id; });
        uidNames_.push_back(it->name);
        uidPriority_.push_back(it->priority);
    }

    const double needBand = r_ + 0.1 * v_;  // see the outline, item 1
    const auto outXf = makeTransform(geometry_);
    for (const auto& mt : model.tissues()) {
        Prepared t;
        t.id = mt.id;
        t.priority = mt.priority;
        t.uid = uidOf[mt.id];
        t.grid = mt.levelSet;
        const double h = t.grid->voxelSize()[0];
        const double band = t.grid->background();
        const double want = std::max(needBand, 2.0 * h);
        if (needSub_ && band < want) {
            // Widen the narrow band (dilation + renormalisation) on a copy.
            auto copy = t.grid->deepCopy();
            openvdb::tools::LevelSetTracker<FloatGrid> tracker(*copy);
            tracker.resize(static_cast<openvdb::Index>(std::ceil(want / h)));
            t.grid = copy;
        }
        t.background = t.grid->background();
        const auto& ls = t.grid->transform();
        auto lsOf = [&](const Vec3d& p) { return ls.worldToIndex(outXf->indexToWorld(p)); };
        t.i0 = lsOf(Vec3d(0, 0, 0));
        t.ex = lsOf(Vec3d(1, 0, 0)) - t.i0;
        t.ey = lsOf(Vec3d(0, 1, 0)) - t.i0;
        t.ez = lsOf(Vec3d(0, 0, 1)) - t.i0;
        const CoordBBox active = t.grid->evalActiveVoxelBoundingBox();
        if (active.empty()) continue;
        t.outBox = outputBoxOf(t, active, ls, geometry_);
        // Mark the output leaves each band leaf (and active tile) can influence: trilinear
        // samples anywhere in an output voxel read level-set voxels within one of the point.
        struct Marks {
            MaskTree leaves;
            std::set<Coord> tops;
        };
        tbb::enumerable_thread_specific<Marks> marks;
        auto mark = [&](const CoordBBox& lsBox, Marks& m) {
            const CoordBBox ob = outputBoxOf(t, lsBox, ls, geometry_);
            const Coord lo(ob.min().x() >> kLeafLog2, ob.min().y() >> kLeafLog2,
                           ob.min().z() >> kLeafLog2);
            const Coord hi(ob.max().x() >> kLeafLog2, ob.max().y() >> kLeafLog2,
                           ob.max().z() >> kLeafLog2);
            for (int x = lo.x(); x <= hi.x(); ++x)
                for (int y = lo.y(); y <= hi.y(); ++y)
                    for (int z = lo.z(); z <= hi.z(); ++z) {
                        m.leaves.setValueOn(Coord(x, y, z));
                        m.tops.insert(Coord(x >> (kTopLog2 - kLeafLog2),
                                            y >> (kTopLog2 - kLeafLog2),
                                            z >> (kTopLog2 - kLeafLog2)));
                    }
        };
        openvdb::tree::LeafManager<const FloatTree> lsLeaves(t.grid->tree());
        tbb::parallel_for(lsLeaves.leafRange(), [&](const auto& range) {
            Marks& m = marks.local();
            for (auto leaf = range.begin(); leaf; ++leaf) {
                if (leaf->isEmpty()) continue;
                CoordBBox b;
                leaf->evalActiveBoundingBox(b, false);
                mark(b, m);
            }
        });
        {
            Marks& m = marks.local();
            auto it = t.grid->tree().cbeginValueOn();
            it.setMaxDepth(FloatTree::ValueOnCIter::LEAF_DEPTH - 1);  // tiles only
            for (; it; ++it) {
                CoordBBox b;
                it.getBoundingBox(b);
                mark(b, m);
            }
        }
        for (auto& m : marks) {
            t.leafMask->topologyUnion(m.leaves);
            t.topBlocks.insert(m.tops.begin(), m.tops.end());
        }
        tissues_.push_back(std::move(t));
    }
    std::stable_sort(tissues_.begin(), tissues_.end(), [](const Prepared& a, const Prepared& b) {
        return a.priority != b.priority ? a.priority > b.priority : a.id < b.id;
    });
    for (int i = 0; i < static_cast<int>(tissues_.size()); ++i) tissues_[i].order = i;
}

double Rasterizer::insideSign(const Prepared& t, FloatGrid::ConstAccessor& acc,
                              const Vec3d& p) const {
    const Vec3d q = t.toLs(p);
    return acc.getValue(
        Coord(int(std::round(q.x())), int(std::round(q.y())), int(std::round(q.z()))));
}

int Rasterizer::resolve(const double* phi, const std::vector<Slot>& slots, int n) const {
    int best = -1;
    for (int s = 0; s < n; ++s) {
        if (best >= 0 && slots[s].t->priority < slots[best].t->priority) break;
        if (phi[s] < 0.0 && (best < 0 || phi[s] < phi[best])) best = s;
    }
    return best;
}

void Rasterizer::initThread(ThreadState& st) const {
    const std::size_t n = uidIds_.size();
    if (st.counts.size() == n) return;
    st.counts.assign(n, 0);
    st.fractionSum.assign(n, 0.0);
    st.fraction.resize(n);
    st.depth.resize(n);
    for (std::size_t u = 0; u < n; ++u) {
        if (options_.fractions) st.fraction[u] = std::make_shared<FloatTree>(u == 0 ? 1.f : 0.f);
        if (options_.thinStructures) st.depth[u] = std::make_shared<FloatTree>(0.f);
    }
    st.fields.resize(tissues_.size());
    st.fractionBuf.resize(options_.fractions ? n : 0);
    st.depthBuf.resize(options_.thinStructures ? n : 0);
}

void Rasterizer::tick() {
    const auto d = ++done_;
    if (!interrupter_) return;
    std::unique_lock<std::mutex> lock(interruptMutex_, std::try_to_lock);
    if (!lock.owns_lock()) return;
    if (interrupter_->wasInterrupted(int(100 * d / std::max<std::int64_t>(1, total_)))) {
        stop_ = true;
    }
}

/// Fill an all-uniform block (no band crosses it) with the resolved label.
void Rasterizer::uniformFill(const Coord& origin, int dim, const std::vector<Slot>& slots,
                             ThreadState& st) {
    std::vector<double> phi(slots.size(), -kInf);  // every slot is inside (outside ones dropped)
    const int s = resolve(phi.data(), slots, static_cast<int>(slots.size()));
    const CoordBBox box(origin, origin + Coord(dim - 1));
    const bool inside = imageBox_.isInside(box);
    // Equal-priority overlap: every slot of the winner's priority with another id.
    if (s >= 0) {
        for (std::size_t o = 0; o < slots.size(); ++o) {
            if (int(o) == s || slots[o].t->priority != slots[s].t->priority) continue;
            if (slots[o].t->id == slots[s].t->id) continue;
            CoordBBox c = box;
            c.intersect(imageBox_);
            if (!c.empty()) {
                st.overlaps[{std::min(slots[o].t->id, slots[s].t->id),
                             std::max(slots[o].t->id, slots[s].t->id)}] +=
                    static_cast<std::int64_t>(c.volume());
            }
            break;
        }
    }
    if (s < 0) return;  // outside: background
    const int uid = slots[s].t->uid;
    const int id = slots[s].t->id;
    if (inside) {
        const int level = dim == kTopDim ? 2 : 1;
        if (dim == kTopDim || dim == kLeafDim) {
            st.labels.addTile(level, origin, id, true);
            if (options_.fractions) {
                st.fraction[uid]->addTile(level, origin, 1.f, true);
                st.fraction[0]->addTile(level, origin, 0.f, true);
            }
        } else {
            st.labels.fill(box, id, true);
            if (options_.fractions) {
                st.fraction[uid]->fill(box, 1.f, true);
                st.fraction[0]->fill(box, 0.f, true);
            }
        }
        st.counts[uid] += static_cast<std::int64_t>(box.volume());
        st.fractionSum[uid] += static_cast<double>(box.volume());
        return;
    }
    CoordBBox c = box;
    c.intersect(imageBox_);
    if (c.empty()) return;
    st.labels.fill(c, id, true);
    if (options_.fractions) {
        st.fraction[uid]->fill(c, 1.f, true);
        st.fraction[0]->fill(c, 0.f, true);
    }
    st.counts[uid] += static_cast<std::int64_t>(c.volume());
    st.fractionSum[uid] += static_cast<double>(c.volume());
}

void Rasterizer::processLeaf(const Coord& origin, const std::vector<Slot>& slots, ThreadState& st) {
    const int n = static_cast<int>(slots.size());
    const int nu = static_cast<int>(uidIds_.size());
    const int S3 = S_ * S_ * S_;
    std::vector<double> phi(n), phiSub(n);
    std::vector<char> near(n);
    std::vector<int> count(nu);
    std::vector<double> depth(nu);
    auto& labels = st.labelBuf;
    labels.reset(0);
    auto& frac = st.fractionBuf;
    auto& dep = st.depthBuf;
    for (int u = 0; u < nu; ++u) {
        if (options_.fractions) frac[u].reset(u == 0 ? 1.f : 0.f);
        if (options_.thinStructures) dep[u].reset(0.f);
    }

    for (int i = 0; i < kLeafDim; ++i)
        for (int j = 0; j < kLeafDim; ++j)
            for (int k = 0; k < kLeafDim; ++k) {
                const Coord c = origin.offsetBy(i, j, k);
                if (!imageBox_.isInside(c)) continue;
                const int offset = (i << 6) | (j << 3) | k;
                const Vec3d p(c.x(), c.y(), c.z());
                bool anyNear = false;
                for (int s = 0; s < n; ++s) {
                    near[s] = 0;
                    if (!slots[s].mixed) {
                        phi[s] = -kInf;
                        continue;
                    }
                    const Prepared& t = *slots[s].t;
                    double f = slots[s].field->sample(p);
                    if (f <= -0.999 * t.background) f = -kInf;  // beyond the band: deep inside
                    phi[s] = f;
                    // Label boundary: the sign may change inside the voxel.
                    if (std::abs(f) < r_) near[s] = anyNear = 1;
                    // Depth: a surface farther than r + v/2 keeps every subsample's depth
                    // above v/2, where it no longer matters (thin means below v/2).
                    else if (options_.thinStructures && std::abs(f) < r_ + 0.5 * v_)
                        near[s] = 1;
                }
                const int best = resolve(phi.data(), slots, n);
                ++st.boundary;
                if (best >= 0) {
                    for (int o = 0; o < n; ++o) {
                        if (o == best || slots[o].t->priority != slots[best].t->priority) continue;
                        if (phi[o] < 0.0 && slots[o].t->id != slots[best].t->id) {
                            st.overlaps[{std::min(slots[o].t->id, slots[best].t->id),
                                         std::max(slots[o].t->id, slots[best].t->id)}] += 1;
                            break;
                        }
                    }
                }
                int labelUid = best >= 0 ? slots[best].t->uid : 0;

                if (!(needSub_ && anyNear)) {
                    // The sign of every level set is constant over the voxel.
                    if (labelUid != 0) {
                        labels.set(offset, uidIds_[labelUid]);
                        if (options_.fractions) {
                            frac[labelUid].set(offset, 1.f);
                            frac[0].set(offset, 0.f);
                        }
                    }
                    st.counts[labelUid] += 1;
                    st.fractionSum[labelUid] += 1.0;
                    continue;
                }

                // Boundary voxel: S^3 subsamples at the centres of a regular sub-lattice.
                ++st.supersampled;
                std::fill(count.begin(), count.end(), 0);
                std::fill(depth.begin(), depth.end(), 0.0);
                auto depthOf = [&](const double* ph, int w) {
                    double d = std::isinf(ph[w]) ? r_ : std::min(r_, -ph[w]);
                    for (int s = 0; s < n && slots[s].t->priority > slots[w].t->priority; ++s) {
                        d = std::min(d, ph[s]);
                    }
                    return d;
                };
                if (best >= 0 && options_.thinStructures) {
                    depth[labelUid] = std::max(depth[labelUid], depthOf(phi.data(), best));
                }
                for (int a = 0; a < S_; ++a)
                    for (int b = 0; b < S_; ++b)
                        for (int e = 0; e < S_; ++e) {
                            const Vec3d q = p + Vec3d((a + 0.5) / S_ - 0.5, (b + 0.5) / S_ - 0.5,
                                                      (e + 0.5) / S_ - 0.5);
                            for (int s = 0; s < n; ++s) {
                                if (!near[s]) {
                                    phiSub[s] = phi[s];
                                    continue;
                                }
                                const Prepared& t = *slots[s].t;
                                double f = slots[s].field->sample(q);
                                if (f <= -0.999 * t.background) f = -kInf;
                                phiSub[s] = f;
                            }
                            const int w = resolve(phiSub.data(), slots, n);
                            if (w < 0) {
                                ++count[0];
                                continue;
                            }
                            const int u = slots[w].t->uid;
                            ++count[u];
                            if (options_.thinStructures) {
                                depth[u] = std::max(depth[u], depthOf(phiSub.data(), w));
                            }
                        }
                if (options_.fractions) {
                    // Dominant tissue: the largest fraction; the centre's tissue keeps ties.
                    int dom = labelUid;
                    for (int u = 0; u < nu; ++u) {
                        if (count[u] > count[dom]) dom = u;
                    }
                    labelUid = dom;
                    for (int u = 1; u < nu; ++u) {
                        if (count[u] > 0) frac[u].set(offset, float(count[u]) / S3);
                        st.fractionSum[u] += double(count[u]) / S3;
                    }
                    st.fractionSum[0] += double(count[0]) / S3;
                    if (count[0] < S3 || labelUid != 0) {
                        frac[0].set(offset, float(count[0]) / S3);
                    }
                }
                if (options_.thinStructures) {
                    for (int u = 1; u < nu; ++u) {
                        if (count[u] > 0 || (u == labelUid && depth[u] > 0.0)) {
                            dep[u].set(offset, float(std::max(depth[u], 1e-6)));
                        }
                    }
                }
                if (labelUid != 0) labels.set(offset, uidIds_[labelUid]);
                st.counts[labelUid] += 1;
                if (!options_.fractions) st.fractionSum[labelUid] += 1.0;
            }

    labels.emit(st.labels, origin, 0);
    for (int u = 0; u < nu; ++u) {
        if (options_.fractions) frac[u].emit(*st.fraction[u], origin, u == 0 ? 1.f : 0.f);
        if (options_.thinStructures) dep[u].emit(*st.depth[u], origin, 0.f);
    }
}

void Rasterizer::processTop(const Coord& topOrigin, ThreadState& st,
                            std::vector<FloatGrid::ConstAccessor>& accs) {
    const CoordBBox topBox(topOrigin, topOrigin + Coord(kTopDim - 1));
    const Coord topKey(topOrigin.x() >> kTopLog2, topOrigin.y() >> kTopLog2,
                       topOrigin.z() >> kTopLog2);
    // Slots of the top block, in priority order; tissues outside the block are dropped.
    std::vector<Slot> topSlots;
    bool anyMixed = false;
    const Vec3d topCentre =
        Vec3d(topOrigin.x(), topOrigin.y(), topOrigin.z()) + Vec3d(0.5 * (kTopDim - 1));
    for (auto& t : tissues_) {
        if (!t.outBox.hasOverlap(topBox)) continue;
        Slot s;
        s.t = &t;
        s.acc = &accs[t.order];
        s.mixed = t.topBlocks.count(topKey) != 0;
        if (!s.mixed && insideSign(t, *s.acc, topCentre) >= 0.0) continue;
        anyMixed = anyMixed || s.mixed;
        topSlots.push_back(s);
    }
    if (!anyMixed) {
        uniformFill(topOrigin, kTopDim, topSlots, st);
        return;
    }
    std::vector<Slot> slots;
    for (int x = 0; x < kTopDim; x += kLeafDim)
        for (int y = 0; y < kTopDim; y += kLeafDim)
            for (int z = 0; z < kTopDim; z += kLeafDim) {
                if (stop_) return;
                const Coord origin = topOrigin.offsetBy(x, y, z);
                const CoordBBox leafBox(origin, origin + Coord(kLeafDim - 1));
                if (!imageBox_.hasOverlap(leafBox)) continue;
                const Coord key(origin.x() >> kLeafLog2, origin.y() >> kLeafLog2,
                                origin.z() >> kLeafLog2);
                const Vec3d centre =
                    Vec3d(origin.x(), origin.y(), origin.z()) + Vec3d(0.5 * (kLeafDim - 1));
                slots.clear();
                bool leafMixed = false;
                for (const Slot& ts : topSlots) {
                    Slot s = ts;
                    if (s.mixed) {
                        if (!s.t->outBox.hasOverlap(leafBox)) continue;
                        s.mixed = s.t->leafMask->isValueOn(key);
                        if (!s.mixed && insideSign(*s.t, *s.acc, centre) >= 0.0) continue;
                    }
                    if (s.mixed) {
                        // Gather the signed distances around the leaf once. Every sample lies
                        // between the block's extremes: beyond the near threshold outside the
                        // tissue cannot matter (dropped, as a tissue outside the leaf), beyond
                        // the band inside it reads as infinitely deep (a uniform slot).
                        LocalField& f = st.fields[s.t->order];
                        f.load(*s.t, *s.acc, origin);
                        if (f.dense()) {
                            if (f.minValue() > 1.0001 * farOutside_) continue;
                            if (f.maxValue() < -0.9995 * s.t->background) s.mixed = false;
                        }
                        s.field = &f;
                    }
                    leafMixed = leafMixed || s.mixed;
                    slots.push_back(s);
                }
                if (!leafMixed) {
                    uniformFill(origin, kLeafDim, slots, st);
                } else {
                    processLeaf(origin, slots, st);
                }
            }
}

RasterResult Rasterizer::run() {
    // Top blocks intersecting both the image and some tissue.
    std::vector<Coord> tops;
    {
        std::set<Coord> keys;
        for (const auto& t : tissues_) {
            CoordBBox b = t.outBox;
            b.intersect(imageBox_);
            if (b.empty()) continue;
            for (int x = b.min().x() >> kTopLog2; x <= (b.max().x() >> kTopLog2); ++x)
                for (int y = b.min().y() >> kTopLog2; y <= (b.max().y() >> kTopLog2); ++y)
                    for (int z = b.min().z() >> kTopLog2; z <= (b.max().z() >> kTopLog2); ++z)
                        keys.insert(Coord(x, y, z));
        }
        for (const auto& k : keys)
            tops.push_back(Coord(k.x() << kTopLog2, k.y() << kTopLog2, k.z() << kTopLog2));
    }
    total_ = static_cast<std::int64_t>(tops.size());
    if (interrupter_) interrupter_->start("rasterize");

    tbb::enumerable_thread_specific<ThreadState> states;
    // Fraction sums per top block, added in block order afterwards: a per-thread double sum
    // depends on how TBB split the work (the report's last digits changed from run to run).
    std::vector<std::vector<double>> topFractionSum(tops.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, tops.size(), 1),
                      [&](const tbb::blocked_range<std::size_t>& range) {
                          ThreadState& st = states.local();
                          initThread(st);
                          std::vector<FloatGrid::ConstAccessor> accs;
                          accs.reserve(tissues_.size());
                          for (const auto& t : tissues_) accs.emplace_back(t.grid->tree());
                          for (std::size_t i = range.begin(); i != range.end(); ++i) {
                              if (stop_) return;
                              std::fill(st.fractionSum.begin(), st.fractionSum.end(), 0.0);
                              processTop(tops[i], st, accs);
                              topFractionSum[i] = st.fractionSum;
                              tick();
                          }
                      });
    if (interrupter_) interrupter_->end();
    if (stop_) throw Interrupted("", "interrupted");

    // Merge the per-thread trees (their top blocks are disjoint).
    const std::size_t nu = uidIds_.size();
    auto labels = openvdb::Int32Grid::create(0);
    std::vector<FloatTree::Ptr> fraction(nu), depth(nu);
    for (std::size_t u = 0; u < nu; ++u) {
        if (options_.fractions) fraction[u] = std::make_shared<FloatTree>(u == 0 ? 1.f : 0.f);
        if (options_.thinStructures) depth[u] = std::make_shared<FloatTree>(0.f);
    }
    std::vector<std::int64_t> counts(nu, 0);
    std::vector<double> fractionSum(nu, 0.0);
    std::map<std::pair<int, int>, std::int64_t> overlaps;
    for (auto& st : states) {
        if (st.counts.empty()) continue;
        labels->tree().merge(st.labels, openvdb::MERGE_ACTIVE_STATES);
        for (std::size_t u = 0; u < nu; ++u) {
            if (options_.fractions)
                fraction[u]->merge(*st.fraction[u], openvdb::MERGE_ACTIVE_STATES);
            if (options_.thinStructures)
                depth[u]->merge(*st.depth[u], openvdb::MERGE_ACTIVE_STATES);
            counts[u] += st.counts[u];
        }
        for (const auto& [k, n] : st.overlaps) overlaps[k] += n;
        result_.boundaryVoxels += st.boundary;
        result_.supersampledVoxels += st.supersampled;
    }
    for (const auto& sums : topFractionSum)
        for (std::size_t u = 0; u < sums.size(); ++u) fractionSum[u] += sums[u];
    openvdb::tools::prune(labels->tree());

    labels->setName("labels");
    labels->setTransform(makeTransform(geometry_));
    labels->setGridClass(openvdb::GRID_UNKNOWN);
    stampCommonMetadata(*labels);
    labels->insertMeta(meta::kImageSize,
                       openvdb::Vec3IMetadata(openvdb::Vec3i(geometry_.size.x(), geometry_.size.y(),
                                                             geometry_.size.z())));
    labels->insertMeta(meta::kSource, openvdb::StringMetadata("femo rasterize"));
    labels->insertMeta(meta::kVoxelMm, openvdb::DoubleMetadata(v_));
    result_.labels = labels;

    if (options_.fractions) {
        for (std::size_t u = 0; u < nu; ++u) {
            openvdb::tools::prune(*fraction[u]);
            auto g = FloatGrid::create(fraction[u]);
            g->setName("fraction/" + uidNames_[u]);
            g->setTransform(makeTransform(geometry_));
            g->setGridClass(openvdb::GRID_FOG_VOLUME);
            stampTissueMetadata(*g, uidIds_[u], uidPriority_[u]);
            g->insertMeta(meta::kImageSize,
                          openvdb::Vec3IMetadata(openvdb::Vec3i(
                              geometry_.size.x(), geometry_.size.y(), geometry_.size.z())));
            result_.fractions.push_back(g);
        }
    }

    // Statistics per tissue.
    const double voxelMl = v_ * v_ * v_ / 1000.0;
    std::map<int, double> lsVolume;
    for (const auto& t : tissues_) lsVolume[t.id] += levelSetVolume(*t.grid) / 1000.0;
    for (std::size_t u = 1; u < nu; ++u) {
        TissueStats s;
        s.id = uidIds_[u];
        s.name = uidNames_[u];
        s.priority = uidPriority_[u];
        s.voxels = counts[u];
        s.labelVolumeMl = counts[u] * voxelMl;
        s.fractionVolumeMl = options_.fractions ? fractionSum[u] * voxelMl : -1.0;
        s.levelSetVolumeMl = lsVolume[s.id];
        if (s.voxels == 0) {
            result_.warnings.push_back("tissue " + s.name + " has no voxel at " + formatNumber(v_) +
                                       " mm");
        }
        result_.tissues.push_back(s);
    }
    for (const auto& [k, n] : overlaps) {
        Overlap o;
        o.idA = k.first;
        o.idB = k.second;
        for (const auto& t : tissues_)
            if (t.id == o.idA) o.priority = t.priority;
        o.voxels = n;
        result_.overlaps.push_back(o);
        auto nameOf = [&](int id) {
            for (std::size_t u = 0; u < nu; ++u)
                if (uidIds_[u] == id) return uidNames_[u];
            return std::to_string(id);
        };
        std::ostringstream w;
        w << "tissues " << nameOf(o.idA) << " and " << nameOf(o.idB)
          << " overlap with equal priority " << o.priority << " in " << n << " voxels ("
          << n * voxelMl << " ml): each voxel goes to the tissue it is deeper inside"
          << " (a tie to the lower id)";
        result_.warnings.push_back(w.str());
    }
    depth_ = std::move(depth);
    if (options_.thinStructures) thinPass();
    depth_.clear();
    return std::move(result_);
}

void Rasterizer::thinPass() {
    const std::size_t nu = uidIds_.size();
    // Half the largest distance from a point of a voxel to its nearest depth sample (the
    // subsamples and the centre): the sampled maximum under-estimates the true one by at most
    // delta, so the midpoint estimate 2 D + delta is within delta of the thickness.
    const double delta = 0.5 * std::sqrt(3.0) * v_ / S_;
    const auto& labelTree = result_.labels->tree();
    for (std::size_t u = 1; u < nu; ++u) {
        if (!depth_[u] || depth_[u]->activeVoxelCount() == 0) continue;
        const int id = uidIds_[u];
        openvdb::tree::LeafManager<const FloatTree> leaves(*depth_[u]);
        struct Thin {
            std::vector<Coord> coords;
            std::vector<float> thickness;
        };
        tbb::enumerable_thread_specific<Thin> found;
        const FloatTree& dt = *depth_[u];
        leaves.foreach ([&](const FloatTree::LeafNodeType& leaf, std::size_t) {
            FloatConstAcc dacc(dt);
            Int32ConstAcc lacc(labelTree);
            Thin& th = found.local();
            for (auto it = leaf.cbeginValueOn(); it; ++it) {
                const Coord c = it.getCoord();
                double dmax = 0.0;
                for (int dx = -1; dx <= 1 && dmax < kInf; ++dx)
                    for (int dy = -1; dy <= 1 && dmax < kInf; ++dy)
                        for (int dz = -1; dz <= 1; ++dz) {
                            const Coord n = c.offsetBy(dx, dy, dz);
                            float d;
                            if (dacc.probeValue(n, d)) {
                                dmax = std::max(dmax, double(d));
                            } else if (imageBox_.isInside(n) && lacc.getValue(n) == id) {
                                dmax = kInf;  // a voxel wholly inside the tissue
                                break;
                            }
                        }
                const double estimate = 2.0 * dmax + delta;
                if (estimate < v_) {
                    th.coords.push_back(c);
                    th.thickness.push_back(float(estimate));
                }
            }
        });
        std::vector<Coord> coords;
        std::vector<float> thickness;
        for (auto& th : found) {
            coords.insert(coords.end(), th.coords.begin(), th.coords.end());
            thickness.insert(thickness.end(), th.thickness.begin(), th.thickness.end());
        }
        if (coords.empty()) continue;
        // In coordinate order: the threads' gathering order varies from run to run, and the
        // report must not.
        {
            std::vector<std::size_t> order(coords.size());
            std::iota(order.begin(), order.end(), std::size_t(0));
            std::sort(order.begin(), order.end(),
                      [&](std::size_t a, std::size_t b) { return coords[a] < coords[b]; });
            std::vector<Coord> c2(coords.size());
            std::vector<float> t2(coords.size());
            for (std::size_t i = 0; i < order.size(); ++i) {
                c2[i] = coords[order[i]];
                t2[i] = thickness[order[i]];
            }
            coords = std::move(c2);
            thickness = std::move(t2);
        }

        // Connected regions (26-neighbourhood) by union-find.
        std::unordered_map<Coord, int> index;
        index.reserve(coords.size() * 2);
        for (int i = 0; i < int(coords.size()); ++i) index[coords[i]] = i;
        std::vector<int> parent(coords.size());
        std::iota(parent.begin(), parent.end(), 0);
        auto find = [&](int a) {
            while (parent[a] != a) a = parent[a] = parent[parent[a]];
            return a;
        };
        for (int i = 0; i < int(coords.size()); ++i)
            for (int dx = -1; dx <= 1; ++dx)
                for (int dy = -1; dy <= 1; ++dy)
                    for (int dz = -1; dz <= 1; ++dz) {
                        const auto it = index.find(coords[i].offsetBy(dx, dy, dz));
                        if (it == index.end()) continue;
                        const int a = find(i), b = find(it->second);
                        if (a != b) parent[a] = b;
                    }
        std::map<int, ThinRegion> regions;
        ThinTissue tt;
        tt.id = id;
        tt.name = uidNames_[u];
        tt.minThicknessMm = kInf;
        Int32ConstAcc lacc(labelTree);
        for (int i = 0; i < int(coords.size()); ++i) {
            ThinRegion& r = regions[find(i)];
            const Vec3d w =
                geometry_.indexToWorld(Vec3d(coords[i].x(), coords[i].y(), coords[i].z()));
            if (r.voxels == 0) r.minThicknessMm = kInf;
            r.voxels += 1;
            r.centroidMm += w;
            r.boundsMm.expand(w);
            r.minThicknessMm = std::min(r.minThicknessMm, double(thickness[i]));
            tt.minThicknessMm = std::min(tt.minThicknessMm, double(thickness[i]));
            if (lacc.getValue(coords[i]) != id) ++tt.lostVoxels;
        }
        tt.voxels = static_cast<std::int64_t>(coords.size());
        for (auto& [k, r] : regions) {
            r.centroidMm /= double(r.voxels);
            tt.regions.push_back(r);
        }
        tt.regionCount = static_cast<std::int64_t>(tt.regions.size());
        std::sort(
            tt.regions.begin(), tt.regions.end(), [](const ThinRegion& a, const ThinRegion& b) {
                if (a.voxels != b.voxels) return a.voxels > b.voxels;
                const Vec3d pa = a.boundsMm.min(), pb = b.boundsMm.min();
                return std::make_tuple(pa[0], pa[1], pa[2]) < std::make_tuple(pb[0], pb[1], pb[2]);
            });
        if (int(tt.regions.size()) > options_.maxThinRegions)
            tt.regions.resize(options_.maxThinRegions);
        tt.minThicknessMm = std::max(0.0, tt.minThicknessMm);
        result_.thin.push_back(std::move(tt));
    }
}

}  // namespace

ImageGeometry rasterGeometry(const Model& model, const RasterOptions& options,
                             std::vector<std::string>* warnings) {
    if (model.empty()) throw InvalidInput(Subject::none(), "empty model: no tissue to rasterize");
    const double v = options.voxelMm;
    if (!std::isfinite(v) || v <= 0.0) {
        std::ostringstream s;
        s << "voxel size must be positive (got " << v << " mm)";
        throw InvalidInput(Subject::none(), s.str());
    }
    if (warnings && (v < 0.5 || v > 8.0)) {
        std::ostringstream s;
        s << "voxel size " << v << " mm is outside the validated range 0.5-8 mm";
        warnings->push_back(s.str());
    }
    if (options.thinSupersampling < 1 || options.thinSupersampling > 8) {
        throw InvalidInput(Subject::none(), "thin-structure supersampling must be 1-8");
    }
    if (options.supersampling < 1 || options.supersampling > 8) {
        throw InvalidInput(Subject::none(), "supersampling must be 1-8 (got " +
                                                std::to_string(options.supersampling) + ")");
    }
    if (options.paddingVoxels < 0)
        throw InvalidInput(Subject::none(), "padding must not be negative");
    const openvdb::BBoxd b = model.worldBounds();
    if (b.min().x() > b.max().x())
        throw InvalidInput(Subject::none(), "empty model: every level set is empty");

    ImageGeometry g;
    g.spacing = Vec3d(v);
    g.direction = openvdb::Mat3d::identity();
    const int pad = options.paddingVoxels;
    // Voxel i (centre o + v i) reaches [o + v (i - 1/2), o + v (i + 1/2)].
    auto lowIndex = [&](double w, double o) { return int(std::floor((w - o) / v + 0.5)); };
    auto highIndex = [&](double w, double o) { return int(std::ceil((w - o) / v - 0.5)); };
    Coord lo, hi;
    if (options.origin) {
        g.origin = *options.origin;
        for (int a = 0; a < 3; ++a) {
            lo[a] = lowIndex(b.min()[a], g.origin[a]);
            hi[a] = highIndex(b.max()[a], g.origin[a]);
        }
        g.size = options.size ? *options.size
                              : Coord(std::max(hi.x() + pad + 1, 1), std::max(hi.y() + pad + 1, 1),
                                      std::max(hi.z() + pad + 1, 1));
    } else {
        for (int a = 0; a < 3; ++a) {
            lo[a] = lowIndex(b.min()[a], 0.0) - pad;
            hi[a] = highIndex(b.max()[a], 0.0) + pad;
        }
        g.origin = Vec3d(lo.x() * v, lo.y() * v, lo.z() * v);
        g.size = options.size ? *options.size : hi - lo + Coord(1);
        hi -= lo;
        lo = Coord(0);
    }
    if (g.size.x() <= 0 || g.size.y() <= 0 || g.size.z() <= 0) {
        throw InvalidInput(Subject::none(), "grid size must be positive");
    }
    if (warnings && (lo.x() < 0 || lo.y() < 0 || lo.z() < 0 || hi.x() >= g.size.x() ||
                     hi.y() >= g.size.y() || hi.z() >= g.size.z())) {
        warnings->push_back(
            "the grid does not cover the whole model: tissue outside it is cropped");
    }
    return g;
}

RasterResult rasterize(const Model& model, const RasterOptions& options,
                       openvdb::util::NullInterrupter* interrupter) {
    Rasterizer r(model, options, interrupter);
    return r.run();
}

nlohmann::json RasterResult::toJson() const {
    nlohmann::json j;
    j["geometry"] = {{"origin_mm", io::vec3Json(geometry.origin)},
                     {"spacing_mm", io::vec3Json(geometry.spacing)},
                     {"size", {geometry.size.x(), geometry.size.y(), geometry.size.z()}},
                     {"frame", "LPS"}};
    j["boundary_voxels"] = boundaryVoxels;
    j["supersampled_voxels"] = supersampledVoxels;
    j["tissues"] = nlohmann::json::array();
    for (const auto& t : tissues) {
        nlohmann::json e = {{"id", t.id},
                            {"tissue", t.name},
                            {"priority", t.priority},
                            {"voxels", t.voxels},
                            {"volume_ml", t.labelVolumeMl},
                            {"level_set_volume_ml", t.levelSetVolumeMl}};
        if (t.fractionVolumeMl >= 0.0) e["fraction_volume_ml"] = t.fractionVolumeMl;
        j["tissues"].push_back(e);
    }
    j["thin_structures"] = nlohmann::json::array();
    for (const auto& t : thin) {
        nlohmann::json e = {{"id", t.id},
                            {"tissue", t.name},
                            {"voxels", t.voxels},
                            {"lost_voxels", t.lostVoxels},
                            {"min_thickness_mm", t.minThicknessMm},
                            {"regions_total", t.regionCount},
                            {"regions", nlohmann::json::array()}};
        for (const auto& r : t.regions) {
            e["regions"].push_back(
                {{"centroid_mm", io::vec3Json(r.centroidMm)},
                 {"bounds_mm", {io::vec3Json(r.boundsMm.min()), io::vec3Json(r.boundsMm.max())}},
                 {"voxels", r.voxels},
                 {"min_thickness_mm", r.minThicknessMm}});
        }
        j["thin_structures"].push_back(e);
    }
    j["overlaps"] = nlohmann::json::array();
    for (const auto& o : overlaps) {
        j["overlaps"].push_back(
            {{"ids", {o.idA, o.idB}}, {"priority", o.priority}, {"voxels", o.voxels}});
    }
    j["warnings"] = warnings;
    return j;
}

}  // namespace femo::raster
