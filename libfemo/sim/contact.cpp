// Penalty contact between the UFU and the body from two level sets (see contact.h).
#include "libfemo/sim/contact.h"

#include <openvdb/math/Math.h>
#include <openvdb/tools/ChangeBackground.h>
#include <openvdb/tools/FastSweeping.h>
#include <openvdb/tools/FindActiveValues.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/text.h"

namespace femo::sim {

namespace {

using openvdb::Coord;
using openvdb::CoordBBox;
using openvdb::FloatGrid;
using openvdb::FloatTree;
using openvdb::Mat3d;
using openvdb::Vec3d;
using LeafT = FloatTree::LeafNodeType;

constexpr double kPi = 3.14159265358979323846;

/// index -> world of a linear transform as x = A i + t (exact for affine maps, which linear
/// OpenVDB transforms are).
struct Affine {
    Mat3d a = Mat3d::identity();
    Vec3d t{0.0};
    Vec3d apply(const Vec3d& p) const { return a * p + t; }
};

Affine indexToWorld(const openvdb::math::Transform& xf) {
    Affine m;
    m.t = xf.indexToWorld(Vec3d(0.0));
    for (int c = 0; c < 3; ++c) {
        Vec3d e(0.0);
        e[c] = 1.0;
        const Vec3d col = xf.indexToWorld(e) - m.t;
        for (int r = 0; r < 3; ++r) m.a(r, c) = col[r];
    }
    return m;
}

/// The contact samples both grids through one affine map each.
constexpr LevelSetRequirements kContactGrid{.linear = true};

struct Resolved {
    double margin = 0.0;  // mm
    double s = 1.0;       // sample spacing in UFU index units
    double sampleMm = 0.0;
    double eps = 0.0;         // mm
    bool unitLattice = true;  // the samples are the UFU's voxel centres
};

Resolved resolve(const FloatGrid& ufu, const ContactOptions& o) {
    if (!(o.marginMm >= 0.0) || !std::isfinite(o.marginMm)) {
        throw InvalidInput(Subject::parameter("marginMm"),
                           "must be >= 0 (got " + formatNumber(o.marginMm) + ")");
    }
    if (!(o.sampleVoxelMm >= 0.0) || !std::isfinite(o.sampleVoxelMm)) {
        throw InvalidInput(Subject::parameter("sampleVoxelMm"),
                           "must be >= 0 (got " + formatNumber(o.sampleVoxelMm) + ")");
    }
    if (!(o.heavisideWidthVoxels > 0.0) || !std::isfinite(o.heavisideWidthVoxels)) {
        throw InvalidInput(Subject::parameter("heavisideWidthVoxels"),
                           "must be > 0 (got " + formatNumber(o.heavisideWidthVoxels) + ")");
    }
    Resolved r;
    const double dx = ufu.voxelSize()[0];
    r.margin = o.marginMm;
    r.sampleMm = o.sampleVoxelMm > 0.0 ? o.sampleVoxelMm : dx;
    r.s = r.sampleMm / dx;
    r.unitLattice = std::abs(r.s - 1.0) <= 1e-9;
    if (r.unitLattice) {
        r.s = 1.0;
        r.sampleMm = dx;
    }
    r.eps = o.heavisideWidthVoxels * r.sampleMm;
    return r;
}

/// The exterior band the UFU needs: every sample with H(m - phi_u) > 0 and every voxel a
/// trilinear stencil there reads must hold its distance, not the background.
double neededBand(const FloatGrid& ufu, const Resolved& r) {
    return r.margin + r.eps + ufu.voxelSize()[0];
}

/// First lattice index j whose sample (j + 1/2) s - 1/2 lies at or after the voxel boundary
/// c - 1/2. A function of c alone, so adjacent boxes split the lattice exactly.
inline int firstSample(int c, double s) {
    return int(std::ceil(double(c) / s - 0.5));
}

/// A piece of the UFU's interior region: a leaf node, or an 8^3 block of a tile.
struct Item {
    Coord origin;
    int dim = 8;
    const LeafT* leaf = nullptr;
    float tileValue = 0.0f;
};

struct Partial {
    double sum = 0.0;
    std::size_t samples = 0;
};

class VolumeIntegral {
  public:
    VolumeIntegral(const FloatGrid& ufu, const FloatGrid& body, const Resolved& r)
        : ufu_(ufu), body_(body), r_(r), find_(body.tree()) {
        const Affine u = indexToWorld(ufu.transform());
        const Affine b = indexToWorld(body.transform());
        // UFU index -> body index: B^-1 (U i + tu - tb).
        const Mat3d binv = b.a.inverse();
        map_.a = binv * u.a;
        map_.t = binv * (u.t - b.t);
    }

    IntersectionVolume run(openvdb::util::NullInterrupter* interrupter) {
        std::vector<Item> items = collect();
        std::vector<Partial> parts(items.size());
        std::atomic<bool> stop{false};
        std::atomic<std::size_t> done{0};
        SerialInterrupter serial(interrupter);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, items.size(), 16),
                          [&](const tbb::blocked_range<std::size_t>& range) {
                              if (stop) return;
                              if (interrupter && serial.wasInterrupted(int(100.0 * double(done) /
                                                                           double(items.size())))) {
                                  stop = true;
                                  return;
                              }
                              openvdb::tree::ValueAccessor<const FloatTree> uacc(ufu_.tree());
                              openvdb::tree::ValueAccessor<const FloatTree> bacc(body_.tree());
                              for (std::size_t i = range.begin(); i != range.end(); ++i) {
                                  parts[i] = evaluate(items[i], uacc, bacc);
                              }
                              done += range.size();
                          });
        if (stop) throw Interrupted("", "interrupted");
        // Added in item order (leaves in tree order, then tile blocks): the same bits for any
        // number of threads.
        IntersectionVolume out;
        double sum = 0.0;
        for (const Partial& p : parts) {
            sum += p.sum;
            out.samples += p.samples;
        }
        out.volumeMm3 = sum * r_.sampleMm * r_.sampleMm * r_.sampleMm;
        out.sampleVoxelMm = r_.sampleMm;
        out.heavisideWidthMm = r_.eps;
        return out;
    }

  private:
    std::vector<Item> collect() const {
        std::vector<Item> items;
        openvdb::tree::LeafManager<const FloatTree> leaves(ufu_.tree());
        items.reserve(leaves.leafCount());
        for (std::size_t i = 0; i < leaves.leafCount(); ++i) {
            const LeafT& leaf = leaves.leaf(i);
            items.push_back(Item{leaf.origin(), int(LeafT::DIM), &leaf, 0.0f});
        }
        // Tiles (active or not) whose value puts them in the dilated UFU: the inside tiles.
        const float reach = float(r_.margin + r_.eps);
        auto tile = ufu_.tree().cbeginValueAll();
        tile.setMaxDepth(FloatTree::ValueAllCIter::LEAF_DEPTH - 1);  // tiles only
        for (; tile; ++tile) {
            if (!(*tile < reach)) continue;
            CoordBBox box;
            tile.getBoundingBox(box);
            for (int x = box.min().x(); x <= box.max().x(); x += int(LeafT::DIM)) {
                for (int y = box.min().y(); y <= box.max().y(); y += int(LeafT::DIM)) {
                    for (int z = box.min().z(); z <= box.max().z(); z += int(LeafT::DIM)) {
                        items.push_back(Item{Coord(x, y, z), int(LeafT::DIM), nullptr, *tile});
                    }
                }
            }
        }
        return items;
    }

    template <typename UAcc, typename BAcc>
    Partial evaluate(const Item& item, UAcc& uacc, BAcc& bacc) const {
        Partial p;
        const double s = r_.s;
        int lo[3], hi[3];
        for (int a = 0; a < 3; ++a) {
            lo[a] = firstSample(item.origin[a], s);
            hi[a] = firstSample(item.origin[a] + item.dim, s);
            if (hi[a] <= lo[a]) return p;
        }
        // The body is one constant over the item when no active value lies under the trilinear
        // stencils of its samples: a level set changes sign only across its active band.
        bool constBody = false;
        double hBody = 0.0;
        {
            const Vec3d a0 = item.origin.asVec3d() - Vec3d(0.5);
            const Vec3d a1 = a0 + Vec3d(double(item.dim));
            Vec3d bmin(std::numeric_limits<double>::max()), bmax(-bmin);
            for (int c = 0; c < 8; ++c) {
                const Vec3d q = map_.apply(
                    Vec3d(c & 1 ? a1[0] : a0[0], c & 2 ? a1[1] : a0[1], c & 4 ? a1[2] : a0[2]));
                for (int a = 0; a < 3; ++a) {
                    bmin[a] = std::min(bmin[a], q[a]);
                    bmax[a] = std::max(bmax[a], q[a]);
                }
            }
            const CoordBBox stencil(Coord::floor(bmin), Coord::floor(bmax).offsetBy(1));
            if (find_.noActiveValues(stencil)) {
                constBody = true;
                hBody = smoothedHeaviside(double(bacc.getValue(stencil.min())), r_.eps);
            }
        }
        const double m = r_.margin, eps = r_.eps;
        double sum = 0.0;
        std::size_t count = 0;
        Coord ijk;
        for (int i = lo[0]; i < hi[0]; ++i) {
            for (int j = lo[1]; j < hi[1]; ++j) {
                for (int k = lo[2]; k < hi[2]; ++k) {
                    Vec3d idx;
                    double phiU;
                    if (r_.unitLattice) {
                        ijk.reset(i, j, k);
                        idx = ijk.asVec3d();
                        phiU =
                            item.leaf ? double(item.leaf->getValue(ijk)) : double(item.tileValue);
                    } else {
                        idx = Vec3d((i + 0.5) * s - 0.5, (j + 0.5) * s - 0.5, (k + 0.5) * s - 0.5);
                        phiU = double(openvdb::tools::BoxSampler::sample(uacc, idx));
                    }
                    const double w = smoothedHeaviside(m - phiU, eps);
                    if (w <= 0.0) continue;
                    ++count;
                    if (constBody) {
                        sum += w * hBody;
                        continue;
                    }
                    const double phiB =
                        double(openvdb::tools::BoxSampler::sample(bacc, map_.apply(idx)));
                    sum += w * smoothedHeaviside(phiB, eps);
                }
            }
        }
        p.sum = sum;
        p.samples = count;
        return p;
    }

    const FloatGrid& ufu_;
    const FloatGrid& body_;
    Resolved r_;
    Affine map_;  // UFU index -> body index
    openvdb::tools::FindActiveValues<FloatTree> find_;
};

/// The UFU grid to integrate on: @a ufu itself when its band is wide enough, else a copy whose
/// exterior band is extended by fast sweeping (kept in @a holder).
const FloatGrid& ufuWithBand(const FloatGrid& ufu, const Resolved& r, FloatGrid::Ptr& holder,
                             openvdb::util::NullInterrupter* interrupter) {
    const double need = neededBand(ufu, r);
    if (double(ufu.background()) >= need) return ufu;
    const double dx = ufu.voxelSize()[0];
    // Onion rings of the exterior band solved by the eikonal equation |grad phi| = 1 (Zhao,
    // "A fast sweeping method for Eikonal equations", Math. Comp. 74, 2005; OpenVDB's
    // tools::dilateSdf). The 26-neighbour dilation reaches every voxel within K voxels
    // (Euclidean) of the old band, since the Chebyshev distance never exceeds the Euclidean one.
    const int rings = int(std::ceil((need - double(ufu.background())) / dx)) + 1;
    holder =
        openvdb::tools::dilateSdf(ufu, rings, openvdb::tools::NN_FACE_EDGE_VERTEX, 1,
                                  openvdb::tools::FastSweepingDomain::SWEEP_GREATER_THAN_ISOVALUE);
    checkInterrupt(interrupter);
    if (double(holder->background()) < need) {  // the rings' far values set the background
        openvdb::tools::changeAsymmetricLevelSetBackground(holder->tree(), float(need),
                                                           -ufu.background());
    }
    holder->setName(ufu.getName());
    holder->setGridClass(openvdb::GRID_LEVEL_SET);
    return *holder;
}

}  // namespace

double smoothedHeaviside(double s, double eps) {
    if (s <= -eps) return 0.0;
    if (s >= eps) return 1.0;
    return 0.5 + s / (2.0 * eps) + std::sin(kPi * s / eps) / (2.0 * kPi);
}

openvdb::FloatGrid::Ptr widenedForMargin(const openvdb::FloatGrid& ufu,
                                         const ContactOptions& options) {
    requireLevelSet(ufu, Subject::object("ufu"), kContactGrid);
    const Resolved r = resolve(ufu, options);
    FloatGrid::Ptr holder;
    const FloatGrid& g = ufuWithBand(ufu, r, holder, nullptr);
    return holder ? holder : g.deepCopy();
}

IntersectionVolume intersectionVolume(const openvdb::FloatGrid& ufu, const openvdb::FloatGrid& body,
                                      const ContactOptions& options,
                                      openvdb::util::NullInterrupter* interrupter) {
    requireLevelSet(ufu, Subject::object("ufu"), kContactGrid);
    requireLevelSet(body, Subject::object("body"), kContactGrid);
    const Resolved r = resolve(ufu, options);
    FloatGrid::Ptr holder;
    const FloatGrid& u = ufuWithBand(ufu, r, holder, interrupter);
    IntersectionVolume out = VolumeIntegral(u, body, r).run(interrupter);
    out.bandWidened = bool(holder);
    return out;
}

IntersectionVolume intersectionVolume(const openvdb::FloatGrid& ufu, const openvdb::FloatGrid& body,
                                      const ContactOptions& options) {
    return intersectionVolume(ufu, body, options, nullptr);
}

ContactForces contactForces(const openvdb::FloatGrid& ufu, const openvdb::FloatGrid& body,
                            const std::vector<openvdb::Vec3d>& positions,
                            const std::vector<openvdb::Vec3d>& normals,
                            const std::vector<double>& areas, const ContactOptions& options,
                            openvdb::util::NullInterrupter* interrupter) {
    requireLevelSet(ufu, Subject::object("ufu"), kContactGrid);
    requireLevelSet(body, Subject::object("body"), kContactGrid);
    if (normals.size() != positions.size() || areas.size() != positions.size()) {
        throw InvalidInput(Subject::object("contact"),
                           "surface samples: " + std::to_string(positions.size()) + " positions, " +
                               std::to_string(normals.size()) + " normals, " +
                               std::to_string(areas.size()) + " areas (sizes differ)");
    }
    const Resolved r = resolve(ufu, options);
    FloatGrid::Ptr holder;
    const FloatGrid& u = ufuWithBand(ufu, r, holder, interrupter);
    ContactForces out;
    out.volume = VolumeIntegral(u, body, r).run(interrupter);
    out.volume.bandWidened = bool(holder);

    // g_i = -A_i H_eps(m - phi_u(x_i)) n_i (the shape derivative of contact.h).
    const std::size_t n = positions.size();
    out.gradient.assign(n, Vec3d(0.0));
    std::vector<double> weightedArea(n, 0.0);
    const Affine toWorld = indexToWorld(u.transform());
    const Mat3d toIndex = toWorld.a.inverse();
    // Beyond the UFU's leaves and tiles (and one voxel for the trilinear stencil) phi_u is the
    // background, which is past margin + eps.
    openvdb::BBoxd reach;
    {
        CoordBBox nodes;  // the band's leaves and active tiles, which enclose the inside
        if (u.tree().evalLeafBoundingBox(nodes)) {
            reach = openvdb::BBoxd(nodes.min().asVec3d() - Vec3d(1.0),
                                   nodes.max().asVec3d() + Vec3d(1.0));
        }
    }
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024),
                      [&](const tbb::blocked_range<std::size_t>& range) {
                          openvdb::tree::ValueAccessor<const FloatTree> acc(u.tree());
                          for (std::size_t i = range.begin(); i != range.end(); ++i) {
                              const Vec3d idx = toIndex * (positions[i] - toWorld.t);
                              if (!reach.isInside(idx)) continue;  // background there: w = 0
                              const double phiU =
                                  double(openvdb::tools::BoxSampler::sample(acc, idx));
                              const double w = smoothedHeaviside(r.margin - phiU, r.eps);
                              if (w <= 0.0) continue;
                              const double len = normals[i].length();
                              if (!(len > 0.0)) continue;
                              weightedArea[i] = areas[i] * w;
                              out.gradient[i] = normals[i] * (-weightedArea[i] / len);
                          }
                      });
    for (double a : weightedArea) out.overlapAreaMm2 += a;
    return out;
}

}  // namespace femo::sim
