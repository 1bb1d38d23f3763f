// Segmentation-realism degradations of a phantom's label map: boundary noise, outlier islands,
// holes and a missing slab, all deterministic in the phantom's seed.
#include <openvdb/tools/Prune.h>

#include <set>
#include <utility>
#include <vector>

#include "libfemo/core/random.h"
#include "libfemo/phantom/phantom.h"

namespace femo::phantom {

namespace {

using nlohmann::json;
using openvdb::Coord;
using Accessor = openvdb::Int32Grid::Accessor;

/// Holes are made only in tissues of at least this priority: the placenta (50) and the
/// structures inside the uterine cavity.
constexpr int kMinHolePriority = 45;

/// The index box of an image.
struct ImageBox {
    Coord size;
    bool contains(const Coord& c) const {
        return c.x() >= 0 && c.y() >= 0 && c.z() >= 0 && c.x() < size[0] && c.y() < size[1] &&
               c.z() < size[2];
    }
};

/// Set voxel @a c to label @a v (0: background, inactive).
void setLabel(Accessor& acc, const Coord& c, int v) {
    if (v == 0) {
        acc.setValueOff(c, 0);
    } else {
        acc.setValueOn(c, v);
    }
}

/// @brief Each labelled voxel with a differently labelled face neighbour (in the image) takes,
/// with probability @a p, one of those neighbours' labels; both choices hash the voxel
/// (streams 1 and 2 of @a seed), so the result does not depend on the visiting order.
/// @return the number of voxels changed
std::size_t addBoundaryNoise(openvdb::Int32Grid& labels, const ImageBox& image, std::uint64_t seed,
                             double p) {
    const auto copy = labels.deepCopy();
    std::vector<std::pair<Coord, int>> changes;
    auto src = copy->getConstAccessor();
    static const Coord nbr[6] = {Coord(1, 0, 0),  Coord(-1, 0, 0), Coord(0, 1, 0),
                                 Coord(0, -1, 0), Coord(0, 0, 1),  Coord(0, 0, -1)};
    for (auto it = copy->cbeginValueOn(); it; ++it) {
        const Coord c = it.getCoord();
        const int v = *it;
        int diff[6], nd = 0;
        for (const Coord& d : nbr) {
            const Coord q = c + d;
            if (!image.contains(q)) continue;
            const int w = src.getValue(q);
            if (w != v) diff[nd++] = w;
        }
        if (nd == 0) continue;
        if (hashUniform(seed, c, 1) >= p) continue;
        changes.emplace_back(c, diff[hashCoord(seed, c, 2) % nd]);
    }
    auto acc = labels.getAccessor();
    for (const auto& [c, v] : changes) setLabel(acc, c, v);
    return changes.size();
}

/// The seeded draws of the islands and holes, in the order they are asked for.
class BlobDraws {
  public:
    BlobDraws(std::uint64_t seed, const ImageBox& image)
        : rng_(seed ^ 0xA5A5A5A5ULL), image_(image) {}
    /// A voxel of the image, uniformly (its k, j, i indices drawn in that order).
    Coord voxel() {
        const int k = rng_.below(image_.size[2]);
        const int j = rng_.below(image_.size[1]);
        const int i = rng_.below(image_.size[0]);
        return Coord(i, j, k);
    }
    /// An integer in [0, n).
    int below(int n) { return rng_.below(n); }
    /// A blob radius: 1 or 2 voxels.
    int radius() { return 1 + rng_.below(2); }

  private:
    Rng rng_;
    ImageBox image_;
};

/// Set the voxels of the image within @a rad voxels of @a c to @a v; @return their number.
int paintBall(Accessor& acc, const ImageBox& image, const Coord& c, int rad, int v) {
    int n = 0;
    for (int i = -rad; i <= rad; ++i) {
        for (int j = -rad; j <= rad; ++j) {
            for (int k = -rad; k <= rad; ++k) {
                if (i * i + j * j + k * k > rad * rad) continue;
                const Coord q = c + Coord(i, j, k);
                if (!image.contains(q)) continue;
                setLabel(acc, q, v);
                ++n;
            }
        }
    }
    return n;
}

/// @brief @a count islands: balls of a label present in the map, other than the one at their
/// centre, centred on labelled voxels (inside the imaged body, not in the air); at most
/// 100 count + 1000 tries. @return one entry per island
json addIslands(openvdb::Int32Grid& labels, const ImageBox& image, BlobDraws& draws, int count,
                const std::vector<int>& present) {
    auto acc = labels.getAccessor();
    json list = json::array();
    for (int i = 0, tries = 0; i < count && tries < 100 * count + 1000; ++tries) {
        const Coord c = draws.voxel();
        const int here = acc.getValue(c);
        if (here == 0) continue;
        int v = present[draws.below(static_cast<int>(present.size()))];
        if (v == here) continue;
        const int rad = draws.radius();
        paintBall(acc, image, c, rad, v);
        list.push_back({{"ijk", {c.x(), c.y(), c.z()}}, {"label", v}, {"radius_voxels", rad}});
        ++i;
    }
    return list;
}

/// @brief @a count holes: balls centred in a tissue of the uterofetal unit (priority >=
/// kMinHolePriority) filled with the label their centre has without that tissue; at most
/// 1000 count + 1000 tries. @return one entry per hole
json addHoles(openvdb::Int32Grid& labels, const Phantom& ph, const ImageBox& image,
              BlobDraws& draws, int count) {
    const ImageGeometry& g = ph.geometry;
    auto acc = labels.getAccessor();
    json list = json::array();
    for (int i = 0, tries = 0; i < count && tries < 1000 * count + 1000; ++tries) {
        const Coord c = draws.voxel();
        const int here = acc.getValue(c);
        const TissueShape* t = ph.tissue(here);
        if (!t || t->priority < kMinHolePriority) continue;
        const Vec3d p = g.indexToWorld(Vec3d(c.x(), c.y(), c.z()));
        const int v = ph.labelAtExcluding(p, here);
        const int rad = draws.radius();
        paintBall(acc, image, c, rad, v);
        list.push_back({{"ijk", {c.x(), c.y(), c.z()}},
                        {"label", here},
                        {"filled_with", v},
                        {"radius_voxels", rad}});
        ++i;
    }
    return list;
}

/// @brief Empty @a slices slices (index axis 2) centred on the centre of the amniotic fluid's
/// bounds (the world origin when the phantom has none). @return the report entry
json removeSlab(openvdb::Int32Grid& labels, const Phantom& ph, int slices) {
    const ImageGeometry& g = ph.geometry;
    const TissueShape* u = ph.tissue(tissue::kAmnioticFluid);
    Vec3d c(0.0);
    if (u) {
        const BBoxd b = u->shape->bounds();
        c = (b.min() + b.max()) * 0.5;
    }
    const int k0 = static_cast<int>(std::lround(g.worldToIndex(c)[2])) - slices / 2;
    std::vector<Coord> off;
    for (auto it = labels.cbeginValueOn(); it; ++it) {
        const int k = it.getCoord().z();
        if (k >= k0 && k < k0 + slices) off.push_back(it.getCoord());
    }
    auto acc = labels.getAccessor();
    for (const auto& q : off) acc.setValueOff(q, 0);
    return {{"first_slice", k0}, {"slices", slices}, {"voxels_removed", off.size()}};
}

}  // namespace

json applyRealism(openvdb::Int32Grid& labels, const Phantom& ph) {
    const RealismOptions& r = ph.options.realism;
    json out = json::object();
    if (!r.any()) return out;
    const ImageBox image{ph.geometry.size};
    const std::uint64_t seed = ph.options.seed;
    // labels present, in a stable order
    std::set<int> present;
    for (auto it = labels.cbeginValueOn(); it; ++it) present.insert(*it);
    const std::vector<int> presentV(present.begin(), present.end());

    if (r.boundaryNoise > 0.0)
        out["boundary_noise_voxels"] = addBoundaryNoise(labels, image, seed, r.boundaryNoise);
    BlobDraws draws(seed, image);
    if (r.islands > 0 && !presentV.empty())
        out["islands"] = addIslands(labels, image, draws, r.islands, presentV);
    if (r.holes > 0) out["holes"] = addHoles(labels, ph, image, draws, r.holes);
    if (r.missingSlab > 0) out["missing_slab"] = removeSlab(labels, ph, r.missingSlab);
    openvdb::tools::pruneInactive(labels.tree());
    return out;
}

}  // namespace femo::phantom
