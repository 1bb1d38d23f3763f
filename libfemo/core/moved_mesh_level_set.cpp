#include "libfemo/core/moved_mesh_level_set.h"

#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"

namespace femo {

namespace {

using openvdb::Coord;
using openvdb::Vec3d;

std::uint64_t edgeKey(unsigned a, unsigned b) {
    if (a > b) std::swap(a, b);
    return (std::uint64_t(a) << 32) | b;
}

/// The feature of a triangle a point is nearest: a vertex, the edge opposite a vertex, or the face.
struct NearestFeature {
    enum class Kind { Vertex, Edge, Face } kind = Kind::Face;
    int index = 0;  ///< the vertex (Vertex), or the vertex opposite the edge (Edge)
    Vec3d point;    ///< the nearest point
};

/// @brief The point of triangle (a, b, c) nearest @a p and its Voronoi region (Ericson,
/// "Real-Time Collision Detection", 2005, sec. 5.1.5).
NearestFeature nearestOnTriangle(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& p) {
    using Kind = NearestFeature::Kind;
    const Vec3d ab = b - a, ac = c - a, ap = p - a;
    const double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0.0 && d2 <= 0.0) return {Kind::Vertex, 0, a};
    const Vec3d bp = p - b;
    const double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0.0 && d4 <= d3) return {Kind::Vertex, 1, b};
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) return {Kind::Edge, 2, a + (d1 / (d1 - d3)) * ab};
    const Vec3d cp = p - c;
    const double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0.0 && d5 <= d6) return {Kind::Vertex, 2, c};
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) return {Kind::Edge, 1, a + (d2 / (d2 - d6)) * ac};
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0)
        return {Kind::Edge, 0, b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b)};
    const double denom = 1.0 / (va + vb + vc);
    return {Kind::Face, 0, a + ab * (vb * denom) + ac * (vc * denom)};
}

/// @brief The angle-weighted pseudonormals (Bærentzen & Aanæs 2005) of the faces, edges and
/// vertices of the faces @a selected of @a mesh, over the whole mesh's incident faces.
class PseudoNormals {
  public:
    PseudoNormals(const TriangleMesh& mesh, const std::vector<std::uint32_t>& selected)
        : mesh_(mesh),
          face_(mesh.triangles.size(), Vec3d(0.0)),
          vertex_(mesh.points.size(), Vec3d(0.0)) {
        tbb::parallel_for(std::size_t(0), mesh.triangles.size(), [&](std::size_t f) {
            const auto& t = mesh.triangles[f];
            const Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
            Vec3d n = (b - a).cross(c - a);
            const double len = n.length();
            face_[f] = len > 0.0 ? n / len : Vec3d(0.0);
        });
        std::vector<std::uint8_t> used(mesh.points.size(), 0);
        for (const std::uint32_t f : selected)
            for (int k = 0; k < 3; ++k) used[mesh.triangles[f][k]] = 1;
        edge_.reserve(selected.size() * 2);
        for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
            const auto& t = mesh.triangles[f];
            if (!used[t[0]] && !used[t[1]] && !used[t[2]]) continue;
            for (int k = 0; k < 3; ++k) {
                const unsigned v = t[k], next = t[(k + 1) % 3], prev = t[(k + 2) % 3];
                if (used[v]) {
                    // The face's angle at v, by atan2 (accurate for small and obtuse angles).
                    const Vec3d u = Vec3d(mesh.points[next]) - Vec3d(mesh.points[v]),
                                w = Vec3d(mesh.points[prev]) - Vec3d(mesh.points[v]);
                    vertex_[v] += std::atan2(u.cross(w).length(), u.dot(w)) * face_[f];
                }
                if (used[v] && used[next]) edge_[edgeKey(v, next)] += face_[f];
            }
        }
    }

    /// The pseudonormal of feature @a n of face @a f.
    Vec3d at(std::uint32_t f, const NearestFeature& n) const {
        const auto& t = mesh_.triangles[f];
        switch (n.kind) {
            case NearestFeature::Kind::Vertex:
                return vertex_[t[n.index]];
            case NearestFeature::Kind::Edge: {
                const auto it = edge_.find(edgeKey(t[(n.index + 1) % 3], t[(n.index + 2) % 3]));
                return it == edge_.end() ? face_[f] : it->second;
            }
            case NearestFeature::Kind::Face:
                break;
        }
        return face_[f];
    }

  private:
    const TriangleMesh& mesh_;
    std::vector<Vec3d> face_;
    std::vector<Vec3d> vertex_;
    std::unordered_map<std::uint64_t, Vec3d> edge_;
};

/// The voxels of the index-space boxes of @a faces of @a meshes, as an active mask.
openvdb::BoolTree faceBoxes(const std::vector<const TriangleMesh*>& meshes,
                            const std::vector<std::uint32_t>& faces,
                            const openvdb::math::Transform& xf) {
    tbb::enumerable_thread_specific<openvdb::BoolTree> local(openvdb::BoolTree(false));
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, faces.size(), 256),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          openvdb::BoolTree& tree = local.local();
                          openvdb::tree::ValueAccessor<openvdb::BoolTree> acc(tree);
                          for (std::size_t i = r.begin(); i < r.end(); ++i)
                              for (const TriangleMesh* m : meshes) {
                                  const auto& t = m->triangles[faces[i]];
                                  openvdb::BBoxd box;
                                  for (int k = 0; k < 3; ++k)
                                      box.expand(xf.worldToIndex(Vec3d(m->points[t[k]])));
                                  const Coord lo = Coord::floor(box.min()),
                                              hi = Coord::ceil(box.max());
                                  for (int x = lo.x(); x <= hi.x(); ++x)
                                      for (int y = lo.y(); y <= hi.y(); ++y)
                                          for (int z = lo.z(); z <= hi.z(); ++z)
                                              acc.setValueOn(Coord(x, y, z), true);
                              }
                      });
    openvdb::BoolTree all(false);
    for (auto& tree : local) all.topologyUnion(tree);
    return all;
}

}  // namespace

openvdb::FloatGrid::Ptr levelSetOfMovedMesh(const openvdb::FloatGrid& levelSet,
                                            const TriangleMesh& before, const TriangleMesh& after,
                                            const MovedMeshLevelSetOptions& options,
                                            MovedMeshLevelSetReport* report) {
    requireLevelSet(levelSet, Subject::object(levelSet.getName()),
                    {.nonEmpty = false, .linear = true});
    if (before.points.size() != after.points.size() ||
        before.triangles.size() != after.triangles.size() ||
        !std::equal(before.triangles.begin(), before.triangles.end(), after.triangles.begin()))
        throw InvalidInput(Subject::object("moved mesh"),
                           "the moved mesh's faces differ from the mesh's (" +
                               std::to_string(after.triangles.size()) + " against " +
                               std::to_string(before.triangles.size()) + ")");
    MovedMeshLevelSetReport rep;
    const openvdb::math::Transform& xf = levelSet.transform();
    const double h = levelSet.voxelSize()[0];
    const float background = levelSet.background();
    const float halfWidth = float(double(background) / h);

    std::vector<std::uint32_t> moved;
    for (std::size_t f = 0; f < after.triangles.size(); ++f) {
        const auto& t = after.triangles[f];
        for (int k = 0; k < 3; ++k)
            if (after.points[t[k]] != before.points[t[k]]) {
                moved.push_back(std::uint32_t(f));
                break;
            }
    }
    rep.movedFaces = moved.size();
    openvdb::FloatGrid::Ptr out;
    if (moved.empty()) {
        out = levelSet.deepCopy();
    } else if (double(moved.size()) > options.wholeMeshFraction * double(after.triangles.size())) {
        out = levelSetFromMesh(after, xf, halfWidth);
        out->setName(levelSet.getName());
        out->insertMeta(levelSet);
        rep.wholeMesh = true;
        rep.recomputedFaces = after.triangles.size();
    }
    if (out) {
        if (report) *report = rep;
        return out;
    }

    // R: the voxels within the band, and a voxel, of a moved face at its old or new place. No
    // other value can change: a voxel's nearest face in the band is within the band of it.
    openvdb::BoolTree region = faceBoxes({&before, &after}, moved, xf);
    const int reach = int(std::ceil(halfWidth)) + 1;
    openvdb::tools::dilateActiveValues(region, reach, openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
    // The faces that can be nearest to a voxel of R: every point of a face is within its
    // longest edge of a vertex, so a vertex within the band plus that edge of R.
    const double longestEdge = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, after.triangles.size(), 4096), 0.0,
        [&](const tbb::blocked_range<std::size_t>& r, double m) {
            for (std::size_t f = r.begin(); f < r.end(); ++f) {
                const auto& t = after.triangles[f];
                for (int k = 0; k < 3; ++k)
                    m = std::max(
                        m, double((after.points[t[k]] - after.points[t[(k + 1) % 3]]).length()));
            }
            return m;
        },
        [](double a, double b) { return std::max(a, b); });
    openvdb::BoolTree reachable(region);
    openvdb::tools::dilateActiveValues(reachable, int(std::ceil(halfWidth + longestEdge / h)) + 1,
                                       openvdb::tools::NN_FACE_EDGE_VERTEX,
                                       openvdb::tools::IGNORE_TILES);
    std::vector<std::uint8_t> near(after.triangles.size(), 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, after.triangles.size(), 4096),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          openvdb::tree::ValueAccessor<const openvdb::BoolTree> acc(reachable);
                          for (std::size_t f = r.begin(); f < r.end(); ++f)
                              for (int k = 0; k < 3; ++k)
                                  if (acc.isValueOn(Coord::round(xf.worldToIndex(
                                          Vec3d(after.points[after.triangles[f][k]]))))) {
                                      near[f] = 1;
                                      break;
                                  }
                      });
    std::vector<std::uint32_t> selected;
    for (std::size_t f = 0; f < near.size(); ++f)
        if (near[f]) selected.push_back(std::uint32_t(f));
    rep.recomputedFaces = selected.size();

    // Their unsigned distances in the band, with the nearest face of each voxel.
    std::vector<openvdb::Vec3s> indexPoints(after.points.size());
    tbb::parallel_for(std::size_t(0), after.points.size(), [&](std::size_t i) {
        indexPoints[i] = openvdb::Vec3s(xf.worldToIndex(Vec3d(after.points[i])));
    });
    std::vector<openvdb::Vec3I> faces(selected.size());
    for (std::size_t i = 0; i < selected.size(); ++i) faces[i] = after.triangles[selected[i]];
    const openvdb::tools::QuadAndTriangleDataAdapter<openvdb::Vec3s, openvdb::Vec3I> adapter(
        indexPoints, faces);
    openvdb::Int32Grid nearestFace;
    const openvdb::FloatGrid::Ptr distance = openvdb::tools::meshToVolume<openvdb::FloatGrid>(
        adapter, xf, halfWidth, halfWidth, openvdb::tools::UNSIGNED_DISTANCE_FIELD, &nearestFace);
    const PseudoNormals normals(after, selected);
    // Faces around each vertex (compressed rows), for the local search of the nearest face.
    std::vector<std::uint32_t> ringStart(after.points.size() + 1, 0), ring;
    for (const auto& t : after.triangles)
        for (int k = 0; k < 3; ++k) ++ringStart[t[k] + 1];
    for (std::size_t v = 0; v < after.points.size(); ++v) ringStart[v + 1] += ringStart[v];
    ring.resize(ringStart.back());
    {
        std::vector<std::uint32_t> fill(ringStart.begin(), ringStart.end() - 1);
        for (std::size_t f = 0; f < after.triangles.size(); ++f)
            for (int k = 0; k < 3; ++k) ring[fill[after.triangles[f][k]]++] = std::uint32_t(f);
    }
    const auto nearestOnFace = [&](std::uint32_t f, const Vec3d& p) {
        const auto& t = after.triangles[f];
        return nearestOnTriangle(Vec3d(after.points[t[0]]), Vec3d(after.points[t[1]]),
                                 Vec3d(after.points[t[2]]), p);
    };

    // R's new values: signed within the band, otherwise inactive (signs by the flood fill).
    struct Write {
        Coord ijk;
        float value;
        bool active;
    };
    std::vector<const openvdb::BoolTree::LeafNodeType*> leaves;
    region.getNodes(leaves);
    std::vector<std::vector<Write>> writes(leaves.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 8),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          const auto dacc = distance->getConstAccessor();
                          const auto facc = nearestFace.getConstAccessor();
                          for (std::size_t l = r.begin(); l < r.end(); ++l)
                              for (auto v = leaves[l]->cbeginValueOn(); v; ++v) {
                                  const Coord ijk = v.getCoord();
                                  float d = 0.0f;
                                  if (!dacc.probeValue(ijk, d) || !(d < background)) {
                                      writes[l].push_back({ijk, background, false});
                                      continue;
                                  }
                                  // OpenVDB's unsigned band takes the nearest face among
                                  // its neighbours' (near the band's rim, not always the
                                  // nearest): descend over the faces around it to the
                                  // nearest, which the pseudonormal test needs.
                                  std::uint32_t f = selected[std::size_t(facc.getValue(ijk))];
                                  const Vec3d p = xf.indexToWorld(ijk);
                                  NearestFeature n = nearestOnFace(f, p);
                                  double best = (p - n.point).lengthSqr();
                                  for (bool improved = true; improved;) {
                                      improved = false;
                                      const auto& t = after.triangles[f];
                                      for (int k = 0; k < 3; ++k)
                                          for (std::uint32_t i = ringStart[t[k]];
                                               i < ringStart[t[k] + 1]; ++i) {
                                              const std::uint32_t g = ring[i];
                                              if (g == f) continue;
                                              const NearestFeature m = nearestOnFace(g, p);
                                              const double dist = (p - m.point).lengthSqr();
                                              if (dist < best) {
                                                  best = dist;
                                                  f = g;
                                                  n = m;
                                                  improved = true;
                                              }
                                          }
                                  }
                                  d = float(std::sqrt(best));
                                  if (!(d < background)) {
                                      writes[l].push_back({ijk, background, false});
                                      continue;
                                  }
                                  const bool inside = (p - n.point).dot(normals.at(f, n)) < 0.0;
                                  writes[l].push_back({ijk, inside ? -d : d, true});
                              }
                      });
    out = levelSet.deepCopy();
    {
        auto acc = out->getAccessor();
        for (const auto& list : writes) {
            rep.recomputedVoxels += list.size();
            for (const Write& w : list) {
                if (w.active)
                    acc.setValueOn(w.ijk, w.value);
                else
                    acc.setValueOff(w.ijk, w.value);
            }
        }
    }
    // Nodes left without active values take tiles; the flood fill then gives every inactive
    // value the sign of the band around it, as after a full conversion.
    openvdb::tools::pruneInactive(out->tree());
    openvdb::tools::signedFloodFill(out->tree());
    openvdb::tools::pruneLevelSet(out->tree());
    if (report) *report = rep;
    return out;
}

}  // namespace femo
