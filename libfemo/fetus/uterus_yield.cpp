#include "libfemo/fetus/uterus_yield.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/Morphology.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <optional>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/point_index.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/text.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/sim/contact.h"

namespace femo::fetus {

namespace {

using Clock = std::chrono::steady_clock;
using openvdb::Vec3d;
using Sampler =
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler>;
using Range = openvdb::tree::IteratorRange<openvdb::FloatGrid::ValueOnCIter>;

/// A level set's trilinear value and central-difference gradient in world space (one per
/// thread: the accessor caches).
struct Field {
    openvdb::FloatGrid::ConstAccessor acc;
    Sampler sampler;
    double h;
    explicit Field(const openvdb::FloatGrid& g)
        : acc(g.getConstAccessor()), sampler(acc, g.transform()), h(0.5 * g.voxelSize()[0]) {}
    double value(const Vec3d& p) const { return double(sampler.wsSample(p)); }
    Vec3d gradient(const Vec3d& p) const {
        Vec3d g;
        for (int k = 0; k < 3; ++k) {
            Vec3d a = p, b = p;
            a[k] += h;
            b[k] -= h;
            g[k] = (value(a) - value(b)) / (2.0 * h);
        }
        return g;
    }
};

/// The largest value of @a field over the zero crossing of @a surface (its active voxels
/// within half a voxel of it): how far the surface reaches outside @a field's inside.
double reachOutside(const openvdb::FloatGrid& surface, const openvdb::FloatGrid& field) {
    const double band = 0.5 * surface.voxelSize()[0];
    return tbb::parallel_reduce(
        Range(surface.cbeginValueOn()), -std::numeric_limits<double>::infinity(),
        [&](Range& r, double m) {
            const Field f(field);
            for (; r; ++r)
                if (std::abs(*r.iterator()) <= band)
                    m = std::max(m, f.value(surface.indexToWorld(r.iterator().getCoord())));
            return m;
        },
        [](double a, double b) { return std::max(a, b); });
}

/// The level set of a function on the voxels of @a xf (the UFU's): its values over a band
/// about the surface (the voxels within @a dilation of @a seeds, points near the surface),
/// clamped to three voxels, and its sign beyond the band (where a flood fill of a band this thin
/// could leak). @a make gives each thread its function (samplers cache). The function must be a
/// distance to first order near the surface (the UFU's level sets are distances), and no mesh is
/// made on the way.
template <typename MakeFunction>
openvdb::FloatGrid::Ptr levelSetOn(const std::vector<Vec3d>& seeds,
                                   const openvdb::math::Transform& xf, int dilation,
                                   const MakeFunction& make) {
    const float bg = float(3.0 * xf.voxelSize()[0]);
    openvdb::FloatGrid::Ptr out = openvdb::FloatGrid::create(bg);
    out->setTransform(xf.copy());
    {
        openvdb::FloatGrid::Accessor acc = out->getAccessor();
        for (const Vec3d& p : seeds) acc.setValueOn(openvdb::Coord::round(xf.worldToIndex(p)), 0.f);
    }
    openvdb::tools::dilateActiveValues(out->tree(), dilation, openvdb::tools::NN_FACE_EDGE_VERTEX);
    out->tree().voxelizeActiveTiles();  // the dilation collapses full leaves into tiles
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(out->tree());
    leaves.foreach ([&](openvdb::FloatTree::LeafNodeType& leaf, std::size_t) {
        auto f = make();
        for (auto it = leaf.beginValueAll(); it; ++it) {
            const double v = f(xf.indexToWorld(it.getCoord()));
            if (it.isValueOn())
                it.setValue(std::clamp(float(v), -bg, bg));
            else
                leaf.setValueOnly(it.pos(), v < 0.0 ? -bg : bg);
        }
    });
    {
        auto f = make();
        for (auto it = out->tree().beginValueOff(); it; ++it) {
            if (it.isVoxelValue()) continue;  // the leaves' voxels are done
            openvdb::CoordBBox box;
            it.getBoundingBox(box);
            it.setValue(f(xf.indexToWorld(box.getCenter())) < 0.0 ? -bg : bg);
        }
    }
    openvdb::tools::pruneLevelSet(out->tree());
    out->setGridClass(openvdb::GRID_LEVEL_SET);
    return out;
}

/// The working level set @a g on the voxels of @a xf (levelSetOn, trilinear).
openvdb::FloatGrid::Ptr onVoxelsOf(const openvdb::FloatGrid& g,
                                   const openvdb::math::Transform& xf) {
    std::vector<Vec3d> seeds;
    const double band = g.voxelSize()[0];
    for (auto it = g.cbeginValueOn(); it; ++it)
        if (it.isVoxelValue() && std::abs(*it) <= band)
            seeds.push_back(g.indexToWorld(it.getCoord()));
    const int dilation = int(std::ceil(2.0 * g.voxelSize()[0] / xf.voxelSize()[0]));
    return levelSetOn(seeds, xf, dilation, [&g] {
        return [f = std::make_shared<Field>(g)](const Vec3d& p) { return f->value(p); };
    });
}

double percentile(std::vector<double> v, double q) {
    if (v.empty()) return 0.0;
    const std::size_t k = std::min(v.size() - 1, std::size_t(q * double(v.size() - 1) + 0.5));
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(k), v.end());
    return v[k];
}

/// Distance along @a dir from @a x to where @a field turns non-negative (linearly between the
/// steps), or 0 if it does not within @a limit.
double rayExit(const Field& field, const Vec3d& x, const Vec3d& dir, double step, double limit) {
    double prev = field.value(x);
    for (double d = step; d <= limit; d += step) {
        const double v = field.value(x + d * dir);
        if (v >= 0.0) return d - step * v / std::max(v - prev, 1e-12);
        prev = v;
    }
    return 0.0;
}

/// Whether the segment from @a x along @a dir, @a length long, enters @a field's inside (in
/// steps of @a step).
bool segmentEnters(const Field& field, const Vec3d& x, const Vec3d& dir, double length,
                   double step) {
    for (double d = step; d < length; d += step)
        if (field.value(x + d * dir) < 0.0) return true;
    return false;
}

/// The points of @a g's surface (its mesh's vertices, spaced about a voxel), to measure the
/// distance from a point inside to the surface.
std::vector<Vec3d> surfacePoints(const openvdb::FloatGrid& g) {
    return toVec3d(meshFromLevelSet(g).points);
}

/// The distance from @a p to the nearest point of @a index.
double nearestDistance(const PointIndex& index, const Vec3d& p) {
    std::vector<std::uint32_t> i;
    std::vector<double> d2;
    index.knn(p, 1, i, d2);
    return d2.empty() ? 0.0 : std::sqrt(d2[0]);
}

void validate(const UterusYieldInputs& in, const UterusYieldOptions& o) {
    if (!in.wall || !in.cavity || !in.fetusWide)
        throw InvalidInput(Subject::object("uterus"),
                           "the uterine wall, the cavity and the posed fetus are required");
    requireLevelSet(*in.wall, Subject::object("uterine wall"), {.nonEmpty = true, .linear = true});
    if (in.placenta) requireLevelSet(*in.placenta, Subject::object("placenta"), {.linear = true});
    requireLevelSet(*in.cavity, Subject::object("amniotic cavity"),
                    {.nonEmpty = true, .linear = true});
    requireLevelSet(*in.fetusWide, Subject::object("posed fetus"),
                    {.nonEmpty = true, .linear = true});
    const auto positive = [](double v, const char* name) {
        if (!(v > 0.0) || !std::isfinite(v))
            throw InvalidInput(Subject::parameter(name), "must be positive");
    };
    positive(o.workVoxelMm, "workVoxelMm");
    positive(o.volumeVoxelMm, "volumeVoxelMm");
    positive(o.maxDrawInMm, "maxDrawInMm");
    if (!(o.blendMm >= 0.0) || !(o.clearanceMm >= 0.0) || !(o.safetyMm >= 0.0))
        throw InvalidInput(Subject::parameter("blendMm"),
                           "the blend, the clearance and the safety must be >= 0");
    if (!(o.leastThicknessFraction >= 0.0 && o.leastThicknessFraction <= 1.0))
        throw InvalidInput(Subject::parameter("leastThicknessFraction"), "must be in [0, 1]");
}

/// The state of one yieldUterus() call, phase by phase.
struct YieldRun {
    YieldRun(const UterusYieldInputs& in, const UterusYieldOptions& o,
             openvdb::util::NullInterrupter* interrupter)
        : in(in), o(o), interrupter(interrupter) {}

    /// The cavity and the fetus on the working voxels, banded for the draw-in and the wall.
    void setUp();
    /// The draw-in a that holds the segmented volume (uterus_yield.h, "Cavity").
    void drawInForVolume();
    /// phi_T from the cavity's and the fetus's signed distances.
    double targetPhi(double cavityPhi, double fetusPhi) const {
        // Beyond the fetus's band its distance is unknown, and far enough not to matter.
        if (fetusPhi >= fetusBand) return cavityPhi + drawIn;
        return shape::smoothMin(cavityPhi + drawIn, fetusPhi - clearance, o.blendMm);
    }
    /// The distance d the cavity's surface moves along the normal line through @a q (a point of
    /// the segmented cavity's surface, @a n its unit normal there): the outermost root of
    /// f(s) = phi_T(q + s n), phi_cav = s along the line (a distance's normal line).
    double lineMotion(const Field& fetusField, const Vec3d& q, const Vec3d& n) const;
    /// The cavity's surface motion and the wall's rest thickness on the normal lines near the
    /// cavity's surface (per voxel).
    void normalLines();
    /// The normal line through @a p: its surface point q, unit direction n, and p's coordinate
    /// u on it (p = q + u n); n = 0 where the far field has no gradient.
    struct Line {
        Vec3d q, n;
        double u = 0.0;
    };
    static Line lineThrough(const Field& far, const Vec3d& p) {
        Vec3d n = far.gradient(p);
        const double l = n.length();
        if (!(l > 0.0)) return {p, Vec3d(0.0), 0.0};
        n /= l;
        const double u = far.value(p);
        return {p - u * n, n, u};
    }
    /// Where the point @a p of a tissue on the cavity goes: it moves with its normal line's
    /// surface point (by the line's d), as a layer whose thickness along the line is scaled by
    /// @a scale (followCavity).
    static Vec3d movedPoint(const Field& far, const Field& motionField, const Vec3d& p,
                            double scale = 1.0) {
        const Line l = lineThrough(far, p);
        return l.q + (motionField.value(l.q) + scale * l.u) * l.n;
    }
    /// The point of the tissue as it was that movedPoint() takes to @a p (a point keeps its
    /// line: the lines are straight).
    static Vec3d restPoint(const Field& far, const Field& motionField, const Vec3d& p,
                           double scale = 1.0) {
        const Line l = lineThrough(far, p);
        return l.q + ((l.u - motionField.value(l.q)) / scale) * l.n;
    }
    /// The level set of phi_T on the UFU's voxels, or with @a wallOffset of phi_T less the
    /// wall's rest thickness on the normal line (times leastThicknessFraction).
    openvdb::FloatGrid::Ptr targetLevelSet(bool wallOffset) const;
    /// @a tissue (the wall, the placenta) moved with the cavity's surface, its thickness along
    /// the normal lines times @a scale.
    openvdb::FloatGrid::Ptr followCavity(const openvdb::FloatGrid& tissue,
                                         double scale = 1.0) const;
    /// The wall's rest thickness where it bounds the cavity.
    void restThickness();
    /// The new cavity, wall and placenta; the figures.
    void outputs();
    void measureThickness();
    void measureAttachment();

    const UterusYieldInputs& in;
    const UterusYieldOptions& o;
    openvdb::util::NullInterrupter* interrupter;
    YieldedUterus res;
    UterusYieldReport& rep = res.report;
    double clearance = 0.0;  ///< c of phi_T: the clearance and the safety
    double drawIn = 0.0;     ///< a of phi_T
    double fetusBand = 0.0;  ///< the fetus's exterior band, mm (a little less)
    static constexpr double deepOutsideMm = 16.0;  ///< cavityDeep's exterior band
    double placentaScale = 1.0;          ///< the placenta's thickness along the lines, times this
    openvdb::FloatGrid::Ptr cavityDeep;  ///< the cavity, banded as deep as it may draw in
    openvdb::FloatGrid::Ptr cavityFar;   ///< and as far out as the placenta reaches
    openvdb::FloatGrid::Ptr motion;  ///< d of the normal line through each voxel (not a level set)
    /// The wall's rest thickness t_0 along the normal line through each voxel (0 where the
    /// placenta bounds the cavity)
    openvdb::FloatGrid::Ptr restWall;
    std::vector<Vec3d> outerRestPoints;               ///< the uterus's surface points as segmented
    std::unique_ptr<PointIndex> outerRest;            ///< and their index (it refers to them)
    std::vector<Vec3d> thicknessAt, thicknessNormal;  ///< the samples' cavity points, normals
    std::vector<double> thicknessRest;                ///< and t_0 there, mm
};

void YieldRun::setUp() {
    clearance = o.clearanceMm + o.safetyMm;
    // Out to a thick wall's outer surface (the wall's offset reads it; the sweeping's first-order
    // error grows with the distance and the voxel, so the far field's is too coarse there).
    cavityDeep =
        shape::widenedLevelSet(*in.cavity, o.workVoxelMm, deepOutsideMm, o.maxDrawInMm + 6.0);
    // The cavity's normal field as far out as the placenta's basal plate (a placenta is 20-35 mm
    // thick in the third trimester: Hadlock et al., Radiology 1981); its gradient is smooth, so
    // coarser voxels do.
    cavityFar = shape::widenedLevelSet(*in.cavity, 2.0 * o.workVoxelMm, 45.0, o.maxDrawInMm + 6.0);
    fetusBand = double(in.fetusWide->background()) - 0.5 * in.fetusWide->voxelSize()[0];
    rep.reachOutsideMm = reachOutside(*in.fetusWide, *cavityFar);
}

void YieldRun::drawInForVolume() {
    // The volumes on a lattice of spacing h over the union's box, each point's share the
    // smoothed Heaviside of -phi_T (eps = h).
    const double h = o.volumeVoxelMm;
    openvdb::BBoxd all =
        cavityDeep->transform().indexToWorld(cavityDeep->evalActiveVoxelBoundingBox());
    all.expand(in.fetusWide->transform().indexToWorld(in.fetusWide->evalActiveVoxelBoundingBox()));
    const openvdb::Vec3i dims((all.max() - all.min()) / h + Vec3d(1.0));
    struct Sample {
        float cavity, fetus;
    };
    const double reach = o.maxDrawInMm + o.blendMm + h;
    tbb::enumerable_thread_specific<std::vector<Sample>> local;
    tbb::parallel_for(tbb::blocked_range<int>(0, dims[0]), [&](const tbb::blocked_range<int>& r) {
        const Field cav(*cavityDeep), fet(*in.fetusWide);
        auto& out = local.local();
        for (int i = r.begin(); i != r.end(); ++i)
            for (int j = 0; j < dims[1]; ++j)
                for (int k = 0; k < dims[2]; ++k) {
                    const Vec3d p = all.min() + h * Vec3d(i, j, k);
                    const double pc = cav.value(p), pf = fet.value(p);
                    if (pc > h + o.blendMm && pf - clearance > reach) continue;
                    out.push_back({float(pc), float(pf)});
                }
    });
    std::vector<Sample> samples;
    for (auto& l : local) samples.insert(samples.end(), l.begin(), l.end());
    std::sort(samples.begin(), samples.end(), [](const Sample& a, const Sample& b) {
        return a.cavity != b.cavity ? a.cavity < b.cavity : a.fetus < b.fetus;
    });  // a fixed order: the sums do not depend on the threads
    const auto volume = [&](bool withFetus) {
        double v = 0.0;
        for (const Sample& q : samples)
            v += sim::smoothedHeaviside(
                withFetus ? -targetPhi(q.cavity, q.fetus) : -(q.cavity + drawIn), h);
        return v * h * h * h;
    };
    drawIn = 0.0;
    const double wanted = volume(false);  // the segmented cavity on the same lattice
    rep.fetusOutsideMl = (volume(true) - wanted) / 1000.0;
    drawIn = o.maxDrawInMm;
    if (volume(true) > wanted)
        throw InvalidInput(Subject::object("uterine wall"),
                           "the uterus cannot yield to the posed fetus: the fetus and its "
                           "clearance take more than the segmented cavity's volume even with the "
                           "cavity drawn in by " +
                               formatNumber(o.maxDrawInMm) + " mm");
    double lo = 0.0, hi = o.maxDrawInMm;
    while (hi - lo > 1e-3) {
        drawIn = 0.5 * (lo + hi);
        (volume(true) > wanted ? lo : hi) = drawIn;
    }
    drawIn = 0.5 * (lo + hi);
    rep.drawInMm = drawIn;
}

double YieldRun::lineMotion(const Field& fetusField, const Vec3d& q, const Vec3d& n) const {
    const auto f = [&](double s) { return targetPhi(s, fetusField.value(q + s * n)); };
    const auto bisect = [&](double in, double out) {  // f(in) <= 0 < f(out)
        for (int k = 0; k < 20 && std::abs(out - in) > 1e-3; ++k) {
            const double m = 0.5 * (in + out);
            (f(m) > 0.0 ? out : in) = m;
        }
        return 0.5 * (in + out);
    };
    const double step = 0.5;
    if (f(0.0) > 0.0) {
        // Drawn in: smin <= min, so f(-a) <= 0; the first root inward from the surface.
        for (double s = -step;; s -= step) {
            if (s <= -drawIn) return bisect(-drawIn, s + step);
            if (f(s) <= 0.0) return bisect(s, s + step);
        }
    }
    // Pressed out: the first point beyond the fetus and its clearance.
    const double limit = rep.reachOutsideMm + clearance + o.blendMm + 2.0 * step;
    for (double s = step; s <= limit; s += step)
        if (f(s) > 0.0) return bisect(s - step, s);
    return limit;
}

void YieldRun::normalLines() {
    // On the working voxels within two of the segmented cavity's surface, each voxel holds the
    // values of the normal line through it, sampled trilinearly at a line's surface point.
    const double band = 2.0 * o.workVoxelMm;
    motion = openvdb::FloatGrid::create(0.f);
    motion->setTransform(cavityDeep->transform().copy());
    motion->tree().topologyUnion(cavityDeep->tree());
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(motion->tree());
    leaves.foreach ([&](openvdb::FloatTree::LeafNodeType& leaf, std::size_t) {
        const Field cav(*cavityDeep), fetusField(*in.fetusWide);
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const Vec3d p = motion->indexToWorld(it.getCoord());
            const double pc = cav.value(p);
            Vec3d n = cav.gradient(p);
            const double l = n.length();
            if (std::abs(pc) > band || !(l > 0.0)) {
                leaf.setValueOff(it.pos(), 0.f);
                continue;
            }
            n /= l;
            it.setValue(float(lineMotion(fetusField, p - pc * n, n)));
        }
    });
    // t_0 of the same lines: the distance from the line's surface point to the uterus's surface
    // (through the placenta where it lies on the cavity; 0 on a seam inside the cavity or at the
    // cervix). The nearest distance, not the ray's exit: the offset of the new cavity by t_0
    // puts the uterus's surface t_0 from it, nearest, and a ray overstates the thickness where
    // the wall is not parallel to the cavity (the thickness measured, restThickness).
    restWall = motion->deepCopy();
    outerRestPoints = surfacePoints(*in.wall);
    outerRest = std::make_unique<PointIndex>(outerRestPoints);
    const double v = in.wall->voxelSize()[0];
    openvdb::tree::LeafManager<openvdb::FloatTree> restLeaves(restWall->tree());
    restLeaves.foreach ([&](openvdb::FloatTree::LeafNodeType& leaf, std::size_t) {
        const Field cav(*cavityDeep), wall(*in.wall);
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const Vec3d p = restWall->indexToWorld(it.getCoord());
            Vec3d n = cav.gradient(p);
            n.normalize();
            const Vec3d q = p - cav.value(p) * n;
            const bool inWall = wall.value(q + v * n) < 0.0;
            it.setValue(inWall ? float(nearestDistance(*outerRest, q)) : 0.f);
        }
    });
}

openvdb::FloatGrid::Ptr YieldRun::targetLevelSet(bool wallOffset) const {
    // phi_T on the cavity's band (deep inside for the cavity itself, far outside for the wall
    // beyond it) and the fetus's band. Less the wall's thickness t_0 of the normal line, phi_T's
    // zero set is offset by t_0 (phi_T is the distance to the union of the drawn-in cavity and
    // the grown fetus, to within the blend's k/4): the wall that far beyond the new cavity,
    // measured along its new normals, where a layer moved along the old ones would thin on the
    // bulge's flanks (by the cosine of their slope).
    const openvdb::FloatGrid& cavityGrid = wallOffset ? *cavityFar : *cavityDeep;
    openvdb::FloatGrid::Ptr g = cavityGrid.deepCopy();
    g->tree().topologyUnion(
        shape::resampledLevelSet(*in.fetusWide, cavityGrid.voxelSize()[0])->tree());
    const double fraction = wallOffset ? o.leastThicknessFraction : 0.0;
    openvdb::tree::LeafManager<openvdb::FloatTree> leaves(g->tree());
    leaves.foreach ([&](openvdb::FloatTree::LeafNodeType& leaf, std::size_t) {
        const Field cav(cavityGrid), deep(*cavityDeep), fetusField(*in.fetusWide), far(*cavityFar),
            rest(*restWall);
        for (auto it = leaf.beginValueOn(); it; ++it) {
            const Vec3d p = g->indexToWorld(it.getCoord());
            double offset = 0.0;
            if (fraction > 0.0) {
                // The median where the line has none: on a seam, and far out on a bulge, where
                // the far field's normal lines no longer lead back to their surface point.
                const Line line = lineThrough(far, p);
                const double t0 = line.n.lengthSqr() > 0.0 ? rest.value(line.q) : 0.0;
                offset =
                    fraction * (t0 < 0.5 * rep.wallThicknessRestMm ? rep.wallThicknessRestMm : t0);
            }
            const double pc = cav.value(p);
            const double pd = std::abs(pc) < deepOutsideMm - 1.0 ? deep.value(p) : pc;
            it.setValue(float(targetPhi(pd, fetusField.value(p)) - offset));
        }
    });
    openvdb::tools::signedFloodFill(g->tree());
    g->setGridClass(openvdb::GRID_LEVEL_SET);
    return onVoxelsOf(*g, in.cavity->transform());
}

openvdb::FloatGrid::Ptr YieldRun::followCavity(const openvdb::FloatGrid& tissue,
                                               double scale) const {
    // A pullback along the normal lines: a point of the moved tissue is the tissue's value at
    // its rest point. The band is found by moving the tissue's surface forward.
    const openvdb::FloatGrid::Ptr source = shape::resampledLevelSet(tissue, o.workVoxelMm);
    std::vector<Vec3d> surface;
    for (auto it = source->cbeginValueOn(); it; ++it)
        if (it.isVoxelValue() && std::abs(*it) <= o.workVoxelMm)
            surface.push_back(source->indexToWorld(it.getCoord()));
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, surface.size(), 4096), [&](const auto& r) {
        const Field far(*cavityFar), shift(*motion);
        for (std::size_t i = r.begin(); i != r.end(); ++i)
            surface[i] = movedPoint(far, shift, surface[i], scale);
    });
    // On the working voxels (the source's detail), then onto the UFU's.
    const openvdb::math::Transform::Ptr work =
        openvdb::math::Transform::createLinearTransform(o.workVoxelMm);
    const openvdb::FloatGrid::Ptr moved =
        levelSetOn(surface, *work, int(std::ceil(3.0 / o.workVoxelMm)), [&] {
            // Fields are built in place: a sampler holds its accessor's address.
            struct Pullback {
                Field far, shift, old;
                const YieldRun& run;
                double scale;
                Pullback(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b,
                         const openvdb::FloatGrid& c, const YieldRun& r, double k)
                    : far(a), shift(b), old(c), run(r), scale(k) {}
                double operator()(const Vec3d& p) const {
                    return old.value(run.restPoint(far, shift, p, scale));
                }
            };
            auto f = std::make_shared<Pullback>(*cavityFar, *motion, *source, *this, scale);
            return [f](const Vec3d& p) { return (*f)(p); };
        });
    return onVoxelsOf(*moved, in.cavity->transform());
}

void YieldRun::restThickness() {
    // At points of the cavity's surface where the wall (not the placenta) bounds it, the wall's
    // thickness t_0 is the distance to the uterus's surface: the local thickness, which a ray
    // along the normal overstates where the wall is not parallel (beside a bulge, in a crease).
    const TriangleMesh mesh = meshFromLevelSet(*cavityDeep);
    const PointIndex& outerIndex = *outerRest;
    std::vector<Vec3d> points = toVec3d(mesh.points), normals;
    std::vector<double> areas;
    vertexNormalsAndAreas(mesh, points, normals, areas);
    const bool inward = enclosedVolume(mesh) < 0.0;
    const Field wall(*in.wall);
    std::optional<Field> placenta;
    if (in.placenta) placenta.emplace(*in.placenta);
    const double v = in.wall->voxelSize()[0];
    for (std::size_t i = 0; i < points.size(); i += 5) {
        const Vec3d nrm = inward ? -normals[i] : normals[i];
        const Vec3d start = points[i] + v * nrm;
        if (wall.value(start) >= 0.0) continue;  // a seam inside the cavity, or the cervix
        if (placenta && placenta->value(start) < 0.0) continue;
        const double t = rayExit(wall, points[i], nrm, 0.25 * v, 40.0);
        // The myometrium's thickness: a ray that runs into the placenta (under its rim) measures
        // the placenta too, and a sub-voxel change of its start changes it by centimetres.
        if (t <= 0.0 || (placenta && segmentEnters(*placenta, points[i], nrm, t, 0.5 * v)))
            continue;
        thicknessAt.push_back(points[i]);
        thicknessNormal.push_back(nrm);
        thicknessRest.push_back(nearestDistance(outerIndex, points[i]));
    }
    rep.wallThicknessRestMm = percentile(thicknessRest, 0.5);
}

void YieldRun::outputs() {
    // The cavity is the target. The uterus's surface lies each line's rest thickness beyond it;
    // the placenta follows the cavity's surface as a layer.
    res.cavity = targetLevelSet(false);
    checkInterrupt(interrupter, 60);
    res.wall = targetLevelSet(true);
    checkInterrupt(interrupter, 80);
    double placentaMlBefore = 0.0, placentaMlAfter = 0.0;
    if (in.placenta) {
        // The placenta keeps its volume (a blood-filled tissue, incompressible over a turn): its
        // thickness along the lines is scaled by the inverse of its area's change, found by
        // fixed-point steps (the volume is about linear in the scale).
        const double wanted = levelSetVolume(*in.placenta);
        const auto layer = [&](double scale) {
            openvdb::FloatGrid::Ptr p = followCavity(*in.placenta, scale);
            openvdb::tools::csgDifference(*p, *res.cavity->deepCopy());
            return p;
        };
        res.placenta = layer(1.0);
        double volume = levelSetVolume(*res.placenta);
        for (int step = 0; step < 3; ++step) {
            const double ratio = volume / wanted;
            // A placenta the new cavity took most of is reported, not thickened without bound.
            if (std::abs(ratio - 1.0) < 0.005 || !(ratio > 0.5)) break;
            placentaScale /= ratio;
            res.placenta = layer(placentaScale);
            volume = levelSetVolume(*res.placenta);
        }
        placentaMlBefore = wanted / 1000.0;
        placentaMlAfter = volume / 1000.0;
        // The nesting rule: the uterus holds the placenta (a thicker placenta may reach past a
        // thin wall behind it).
        openvdb::tools::csgUnion(*res.wall, *res.placenta->deepCopy());
    }
    rep.cavityVolumeBeforeMl = levelSetVolume(*in.cavity) / 1000.0;
    rep.cavityVolumeAfterMl = levelSetVolume(*res.cavity) / 1000.0;
    rep.cavityVolumeChangePercent =
        100.0 * (rep.cavityVolumeAfterMl / rep.cavityVolumeBeforeMl - 1.0);
    // The wall's own tissue: the uterus less the cavity and the placenta.
    rep.wallVolumeBeforeMl =
        levelSetVolume(*in.wall) / 1000.0 - rep.cavityVolumeBeforeMl - placentaMlBefore;
    rep.wallVolumeAfterMl =
        levelSetVolume(*res.wall) / 1000.0 - rep.cavityVolumeAfterMl - placentaMlAfter;
    if (in.placenta) {
        rep.placentaVolumeBeforeMl = placentaMlBefore;
        rep.placentaVolumeAfterMl = placentaMlAfter;
        rep.placentaVolumeChangePercent =
            100.0 * (rep.placentaVolumeAfterMl / rep.placentaVolumeBeforeMl - 1.0);
        rep.placentaThicknessScale = placentaScale;
        measureAttachment();
    }
    measureThickness();
    rep.leastClearanceMm = -reachOutside(*in.fetusWide, *res.cavity);
    rep.fitted = rep.leastClearanceMm >= o.clearanceMm - 0.5 * in.cavity->voxelSize()[0];
    // The pressed area: the new cavity's surface within the clearance and half a millimetre of
    // the fetus.
    const TriangleMesh after = meshFromLevelSet(*res.cavity);
    const Field posedFetus(*in.fetusWide);
    double pressed = 0.0;
    for (const auto& tri : after.triangles) {
        const Vec3d a(after.points[tri[0]]), b(after.points[tri[1]]), c(after.points[tri[2]]);
        if (posedFetus.value((a + b + c) / 3.0) < clearance + 0.5)
            pressed += 0.5 * (b - a).cross(c - a).length();
    }
    rep.contactAreaMm2 = pressed;
}

void YieldRun::measureThickness() {
    // After: from where the sample's normal line meets the new cavity (the line's motion d), the
    // distance to the new uterus's surface (restThickness).
    const Field wall(*res.wall), cav(*res.cavity), shift(*motion);
    const std::vector<Vec3d> outer = surfacePoints(*res.wall);
    const PointIndex outerIndex(outer);
    std::optional<Field> placenta;
    if (res.placenta) placenta.emplace(*res.placenta);
    const double step = 0.25 * in.wall->voxelSize()[0];
    std::vector<double> change;
    for (std::size_t k = 0; k < thicknessAt.size(); ++k) {
        Vec3d y = thicknessAt[k] + shift.value(thicknessAt[k]) * thicknessNormal[k];
        for (int it = 0; it < 4; ++it) {  // onto the new cavity's surface (the resampling)
            const Vec3d g = cav.gradient(y);
            const double l2 = g.lengthSqr();
            if (l2 <= 0.0) break;
            y -= cav.value(y) * g / l2;
        }
        Vec3d nrm = cav.gradient(y);
        if (nrm.length() <= 0.0) continue;
        nrm.normalize();
        const double t = rayExit(wall, y, nrm, step, 60.0);
        if (t <= 0.0 || (placenta && segmentEnters(*placenta, y, nrm, t, 2.0 * step))) continue;
        change.push_back(100.0 * std::abs(nearestDistance(outerIndex, y) / thicknessRest[k] - 1.0));
    }
    rep.thicknessSamples = change.size();
    rep.wallThicknessChangeMedianPercent = percentile(change, 0.5);
    rep.wallThicknessChangeP95Percent = percentile(change, 0.95);
    rep.wallThicknessChangeMaxPercent =
        change.empty() ? 0.0 : *std::max_element(change.begin(), change.end());
}

void YieldRun::measureAttachment() {
    // The basal plate: the placenta's surface away from the cavity (it faces the myometrium).
    // Each of its points moves with its normal line (movedPoint, the placenta's scale);
    // attached, it is still on the new placenta and in the new wall (inside the uterus and
    // outside the cavity), to within a voxel.
    const TriangleMesh basal = meshFromLevelSet(*in.placenta);
    const Field cavityBefore(*in.cavity), far(*cavityFar), shift(*motion);
    const Field placentaAfter(*res.placenta), uterusAfter(*res.wall), cavityAfter(*res.cavity);
    const double v = in.wall->voxelSize()[0];
    std::size_t count = 0, attached = 0;
    for (std::size_t i = 0; i < basal.points.size(); i += 7) {
        const Vec3d p(basal.points[i]);
        if (cavityBefore.value(p) <= 2.0 * v) continue;
        ++count;
        const Vec3d q = movedPoint(far, shift, p, placentaScale);
        attached +=
            placentaAfter.value(q) <= v && uterusAfter.value(q) <= v && cavityAfter.value(q) > 0.0;
    }
    rep.placentaAttachedPercent = count ? 100.0 * double(attached) / double(count) : 100.0;
}

}  // namespace

YieldedUterus yieldUterus(const UterusYieldInputs& inputs, const UterusYieldOptions& options,
                          openvdb::util::NullInterrupter* interrupter) {
    const auto t0 = Clock::now();
    validate(inputs, options);
    YieldRun run(inputs, options, interrupter);
    run.setUp();
    if (run.rep.reachOutsideMm <= -run.clearance) {
        // The fetus keeps the clearance: nothing yields.
        run.res.wall = inputs.wall->deepCopy();
        if (inputs.placenta) run.res.placenta = inputs.placenta->deepCopy();
        run.res.cavity = inputs.cavity->deepCopy();
        run.rep.fitted = true;
        run.rep.leastClearanceMm = -run.rep.reachOutsideMm;
        run.rep.seconds = secondsSince(t0);
        return std::move(run.res);
    }
    run.rep.deformed = true;
    checkInterrupt(interrupter, 10);
    run.drawInForVolume();
    run.normalLines();
    checkInterrupt(interrupter, 30);
    run.restThickness();
    checkInterrupt(interrupter, 40);
    run.outputs();
    run.rep.seconds = secondsSince(t0);
    return std::move(run.res);
}

nlohmann::json toJson(const UterusYieldReport& r) {
    return {{"deformed", r.deformed},
            {"fitted", r.fitted},
            {"seconds", r.seconds},
            {"reach_outside_mm", r.reachOutsideMm},
            {"fetus_outside_ml", r.fetusOutsideMl},
            {"draw_in_mm", r.drawInMm},
            {"least_clearance_mm", r.leastClearanceMm},
            {"contact_area_mm2", r.contactAreaMm2},
            {"cavity_volume_before_ml", r.cavityVolumeBeforeMl},
            {"cavity_volume_after_ml", r.cavityVolumeAfterMl},
            {"cavity_volume_change_percent", r.cavityVolumeChangePercent},
            {"wall_volume_before_ml", r.wallVolumeBeforeMl},
            {"wall_volume_after_ml", r.wallVolumeAfterMl},
            {"placenta_volume_before_ml", r.placentaVolumeBeforeMl},
            {"placenta_volume_after_ml", r.placentaVolumeAfterMl},
            {"placenta_volume_change_percent", r.placentaVolumeChangePercent},
            {"placenta_attached_percent", r.placentaAttachedPercent},
            {"placenta_thickness_scale", r.placentaThicknessScale},
            {"wall_thickness",
             {{"samples", r.thicknessSamples},
              {"rest_median_mm", r.wallThicknessRestMm},
              {"change_median_percent", r.wallThicknessChangeMedianPercent},
              {"change_p95_percent", r.wallThicknessChangeP95Percent},
              {"change_max_percent", r.wallThicknessChangeMaxPercent}}}};
}

}  // namespace femo::fetus
