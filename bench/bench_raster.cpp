// Benchmark of `femo rasterize` on an analytic pregnant-body model (body, fat layer, bladder,
// uterus, placenta, amniotic fluid, cord, fetus with organs) whose exact truth is known.
//
//   bench_raster [accuracy|speed|speed:V|all] [--out DIR]
//   bench_raster [accuracy|speed|speed:V|all] --phantom DIR [--body BODY.vdb] [--out DIR]
//     (DIR from `femo phantom --ga 30 --out DIR`, BODY.vdb from `femo body`)
//
// accuracy: at 1 and 2 mm, per UFU tissue, Dice against the exact truth at the voxel centres
//   and the volume error against the exact volume (adaptive octree integration to 1/4 mm
//   cells), for femo's path (level sets -> rasterize) and for the naive path (the MRI-like
//   1 x 1 x 4 mm source label map resampled by nearest neighbour). Staircase figure: RMS and
//   max distance of the label boundary faces' centres to the true surface; a PNG
//   (naive | femo | truth) of a sagittal slice.
// speed: time and peak RSS (getrusage ru_maxrss, one child process per voxel size, the model
//   included) to rasterize the whole model at 2, 1 and 0.5 mm.
// The analytic model is built from spheres, capsules and half-spaces (exact signed distances
// combined by min/max, whose signs are exact). With --phantom the same measurements run on
// `femo phantom` output: its truth.vdb is the model, its labels.nii.gz the naive source, and
// the phantom rebuilt from phantom.json (libfemo/phantom) the exact truth; with --body, the
// whole-model timing uses `femo body`'s body.vdb plus the phantom's UFU level sets.
#include <openvdb/openvdb.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/picture.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/phantom/phantom.h"
#include "libfemo/raster/rasterize.h"

using openvdb::Coord;
using openvdb::Vec3d;
using Sdf = std::function<double(const Vec3d&)>;

namespace {

struct AnalyticTissue {
    int id;
    int priority;
    Sdf sdf;
    openvdb::BBoxd box;  // contains the zero set
    double lsVoxel;
};

Sdf sphere(Vec3d c, double r) {
    return [=](const Vec3d& p) { return (p - c).length() - r; };
}
Sdf capsule(Vec3d a, Vec3d b, double r) {
    return [=](const Vec3d& p) {
        const Vec3d ab = b - a;
        const double t = std::clamp((p - a).dot(ab) / ab.dot(ab), 0.0, 1.0);
        return (p - (a + t * ab)).length() - r;
    };
}
Sdf halfSpace(Vec3d point, Vec3d normal) {  // inside where (p - point).n < 0
    normal.normalize();
    return [=](const Vec3d& p) { return (p - point).dot(normal); };
}
Sdf unite(std::vector<Sdf> s) {
    return [=](const Vec3d& p) {
        double d = 1e30;
        for (const auto& f : s) d = std::min(d, f(p));
        return d;
    };
}
Sdf intersect(std::vector<Sdf> s) {
    return [=](const Vec3d& p) {
        double d = -1e30;
        for (const auto& f : s) d = std::max(d, f(p));
        return d;
    };
}
openvdb::BBoxd ball(Vec3d c, double r) {
    return openvdb::BBoxd(c - Vec3d(r), c + Vec3d(r));
}

const Vec3d kShift(0.31, 0.17, 0.23);

/// The model (LPS mm, +z superior, -y anterior).
std::vector<AnalyticTissue> buildModel() {
    std::vector<AnalyticTissue> m;
    const auto& table = femo::TissueTable::builtin();
    auto add = [&](int id, Sdf f, openvdb::BBoxd box, double voxel) {
        m.push_back({id, table.priorityOf(id), std::move(f), box, voxel});
    };
    // Body: a 1.8 m capsule (r 150 mm) with a pregnant belly; fat: the outer 15 mm of it.
    const Sdf body = unite({capsule({0, 0, -800}, {0, 0, 700}, 150), sphere({0, -120, 0}, 170)});
    const openvdb::BBoxd bodyBox(Vec3d(-175, -295, -955), Vec3d(175, 155, 855));
    add(1, body, bodyBox, 1.0);
    add(
        2,
        [body](const Vec3d& p) {
            const double d = body(p);
            return std::max(d, -d - 15.0);
        },
        bodyBox, 1.0);
    // Uterofetal unit.
    const Vec3d cu(0, -110, -20);
    const Vec3d n = Vec3d(0, -0.8, 0.6).unitSafe();  // placenta side: anterior-superior
    const Vec3d ca = cu - 15.0 * n;                  // amniotic sac, shifted away from it
    add(10, sphere(cu, 125), ball(cu, 125), 0.5);
    add(11, intersect({sphere(cu, 120), halfSpace(cu + 40.0 * n, -n)}), ball(cu, 120), 0.5);
    add(12, sphere(ca, 105), ball(ca, 105), 0.5);
    add(4, sphere(Vec3d(0, -80, -185), 35), ball(Vec3d(0, -80, -185), 35), 0.5);
    // Fetus, cephalic: head down.
    const Vec3d head = ca + Vec3d(0, 0, -50), t0 = ca + Vec3d(0, 5, 10), t1 = ca + Vec3d(0, 5, 55);
    const Sdf fetus = unite({sphere(head, 45), capsule(t0, t1, 38),
                             capsule(t0 + Vec3d(25, -15, 0), t0 + Vec3d(35, -40, 30), 9),
                             capsule(t0 + Vec3d(-25, -15, 0), t0 + Vec3d(-35, -40, 30), 9),
                             capsule(t1 + Vec3d(20, -10, 20), t1 + Vec3d(30, -45, -10), 12),
                             capsule(t1 + Vec3d(-20, -10, 20), t1 + Vec3d(-30, -45, -10), 12)});
    add(20, fetus, ball(ca, 105), 0.5);
    const Vec3d cordEnd = cu + 100.0 * n;
    add(13, capsule(t0 + Vec3d(0, -35, 5), cordEnd, 7), ball(0.5 * (t0 + cordEnd), 100), 0.5);
    add(22, sphere(head, 41), ball(head, 41), 0.5);
    add(21, sphere(head, 38), ball(head, 38), 0.5);
    add(24, unite({sphere(head + Vec3d(15, -38, -10), 6), sphere(head + Vec3d(-15, -38, -10), 6)}),
        ball(head + Vec3d(0, -38, -10), 25), 0.5);
    add(25, unite({sphere(t0 + Vec3d(14, 0, 25), 14), sphere(t0 + Vec3d(-14, 0, 25), 14)}),
        ball(t0 + Vec3d(0, 0, 25), 30), 0.5);
    add(26, sphere(t0 + Vec3d(4, -12, 18), 11), ball(t0 + Vec3d(4, -12, 18), 11), 0.5);
    add(27, sphere(t1 + Vec3d(-12, -8, -10), 10), ball(t1 + Vec3d(-12, -8, -10), 10), 0.5);
    add(28, sphere(t1 + Vec3d(0, -10, 25), 7), ball(t1 + Vec3d(0, -10, 25), 7), 0.5);
    // Off the voxel lattice (integer centres and radii would put lattice points exactly on
    // the surfaces and bias centre sampling).
    for (auto& t : m) {
        t.sdf = [f = t.sdf](const Vec3d& p) { return f(p - kShift); };
        t.box = openvdb::BBoxd(t.box.min() + kShift, t.box.max() + kShift);
    }
    std::sort(m.begin(), m.end(),
              [](const auto& a, const auto& b) { return a.priority > b.priority; });
    return m;
}

int truthLabel(const std::vector<AnalyticTissue>& m, const Vec3d& p) {
    for (const auto& t : m) {
        if (p.x() < t.box.min().x() - 1 || p.y() < t.box.min().y() - 1 ||
            p.z() < t.box.min().z() - 1 || p.x() > t.box.max().x() + 1 ||
            p.y() > t.box.max().y() + 1 || p.z() > t.box.max().z() + 1)
            continue;
        if (t.sdf(p) < 0.0) return t.id;
    }
    return 0;
}

/// Narrow-band level set of an analytic shape (|sdf| is a lower bound of the distance, so
/// leaves whose centre is farther than band + half diagonal hold no band voxel).
openvdb::FloatGrid::Ptr levelSet(const AnalyticTissue& t) {
    const double h = t.lsVoxel, band = 3.0 * h;
    auto grid = openvdb::FloatGrid::create(float(band));
    grid->setTransform(openvdb::math::Transform::createLinearTransform(h));
    grid->setGridClass(openvdb::GRID_LEVEL_SET);
    const Coord lo(int(std::floor(t.box.min().x() / h)) - 8,
                   int(std::floor(t.box.min().y() / h)) - 8,
                   int(std::floor(t.box.min().z() / h)) - 8);
    const Coord hi(int(std::ceil(t.box.max().x() / h)) + 8, int(std::ceil(t.box.max().y() / h)) + 8,
                   int(std::ceil(t.box.max().z() / h)) + 8);
    std::vector<Coord> leaves;
    for (int x = lo.x() & ~7; x <= hi.x(); x += 8)
        for (int y = lo.y() & ~7; y <= hi.y(); y += 8)
            for (int z = lo.z() & ~7; z <= hi.z(); z += 8) leaves.emplace_back(x, y, z);
    tbb::enumerable_thread_specific<openvdb::FloatTree> trees{openvdb::FloatTree(float(band))};
    const double halfDiag = 0.5 * std::sqrt(3.0) * 8 * h;
    tbb::parallel_for(std::size_t(0), leaves.size(), [&](std::size_t i) {
        const Coord o = leaves[i];
        const Vec3d c = Vec3d(o.x() + 3.5, o.y() + 3.5, o.z() + 3.5) * h;
        if (std::abs(t.sdf(c)) > band + halfDiag) return;
        auto* leaf = new openvdb::FloatTree::LeafNodeType(o, float(band), false);
        bool any = false;
        for (int a = 0; a < 8; ++a)
            for (int b = 0; b < 8; ++b)
                for (int e = 0; e < 8; ++e) {
                    const Coord q = o.offsetBy(a, b, e);
                    const double d = t.sdf(Vec3d(q.x(), q.y(), q.z()) * h);
                    if (std::abs(d) < band) {
                        leaf->setValueOn(q, float(d));
                        any = true;
                    } else {
                        leaf->setValueOff(q, float(d < 0 ? -band : band));
                    }
                }
        if (any)
            trees.local().addLeaf(leaf);
        else
            delete leaf;
    });
    for (auto& tr : trees) grid->tree().merge(tr, openvdb::MERGE_ACTIVE_STATES);
    openvdb::tools::signedFloodFill(grid->tree());
    grid->setName(femo::TissueTable::builtin().nameOf(t.id));
    femo::stampTissueMetadata(*grid, t.id, t.priority);
    return grid;
}

femo::raster::Model modelOf(const std::vector<AnalyticTissue>& m) {
    femo::raster::Model model;
    for (const auto& t : m) {
        femo::raster::ModelTissue e;
        e.id = t.id;
        e.name = femo::TissueTable::builtin().nameOf(t.id);
        e.priority = t.priority;
        e.levelSet = levelSet(t);
        model.add(e);
    }
    return model;
}

/// Exact visible volume (mm^3) per label inside @a box, by adaptive octree integration: a
/// cell whose centre is farther than its half diagonal from every surface is uniform.
std::map<int, double> exactVolumes(const std::vector<AnalyticTissue>& m, const openvdb::BBoxd& box,
                                   double finest) {
    const double top = 8.0;
    std::vector<Vec3d> cells;
    for (double x = box.min().x(); x < box.max().x(); x += top)
        for (double y = box.min().y(); y < box.max().y(); y += top)
            for (double z = box.min().z(); z < box.max().z(); z += top) cells.emplace_back(x, y, z);
    tbb::enumerable_thread_specific<std::map<int, double>> acc;
    std::function<void(const Vec3d&, double, std::map<int, double>&)> visit =
        [&](const Vec3d& lo, double s, std::map<int, double>& out) {
            const Vec3d c = lo + Vec3d(0.5 * s);
            const double hd = 0.5 * std::sqrt(3.0) * s;
            bool uniform = true;
            for (const auto& t : m) {
                if (std::abs(t.sdf(c)) <= hd) {
                    uniform = false;
                    break;
                }
            }
            if (uniform || s <= finest) {
                out[truthLabel(m, c)] += s * s * s;
                return;
            }
            for (int i = 0; i < 8; ++i)
                visit(
                    lo + Vec3d((i & 1) ? 0.5 * s : 0, (i & 2) ? 0.5 * s : 0, (i & 4) ? 0.5 * s : 0),
                    0.5 * s, out);
        };
    tbb::parallel_for(std::size_t(0), cells.size(),
                      [&](std::size_t i) { visit(cells[i], top, acc.local()); });
    std::map<int, double> total;
    for (auto& a : acc)
        for (auto& [k, v] : a) total[k] += v;
    return total;
}

double rssMb() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return u.ru_maxrss / 1024.0;  // kB on Linux
}

double since(std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

/// The source label map of the naive path: the truth sampled at MRI-like voxel centres.
struct SourceMap {
    Vec3d origin, spacing;
    Coord size;
    std::vector<int> labels;
    int at(const Vec3d& w) const {
        const Vec3d i = (w - origin) / spacing;
        const Coord c(int(std::lround(i.x())), int(std::lround(i.y())), int(std::lround(i.z())));
        if (c.x() < 0 || c.y() < 0 || c.z() < 0 || c.x() >= size.x() || c.y() >= size.y() ||
            c.z() >= size.z())
            return 0;
        return labels[(std::size_t(c.z()) * size.y() + c.y()) * size.x() + c.x()];
    }
};

/// What the accuracy measurement needs from a truth: the exact label at a point, the naive
/// path's label (nearest neighbour in the source label map), each tissue's visible-region
/// signed distance (exact sign), the exact visible volumes (mm^3) inside the evaluation box.
struct TruthView {
    std::function<int(const Vec3d&)> truth, naive;
    std::function<double(int, const Vec3d&)> visible;
    std::vector<int> ids;  // tissues measured
    std::map<int, double> exact;
    openvdb::BBoxd fov;  // evaluation box (world)
    Vec3d centre;        // the figure's sagittal slice passes through it
    std::string figure;  // PNG file name
};

/// Dice, volume error and staircase figure of femo's path and the naive one at 2 and 1 mm.
nlohmann::json evaluate(const femo::raster::Model& model, const TruthView& tv,
                        const std::string& outDir) {
    nlohmann::json out;
    for (double v : {2.0, 1.0}) {
        femo::raster::RasterOptions o;
        o.voxelMm = v;
        o.fractions = true;
        o.thinStructures = true;
        const auto t0 = std::chrono::steady_clock::now();
        const auto r = femo::raster::rasterize(model, o);
        const double seconds = since(t0);
        const auto& g = r.geometry;
        // Target voxels within the FOV.
        const Vec3d iLo = g.worldToIndex(tv.fov.min()), iHi = g.worldToIndex(tv.fov.max());
        const Coord lo(int(std::ceil(iLo.x())), int(std::ceil(iLo.y())), int(std::ceil(iLo.z())));
        const Coord hi(int(std::floor(iHi.x())), int(std::floor(iHi.y())),
                       int(std::floor(iHi.z())));
        struct Tally {
            std::map<int, std::int64_t> truth, ours, naive, oursHit, naiveHit;
            std::map<int, double> oursFaceSq, naiveFaceSq, oursFaceMax, naiveFaceMax;
            std::map<int, std::int64_t> oursFaces, naiveFaces;
        };
        tbb::enumerable_thread_specific<Tally> tallies;
        tbb::parallel_for(lo.z(), hi.z() + 1, [&](int k) {
            auto acc = r.labels->getConstAccessor();
            Tally& ty = tallies.local();
            for (int j = lo.y(); j <= hi.y(); ++j)
                for (int i = lo.x(); i <= hi.x(); ++i) {
                    const Vec3d w = g.indexToWorld(Vec3d(i, j, k));
                    const int t = tv.truth(w), a = acc.getValue(Coord(i, j, k)), b = tv.naive(w);
                    ++ty.truth[t];
                    ++ty.ours[a];
                    ++ty.naive[b];
                    if (a == t) ++ty.oursHit[t];
                    if (b == t) ++ty.naiveHit[t];
                    // Boundary faces towards +x, +y, +z: distance of the face centre to the
                    // true surface of each side's tissue.
                    for (int ax = 0; ax < 3; ++ax) {
                        Vec3d d(0.0);
                        d[ax] = 1.0;
                        const Vec3d fw = g.indexToWorld(Vec3d(i, j, k) + 0.5 * d);
                        const Vec3d nw = g.indexToWorld(Vec3d(i, j, k) + d);
                        const int a2 =
                            acc.getValue(Coord(i + int(d.x()), j + int(d.y()), k + int(d.z())));
                        const int b2 = tv.naive(nw);
                        for (auto [l1, l2, sq, mx, cnt] :
                             {std::tuple{a, a2, &ty.oursFaceSq, &ty.oursFaceMax, &ty.oursFaces},
                              std::tuple{b, b2, &ty.naiveFaceSq, &ty.naiveFaceMax,
                                         &ty.naiveFaces}}) {
                            if (l1 == l2) continue;
                            for (int l : {l1, l2}) {
                                if (std::find(tv.ids.begin(), tv.ids.end(), l) == tv.ids.end())
                                    continue;
                                const double e = std::abs(tv.visible(l, fw));
                                (*sq)[l] += e * e;
                                (*mx)[l] = std::max((*mx)[l], e);
                                ++(*cnt)[l];
                            }
                        }
                    }
                }
        });
        Tally all;
        for (auto& ty : tallies) {
            using Counts = std::map<int, std::int64_t>;
            const std::pair<Counts*, Counts*> pairs[] = {
                {&all.truth, &ty.truth},          {&all.ours, &ty.ours},
                {&all.naive, &ty.naive},          {&all.oursHit, &ty.oursHit},
                {&all.naiveHit, &ty.naiveHit},    {&all.oursFaces, &ty.oursFaces},
                {&all.naiveFaces, &ty.naiveFaces}};
            for (const auto& p : pairs)
                for (auto& [k2, n2] : *p.second) (*p.first)[k2] += n2;
            for (auto& [k2, x] : ty.oursFaceSq) all.oursFaceSq[k2] += x;
            for (auto& [k2, x] : ty.naiveFaceSq) all.naiveFaceSq[k2] += x;
            for (auto& [k2, x] : ty.oursFaceMax)
                all.oursFaceMax[k2] = std::max(all.oursFaceMax[k2], x);
            for (auto& [k2, x] : ty.naiveFaceMax)
                all.naiveFaceMax[k2] = std::max(all.naiveFaceMax[k2], x);
        }
        const double vox = v * v * v;
        nlohmann::json rows = nlohmann::json::array();
        double minDiceOurs = 1.0, minDiceNaive = 1.0, maxVolOurs = 0.0, maxVolNaive = 0.0,
               maxVolFrac = 0.0;
        for (int id : tv.ids) {
            const double dOurs = 2.0 * all.oursHit[id] / double(all.truth[id] + all.ours[id]);
            const double dNaive = 2.0 * all.naiveHit[id] / double(all.truth[id] + all.naive[id]);
            // Fraction volume inside the evaluation box (the voxels the counts cover).
            double fracMl = 0.0;
            const openvdb::CoordBBox evalBox(lo, hi);
            for (const auto& f : r.fractions) {
                const auto m = f->getMetadata<openvdb::Int32Metadata>(femo::meta::kTissueId);
                if (!m || m->value() != id) continue;
                for (auto it = f->cbeginValueOn(); it; ++it) {
                    openvdb::CoordBBox b;
                    it.getBoundingBox(b);
                    b.intersect(evalBox);
                    if (!b.empty()) fracMl += double(*it) * double(b.volume()) * vox / 1000.0;
                }
            }
            const double ex = tv.exact.at(id);
            const double vOurs = all.ours[id] * vox / ex - 1.0;
            const double vNaive = all.naive[id] * vox / ex - 1.0;
            const double vFrac = fracMl * 1000.0 / ex - 1.0;
            if (all.truth[id] > 20) {
                minDiceOurs = std::min(minDiceOurs, dOurs);
                minDiceNaive = std::min(minDiceNaive, dNaive);
                maxVolOurs = std::max(maxVolOurs, std::abs(vOurs));
                maxVolNaive = std::max(maxVolNaive, std::abs(vNaive));
                maxVolFrac = std::max(maxVolFrac, std::abs(vFrac));
            }
            rows.push_back(
                {{"id", id},
                 {"tissue", femo::TissueTable::builtin().nameOf(id)},
                 {"truth_voxels", all.truth[id]},
                 {"exact_ml", ex / 1000.0},
                 {"dice_femo", dOurs},
                 {"dice_naive", dNaive},
                 {"volume_error_femo", vOurs},
                 {"volume_error_femo_fractions", vFrac},
                 {"volume_error_naive", vNaive},
                 {"staircase_rms_mm_femo",
                  std::sqrt(all.oursFaceSq[id] / std::max<std::int64_t>(1, all.oursFaces[id]))},
                 {"staircase_rms_mm_naive",
                  std::sqrt(all.naiveFaceSq[id] / std::max<std::int64_t>(1, all.naiveFaces[id]))},
                 {"staircase_max_mm_femo", all.oursFaceMax[id]},
                 {"staircase_max_mm_naive", all.naiveFaceMax[id]}});
        }
        double sqO = 0, sqN = 0;
        std::int64_t nO = 0, nN = 0;
        for (int id : tv.ids) {
            sqO += all.oursFaceSq[id];
            sqN += all.naiveFaceSq[id];
            nO += all.oursFaces[id];
            nN += all.naiveFaces[id];
        }
        nlohmann::json thin = nlohmann::json::array();
        for (const auto& t : r.thin)
            thin.push_back(
                {{"tissue", t.name}, {"voxels", t.voxels}, {"min_thickness_mm", t.minThicknessMm}});
        out[v == 1.0 ? "1mm" : "2mm"] = {
            {"tissues", rows},
            {"min_dice_femo", minDiceOurs},
            {"min_dice_naive", minDiceNaive},
            {"max_abs_volume_error_femo", maxVolOurs},
            {"max_abs_volume_error_femo_fractions", maxVolFrac},
            {"max_abs_volume_error_naive", maxVolNaive},
            {"staircase_rms_mm_femo", std::sqrt(sqO / std::max<std::int64_t>(1, nO))},
            {"staircase_rms_mm_naive", std::sqrt(sqN / std::max<std::int64_t>(1, nN))},
            {"thin_structures", thin},
            {"rasterize_seconds_with_fractions", seconds}};

        if (v == 1.0) {
            // Sagittal slice through the uterus centre: naive | femo | truth.
            const int W = hi.y() - lo.y() + 1, H = hi.z() - lo.z() + 1;
            std::vector<std::uint8_t> rgb(std::size_t(3 * W) * 3 * H);
            const Vec3d ci = g.worldToIndex(tv.centre);
            const int i = int(std::lround(ci.x()));
            auto acc = r.labels->getConstAccessor();
            const auto& table = femo::TissueTable::builtin();
            for (int row = 0; row < H; ++row)
                for (int col = 0; col < W; ++col) {
                    const int j = lo.y() + col, k = hi.z() - row;
                    const Vec3d w = g.indexToWorld(Vec3d(i, j, k));
                    const int ls[3] = {tv.naive(w), acc.getValue(Coord(i, j, k)), tv.truth(w)};
                    for (int p = 0; p < 3; ++p) {
                        const auto c = table.colorOf(ls[p]);
                        const std::size_t at = (std::size_t(row) * 3 * W + p * W + col) * 3;
                        rgb[at] = c[0];
                        rgb[at + 1] = c[1];
                        rgb[at + 2] = c[2];
                    }
                }
            femo::io::writePng(outDir + "/" + tv.figure, 3 * W, H, rgb);
            out["figure"] = outDir + "/" + tv.figure + " (sagittal, naive | femo | truth, 1 mm)";
        }
    }
    return out;
}

nlohmann::json accuracy(const std::string& outDir) {
    const auto m = buildModel();
    const auto model = modelOf(m);
    // Field of view of the UFU acquisition: the uterus and bladder with a 20 mm margin.
    const Vec3d cu = Vec3d(0, -110, -20) + kShift;
    const openvdb::BBoxd fov(cu - Vec3d(145, 145, 220), cu + Vec3d(145, 145, 145));
    SourceMap src;
    src.spacing = Vec3d(1.0, 1.0, 4.0);
    src.origin = fov.min() + Vec3d(0.37, 0.21, 1.3);
    const Vec3d ext = fov.extents();
    src.size = Coord(int(ext.x() / 1.0), int(ext.y() / 1.0), int(ext.z() / 4.0));
    src.labels.resize(std::size_t(src.size.x()) * src.size.y() * src.size.z());
    tbb::parallel_for(0, src.size.z(), [&](int k) {
        for (int j = 0; j < src.size.y(); ++j)
            for (int i = 0; i < src.size.x(); ++i)
                src.labels[(std::size_t(k) * src.size.y() + j) * src.size.x() + i] =
                    truthLabel(m, src.origin + Vec3d(i, j, k) * src.spacing);
    });
    std::map<int, const AnalyticTissue*> byId;
    for (const auto& t : m) byId[t.id] = &t;
    const std::vector<int> ufu{4, 10, 11, 12, 13, 20, 21, 22, 24, 25, 26, 27, 28};
    // UFU tissues outrank body and fat, so their visible volumes ignore those two.
    std::vector<AnalyticTissue> inner;
    for (const auto& t : m)
        if (t.id != 1 && t.id != 2) inner.push_back(t);
    auto exact = exactVolumes(inner, fov, 0.25);

    TruthView tv;
    tv.truth = [&m](const Vec3d& p) { return truthLabel(m, p); };
    tv.naive = [&src](const Vec3d& p) { return src.at(p); };
    // Visible-region signed distance of a tissue (exact sign; a lower bound of distance).
    tv.visible = [&m, &byId](int id, const Vec3d& p) {
        const AnalyticTissue* t = byId.at(id);
        double d = t->sdf(p);
        for (const auto& h : m)
            if (h.priority > t->priority) d = std::max(d, -h.sdf(p));
        return d;
    };
    tv.ids = ufu;
    tv.exact = exact;
    tv.fov = fov;
    tv.centre = cu;
    tv.figure = "raster_staircase.png";
    return evaluate(model, tv, outDir);
}

nlohmann::json speed(double v) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto m = buildModel();
    const auto model = modelOf(m);
    const double build = since(t0);
    const double rssModel = rssMb();
    femo::raster::RasterOptions o;
    o.voxelMm = v;
    auto cpu = [] {
        rusage u{};
        getrusage(RUSAGE_SELF, &u);
        return u.ru_utime.tv_sec + u.ru_stime.tv_sec +
               1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
    };
    const double c0 = cpu();
    const auto t1 = std::chrono::steady_clock::now();
    const auto r = femo::raster::rasterize(model, o);
    const double secs = since(t1);
    const double cpuSecs = cpu() - c0;
    std::uint64_t mem = r.labels->memUsage();
    return {
        {"voxel_mm", v},
        {"grid", {r.geometry.size.x(), r.geometry.size.y(), r.geometry.size.z()}},
        {"dense_voxels", double(r.geometry.size.x()) * r.geometry.size.y() * r.geometry.size.z()},
        {"rasterize_seconds", secs},
        {"rasterize_cpu_seconds", cpuSecs},
        {"model_build_seconds", build},
        {"peak_rss_mb", rssMb()},
        {"rss_after_model_mb", rssModel},
        {"labels_grid_mb", mem / 1048576.0},
        {"leaf_voxels", r.labels->tree().leafCount() * 512.0},
        {"boundary_voxels", r.boundaryVoxels},
        {"supersampled_voxels", r.supersampledVoxels},
        {"threads", "TBB default"}};
}

// ---- femo phantom truth -----------------------------------------------------------------

/// Exact visible volume (mm^3) per label of a phantom inside @a box: the adaptive octree of
/// exactVolumes() with the phantom's shapes (a cell is uniform when every tissue's distance at
/// its centre exceeds its Lipschitz bound times the half diagonal).
std::map<int, double> phantomVolumes(const femo::phantom::Phantom& ph, const openvdb::BBoxd& box,
                                     double finest) {
    const double top = 8.0;
    std::vector<Vec3d> cells;
    for (double x = box.min().x(); x < box.max().x(); x += top)
        for (double y = box.min().y(); y < box.max().y(); y += top)
            for (double z = box.min().z(); z < box.max().z(); z += top) cells.emplace_back(x, y, z);
    tbb::enumerable_thread_specific<std::map<int, double>> acc;
    std::function<void(const Vec3d&, double, std::map<int, double>&)> visit =
        [&](const Vec3d& lo, double s, std::map<int, double>& out) {
            // Clip the cell to the box (the box need not be a multiple of the top cell).
            const Vec3d hiCorner = openvdb::math::minComponent(lo + Vec3d(s), box.max());
            if (hiCorner.x() <= lo.x() || hiCorner.y() <= lo.y() || hiCorner.z() <= lo.z()) return;
            const bool clipped = hiCorner != lo + Vec3d(s);
            const Vec3d c = lo + Vec3d(0.5 * s);
            const double hd = 0.5 * std::sqrt(3.0) * s;
            bool uniform = !clipped;
            for (const auto& t : ph.tissues) {
                if (!uniform) break;
                if (femo::shape::distanceToBox(t.shape->bounds(), c) > hd) continue;
                if (std::abs(t.shape->distance(c)) <= t.shape->lipschitz() * hd) uniform = false;
            }
            if (uniform || s <= finest) {
                const Vec3d e = hiCorner - lo;
                out[ph.labelAt(0.5 * (lo + hiCorner))] += e.x() * e.y() * e.z();
                return;
            }
            for (int i = 0; i < 8; ++i)
                visit(
                    lo + Vec3d((i & 1) ? 0.5 * s : 0, (i & 2) ? 0.5 * s : 0, (i & 4) ? 0.5 * s : 0),
                    0.5 * s, out);
        };
    tbb::parallel_for(std::size_t(0), cells.size(),
                      [&](std::size_t i) { visit(cells[i], top, acc.local()); });
    std::map<int, double> total;
    for (auto& a : acc)
        for (auto& [k, v] : a) total[k] += v;
    return total;
}

/// The phantom of DIR/phantom.json rebuilt from its parameters (the exact shapes).
femo::phantom::Phantom phantomOf(const std::string& dir) {
    std::ifstream in(dir + "/phantom.json");
    const auto j = nlohmann::json::parse(in);
    const auto& p = j.at("parameters");
    femo::phantom::PhantomOptions o;
    o.gaWeeks = p.at("ga_weeks").get<double>();
    o.seed = p.at("seed").get<std::uint64_t>();
    o.variation = p.at("variation_z_sd").get<double>();
    o.twins = p.at("twins").get<bool>();
    o.modality = femo::phantom::parseModality(p.at("modality").get<std::string>());
    o.presentation = femo::phantom::parsePresentation(p.at("presentation").get<std::string>());
    o.placenta = femo::phantom::parsePlacentaSite(p.at("placenta").get<std::string>());
    o.maternalBladder =
        femo::phantom::parseBladderState(p.at("maternal_bladder").get<std::string>());
    o.fovMarginMm = p.at("fov_margin_mm").get<double>();
    o.obliqueXDeg = p.at("oblique_deg").at(0).get<double>();
    o.obliqueYDeg = p.at("oblique_deg").at(1).get<double>();
    return femo::phantom::buildPhantom(o, femo::TissueTable::builtin());
}

/// Accuracy on `femo phantom` output: the model is DIR/truth.vdb (truth level sets), the naive
/// path resamples DIR/labels.nii.gz (1 x 1 x 4 mm) by nearest neighbour, the truth is the
/// phantom's exact shapes (rebuilt from DIR/phantom.json).
nlohmann::json phantomAccuracy(const std::string& dir, const std::string& outDir) {
    const auto ph = phantomOf(dir);
    const auto& table = femo::TissueTable::builtin();
    std::vector<std::string> warnings;
    const auto model = femo::raster::modelFromGrids(femo::io::readVdb(dir + "/truth.vdb"), table,
                                                    dir + "/truth.vdb", &warnings);
    const auto labels = femo::io::readLabelImage(dir + "/labels.nii.gz");
    const auto& xf = labels->transform();
    tbb::enumerable_thread_specific<openvdb::Int32Grid::ConstAccessor> accs(
        labels->getConstAccessor());
    // Sanity check: the rebuilt phantom labels the source voxel centres as the file does.
    std::int64_t agree = 0, total = 0;
    for (auto it = labels->cbeginValueOn(); it; ++it) {
        if (!it.isVoxelValue() || (it.getCoord().x() + it.getCoord().y()) % 7 != 0) continue;
        const Vec3d w = xf.indexToWorld(it.getCoord());
        ++total;
        if (ph.labelAt(w) == *it) ++agree;
    }
    TruthView tv;
    tv.truth = [&ph](const Vec3d& p) { return ph.labelAt(p); };
    tv.naive = [&](const Vec3d& p) {
        const Vec3d i = xf.worldToIndex(p);
        return accs.local().getValue(Coord(int(std::floor(i.x() + 0.5)),
                                           int(std::floor(i.y() + 0.5)),
                                           int(std::floor(i.z() + 0.5))));
    };
    tv.visible = [&ph](int id, const Vec3d& p) {
        const femo::phantom::TissueShape* t = ph.tissue(id);
        double d = t->shape->distance(p);
        for (const auto& h : ph.tissues) {
            if (h.priority <= t->priority) continue;
            if (femo::shape::distanceToBox(h.shape->bounds(), p) > std::abs(d)) continue;
            d = std::max(d, -h.shape->distance(p));
        }
        return d;
    };
    for (const auto& t : ph.tissues) tv.ids.push_back(t.id);
    // Evaluation box: the field of view less 4 mm (the truth is clipped at the FOV).
    const auto fb = ph.fieldOfView->bounds();
    tv.fov = openvdb::BBoxd(fb.min() + Vec3d(4.0), fb.max() - Vec3d(4.0));
    tv.exact = phantomVolumes(ph, tv.fov, 0.25);
    for (int id : tv.ids) tv.exact.emplace(id, 0.0);
    const femo::phantom::TissueShape* uterus = ph.tissue(10);
    tv.centre = uterus ? uterus->shape->bounds().getCenter() : tv.fov.getCenter();
    tv.figure = "raster_staircase_phantom.png";
    auto out = evaluate(model, tv, outDir);
    out["source_label_map"] = dir + "/labels.nii.gz";
    out["model"] = dir + "/truth.vdb";
    out["rebuilt_phantom_agreement"] = double(agree) / double(std::max<std::int64_t>(1, total));
    out["evaluation_box_mm"] = {{tv.fov.min().x(), tv.fov.min().y(), tv.fov.min().z()},
                                {tv.fov.max().x(), tv.fov.max().y(), tv.fov.max().z()}};
    out["warnings"] = warnings;
    return out;
}

/// Time and peak RSS of a whole femo model: `femo body` level set(s) plus the phantom's UFU
/// truth level sets (its maternal_body, clipped to the FOV, left out). Not registered.
nlohmann::json speedFemo(double v, const std::string& bodyVdb, const std::string& truthVdb) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto& table = femo::TissueTable::builtin();
    femo::raster::Model model;
    const auto body = femo::raster::modelFromGrids(femo::io::readVdb(bodyVdb), table, bodyVdb);
    const auto ufu = femo::raster::modelFromGrids(femo::io::readVdb(truthVdb), table, truthVdb);
    for (const auto& t : body.tissues()) model.add(t);
    for (const auto& t : ufu.tissues())
        if (t.id != 1) model.add(t);
    const double load = since(t0);
    const double rssModel = rssMb();
    femo::raster::RasterOptions o;
    o.voxelMm = v;
    auto cpu = [] {
        rusage u{};
        getrusage(RUSAGE_SELF, &u);
        return u.ru_utime.tv_sec + u.ru_stime.tv_sec +
               1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
    };
    const double c0 = cpu();
    const auto t1 = std::chrono::steady_clock::now();
    const auto r = femo::raster::rasterize(model, o);
    const double secs = since(t1);
    const double cpuSecs = cpu() - c0;
    return {{"voxel_mm", v},
            {"model", bodyVdb + " + " + truthVdb + " (UFU not registered into the body)"},
            {"tissues", model.tissues().size()},
            {"grid", {r.geometry.size.x(), r.geometry.size.y(), r.geometry.size.z()}},
            {"rasterize_seconds", secs},
            {"rasterize_cpu_seconds", cpuSecs},
            {"model_load_seconds", load},
            {"peak_rss_mb", rssMb()},
            {"rss_after_model_mb", rssModel},
            {"labels_grid_mb", r.labels->memUsage() / 1048576.0},
            {"boundary_voxels", r.boundaryVoxels},
            {"supersampled_voxels", r.supersampledVoxels}};
}

/// Run @a fn in a child process (so peak RSS is per run) and return its JSON.
nlohmann::json inChild(const std::function<nlohmann::json()>& fn) {
    int fd[2];
    if (pipe(fd) != 0) return {{"error", "pipe"}};
    const pid_t pid = fork();
    if (pid == 0) {
        close(fd[0]);
        std::string s;
        try {
            s = fn().dump();
        } catch (const std::exception& e) {
            s = nlohmann::json({{"error", e.what()}}).dump();
        }
        const char* p = s.data();
        std::size_t left = s.size();
        while (left > 0) {
            const ssize_t n = write(fd[1], p, left);
            if (n <= 0) break;
            p += n;
            left -= std::size_t(n);
        }
        close(fd[1]);
        _exit(0);
    }
    close(fd[1]);
    std::string s;
    char buf[4096];
    ssize_t n;
    while ((n = read(fd[0], buf, sizeof buf)) > 0) s.append(buf, std::size_t(n));
    close(fd[0]);
    int status = 0;
    waitpid(pid, &status, 0);
    return s.empty() ? nlohmann::json({{"error", "child failed"}}) : nlohmann::json::parse(s);
}

}  // namespace

int main(int argc, char** argv) {
    openvdb::initialize();
    std::string mode = "all", outDir = ".", phantomDir, bodyVdb;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--out" && i + 1 < argc)
            outDir = argv[++i];
        else if (a == "--phantom" && i + 1 < argc)
            phantomDir = argv[++i];
        else if (a == "--body" && i + 1 < argc)
            bodyVdb = argv[++i];
        else
            mode = a;
    }
    if (!phantomDir.empty()) {
        // femo phantom output: accuracy on its truth; with --body also whole-model timing.
        nlohmann::json report;
        if (mode == "all" || mode == "accuracy")
            report["phantom_accuracy"] =
                inChild([&] { return phantomAccuracy(phantomDir, outDir); });
        if (!bodyVdb.empty() && (mode == "all" || mode.rfind("speed", 0) == 0)) {
            std::vector<double> sizes{2.0, 1.0, 0.5};
            if (mode.rfind("speed:", 0) == 0) sizes = {std::stod(mode.substr(6))};
            for (double v : sizes)
                report["speed_femo"].push_back(
                    inChild([&, v] { return speedFemo(v, bodyVdb, phantomDir + "/truth.vdb"); }));
        }
        std::printf("%s\n", report.dump(2).c_str());
        return 0;
    }
    nlohmann::json report;
    report["model"] =
        "analytic pregnant body: 1.8 m capsule body with belly, 15 mm fat layer, bladder, "
        "uterus, placenta, amniotic fluid, cord, fetus with brain, CSF, eyes, lungs, heart, "
        "stomach, bladder (spheres, capsules, half-spaces)";
    if (mode == "accuracy" || mode == "all")
        report["accuracy"] = inChild([&] { return accuracy(outDir); });
    if (mode == "speed" || mode == "all") {
        for (double v : {2.0, 1.0, 0.5})
            report["speed"].push_back(inChild([v] { return speed(v); }));
    } else if (mode.rfind("speed:", 0) == 0) {  // one voxel size, e.g. speed:1
        const double v = std::stod(mode.substr(6));
        report["speed"].push_back(inChild([v] { return speed(v); }));
    }
    std::printf("%s\n", report.dump(2).c_str());
    return 0;
}
