#include "libfemo/sim/hex_lattice.h"

#include <openvdb/tools/Interpolation.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/text.h"
#include "libfemo/sim/vtu.h"

namespace femo::sim {

namespace {

constexpr int kKeyBits = 21;  // lattice coordinates below 2^21 per axis

std::uint64_t keyOf(const openvdb::Coord& c) {
    return (std::uint64_t(std::uint32_t(c[0])) << (2 * kKeyBits)) |
           (std::uint64_t(std::uint32_t(c[1])) << kKeyBits) | std::uint64_t(std::uint32_t(c[2]));
}

bool inKeyRange(const openvdb::Coord& c) {
    for (int a = 0; a < 3; ++a)
        if (c[a] < 0 || c[a] >= (1 << kKeyBits)) return false;
    return true;
}

/// Linear cell index -> lattice coordinate (x fastest).
openvdb::Coord cellOfIndex(std::int64_t i, const openvdb::Coord& dims) {
    const std::int64_t nx = dims[0], ny = dims[1];
    return openvdb::Coord(int(i % nx), int((i / nx) % ny), int(i / (nx * ny)));
}

/// Whether some point of @a box (world) may lie inside the level set, by recursive octree
/// subdivision (see HexLattice::fromLevelSet). @a sampleAt returns the trilinear SDF value.
template <typename SampleFn>
bool mayReachInside(const openvdb::BBoxd& box, const SampleFn& sampleAt, double background,
                    double minHalfDiagonal) {
    const openvdb::Vec3d c = box.getCenter();
    const double halfDiag = 0.5 * (box.max() - box.min()).length();
    const double d = sampleAt(c);
    if (d < 0.0) return true;
    const bool inBand = d < background * (1.0 - 1e-6);
    // d is a lower bound of the distance to the inside when inside the band (distance values,
    // Lipschitz 1) and at least the band half width outside it.
    const double lowerBound = inBand ? d : background;
    if (lowerBound >= halfDiag) return false;
    if (halfDiag <= minHalfDiagonal) return inBand;  // d < half diagonal: may reach inside
    const openvdb::Vec3d lo = box.min(), hi = box.max();
    for (int o = 0; o < 8; ++o) {
        openvdb::Vec3d a, b;
        for (int k = 0; k < 3; ++k) {
            const bool up = (o >> k) & 1;
            a[k] = up ? c[k] : lo[k];
            b[k] = up ? hi[k] : c[k];
        }
        if (mayReachInside(openvdb::BBoxd(a, b), sampleAt, background, minHalfDiagonal))
            return true;
    }
    return false;
}

}  // namespace

HexLattice HexLattice::build(const openvdb::BBoxd& region, double cellMm,
                             const std::function<void(const openvdb::Coord&, std::int64_t,
                                                      std::int64_t, std::uint8_t*)>& mark,
                             openvdb::util::NullInterrupter* interrupter) {
    if (!(cellMm > 0.0) || !std::isfinite(cellMm))
        throw InvalidInput(Subject::none(), "lattice cell size must be positive (got " +
                                                formatNumber(cellMm) + " mm)");
    const openvdb::Vec3d extent = region.max() - region.min();
    if (!(extent[0] > 0.0 && extent[1] > 0.0 && extent[2] > 0.0))
        throw InvalidInput(Subject::none(), "lattice region is empty");
    openvdb::Coord dims;
    for (int a = 0; a < 3; ++a) {
        const double n = std::ceil(extent[a] / cellMm - 1e-9);
        if (n >= double((1 << kKeyBits) - 1))
            throw InvalidInput(Subject::none(), "lattice has too many cells along an axis");
        dims[a] = std::max(1, int(n));
    }
    const std::int64_t total = std::int64_t(dims[0]) * dims[1] * dims[2];
    if (total > std::int64_t(std::numeric_limits<std::int32_t>::max()))
        throw InvalidInput(Subject::none(), "lattice has more than 2^31 cells");

    if (interrupter) interrupter->start("hexahedral lattice");
    std::vector<std::uint8_t> keep(std::size_t(total), 0);
    SerialInterrupter serial(interrupter);  // polled from the TBB workers
    const std::int64_t chunk = std::max<std::int64_t>(1, std::int64_t(dims[0]) * dims[1]);
    tbb::parallel_for(tbb::blocked_range<std::int64_t>(0, total, chunk),
                      [&](const tbb::blocked_range<std::int64_t>& r) {
                          if (serial.wasInterrupted()) return;
                          mark(dims, r.begin(), r.end(), keep.data());
                      });
    checkInterrupt(interrupter);

    HexLattice L;
    L.cellMm_ = cellMm;
    L.origin_ = region.min();
    for (std::int64_t i = 0; i < total; ++i) {
        if (!keep[std::size_t(i)]) continue;
        const openvdb::Coord cell = cellOfIndex(i, dims);
        std::array<std::int32_t, 8> nodes{};
        for (int a = 0; a < 8; ++a) {
            const openvdb::Coord nc =
                cell.offsetBy(kHexCorner[a][0], kHexCorner[a][1], kHexCorner[a][2]);
            const auto [it, added] =
                L.nodeIndex_.try_emplace(keyOf(nc), std::int32_t(L.rest_.size()));
            if (added) {
                L.nodeCoords_.push_back(nc);
                L.rest_.push_back(L.origin_ + cellMm * nc.asVec3d());
            }
            nodes[a] = it->second;
        }
        L.elementIndex_.emplace(keyOf(cell), std::int32_t(L.elements_.size()));
        L.elements_.push_back(nodes);
        L.cells_.push_back(cell);
    }
    L.fixed_.assign(L.rest_.size(), 0);
    if (interrupter) interrupter->end();
    return L;
}

HexLattice HexLattice::fromPredicate(const openvdb::BBoxd& region, const CellPredicate& holdsMatter,
                                     double cellMm, openvdb::util::NullInterrupter* interrupter) {
    if (!holdsMatter) throw InvalidInput(Subject::none(), "lattice predicate is empty");
    const openvdb::Vec3d origin = region.min();
    return build(
        region, cellMm,
        [&](const openvdb::Coord& dims, std::int64_t b, std::int64_t e, std::uint8_t* keep) {
            for (std::int64_t i = b; i < e; ++i) {
                const openvdb::Vec3d lo = origin + cellMm * cellOfIndex(i, dims).asVec3d();
                keep[i] = holdsMatter(openvdb::BBoxd(lo, lo + openvdb::Vec3d(cellMm))) ? 1 : 0;
            }
        },
        interrupter);
}

HexLattice HexLattice::fromLevelSet(const openvdb::FloatGrid& levelSet,
                                    const openvdb::BBoxd& region, double cellMm,
                                    openvdb::util::NullInterrupter* interrupter) {
    requireLevelSet(levelSet, Subject::object("lattice"));
    const double background = levelSet.background();
    const openvdb::Vec3d vs = levelSet.voxelSize();
    const double voxel = std::min({vs[0], vs[1], vs[2]});
    const openvdb::Vec3d origin = region.min();
    return build(
        region, cellMm,
        [&](const openvdb::Coord& dims, std::int64_t b, std::int64_t e, std::uint8_t* keep) {
            const auto acc = levelSet.getConstAccessor();
            const openvdb::math::Transform& xform = levelSet.transform();
            const auto sampleAt = [&](const openvdb::Vec3d& p) {
                return double(openvdb::tools::BoxSampler::sample(acc, xform.worldToIndex(p)));
            };
            for (std::int64_t i = b; i < e; ++i) {
                const openvdb::Vec3d lo = origin + cellMm * cellOfIndex(i, dims).asVec3d();
                keep[i] = mayReachInside(openvdb::BBoxd(lo, lo + openvdb::Vec3d(cellMm)), sampleAt,
                                         background, 0.5 * voxel)
                              ? 1
                              : 0;
            }
        },
        interrupter);
}

HexLattice HexLattice::fromLevelSet(const openvdb::FloatGrid& levelSet, double cellMm,
                                    openvdb::util::NullInterrupter* interrupter) {
    requireLevelSet(levelSet, Subject::object("lattice"), {.nonEmpty = true});
    const openvdb::CoordBBox ib = levelSet.evalActiveVoxelBoundingBox();
    openvdb::BBoxd world;
    for (int c = 0; c < 8; ++c) {
        const openvdb::Vec3d corner((c & 1) ? ib.max()[0] + 0.5 : ib.min()[0] - 0.5,
                                    (c & 2) ? ib.max()[1] + 0.5 : ib.min()[1] - 0.5,
                                    (c & 4) ? ib.max()[2] + 0.5 : ib.min()[2] - 0.5);
        world.expand(levelSet.transform().indexToWorld(corner));
    }
    return fromLevelSet(levelSet, world, cellMm, interrupter);
}

openvdb::BBoxd HexLattice::cellBox(std::size_t e) const {
    const openvdb::Vec3d lo = origin_ + cellMm_ * cells_.at(e).asVec3d();
    return openvdb::BBoxd(lo, lo + openvdb::Vec3d(cellMm_));
}

std::int32_t HexLattice::findNode(const openvdb::Coord& ijk) const {
    if (!inKeyRange(ijk)) return -1;
    const auto it = nodeIndex_.find(keyOf(ijk));
    return it == nodeIndex_.end() ? -1 : it->second;
}

std::int32_t HexLattice::findElement(const openvdb::Coord& ijk) const {
    if (!inKeyRange(ijk)) return -1;
    const auto it = elementIndex_.find(keyOf(ijk));
    return it == elementIndex_.end() ? -1 : it->second;
}

void HexLattice::setFixed(std::size_t n, std::uint8_t mask) {
    if (n >= fixed_.size())
        throw InvalidInput(Subject::none(), "node " + std::to_string(n) + " is not in the lattice");
    fixed_[n] = mask & kFixAll;
}

std::size_t HexLattice::fixWhere(const std::function<bool(const openvdb::Vec3d&)>& where,
                                 std::uint8_t mask) {
    std::size_t count = 0;
    for (std::size_t n = 0; n < rest_.size(); ++n) {
        if (!where(rest_[n])) continue;
        fixed_[n] |= mask & kFixAll;
        ++count;
    }
    return count;
}

Embedding embed(const HexLattice& lattice, const std::vector<openvdb::Vec3d>& points) {
    Embedding out;
    const std::size_t n = points.size();
    out.rest = points;
    out.element.assign(n, -1);
    out.nodes.assign(n, {-1, -1, -1, -1, -1, -1, -1, -1});
    out.weights.assign(n, {});
    const double h = lattice.cellMm();
    constexpr double kFaceTol = 1e-9;  // in cells: a point this close to a face may use either side
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, n, 1024), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                const openvdb::Vec3d u = (points[i] - lattice.origin()) / h;
                if (!std::isfinite(u[0]) || !std::isfinite(u[1]) || !std::isfinite(u[2])) continue;
                if (std::abs(u[0]) > 2e6 || std::abs(u[1]) > 2e6 || std::abs(u[2]) > 2e6) continue;
                int base[3], alt[3];
                for (int a = 0; a < 3; ++a) {
                    base[a] = int(std::floor(u[a]));
                    const double f = u[a] - base[a];
                    alt[a] =
                        f < kFaceTol ? base[a] - 1 : (f > 1.0 - kFaceTol ? base[a] + 1 : base[a]);
                }
                for (int c = 0; c < 8; ++c) {
                    const openvdb::Coord cell((c & 1) ? alt[0] : base[0],
                                              (c & 2) ? alt[1] : base[1],
                                              (c & 4) ? alt[2] : base[2]);
                    if (c && ((c & 1 && alt[0] == base[0]) || (c & 2 && alt[1] == base[1]) ||
                              (c & 4 && alt[2] == base[2])))
                        continue;  // the same cell again
                    const std::int32_t e = lattice.findElement(cell);
                    if (e < 0) continue;
                    openvdb::Vec3d t = u - cell.asVec3d();
                    for (int a = 0; a < 3; ++a) t[a] = std::clamp(t[a], 0.0, 1.0);
                    out.element[i] = e;
                    out.nodes[i] = lattice.element(std::size_t(e));
                    for (int a = 0; a < 8; ++a) {
                        // Trilinear shape function of corner a (Hughes 3.5), in local [0,1]^3.
                        double w = 1.0;
                        for (int k = 0; k < 3; ++k) w *= kHexCorner[a][k] ? t[k] : 1.0 - t[k];
                        out.weights[i][a] = w;
                    }
                    break;
                }
            }
        });
    for (std::size_t i = 0; i < n; ++i) out.outside += out.element[i] < 0;
    return out;
}

std::vector<openvdb::Vec3d> deform(const Embedding& embedding,
                                   const std::vector<openvdb::Vec3d>& nodePositions) {
    const std::size_t n = embedding.size();
    std::vector<openvdb::Vec3d> out(embedding.rest);
    for (std::size_t i = 0; i < n; ++i) {
        if (embedding.element[i] < 0) continue;
        for (const std::int32_t node : embedding.nodes[i])
            if (node < 0 || std::size_t(node) >= nodePositions.size())
                throw InvalidInput(Subject::none(),
                                   "embedding refers to node " + std::to_string(node) +
                                       " of a lattice with " +
                                       std::to_string(nodePositions.size()) + " nodes");
    }
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, n, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                if (embedding.element[i] < 0) continue;
                openvdb::Vec3d p(0.0);
                for (int a = 0; a < 8; ++a)
                    p +=
                        embedding.weights[i][a] * nodePositions[std::size_t(embedding.nodes[i][a])];
                out[i] = p;
            }
        });
    return out;
}

void writeVtu(const std::string& path, const HexLattice& lattice,
              const std::vector<openvdb::Vec3d>& positions) {
    const std::size_t nn = lattice.nodeCount(), ne = lattice.elementCount();
    if (positions.size() != nn)
        throw InvalidInput(Subject::file(path), "writeVtu: " + std::to_string(positions.size()) +
                                                    " positions for " + std::to_string(nn) +
                                                    " nodes");
    VtuGrid g;
    g.cellSize = 8;
    g.cellType = 12;  // VTK_HEXAHEDRON
    VtuArray disp{"displacement", 3, {}, {}, {}}, fixed{"fixed", 1, {}, {}, {}};
    const auto& rest = lattice.restPositions();
    for (std::size_t i = 0; i < nn; ++i) {
        for (int a = 0; a < 3; ++a) {
            disp.float64.push_back(positions[i][a] - rest[i][a]);
            g.points.push_back(positions[i][a]);
        }
        fixed.uint8.push_back(lattice.fixedMask(i));
    }
    VtuArray element{"element", 1, {}, {}, {}};
    for (std::size_t e = 0; e < ne; ++e) {
        element.int32.push_back(std::int32_t(e));
        for (int a = 0; a < 8; ++a) g.connectivity.push_back(lattice.element(e)[a]);
    }
    g.pointData = {std::move(disp), std::move(fixed)};
    g.cellData = {std::move(element)};
    writeVtuFile(path, g);
}

}  // namespace femo::sim
