#include "libfemo/sim/isosurface_stuffing.h"

#include <openvdb/tools/Morphology.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "libfemo/core/error.h"
#include "libfemo/core/progress.h"

namespace femo::sim {

using openvdb::Coord;
using openvdb::Vec3d;

namespace {

constexpr std::int32_t kNone = -1;
using IdAccessor = openvdb::tree::ValueAccessor<openvdb::Int32Tree>;
using IdConstAccessor = openvdb::tree::ValueAccessor<const openvdb::Int32Tree>;
using CellAccessor = openvdb::tree::ValueAccessor<openvdb::BoolTree>;
using CellConstAccessor = openvdb::tree::ValueAccessor<const openvdb::BoolTree>;

/// The BCC lattice over the active cubes: node ids in two sparse trees (corners at integer
/// lattice coordinates, the centre of cube ijk at ijk + 1/2).
struct Lattice {
    double h = 0.0;  ///< cube edge; node positions are h times their lattice coordinates
    openvdb::BoolTree cells{false};
    openvdb::Int32Tree corner{kNone}, centre{kNone};
    std::vector<Vec3d> position;  ///< per node
    std::vector<std::uint8_t> isCentre;
    std::vector<Coord> coord;     ///< per node: its corner coordinate or its cube
    std::vector<Coord> cellList;  ///< active cubes, in tree order
};

/// One neighbour of a node: the node and whether the edge is long (black).
struct Edge {
    std::int32_t other;
    bool isLong;
};

/// The up to 14 lattice neighbours of node @a n (6 long, 8 short).
int neighbours(const Lattice& L, IdConstAccessor& cornerAcc, IdConstAccessor& centreAcc,
               std::int32_t n, Edge out[14]) {
    const Coord c = L.coord[std::size_t(n)];
    int m = 0;
    static const Coord kAxis[6] = {Coord(1, 0, 0),  Coord(-1, 0, 0), Coord(0, 1, 0),
                                   Coord(0, -1, 0), Coord(0, 0, 1),  Coord(0, 0, -1)};
    auto& same = L.isCentre[std::size_t(n)] ? centreAcc : cornerAcc;
    auto& other = L.isCentre[std::size_t(n)] ? cornerAcc : centreAcc;
    for (const Coord& d : kAxis) {
        const std::int32_t w = same.getValue(c + d);
        if (w != kNone) out[m++] = {w, true};
    }
    // A centre of cube c touches the corners c + {0,1}^3; a corner c the centres c - {0,1}^3.
    const int sign = L.isCentre[std::size_t(n)] ? 1 : -1;
    for (int i = 0; i < 8; ++i) {
        const Coord d(sign * (i & 1), sign * ((i >> 1) & 1), sign * ((i >> 2) & 1));
        const std::int32_t w = other.getValue(c + d);
        if (w != kNone) out[m++] = {w, false};
    }
    return m;
}

/// The zero of f on the segment a (value fa) -> b (value fb), fa and fb of opposite signs:
/// Illinois regula falsi (Dowell & Jarratt 1971).
Vec3d cutPoint(const FieldSampler& f, const Vec3d& a, double fa, const Vec3d& b, double fb,
               int iterations, double* tOut) {
    double t0 = 0.0, t1 = 1.0, f0 = fa, f1 = fb;
    double t = f0 / (f0 - f1);
    int side = 0;
    for (int it = 0; it < iterations; ++it) {
        const double ft = f(a + t * (b - a));
        if (ft == 0.0) break;
        if ((ft < 0.0) == (f0 < 0.0)) {
            t0 = t;
            f0 = ft;
            if (side == -1) f1 *= 0.5;
            side = -1;
        } else {
            t1 = t;
            f1 = ft;
            if (side == 1) f0 *= 0.5;
            side = 1;
        }
        t = t0 + f0 * (t1 - t0) / (f0 - f1);
        if (!(t > t0 && t < t1)) t = 0.5 * (t0 + t1);
    }
    *tOut = t;
    return a + t * (b - a);
}

inline std::uint64_t edgeKey(std::int32_t a, std::int32_t b) {
    if (a > b) std::swap(a, b);
    return (std::uint64_t(std::uint32_t(a)) << 32) | std::uint32_t(b);
}

/// The output vertices before compaction: the lattice nodes (warped), then the cut points.
struct StuffingVertices {
    std::vector<Vec3d> vertex;     ///< positions
    std::vector<double> value;     ///< f after warping (0 at the cut points)
    std::vector<Vec3d> reference;  ///< the same before warping
    std::unordered_map<std::uint64_t, std::int32_t> cutId;  ///< cut point of each edge key
};

/// 1. The cubes: every cube that overlaps an active voxel or tile of @a region, dilated by one
/// cube (so that the tetrahedra around every cut edge exist).
void addLatticeCubes(Lattice& L, const openvdb::BoolGrid& region) {
    CellAccessor acc(L.cells);
    for (auto it = region.cbeginValueOn(); it; ++it) {
        openvdb::CoordBBox ib;
        it.getBoundingBox(ib);
        const Vec3d lo = region.indexToWorld(ib.min().asVec3d() - Vec3d(0.5));
        const Vec3d hi = region.indexToWorld(ib.max().asVec3d() + Vec3d(0.5));
        const Vec3d a = openvdb::math::minComponent(lo, hi) / L.h;
        const Vec3d b = openvdb::math::maxComponent(lo, hi) / L.h;
        const Coord ca(int(std::floor(a[0])), int(std::floor(a[1])), int(std::floor(a[2])));
        const Coord cb(int(std::floor(b[0])), int(std::floor(b[1])), int(std::floor(b[2])));
        if (ib.volume() > 1) {
            L.cells.fill(openvdb::CoordBBox(ca, cb), true, true);
        } else {
            for (int i = ca[0]; i <= cb[0]; ++i)
                for (int j = ca[1]; j <= cb[1]; ++j)
                    for (int k = ca[2]; k <= cb[2]; ++k) acc.setValueOn(Coord(i, j, k), true);
        }
    }
    L.cells.voxelizeActiveTiles();
    openvdb::tools::dilateActiveValues(L.cells, 1, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
}

/// 2. Nodes, in the cubes' tree order (deterministic).
void addLatticeNodes(Lattice& L) {
    IdAccessor cornerAcc(L.corner), centreAcc(L.centre);
    for (auto it = L.cells.cbeginValueOn(); it; ++it) {
        const Coord c = it.getCoord();
        L.cellList.push_back(c);
        centreAcc.setValue(c, std::int32_t(L.position.size()));
        L.position.push_back(L.h * (c.asVec3d() + Vec3d(0.5)));
        L.isCentre.push_back(1);
        L.coord.push_back(c);
        for (int i = 0; i < 8; ++i) {
            const Coord d = c + Coord(i & 1, (i >> 1) & 1, (i >> 2) & 1);
            if (cornerAcc.getValue(d) != kNone) continue;
            cornerAcc.setValue(d, std::int32_t(L.position.size()));
            L.position.push_back(L.h * d.asVec3d());
            L.isCentre.push_back(0);
            L.coord.push_back(d);
        }
    }
}

/// 3. f at the nodes.
std::vector<double> sampleNodes(const Lattice& L, const FieldSamplerFactory& makeSampler) {
    const std::size_t nn = L.position.size();
    std::vector<double> f(nn);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nn, 4096),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          const FieldSampler s = makeSampler();
                          for (std::size_t i = r.begin(); i != r.end(); ++i)
                              f[i] = s(L.position[i]);
                      });
    return f;
}

/// 4. Warping: each node against the cut points of its own edges, from the original values
/// @a f (the cut point of an edge is computed from its lower-index end, so both ends see the
/// same point). Sets the warped positions and values; returns the number of warped nodes.
std::size_t warpNodes(const Lattice& L, const std::vector<double>& f,
                      const FieldSamplerFactory& makeSampler, const StuffingOptions& o,
                      std::vector<Vec3d>& warpedPos, std::vector<double>& g) {
    const std::size_t nn = L.position.size();
    warpedPos = L.position;
    g = f;  // values after warping
    std::vector<std::uint8_t> warped(nn, 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nn, 2048),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          const FieldSampler s = makeSampler();
                          IdConstAccessor ca(L.corner), ce(L.centre);
                          Edge e[14];
                          for (std::size_t v = r.begin(); v != r.end(); ++v) {
                              if (f[v] == 0.0) continue;
                              const int m = neighbours(L, ca, ce, std::int32_t(v), e);
                              double best = 1e300;
                              Vec3d target;
                              for (int k = 0; k < m; ++k) {
                                  const auto w = std::size_t(e[k].other);
                                  if (!((f[v] < 0.0 && f[w] > 0.0) || (f[v] > 0.0 && f[w] < 0.0)))
                                      continue;
                                  const std::size_t a = std::min(v, w), b = std::max(v, w);
                                  double t;
                                  const Vec3d c = cutPoint(s, L.position[a], f[a], L.position[b],
                                                           f[b], o.rootIterations, &t);
                                  const double fromV =
                                      a == v ? t : 1.0 - t;  // fraction of |e| from v
                                  const double alpha = e[k].isLong ? o.alphaLong : o.alphaShort;
                                  const double d = (c - L.position[v]).length();
                                  if (fromV < alpha && d < best) {
                                      best = d;
                                      target = c;
                                  }
                              }
                              if (best < 1e300) {
                                  warpedPos[v] = target;
                                  g[v] = 0.0;
                                  warped[v] = 1;
                              }
                          }
                      });
    std::size_t count = 0;
    for (const auto w : warped) count += w;
    return count;
}

/// 5. The surviving cut points (edges whose warped values @a g still have opposite signs),
/// made vertices in node order after the warped nodes @a warpedPos.
StuffingVertices cutVertices(const Lattice& L, const std::vector<double>& f,
                             const std::vector<double>& g, std::vector<Vec3d> warpedPos,
                             const FieldSamplerFactory& makeSampler, const StuffingOptions& o) {
    const std::size_t nn = L.position.size();
    std::vector<std::vector<std::pair<std::uint64_t, Vec3d>>> cutsOf(nn);
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, nn, 2048),
        [&](const tbb::blocked_range<std::size_t>& r) {
            const FieldSampler s = makeSampler();
            IdConstAccessor ca(L.corner), ce(L.centre);
            Edge e[14];
            for (std::size_t v = r.begin(); v != r.end(); ++v) {
                if (g[v] == 0.0) continue;
                const int m = neighbours(L, ca, ce, std::int32_t(v), e);
                for (int k = 0; k < m; ++k) {
                    const auto w = std::size_t(e[k].other);
                    if (w < v || !((g[v] < 0.0 && g[w] > 0.0) || (g[v] > 0.0 && g[w] < 0.0)))
                        continue;
                    double t;
                    const Vec3d c =
                        cutPoint(s, L.position[v], f[v], L.position[w], f[w], o.rootIterations, &t);
                    cutsOf[v].emplace_back(edgeKey(std::int32_t(v), std::int32_t(w)), c);
                }
            }
        });
    StuffingVertices out;
    out.vertex = std::move(warpedPos);  // output vertices: lattice nodes, then cut points
    out.value = g;
    out.reference = L.position;  // the same before warping
    for (std::size_t v = 0; v < nn; ++v)
        for (const auto& [key, c] : cutsOf[v]) {
            out.cutId.emplace(key, std::int32_t(out.vertex.size()));
            out.vertex.push_back(c);
            out.reference.push_back(c);
            out.value.push_back(0.0);
        }
    return out;
}

/// 6. The stencils of one chunk of cubes: the output tetrahedra of the four lattice tetrahedra
/// on each face that a cube shares with its +x, +y or +z neighbour, per cube and face direction.
/// Inside nodes are ordered deeper first (smaller original f, then index): the quadrilateral
/// faces are split through the earlier of their two inside nodes.
class StencilChunk {
  public:
    StencilChunk(const Lattice& L, const std::vector<double>& f, const StuffingVertices& v,
                 const FieldSampler& s, std::vector<std::array<std::int32_t, 4>>& tets)
        : lattice_(L),
          f_(f),
          v_(v),
          s_(s),
          ca_(L.corner),
          ce_(L.centre),
          cells_(L.cells),
          tets_(tets) {}

    /// The stencils of the cubes [@a begin, @a end) of the lattice's cube list.
    void cubes(std::size_t begin, std::size_t end) {
        for (std::size_t ci = begin; ci < end; ++ci) {
            const Coord c = lattice_.cellList[ci];
            const std::int32_t c0 = ce_.getValue(c);
            for (int axis = 0; axis < 3; ++axis) {
                Coord dn(0);
                dn[axis] = 1;
                if (!cells_.isValueOn(c + dn)) continue;
                const std::int32_t c1 = ce_.getValue(c + dn);
                // The shared face's square: corners c + dn + {0,1} in the two other axes.
                const int u = (axis + 1) % 3, w = (axis + 2) % 3;
                Coord q[4];
                for (int k = 0; k < 4; ++k) {
                    q[k] = c + dn;
                    q[k][u] += (k == 1 || k == 2) ? 1 : 0;
                    q[k][w] += (k >= 2) ? 1 : 0;
                }
                for (int k = 0; k < 4; ++k) {
                    const std::int32_t t[4] = {c0, c1, ca_.getValue(q[k]),
                                               ca_.getValue(q[(k + 1) % 4])};
                    tetrahedron(t);
                }
            }
        }
    }

    std::size_t degenerate = 0;  ///< output tetrahedra of zero volume (dropped)

  private:
    /// The stencil of the lattice tetrahedron @a t by the signs of its nodes (the paper's
    /// figure 3).
    void tetrahedron(const std::int32_t t[4]) {
        std::int32_t neg[4], pos[4], zer[4];
        int nN = 0, nP = 0, nZ = 0;
        for (int i = 0; i < 4; ++i) {
            const std::int32_t x = t[i];
            const double gx = v_.value[std::size_t(x)];
            if (gx < 0.0)
                neg[nN++] = x;
            else if (gx > 0.0)
                pos[nP++] = x;
            else
                zer[nZ++] = x;
        }
        if (nN == 0) return;
        if (nP == 0) {
            if (nZ == 4) {
                const Vec3d m =
                    0.25 * (v_.vertex[t[0]] + v_.vertex[t[1]] + v_.vertex[t[2]] + v_.vertex[t[3]]);
                if (!(s_(m) < 0.0)) return;
            }
            emit(t[0], t[1], t[2], t[3]);
            return;
        }
        if (nN == 1) {
            const std::int32_t n = neg[0];
            if (nP == 3)
                emit(n, cut(n, pos[0]), cut(n, pos[1]), cut(n, pos[2]));
            else if (nP == 2)
                emit(n, zer[0], cut(n, pos[0]), cut(n, pos[1]));
            else
                emit(n, zer[0], zer[1], cut(n, pos[0]));
        } else if (nN == 2 && nP == 1) {
            // Pyramid: apex the zero node over the quad (n1, n2, c2, c1).
            std::int32_t a = neg[0], b = neg[1];
            if (before(b, a)) std::swap(a, b);
            const std::int32_t p = pos[0], ca1 = cut(a, p), cb1 = cut(b, p), z = zer[0];
            // Diagonal a - cb1.
            emit(z, a, b, cb1);
            emit(z, a, cb1, ca1);
        } else if (nN == 2) {
            // Prism between the two inside nodes; a the earlier of them.
            std::int32_t a = neg[0], b = neg[1];
            if (before(b, a)) std::swap(a, b);
            const std::int32_t ca1 = cut(a, pos[0]), ca2 = cut(a, pos[1]), cb1 = cut(b, pos[0]),
                               cb2 = cut(b, pos[1]);
            emit(a, b, cb1, cb2);
            // The inner quad (ca1, ca2, cb2, cb1) through its smallest vertex.
            if (std::min(ca1, cb2) < std::min(ca2, cb1)) {
                emit(a, ca1, ca2, cb2);
                emit(a, ca1, cb2, cb1);
            } else {
                emit(a, ca1, ca2, cb1);
                emit(a, ca2, cb2, cb1);
            }
        } else {
            // Three inside: a prism cut off the outside corner p.
            std::int32_t n3[3] = {neg[0], neg[1], neg[2]};
            std::sort(n3, n3 + 3, [this](std::int32_t x, std::int32_t y) { return before(x, y); });
            const std::int32_t a = n3[0], b = n3[1], c2 = n3[2], p = pos[0];
            const std::int32_t cA = cut(a, p), cB = cut(b, p), cC = cut(c2, p);
            emit(a, cA, cB, cC);
            // Quad (b, c2, cC, cB) through b, the earlier of its inside nodes.
            emit(a, b, c2, cC);
            emit(a, b, cC, cB);
        }
    }

    /// Whether inside node @a a is deeper than @a b (smaller original f, then index).
    bool before(std::int32_t a, std::int32_t b) const {
        return f_[std::size_t(a)] < f_[std::size_t(b)] ||
               (f_[std::size_t(a)] == f_[std::size_t(b)] && a < b);
    }

    /// The cut point vertex of the edge a-b, or kNone.
    std::int32_t cut(std::int32_t a, std::int32_t b) const {
        const auto it = v_.cutId.find(edgeKey(a, b));
        return it == v_.cutId.end() ? kNone : it->second;
    }

    /// One output tetrahedron, unless a vertex is missing.
    void emit(std::int32_t a, std::int32_t b, std::int32_t c, std::int32_t d) {
        if (a == kNone || b == kNone || c == kNone || d == kNone) return;
        // Oriented on the unwarped lattice, where every stencil piece is a proper
        // tetrahedron; a piece that warping inverts then shows in tetQuality().
        const auto& r = v_.reference;
        const double v = tetVolume(r[a], r[b], r[c], r[d]);
        if (v == 0.0) {
            ++degenerate;
            return;
        }
        if (v > 0.0)
            tets_.push_back({a, b, c, d});
        else
            tets_.push_back({a, c, b, d});
    }

    const Lattice& lattice_;
    const std::vector<double>& f_;
    const StuffingVertices& v_;
    const FieldSampler& s_;
    IdConstAccessor ca_, ce_;
    CellConstAccessor cells_;
    std::vector<std::array<std::int32_t, 4>>& tets_;
};

/// 7. Compact: only the vertices some tetrahedron uses, in order of first use; the chunks'
/// tetrahedra concatenated in order.
void compactTets(std::vector<std::vector<std::array<std::int32_t, 4>>>& out,
                 const StuffingVertices& v, StuffingResult& res) {
    std::vector<std::int32_t> remap(v.vertex.size(), kNone);
    for (auto& chunk : out) {
        for (auto& t : chunk) {
            for (auto& x : t) {
                if (remap[std::size_t(x)] == kNone) {
                    remap[std::size_t(x)] = std::int32_t(res.mesh.points.size());
                    res.mesh.points.push_back(v.vertex[std::size_t(x)]);
                    res.value.push_back(float(v.value[std::size_t(x)]));
                }
                x = remap[std::size_t(x)];
            }
            res.mesh.tets.push_back(t);
        }
        chunk.clear();
        chunk.shrink_to_fit();
    }
}

}  // namespace

StuffingResult isosurfaceStuffing(const FieldSamplerFactory& makeSampler,
                                  const openvdb::BoolGrid& region, const StuffingOptions& o,
                                  openvdb::util::NullInterrupter* interrupter) {
    if (!(o.latticeMm > 0.0) || !std::isfinite(o.latticeMm))
        throw InvalidInput(Subject::parameter("latticeMm"), "the lattice spacing must be positive");
    if (!(o.alphaLong >= 0.0 && o.alphaLong < 0.5))
        throw InvalidInput(Subject::parameter("alphaLong"), "must be in [0, 0.5)");
    if (!(o.alphaShort >= 0.0 && o.alphaShort < 0.5))
        throw InvalidInput(Subject::parameter("alphaShort"), "must be in [0, 0.5)");
    if (o.rootIterations < 0)
        throw InvalidInput(Subject::parameter("rootIterations"), "must be >= 0");
    if (region.activeVoxelCount() == 0)
        throw InvalidInput(Subject::object("region"), "the region is empty");

    Lattice L;
    L.h = o.latticeMm;
    addLatticeCubes(L, region);
    checkInterrupt(interrupter);
    addLatticeNodes(L);
    StuffingResult res;
    res.cells = L.cellList.size();
    res.latticeNodes = L.position.size();
    const std::vector<double> f = sampleNodes(L, makeSampler);
    checkInterrupt(interrupter);
    std::vector<Vec3d> warpedPos;
    std::vector<double> g;
    res.warpedNodes = warpNodes(L, f, makeSampler, o, warpedPos, g);
    checkInterrupt(interrupter);
    const StuffingVertices vertices = cutVertices(L, f, g, std::move(warpedPos), makeSampler, o);
    res.cutPoints = vertices.cutId.size();
    checkInterrupt(interrupter);

    // 6. Stencils, per cube and face direction, in chunks concatenated in order.
    constexpr std::size_t kChunk = 2048;
    const std::size_t chunks = (L.cellList.size() + kChunk - 1) / kChunk;
    std::vector<std::vector<std::array<std::int32_t, 4>>> out(chunks);
    std::vector<std::size_t> degenerate(chunks, 0);
    tbb::parallel_for(std::size_t(0), chunks, [&](std::size_t ch) {
        const FieldSampler s = makeSampler();
        StencilChunk stencils(L, f, vertices, s, out[ch]);
        stencils.cubes(ch * kChunk, std::min(L.cellList.size(), (ch + 1) * kChunk));
        degenerate[ch] = stencils.degenerate;
    });
    for (const std::size_t d : degenerate) res.degenerate += d;
    compactTets(out, vertices, res);
    return res;
}

}  // namespace femo::sim
