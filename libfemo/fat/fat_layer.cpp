#include "libfemo/fat/fat_layer.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/GridOperators.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetRebuild.h>
#include <openvdb/tools/LevelSetUtil.h>
#include <openvdb/tools/MeshToVolume.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tools/ValueTransformer.h>
#include <tbb/parallel_for.h>

#include <chrono>
#include <cmath>

#include "libfemo/body/insertion.h"
#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/tissue.h"
#include "libfemo/core/wendland.h"
#include "libfemo/fat/body_regions.h"
#include "libfemo/io/json_io.h"

namespace femo::fat {

using openvdb::Vec3d;
using Clock = std::chrono::steady_clock;

Posture postureFromName(const std::string& name) {
    if (name == "supine") return Posture::Supine;
    if (name == "standing") return Posture::Standing;
    throw InvalidInput(Subject::parameter("posture"),
                       "must be supine or standing, not '" + name + "'");
}
const char* postureName(Posture p) {
    return p == Posture::Supine ? "supine" : "standing";
}
Vec3d gravityOf(Posture p) {
    // LPS: +y posterior, +z superior; g = 9.81 m/s^2 = 9810 mm/s^2.
    return p == Posture::Supine ? Vec3d(0.0, 9810.0, 0.0) : Vec3d(0.0, 0.0, -9810.0);
}

namespace {

double sampleAt(const openvdb::FloatGrid::ConstAccessor& acc, const openvdb::math::Transform& x,
                const Vec3d& p) {
    return double(openvdb::tools::BoxSampler::sample(acc, x.worldToIndex(p)));
}

/// The surface {phi = iso} of a wide-band distance field, for resolving stroke centres (one
/// thread: the accessor is shared by every query of the ray marches).
struct Surface {
    const openvdb::FloatGrid& phi;
    double iso;
    const TriangleMesh& mesh;  ///< the same surface, meshed
    openvdb::FloatGrid::ConstAccessor acc = phi.getConstAccessor();
    double value(const Vec3d& p) const { return sampleAt(acc, phi.transform(), p) - iso; }
};

/// The world point of a stroke or anchor centre on @a s.
Vec3d resolveCentre(const Centre& c, double radius, const io::Landmarks& lm, const Surface& s,
                    const std::string& file, const std::string& what) {
    Vec3d p;
    if (c.point) {
        p = *c.point + c.offsetMm;
    } else {
        if (!lm.has(c.landmark)) {
            std::string names;
            for (const auto& [n, q] : lm.points) names += (names.empty() ? "" : ", ") + n;
            throw InvalidInput(Subject::file(file), what + ": no landmark '" + c.landmark +
                                                        "' in the model (landmarks: " + names +
                                                        ")");
        }
        p = lm.points.at(c.landmark) + c.offsetMm;
    }
    if (c.toward) {
        // March along the ray for the crossings out of the body (value from <= 0 to > 0).
        const double step = 0.5 * s.phi.voxelSize()[0], maxLen = 2000.0;
        std::optional<Vec3d> hit;
        double prev = s.value(p);
        for (double t = step; t <= maxLen; t += step) {
            const Vec3d q = p + t * *c.toward;
            const double v = s.value(q);
            if (prev <= 0.0 && v > 0.0) {
                double lo = t - step, hi = t;  // bisection on the crossing
                for (int it = 0; it < 12; ++it) {
                    const double mid = 0.5 * (lo + hi);
                    (s.value(p + mid * *c.toward) > 0.0 ? hi : lo) = mid;
                }
                hit = p + 0.5 * (lo + hi) * *c.toward;
                if (!c.lastHit) break;
            }
            prev = v;
        }
        if (!hit)
            throw InvalidInput(Subject::file(file), what + ": the ray from the " + c.describe() +
                                                        " never leaves the body");
        return *hit;
    }
    // Projected onto the surface (its mesh: exact beyond the distance field's band too).
    const Vec3d q = closestPointsOnMesh({p}, s.mesh).front();
    const double off = (q - p).length();
    if (off > radius)
        throw InvalidInput(Subject::file(file),
                           what + ": its centre is " + std::to_string(int(std::lround(off))) +
                               " mm off the body, more than its radius (" +
                               std::to_string(int(std::lround(radius))) + " mm)");
    return q;
}

double smoothstep(double x) {
    x = std::clamp(x, 0.0, 1.0);
    return x * x * (3.0 - 2.0 * x);
}

openvdb::FloatGrid::Ptr unionWith(const openvdb::FloatGrid& a, const openvdb::FloatGrid& b) {
    return openvdb::tools::csgUnionCopy(a, b);
}

}  // namespace

LayerSettling settleLayer(const openvdb::FloatGrid& muscle, const openvdb::FloatGrid& outer,
                          const TriangleMesh& outerMesh, const std::vector<LayerAnchor>& anchors,
                          const Vec3d& gravity, const FatOptions& o,
                          openvdb::util::NullInterrupter* interrupter) {
    auto tPhase = Clock::now();
    LayerSettling out;
    // Isosurface stuffing of the layer f = max(phi_outer, -phi_muscle), over the outer
    // surface's interior less the muscle's (its band kept).
    const auto region = openvdb::tools::sdfInteriorMask(outer);
    {
        const auto inner = openvdb::tools::sdfInteriorMask(muscle);
        region->tree().topologyDifference(inner->tree());
        region->tree().topologyUnion(muscle.tree());
    }
    const sim::FieldSamplerFactory field = [&]() -> sim::FieldSampler {
        return [ao = outer.getConstAccessor(), am = muscle.getConstAccessor(),
                &xo = outer.transform(), &xm = muscle.transform()](const Vec3d& p) {
            return std::max(sampleAt(ao, xo, p), -sampleAt(am, xm, p));
        };
    };
    sim::StuffingResult stuffed = sim::isosurfaceStuffing(field, *region, o.stuffing, interrupter);
    out.tets = std::move(stuffed.mesh);
    if (out.tets.empty())
        throw InvalidInput(Subject::file(o.modelName),
                           "the fat layer is empty (zero thickness everywhere)");
    // The paper's bounds for its safe parameters: 10.7 to 164.8 degrees (Labelle & Shewchuk
    // 2007, table 1).
    const sim::TetQuality q = sim::tetQuality(out.tets, 10.7, 164.8, 5.0);
    const std::size_t nn = out.tets.points.size();
    out.report.stuffing = {.cells = stuffed.cells,
                           .latticeNodes = stuffed.latticeNodes,
                           .warpedNodes = stuffed.warpedNodes,
                           .cutPoints = stuffed.cutPoints,
                           .degenerateDropped = stuffed.degenerate,
                           .vertices = nn,
                           .quality = q,
                           .seconds = secondsSince(tPhase)};
    checkInterrupt(interrupter);
    // The muscle side and the anchors fixed.
    out.fixed.assign(nn, 0);
    {
        const auto am = muscle.getConstAccessor();
        const double fixBelow = 0.1 * o.stuffing.latticeMm;
        for (std::size_t i = 0; i < nn; ++i) {
            const Vec3d& p = out.tets.points[i];
            if (sampleAt(am, muscle.transform(), p) < fixBelow) out.fixed[i] = 1;
            for (const auto& a : anchors)
                if ((p - a.centre).length() < a.radiusMm) out.fixed[i] = 1;
        }
    }
    out.outer = outerMesh;
    if (!o.settle) {
        out.settled = out.tets.points;
        return out;
    }
    sim::TetFemReport fem;
    out.settled = sim::settleUnderLoad(out.tets, out.fixed, gravity, o.fem, &fem, interrupter);
    const sim::TetLocation loc = sim::locatePoints(out.tets, toVec3d(outerMesh.points));
    const std::vector<Vec3d> moved = sim::interpolate(out.tets, loc, out.settled);
    double maxD = 0.0, sumD = 0.0;
    for (std::size_t i = 0; i < moved.size(); ++i) {
        const double d = (moved[i] - Vec3d(outerMesh.points[i])).length();
        maxD = std::max(maxD, d);
        sumD += d;
        out.outer.points[i] = openvdb::Vec3s(moved[i]);
    }
    out.report.settling = SettlingReport{
        .gravityMmS2 = gravity,
        .youngKPa = o.fem.youngKPa,
        .poisson = o.fem.poisson,
        .densityKgM3 = o.fem.densityKgM3,
        .fem = fem,
        .fixedNodes = nn - fem.freeNodes,
        .envelopeMaxDisplacementMm = maxD,
        .envelopeMeanDisplacementMm = moved.empty() ? 0.0 : sumD / double(moved.size()),
        .envelopeVerticesOutsideTets = loc.outside};
    return out;
}

openvdb::FloatGrid::Ptr skinAndFat(const openvdb::FloatGrid& envelope,
                                   const openvdb::FloatGrid& muscle, double skinMm,
                                   openvdb::FloatGrid::Ptr& skin, openvdb::FloatGrid::Ptr& fat) {
    if (!(skinMm > 0.0))
        throw InvalidInput(Subject::parameter("skinMm"), "the skin thickness must be positive");
    // The envelope is the union of the outer surface's exact distance band (levelSetFromMesh)
    // with the muscle inside it, so its values there are distances to the skin surface and the
    // surface eroded by skinMm is the envelope's -skinMm isosurface: its values shifted by
    // skinMm, while the band keeps two voxels inside (the offset of an exact signed distance;
    // Osher & Fedkiw 2003, ch. 2). A skin too thick for the band is rebuilt at its depth.
    const double band = envelope.background();
    const double voxel = envelope.voxelSize()[0];
    openvdb::FloatGrid::Ptr eroded;
    if (band - skinMm >= 2.0 * voxel) {
        eroded = envelope.deepCopy();
        const float shift = float(skinMm), outside = float(band);
        openvdb::tools::foreach (eroded->beginValueOn(),
                                 [shift, outside](const openvdb::FloatGrid::ValueOnIter& it) {
                                     it.setValue(std::min(*it + shift, outside));
                                 });
        openvdb::tools::pruneLevelSet(eroded->tree());
    } else {
        eroded = openvdb::tools::levelSetRebuild(envelope, float(-skinMm), 3.0f);
    }
    skin = openvdb::tools::csgDifferenceCopy(envelope, *eroded);
    fat = openvdb::tools::csgDifferenceCopy(*eroded, muscle);
    const TissueTable& table = TissueTable::builtin();
    for (auto& [grid, id] :
         {std::pair{fat, tissue::kMaternalFat}, std::pair{skin, tissue::kMaternalSkin}}) {
        grid->setName(table.nameOf(id));
        grid->setGridClass(openvdb::GRID_LEVEL_SET);
        stampCommonMetadata(*grid);
        stampTissueMetadata(*grid, id, table.priorityOf(id));
    }
    return eroded;
}

FatResult buildFatLayer(const openvdb::FloatGrid& body, const io::Landmarks& landmarks,
                        const StrokeSet& strokes, const FatOptions& o,
                        openvdb::util::NullInterrupter* interrupter) {
    const auto t0 = Clock::now();
    auto tPhase = t0;
    FatResult res;
    FatReport& rep = res.report;
    FatTiming& timing = rep.timingSeconds;
    const double base = o.baseThicknessMm.value_or(strokes.baseThicknessMm);
    if (!(base >= 0.0) || !std::isfinite(base))
        throw InvalidInput(Subject::parameter("baseThicknessMm"),
                           "the base thickness must not be negative");
    if (!(o.skinMm > 0.0) || !std::isfinite(o.skinMm))
        throw InvalidInput(Subject::parameter("skinMm"), "the skin thickness must be positive");
    if (o.voxelMm < 0.0) throw InvalidInput(Subject::parameter("voxelMm"), "must not be negative");
    requireLevelSet(body, Subject::file(o.modelName), {.nonEmpty = true});
    const std::string file = strokes.name.empty() ? "strokes" : strokes.name;

    // 1. The muscle layer and its wide-band distance (the outer surface at rest is phi = t0).
    const TriangleMesh muscleMesh = meshFromLevelSet(body);
    const double voxel = o.voxelMm > 0.0 ? o.voxelMm : body.voxelSize()[0];
    openvdb::FloatGrid::Ptr muscle;
    if (o.voxelMm > 0.0 && std::abs(o.voxelMm - body.voxelSize()[0]) > 1e-9) {
        muscle = levelSetFromMesh(muscleMesh, voxel, 3.0f);
    } else {
        muscle = body.deepCopy();
    }
    muscle->setName(body.getName());
    res.muscle = muscle;
    const auto& xform = muscle->transform();
    std::vector<openvdb::Vec3s> mp = muscleMesh.points;
    std::vector<openvdb::Vec3I> mt = muscleMesh.triangles;
    const float exBand = float((base + 4.0 * voxel) / voxel), inBand = 3.0f;
    const auto wide = openvdb::tools::meshToSignedDistanceField<openvdb::FloatGrid>(
        xform, mp, mt, std::vector<openvdb::Vec4I>(), exBand, inBand);
    TriangleMesh outer = meshFromLevelSet(*wide, base);
    const TriangleMesh restOuterMesh = outer;
    const Surface restOuter{*wide, base, restOuterMesh};
    timing.muscle = secondsSince(tPhase);
    tPhase = Clock::now();
    checkInterrupt(interrupter);

    // 2. The sculpted outer surface.
    std::vector<Vec3d> strokeCentres, anchorCentres;
    for (std::size_t i = 0; i < strokes.strokes.size(); ++i) {
        const auto& s = strokes.strokes[i];
        strokeCentres.push_back(resolveCentre(s.centre, s.radiusMm, landmarks, restOuter, file,
                                              "strokes[" + std::to_string(i) + "]"));
        const Vec3d& p = strokeCentres.back();
        rep.strokes.strokes.push_back({.centre = p, .radiusMm = s.radiusMm, .alphaMm = s.alphaMm});
    }
    for (std::size_t i = 0; i < strokes.anchors.size(); ++i) {
        const auto& a = strokes.anchors[i];
        anchorCentres.push_back(resolveCentre(a.centre, a.radiusMm, landmarks, restOuter, file,
                                              "anchors[" + std::to_string(i) + "]"));
        const Vec3d& p = anchorCentres.back();
        rep.strokes.anchors.push_back({.centre = p, .radiusMm = a.radiusMm});
    }
    const auto anchorMask = [&](const Vec3d& q) {
        double m = 1.0;
        for (std::size_t a = 0; a < anchorCentres.size(); ++a) {
            const double r = strokes.anchors[a].radiusMm;
            m *= smoothstep(((q - anchorCentres[a]).length() - r) / (0.5 * r));
        }
        return m;
    };
    const auto strokeDisplacement = [&](const Vec3d& q) {
        double d = 0.0;
        for (std::size_t s = 0; s < strokeCentres.size(); ++s) {
            const auto& st = strokes.strokes[s];
            d += st.alphaMm * wendlandC2((q - strokeCentres[s]).length() / st.radiusMm);
        }
        return d;
    };
    {
        const std::vector<Vec3d> pts = toVec3d(outer.points);
        std::vector<Vec3d> normals;
        std::vector<double> areas;
        vertexNormalsAndAreas(outer, pts, normals, areas);
        std::vector<double> mask(pts.size());
        tbb::parallel_for(std::size_t(0), pts.size(), [&](std::size_t i) {
            mask[i] = anchorMask(pts[i]);
            const double d = mask[i] * strokeDisplacement(pts[i]);
            outer.points[i] = openvdb::Vec3s(pts[i] + d * normals[i]);
        });
        if (!anchorCentres.empty() && *std::max_element(mask.begin(), mask.end()) == 0.0)
            throw InvalidInput(Subject::file(file),
                               "anchors: they cover the whole body, no free region is left");
    }
    const openvdb::FloatGrid::Ptr sculpted =
        unionWith(*levelSetFromMesh(outer, xform, 3.0f), *muscle);
    timing.sculpt = secondsSince(tPhase);
    tPhase = Clock::now();
    checkInterrupt(interrupter);

    // 3-4. Stuffing and settling.
    LayerSettling settled = settleLayer(*muscle, *sculpted, outer, rep.strokes.anchors,
                                        gravityOf(o.posture), o, interrupter);
    rep.layer = settled.report;
    timing.stuffing = rep.layer.stuffing.seconds;
    timing.settling = rep.layer.settling ? rep.layer.settling->fem.seconds : 0.0;
    tPhase = Clock::now();
    res.tets = std::move(settled.tets);
    res.settled = std::move(settled.settled);
    res.fixed = std::move(settled.fixed);

    // 5. The envelope, the skin and the fat.
    res.envelope = unionWith(*levelSetFromMesh(settled.outer, xform, 3.0f), *muscle);
    res.envelope->setName("envelope");
    res.envelopeMesh = meshFromLevelSet(*res.envelope);
    const openvdb::FloatGrid::Ptr eroded =
        skinAndFat(*res.envelope, *muscle, o.skinMm, res.skin, res.fat);
    timing.skin = secondsSince(tPhase);
    tPhase = Clock::now();

    // The report: volumes, thickness per region, quality.
    const double ml = 1e-3;
    const double vMuscle = enclosedVolume(muscleMesh),
                 vSculpted = enclosedVolume(meshFromLevelSet(*sculpted)),
                 vEnvelope = enclosedVolume(res.envelopeMesh),
                 vEroded = enclosedVolume(meshFromLevelSet(*eroded));
    // First-order target: sum over the muscle surface of area x intended thickness t0 + the
    // sculpting at the point t0 above it (the offset volume to first order in t).
    double firstOrder = 0.0;
    std::vector<Vec3d> mpts = toVec3d(muscleMesh.points), mNormals;
    std::vector<double> mAreas;
    vertexNormalsAndAreas(muscleMesh, mpts, mNormals, mAreas);
    for (std::size_t i = 0; i < mpts.size(); ++i) {
        const Vec3d q = mpts[i] + base * mNormals[i];
        firstOrder += mAreas[i] * std::max(0.0, base + anchorMask(q) * strokeDisplacement(q));
    }
    const openvdb::BBoxd bounds = analyzeMesh(muscleMesh).bounds;
    const BodyFrame frame = bodyFrame(landmarks, bounds.min()[2], bounds.max()[2], o.modelName);
    const std::vector<double> thick = distancesToMesh(mpts, res.envelopeMesh);
    std::map<std::string, std::vector<double>> byRegion;
    for (std::size_t i = 0; i < mpts.size(); ++i) {
        byRegion[bodyRegion(mpts[i], frame)].push_back(thick[i]);
        byRegion["all"].push_back(thick[i]);
    }
    for (const auto& r : kRegions) rep.thicknessMm[r] = distribution(byRegion[r]);
    rep.thicknessMm["all"] = distribution(byRegion["all"]);
    rep.envelopeMesh = analyzeMesh(res.envelopeMesh);
    rep.strokes.name = strokes.name;
    rep.strokes.baseThicknessMm = base;
    rep.strokes.aimsMm = strokes.aims;
    rep.strokes.sources = strokes.sources;
    rep.parameters = {.skinMm = o.skinMm,
                      .voxelMm = voxel,
                      .latticeMm = o.stuffing.latticeMm,
                      .alphaLong = o.stuffing.alphaLong,
                      .alphaShort = o.stuffing.alphaShort,
                      .posture = o.posture};
    rep.volumesMl = {.muscle = vMuscle * ml,
                     .sculptedEnvelope = vSculpted * ml,
                     .envelope = vEnvelope * ml,
                     .layerSculpted = (vSculpted - vMuscle) * ml,
                     .layer = (vEnvelope - vMuscle) * ml,
                     .skin = (vEnvelope - vEroded) * ml,
                     .fat = (vEroded - vMuscle) * ml,
                     .firstOrderTarget = firstOrder * ml,
                     .changePercent = 100.0 * ((vEnvelope - vMuscle) - (vSculpted - vMuscle)) /
                                      std::max(1e-9, vSculpted - vMuscle)};
    timing.report = secondsSince(tPhase);
    rep.seconds = secondsSince(t0);
    return res;
}

nlohmann::json toJson(const LayerSettlingReport& r) {
    const StuffingReport& st = r.stuffing;
    const sim::TetQuality& q = st.quality;
    nlohmann::json j;
    j["stuffing"] = {{"cells", st.cells},
                     {"lattice_nodes", st.latticeNodes},
                     {"warped_nodes", st.warpedNodes},
                     {"cut_points", st.cutPoints},
                     {"degenerate_dropped", st.degenerateDropped},
                     {"elements", q.elements},
                     {"vertices", st.vertices},
                     {"min_dihedral_deg", q.minDihedralDeg},
                     {"max_dihedral_deg", q.maxDihedralDeg},
                     {"min_dihedral_at", q.minAt},
                     {"slivers_below_5_deg", q.slivers},
                     {"paper_bounds_deg", {q.boundMinDeg, q.boundMaxDeg}},
                     {"outside_paper_bounds", q.belowBound},
                     {"inverted", q.inverted},
                     {"volume_ml", q.volumeMm3 * 1e-3},
                     {"seconds", st.seconds}};
    if (!r.settling) {
        j["settling"] = {{"settled", false}};
        return j;
    }
    const SettlingReport& se = *r.settling;
    const sim::TetFemReport& fem = se.fem;
    j["settling"] = {{"gravity_mm_s2", io::vec3Json(se.gravityMmS2)},
                     {"young_kpa", se.youngKPa},
                     {"poisson", se.poisson},
                     {"density_kg_m3", se.densityKgM3},
                     {"iterations", fem.iterations},
                     {"factorisations", fem.factorisations},
                     {"cg_iterations", fem.linearIterations},
                     {"converged", fem.converged},
                     {"residual_ratio", fem.residualRatio},
                     {"free_nodes", fem.freeNodes},
                     {"fixed_nodes", se.fixedNodes},
                     {"max_node_displacement_mm", fem.maxDisplacementMm},
                     {"mean_node_displacement_mm", fem.meanDisplacementMm},
                     {"min_jacobian", fem.minJacobian},
                     {"tet_volume_change_percent", fem.volumeChangePercent},
                     {"envelope_max_displacement_mm", se.envelopeMaxDisplacementMm},
                     {"envelope_mean_displacement_mm", se.envelopeMeanDisplacementMm},
                     {"envelope_vertices_outside_tets", se.envelopeVerticesOutsideTets},
                     {"seconds", fem.seconds}};
    return j;
}

nlohmann::json toJson(const FatReport& r) {
    nlohmann::json strokes = nlohmann::json::array(), anchors = nlohmann::json::array();
    for (const auto& s : r.strokes.strokes)
        strokes.push_back({{"centre", io::vec3Json(s.centre)},
                           {"radius_mm", s.radiusMm},
                           {"alpha_mm", s.alphaMm}});
    for (const auto& a : r.strokes.anchors)
        anchors.push_back({{"centre", io::vec3Json(a.centre)}, {"radius_mm", a.radiusMm}});
    nlohmann::json thickness;
    for (const auto& [region, d] : r.thicknessMm) thickness[region] = toJson(d);
    thickness["note"] =
        "skin + fat, from each vertex of the muscle surface to the envelope (closest point)";
    const FatVolumes& v = r.volumesMl;
    const FatTiming& t = r.timingSeconds;
    nlohmann::json j = toJson(r.layer);
    j["strokes"] = {{"name", r.strokes.name},      {"base_thickness_mm", r.strokes.baseThicknessMm},
                    {"strokes", strokes},          {"anchors", anchors},
                    {"aims_mm", r.strokes.aimsMm}, {"sources", r.strokes.sources}};
    j["parameters"] = {
        {"skin_mm", r.parameters.skinMm},         {"voxel_mm", r.parameters.voxelMm},
        {"lattice_mm", r.parameters.latticeMm},   {"alpha_long", r.parameters.alphaLong},
        {"alpha_short", r.parameters.alphaShort}, {"posture", postureName(r.parameters.posture)}};
    j["volumes_ml"] = {{"muscle", v.muscle},
                       {"sculpted_envelope", v.sculptedEnvelope},
                       {"envelope", v.envelope},
                       {"layer_sculpted", v.layerSculpted},
                       {"layer", v.layer},
                       {"skin", v.skin},
                       {"fat", v.fat},
                       {"first_order_target", v.firstOrderTarget},
                       {"change_percent", v.changePercent},
                       {"note",
                        "layer = skin + fat = envelope - muscle; change = settled layer against "
                        "the sculpted one (the preset's target)"}};
    j["thickness_mm"] = thickness;
    j["envelope_mesh"] = {{"closed", r.envelopeMesh.closed},
                          {"components", r.envelopeMesh.components},
                          {"vertices", r.envelopeMesh.vertices},
                          {"faces", r.envelopeMesh.faces}};
    j["timing_seconds"] = {{"muscle", t.muscle},     {"sculpt", t.sculpt}, {"stuffing", t.stuffing},
                           {"settling", t.settling}, {"skin", t.skin},     {"report", t.report}};
    j["seconds"] = r.seconds;
    return j;
}

}  // namespace femo::fat
