#include "libfemo/surface/sampling.h"

#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <array>
#include <cmath>

#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"

namespace femo::surface {

void PointSamples::keep(const std::vector<char>& flags) {
    std::size_t j = 0;
    for (std::size_t i = 0; i < points.size(); ++i) {
        if (!flags[i]) continue;
        points[j] = points[i];
        normals[j] = normals[i];
        reference[j] = reference[i];
        weights[j] = weights[i];
        areas[j] = areas[i];
        ++j;
    }
    points.resize(j);
    normals.resize(j);
    reference.resize(j);
    weights.resize(j);
    areas.resize(j);
}

namespace {
/// World vectors of the three unit index steps of a (linear) transform.
std::array<openvdb::Vec3d, 3> indexAxes(const openvdb::math::Transform& xf) {
    const openvdb::Vec3d o = xf.indexToWorld(openvdb::Vec3d(0.0));
    std::array<openvdb::Vec3d, 3> axis;
    for (int a = 0; a < 3; ++a) {
        openvdb::Vec3d e(0.0);
        e[a] = 1.0;
        axis[a] = xf.indexToWorld(e) - o;
    }
    return axis;
}
}  // namespace

openvdb::Vec2d spacingRange(const openvdb::math::Transform& transform) {
    double lo = 1e300, hi = 0.0;
    for (const openvdb::Vec3d& e : indexAxes(transform)) {
        lo = std::min(lo, e.length());
        hi = std::max(hi, e.length());
    }
    return {lo, hi};
}

PointSamples sampleBoundary(const openvdb::BoolGrid& maskIn, const SamplingOptions& options) {
    // Work on voxels only (a mask may hold active tiles).
    openvdb::BoolTree tree(maskIn.tree());
    tree.voxelizeActiveTiles();
    const auto& xf = maskIn.transform();

    // Face normals, areas and weights for the 6 faces.
    const std::array<openvdb::Vec3d, 3> axis = indexAxes(xf);
    openvdb::Vec3d faceNormal[6];
    double faceWeight[6], faceArea[6];
    const openvdb::Coord step[6] = {openvdb::Coord(-1, 0, 0), openvdb::Coord(1, 0, 0),
                                    openvdb::Coord(0, -1, 0), openvdb::Coord(0, 1, 0),
                                    openvdb::Coord(0, 0, -1), openvdb::Coord(0, 0, 1)};
    for (int f = 0; f < 6; ++f) {
        const int a = f / 2, b = (a + 1) % 3, c = (a + 2) % 3;
        openvdb::Vec3d n = axis[b].cross(axis[c]);
        const double area = n.length();
        n.normalize();
        const openvdb::Vec3d out = (f % 2 ? 1.0 : -1.0) * axis[a];
        if (n.dot(out) < 0.0) n = -n;
        faceNormal[f] = n;
        faceArea[f] = area;
        const double spacing = std::abs(out.dot(n));  // distance between the voxel centres' planes
        faceWeight[f] = options.confidenceWeights ? area / (spacing * spacing) : area;
    }
    // Normalise so the largest weight is 1 (weights are relative).
    const double wmax = *std::max_element(faceWeight, faceWeight + 6);
    for (double& w : faceWeight) w /= wmax;

    openvdb::tree::LeafManager<const openvdb::BoolTree> leaves(tree);
    std::vector<PointSamples> perLeaf(leaves.leafCount());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.leafCount()),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                          openvdb::tree::ValueAccessor<const openvdb::BoolTree> acc(tree);
                          for (std::size_t l = r.begin(); l != r.end(); ++l) {
                              PointSamples& s = perLeaf[l];
                              for (auto it = leaves.leaf(l).cbeginValueOn(); it; ++it) {
                                  const openvdb::Coord ijk = it.getCoord();
                                  for (int f = 0; f < 6; ++f) {
                                      if (acc.isValueOn(ijk + step[f])) continue;
                                      const openvdb::Vec3d c =
                                          openvdb::Vec3d(ijk.asVec3d()) + 0.5 * step[f].asVec3d();
                                      s.points.push_back(xf.indexToWorld(c));
                                      s.normals.push_back(faceNormal[f]);
                                      s.reference.push_back(faceNormal[f]);
                                      s.weights.push_back(static_cast<float>(faceWeight[f]));
                                      s.areas.push_back(static_cast<float>(faceArea[f]));
                                  }
                              }
                          }
                      });
    PointSamples all;
    std::size_t n = 0;
    for (const auto& s : perLeaf) n += s.size();
    all.points.reserve(n);
    all.normals.reserve(n);
    all.reference.reserve(n);
    all.weights.reserve(n);
    all.areas.reserve(n);
    for (const auto& s : perLeaf) {
        all.points.insert(all.points.end(), s.points.begin(), s.points.end());
        all.normals.insert(all.normals.end(), s.normals.begin(), s.normals.end());
        all.reference.insert(all.reference.end(), s.reference.begin(), s.reference.end());
        all.weights.insert(all.weights.end(), s.weights.begin(), s.weights.end());
        all.areas.insert(all.areas.end(), s.areas.begin(), s.areas.end());
    }
    return all;
}

PointSamples mergeSmallFaces(const PointSamples& faces, const openvdb::math::Transform& xf) {
    const std::array<openvdb::Vec3d, 3> axis = indexAxes(xf);
    // Block size of the faces normal to each index axis, per in-face axis: the power of two
    // nearest (on a log scale) to sqrt(largest face area / this face's area), at most 8.
    double area[3];
    for (int a = 0; a < 3; ++a) area[a] = axis[(a + 1) % 3].cross(axis[(a + 2) % 3]).length();
    const double amax = std::max({area[0], area[1], area[2]});
    int block[3];
    bool any = false;
    for (int a = 0; a < 3; ++a) {
        const double ratio = std::sqrt(amax / area[a]);
        int n = 1;
        while (n < 8 && 2.0 * n < ratio * std::sqrt(2.0)) n *= 2;
        block[a] = n;
        any = any || n > 1;
    }
    if (!any || faces.empty()) return faces;

    // Key of a face: (axis and side, plane, block along b, block along c), then its index.
    struct Key {
        std::array<int, 4> k;
        std::uint32_t index;
        bool operator<(const Key& o) const { return k != o.k ? k < o.k : index < o.index; }
    };
    std::vector<Key> keys(faces.size());
    tbb::parallel_for(std::size_t(0), faces.size(), [&](std::size_t i) {
        const openvdb::Vec3d idx = xf.worldToIndex(faces.points[i]);
        // A face centre is half-integer along its normal's axis, integer along the others.
        int a = 0;
        double best = -1.0;
        for (int d = 0; d < 3; ++d) {
            const double frac = std::abs(idx[d] - std::round(idx[d]));
            if (frac > best) best = frac, a = d;
        }
        const int b = (a + 1) % 3, c = (a + 2) % 3, n = block[a];
        const int side = faces.reference[i].dot(axis[a]) > 0.0 ? 1 : 0;
        auto floorDiv = [](int v, int m) { return v >= 0 ? v / m : -((-v + m - 1) / m); };
        keys[i] = {{2 * a + side, int(std::lround(2.0 * idx[a])),
                    floorDiv(int(std::lround(idx[b])), n), floorDiv(int(std::lround(idx[c])), n)},
                   std::uint32_t(i)};
    });
    tbb::parallel_sort(keys.begin(), keys.end());

    PointSamples out;
    for (std::size_t g = 0; g < keys.size();) {
        std::size_t e = g + 1;
        while (e < keys.size() && keys[e].k == keys[g].k) ++e;
        openvdb::Vec3d p(0.0);
        double w = 0.0, ar = 0.0;
        for (std::size_t j = g; j < e; ++j) {
            const std::uint32_t i = keys[j].index;
            p += faces.points[i] * double(faces.areas[i]);
            w += faces.weights[i];
            ar += faces.areas[i];
        }
        const std::uint32_t first = keys[g].index;
        out.points.push_back(p / ar);
        out.normals.push_back(faces.normals[first]);
        out.reference.push_back(faces.reference[first]);
        out.weights.push_back(float(w));
        out.areas.push_back(float(ar));
        g = e;
    }
    return out;
}

openvdb::BoolGrid::Ptr labelSetMask(const openvdb::Int32Grid& labelMap,
                                    const std::set<int>& labels) {
    return femo::labelMask(labelMap, labels);
}

bool touchesImageBorder(const openvdb::BoolGrid& mask, const openvdb::Int32Grid& labelMap) {
    openvdb::CoordBBox image;
    if (auto m = labelMap.getMetadata<openvdb::Vec3IMetadata>(meta::kImageSize)) {
        const auto s = m->value();
        image = openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(s[0] - 1, s[1] - 1, s[2] - 1));
    } else {
        image = labelMap.evalActiveVoxelBoundingBox();
    }
    const openvdb::CoordBBox box = mask.evalActiveVoxelBoundingBox();
    if (box.empty()) return false;
    // Quick reject: the mask's box lies strictly inside the image's.
    bool possible = false;
    for (int a = 0; a < 3; ++a) {
        if (box.min()[a] <= image.min()[a] || box.max()[a] >= image.max()[a]) possible = true;
    }
    if (!possible) return false;
    for (auto it = mask.cbeginValueOn(); it; ++it) {
        openvdb::CoordBBox b;
        it.getBoundingBox(b);
        for (int a = 0; a < 3; ++a) {
            if (b.min()[a] <= image.min()[a] || b.max()[a] >= image.max()[a]) return true;
        }
    }
    return false;
}

}  // namespace femo::surface
