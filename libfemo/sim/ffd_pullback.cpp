#include "libfemo/sim/ffd_pullback.h"

#include <openvdb/tools/Interpolation.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/progress.h"

namespace femo::sim {

TrilinearMap::TrilinearMap(const std::array<openvdb::Vec3d, 8>& x) {
    // Corners by kHexCorner: 0 (0,0,0) 1 (1,0,0) 2 (1,1,0) 3 (0,1,0) 4 (0,0,1) 5 (1,0,1)
    // 6 (1,1,1) 7 (0,1,1); the coefficients are the finite differences of the corners.
    c_[0] = x[0];
    c_[1] = x[1] - x[0];
    c_[2] = x[3] - x[0];
    c_[3] = x[4] - x[0];
    c_[4] = x[2] - x[1] - x[3] + x[0];
    c_[5] = x[7] - x[3] - x[4] + x[0];
    c_[6] = x[5] - x[1] - x[4] + x[0];
    c_[7] = x[6] - x[2] - x[5] - x[7] + x[1] + x[3] + x[4] - x[0];
}

bool TrilinearMap::invert(const openvdb::Vec3d& p, openvdb::Vec3d& xi, int iterations) const {
    for (int it = 0; it < iterations; ++it) {
        const double u = xi[0], v = xi[1], w = xi[2];
        const openvdb::Vec3d r = c_[0] + c_[1] * u + c_[2] * v + c_[3] * w + c_[4] * (u * v) +
                                 c_[5] * (v * w) + c_[6] * (u * w) + c_[7] * (u * v * w) - p;
        // Columns of the Jacobian: the partial derivatives in u, v, w.
        const openvdb::Vec3d du = c_[1] + c_[4] * v + c_[6] * w + c_[7] * (v * w);
        const openvdb::Vec3d dv = c_[2] + c_[4] * u + c_[5] * w + c_[7] * (u * w);
        const openvdb::Vec3d dw = c_[3] + c_[5] * v + c_[6] * u + c_[7] * (u * v);
        // J^-1 r by Cramer's rule: det = du . (dv x dw).
        const openvdb::Vec3d vw = dv.cross(dw), wu = dw.cross(du), uv = du.cross(dv);
        const double det = du.dot(vw);
        if (!(std::abs(det) > 1e-12)) return false;
        const openvdb::Vec3d step(vw.dot(r) / det, wu.dot(r) / det, uv.dot(r) / det);
        xi -= step;
        if (!xi.isFinite() || std::abs(xi[0] - 0.5) > 4 || std::abs(xi[1] - 0.5) > 4 ||
            std::abs(xi[2] - 0.5) > 4)
            return false;  // diverging: far outside this element
        if (std::max({std::abs(step[0]), std::abs(step[1]), std::abs(step[2])}) < 1e-10) break;
    }
    constexpr double tol = 1e-6;
    for (int k = 0; k < 3; ++k)
        if (xi[k] < -tol || xi[k] > 1.0 + tol) return false;
    return true;
}

namespace {

template <typename GridT>
using Write = detail::VoxelWrite<typename GridT::ValueType>;

/// Index box of the voxels whose centres may lie in the world box @a w.
openvdb::CoordBBox indexBox(const openvdb::math::Transform& xf, const openvdb::BBoxd& w) {
    openvdb::BBoxd ib;
    for (int c = 0; c < 8; ++c)
        ib.expand(xf.worldToIndex(openvdb::Vec3d(c & 1 ? w.max()[0] : w.min()[0],
                                                 c & 2 ? w.max()[1] : w.min()[1],
                                                 c & 4 ? w.max()[2] : w.min()[2])));
    return openvdb::CoordBBox(openvdb::Coord::floor(ib.min()), openvdb::Coord::ceil(ib.max()));
}

/// The voxels (centres) of @a xf inside the hexahedron @a corners, with their natural
/// coordinates.
template <typename Fn>
void forEachVoxelIn(const openvdb::math::Transform& xf,
                    const std::array<openvdb::Vec3d, 8>& corners, int iterations, const Fn& fn) {
    openvdb::BBoxd box;
    for (const auto& c : corners) box.expand(c);
    const openvdb::CoordBBox ib = indexBox(xf, box);
    const TrilinearMap map(corners);
    openvdb::Vec3d xi(0.5);
    for (auto it = ib.begin(); it; ++it) {
        const openvdb::Vec3d p = xf.indexToWorld(*it);
        if (!box.isInside(p)) continue;
        openvdb::Vec3d guess = xi;
        if (!map.invert(p, guess, iterations)) {
            xi = openvdb::Vec3d(0.5);
            continue;
        }
        xi = guess;  // warm start for the next voxel of the row
        fn(*it, guess);
    }
}

/// Re-map the elements @a changed of @a lattice in @a out from their corner positions
/// @a oldCorners to @a newCorners (a function of the element index each): the voxels of the old
/// image are cleared (@a cleared, inactive), then those of the new image take the rest value at
/// their pre-image (@a makeSampler() makes, per task, a callable giving the rest value at a
/// world point and whether it is active). All clears before all fills, each in element order.
/// The elements of @a halo (unchanged neighbours of changed ones) are filled again at
/// @a oldCorners without clearing: a changed element's cleared old image may reach into a
/// neighbour's image by up to the motion tolerance along their shared face.
///
/// @a deep (may be null) marks the elements whose rest cell, widened by a voxel, holds no active
/// voxel of the rest level set: their whole image is inside (the value -@a deepValue, inactive).
/// They are not mapped voxel by voxel: their old image needs no clearing (it stays inside, or
/// another element's image overwrites it), and their new image only has to turn back to inside
/// the voxels this remap cleared and no mapped element refilled. Every such voxel lies in some
/// element's image (the interior has no gaps), so the box of each deep image, restricted to
/// the cleared voxels, is exact.
template <typename GridT, typename OldCorners, typename NewCorners, typename SamplerFactory>
void remap(GridT& out, const HexLattice& lattice, const std::vector<std::int32_t>& changed,
           const std::vector<std::int32_t>& halo, const OldCorners& oldCorners,
           const NewCorners& newCorners, const PullBackOptions& options,
           typename GridT::ValueType cleared, const SamplerFactory& makeSampler,
           PullBackReport& rep, openvdb::util::NullInterrupter* interrupter,
           const std::vector<std::uint8_t>* deep = nullptr,
           typename GridT::ValueType deepValue = {},
           std::vector<std::vector<Write<GridT>>>* images = nullptr) {
    const openvdb::math::Transform& xf = out.transform();
    const std::size_t nc = changed.size();
    std::vector<std::vector<openvdb::Coord>> clears(nc);
    std::vector<std::vector<Write<GridT>>> fills(nc + halo.size());
    std::vector<openvdb::CoordBBox> deepBoxes(nc + halo.size());
    const auto elementOf = [&](std::size_t m) {
        return std::size_t(m < nc ? changed[m] : halo[m - nc]);
    };
    // The image an element was last mapped to, when @a images keeps it: the voxels of its old
    // image without Newton iterations, and a halo element's fill as it was.
    const auto cachedImage = [&](std::size_t e) -> const std::vector<Write<GridT>>* {
        return images && !(*images)[e].empty() ? &(*images)[e] : nullptr;
    };
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, nc + halo.size(), 16),
        [&](const tbb::blocked_range<std::size_t>& r) {
            auto sample = makeSampler();
            for (std::size_t m = r.begin(); m != r.end(); ++m) {
                if (interrupter && interrupter->wasInterrupted()) return;
                const bool isChanged = m < nc;
                const std::size_t e = elementOf(m);
                if (deep && (*deep)[e]) {
                    openvdb::BBoxd box;
                    for (const auto& c : isChanged ? newCorners(e) : oldCorners(e)) box.expand(c);
                    deepBoxes[m] = indexBox(xf, box);
                    continue;
                }
                const bool cached = cachedImage(e) != nullptr;
                if (!isChanged && cached) continue;  // refilled from its kept image
                if (isChanged && !cached)
                    forEachVoxelIn(xf, oldCorners(e), options.newtonIterations,
                                   [&](const openvdb::Coord& ijk, const openvdb::Vec3d&) {
                                       clears[m].push_back(ijk);
                                   });
                const openvdb::Vec3d origin = lattice.cellBox(e).min();
                forEachVoxelIn(xf, isChanged ? newCorners(e) : oldCorners(e),
                               options.newtonIterations,
                               [&](const openvdb::Coord& ijk, const openvdb::Vec3d& xi) {
                                   Write<GridT> w{ijk, {}, false};
                                   sample(origin + xi * lattice.cellMm(), w.value, w.active);
                                   fills[m].push_back(w);
                               });
            }
        });
    checkInterrupt(interrupter);
    auto acc = out.getAccessor();
    openvdb::BoolGrid clearedMask(false);
    auto cacc = clearedMask.getAccessor();
    const auto clear = [&](const openvdb::Coord& c) {
        acc.setValueOff(c, cleared);
        if (deep) cacc.setValueOn(c, true);
    };
    for (std::size_t m = 0; m < nc; ++m) {
        if (const auto* image = cachedImage(elementOf(m))) {
            rep.voxelsCleared += image->size();
            for (const auto& w : *image) clear(w.ijk);
            continue;
        }
        rep.voxelsCleared += clears[m].size();
        for (const auto& c : clears[m]) clear(c);
    }
    if (deep)
        for (std::size_t m = 0; m < nc; ++m) rep.deepElements += (*deep)[std::size_t(changed[m])];
    if (deep)
        for (const auto& box : deepBoxes) {
            if (box.empty()) continue;
            for (auto it = box.begin(); it; ++it)
                if (cacc.isValueOn(*it)) acc.setValueOff(*it, deepValue);
        }
    for (std::size_t m = 0; m < fills.size(); ++m) {
        const auto* image = m < nc ? nullptr : cachedImage(elementOf(m));
        const auto& list = image ? *image : fills[m];
        rep.voxelsWritten += list.size();
        for (const auto& w : list) {
            if (w.active)
                acc.setValueOn(w.ijk, w.value);
            else
                acc.setValueOff(w.ijk, w.value);
        }
    }
    if (images)
        for (std::size_t m = 0; m < fills.size(); ++m)
            if (m < nc || (*images)[elementOf(m)].empty())
                (*images)[elementOf(m)] = std::move(fills[m]);
    out.tree().prune();
}

std::array<openvdb::Vec3d, 8> cornersOf(const HexLattice& lattice, std::size_t e,
                                        const std::vector<openvdb::Vec3d>& positions) {
    std::array<openvdb::Vec3d, 8> c;
    for (int a = 0; a < 8; ++a)
        c[std::size_t(a)] = positions[std::size_t(lattice.element(e)[std::size_t(a)])];
    return c;
}

void requirePositions(const HexLattice& lattice, const std::vector<openvdb::Vec3d>& positions) {
    if (positions.size() != lattice.nodeCount())
        throw InvalidInput(Subject::object("positions"),
                           std::to_string(positions.size()) + " positions for " +
                               std::to_string(lattice.nodeCount()) + " nodes");
}

/// Elements with a node farther than @a tol from its position in @a reference.
std::vector<std::int32_t> movedElements(const HexLattice& lattice,
                                        const std::vector<openvdb::Vec3d>& positions,
                                        const std::vector<openvdb::Vec3d>& reference, double tol) {
    std::vector<std::int32_t> moved;
    for (std::size_t e = 0; e < lattice.elementCount(); ++e)
        for (const std::int32_t n : lattice.element(e))
            if ((positions[std::size_t(n)] - reference[std::size_t(n)]).length() > tol) {
                moved.push_back(std::int32_t(e));
                break;
            }
    return moved;
}

/// The sampler factory of a level set (trilinear in the band; beyond it the background with
/// the sign of the tile, inactive).
auto levelSetSampler(const openvdb::FloatGrid& rest) {
    return [&rest] {
        const float bg = rest.background();
        return [&rest, bg, acc = openvdb::FloatGrid::ConstAccessor(rest.tree())](
                   const openvdb::Vec3d& X, float& value, bool& active) {
            value = openvdb::tools::BoxSampler::sample(acc, rest.worldToIndex(X));
            active = std::abs(value) < bg;
            if (!active) value = value < 0.0f ? -bg : bg;
        };
    };
}

}  // namespace

namespace {
/// The one-shot pull-back from the rest state (pullBackLevelSet, pullBackLabels).
template <typename GridT, typename SamplerFactory>
typename GridT::Ptr pullBackFromRest(const GridT& rest, const HexLattice& lattice,
                                     const std::vector<openvdb::Vec3d>& positions,
                                     const PullBackOptions& options, PullBackReport* report,
                                     openvdb::util::NullInterrupter* interrupter,
                                     const SamplerFactory& makeSampler) {
    requirePositions(lattice, positions);
    const auto moved =
        movedElements(lattice, positions, lattice.restPositions(), options.movedToleranceMm);
    auto out = rest.deepCopy();
    PullBackReport rep;
    rep.movedElements = moved.size();
    const auto restCorners = [&](std::size_t e) {
        return cornersOf(lattice, e, lattice.restPositions());
    };
    const auto newCorners = [&](std::size_t e) { return cornersOf(lattice, e, positions); };
    remap(*out, lattice, moved, {}, restCorners, newCorners, options, rest.background(),
          makeSampler, rep, interrupter);
    if (report) *report = rep;
    return out;
}
}  // namespace

openvdb::FloatGrid::Ptr pullBackLevelSet(const openvdb::FloatGrid& rest, const HexLattice& lattice,
                                         const std::vector<openvdb::Vec3d>& positions,
                                         const PullBackOptions& options, PullBackReport* report,
                                         openvdb::util::NullInterrupter* interrupter) {
    requireLevelSet(rest, Subject::object("rest"));
    return pullBackFromRest(rest, lattice, positions, options, report, interrupter,
                            levelSetSampler(rest));
}

openvdb::Int32Grid::Ptr pullBackLabels(const openvdb::Int32Grid& rest, const HexLattice& lattice,
                                       const std::vector<openvdb::Vec3d>& positions,
                                       const PullBackOptions& options, PullBackReport* report,
                                       openvdb::util::NullInterrupter* interrupter) {
    return pullBackFromRest(rest, lattice, positions, options, report, interrupter, [&rest] {
        return [&rest, acc = openvdb::Int32Grid::ConstAccessor(rest.tree())](
                   const openvdb::Vec3d& X, std::int32_t& value, bool& active) {
            active = acc.probeValue(openvdb::Coord::round(rest.worldToIndex(X)), value);
        };
    });
}

PulledBackLevelSet::PulledBackLevelSet(openvdb::FloatGrid::ConstPtr rest, const HexLattice& lattice,
                                       const PullBackOptions& options)
    : rest_(std::move(rest)), lattice_(&lattice), options_(options) {
    if (!rest_) throw InvalidInput(Subject::object("rest"), "no grid");
    requireLevelSet(*rest_, Subject::object("rest"));
    grid_ = rest_->deepCopy();
    incStart_.assign(lattice.nodeCount() + 1, 0);
    for (const auto& el : lattice.elements())
        for (const std::int32_t n : el) ++incStart_[std::size_t(n) + 1];
    for (std::size_t n = 0; n < lattice.nodeCount(); ++n) incStart_[n + 1] += incStart_[n];
    incElem_.resize(std::size_t(incStart_.back()));
    std::vector<std::int32_t> fill(incStart_.begin(), incStart_.end() - 1);
    for (std::size_t e = 0; e < lattice.elementCount(); ++e)
        for (const std::int32_t n : lattice.element(e))
            incElem_[std::size_t(fill[std::size_t(n)]++)] = std::int32_t(e);
    corners_.resize(lattice.elementCount());
    images_.resize(lattice.elementCount());
    for (std::size_t e = 0; e < lattice.elementCount(); ++e)
        corners_[e] = cornersOf(lattice, e, lattice.restPositions());
    // Deep elements: no active rest voxel within a voxel of the rest cell, and inside. Each
    // active voxel marks the cells its one-voxel neighbourhood touches.
    deep_.assign(lattice.elementCount(), 1);
    const double v = rest_->voxelSize()[0], cell = lattice.cellMm();
    const openvdb::Vec3d o = lattice.origin();
    for (auto it = rest_->cbeginValueOn(); it; ++it) {
        const openvdb::Vec3d w = rest_->indexToWorld(it.getCoord());
        const openvdb::Coord lo = openvdb::Coord::floor((w - o - openvdb::Vec3d(v)) / cell),
                             hi = openvdb::Coord::floor((w - o + openvdb::Vec3d(v)) / cell);
        for (int i = lo.x(); i <= hi.x(); ++i)
            for (int j = lo.y(); j <= hi.y(); ++j)
                for (int k = lo.z(); k <= hi.z(); ++k)
                    if (const std::int32_t e = lattice.findElement(openvdb::Coord(i, j, k)); e >= 0)
                        deep_[std::size_t(e)] = 0;
    }
    // A cell with no band voxel near it is wholly inside or wholly outside: only inside ones
    // are deep (an element holds matter, but check the sign at its centre).
    const auto racc = rest_->getConstAccessor();
    for (std::size_t e = 0; e < lattice.elementCount(); ++e)
        if (deep_[e] && !(openvdb::tools::BoxSampler::sample(
                              racc, rest_->worldToIndex(lattice.cellBox(e).getCenter())) < 0.0f))
            deep_[e] = 0;
}

PullBackReport PulledBackLevelSet::update(const std::vector<openvdb::Vec3d>& positions,
                                          openvdb::util::NullInterrupter* interrupter,
                                          const openvdb::BBoxd* within) {
    requirePositions(*lattice_, positions);
    const HexLattice& lattice = *lattice_;
    // Only an image that reaches the box can change a voxel inside it.
    const auto reaches = [&](std::size_t e) {
        if (!within) return true;
        openvdb::BBoxd box;
        for (int a = 0; a < 8; ++a) {
            box.expand(corners_[e][std::size_t(a)]);
            box.expand(positions[std::size_t(lattice.element(e)[std::size_t(a)])]);
        }
        return box.hasOverlap(*within);
    };
    std::vector<std::int32_t> changed;
    for (std::size_t e = 0; e < lattice.elementCount(); ++e)
        for (int a = 0; a < 8; ++a)
            if ((positions[std::size_t(lattice.element(e)[std::size_t(a)])] -
                 corners_[e][std::size_t(a)])
                    .length() > options_.movedToleranceMm) {
                if (reaches(e)) changed.push_back(std::int32_t(e));
                break;
            }
    // The halo: unchanged elements sharing a node with a changed one.
    std::vector<std::uint8_t> mark(lattice.elementCount(), 0);
    for (const std::int32_t e : changed) mark[std::size_t(e)] = 1;
    std::vector<std::int32_t> halo;
    for (const std::int32_t e : changed)
        for (const std::int32_t n : lattice.element(std::size_t(e)))
            for (std::int32_t i = incStart_[std::size_t(n)]; i < incStart_[std::size_t(n) + 1];
                 ++i) {
                const std::int32_t f = incElem_[std::size_t(i)];
                if (!mark[std::size_t(f)]) {
                    mark[std::size_t(f)] = 2;
                    halo.push_back(f);
                }
            }
    std::sort(halo.begin(), halo.end());
    PullBackReport rep;
    rep.movedElements = changed.size();
    const auto oldCorners = [&](std::size_t e) { return corners_[e]; };
    const auto newCorners = [&](std::size_t e) { return cornersOf(lattice, e, positions); };
    auto next = grid_->deepCopy();  // the current grid stays valid if this is interrupted
    remap(*next, lattice, changed, halo, oldCorners, newCorners, options_, rest_->background(),
          levelSetSampler(*rest_), rep, interrupter, &deep_, -rest_->background(), &images_);
    for (const std::int32_t e : changed)
        corners_[std::size_t(e)] = cornersOf(lattice, std::size_t(e), positions);
    grid_ = next;
    return rep;
}

}  // namespace femo::sim
