#include "libfemo/fat/posture.h"

#include <openvdb/tools/Composite.h>
#include <tbb/parallel_for.h>

#include <Eigen/Dense>
#include <chrono>
#include <cmath>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/mesh_quality.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/json_io.h"
#include "libfemo/sim/ffd_pullback.h"

namespace femo::fat {

using openvdb::Vec3d;

namespace {

/// The rotation that carried a grid's transform @a before to @a after (world to world).
Eigen::Matrix3d rotationBetween(const openvdb::math::Transform& before,
                                const openvdb::math::Transform& after) {
    Eigen::Matrix3d B, A;
    const Vec3d o0 = before.indexToWorld(Vec3d(0.0)), o1 = after.indexToWorld(Vec3d(0.0));
    for (int k = 0; k < 3; ++k) {
        Vec3d e(0.0);
        e[k] = 1.0;
        const Vec3d b = before.indexToWorld(e) - o0, a = after.indexToWorld(e) - o1;
        for (int r = 0; r < 3; ++r) {
            B(r, k) = b[r];
            A(r, k) = a[r];
        }
    }
    return A * B.inverse();
}

/// The least distance from the vertices of @a skin to the surface of @a fetus (mm).
double leastDistance(const TriangleMesh& skin, const TriangleMesh& fetus) {
    const std::vector<Vec3d> pts = toVec3d(skin.points);
    return pts.empty() ? 0.0 : leastDistanceToMesh(pts, fetus);
}

}  // namespace

void validate(const PostureOptions& o) {
    if (!(o.angleDeg >= 0.0 && o.angleDeg <= 50.0))
        throw InvalidInput(Subject::parameter("angleDeg"),
                           "the standing rotation must be in [0, 50] degrees");
}

PostureResult standingPosture(const openvdb::GridPtrVec& grids, const io::Landmarks& lm,
                              const PostureOptions& o,
                              openvdb::util::NullInterrupter* interrupter) {
    const auto t0 = std::chrono::steady_clock::now();
    PostureResult res;
    PostureReport& rep = res.report;
    auto tPhase = t0;
    const auto phaseDone = [&](auto PostureTiming::*phase) {
        rep.timingSeconds.*phase = secondsSince(tPhase);
        tPhase = std::chrono::steady_clock::now();
    };
    validate(o);
    for (const char* n : {"femoral_head_left", "femoral_head_right"})
        if (!lm.has(n))
            throw InvalidInput(Subject::file(o.modelName),
                               std::string("no landmark ") + n +
                                   ": the posture turns the UFU about the "
                                   "femoral heads (give --landmarks)");
    // The body layers and the UFU.
    openvdb::FloatGrid::Ptr muscle, fatGrid, skinGrid;
    openvdb::GridPtrVec ufu;
    for (const auto& g : grids) {
        auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        if (!f || !isLevelSet(*f, {.nonEmpty = true})) continue;
        const int id = tissueIdOf(*f, f->getName() == "body" ? tissue::kMaternalBody : -1);
        if (id == tissue::kMaternalBody)
            muscle = f;
        else if (id == tissue::kMaternalFat)
            fatGrid = f;
        else if (id == tissue::kMaternalSkin)
            skinGrid = f;
        else
            ufu.push_back(f);
    }
    if (!muscle)
        throw InvalidInput(Subject::file(o.modelName), "no body level set (tissue 1) in the model");
    if (ufu.empty())
        throw InvalidInput(Subject::file(o.modelName), "no UFU level set in the model to turn");
    const bool layered = fatGrid && skinGrid;
    openvdb::FloatGrid::Ptr envelope = muscle->deepCopy();
    if (layered) {
        openvdb::tools::csgUnion(*envelope, *fatGrid->deepCopy());
        openvdb::tools::csgUnion(*envelope, *skinGrid->deepCopy());
    }
    const TriangleMesh envelopeBefore = meshFromLevelSet(*envelope);
    phaseDone(&PostureTiming::envelope);

    const Vec3d fl = lm.points.at("femoral_head_left"), fr = lm.points.at("femoral_head_right");
    body::InsertOptions io = o.insert;
    io.rotationDeg = o.angleDeg;
    io.rotationPivot = 0.5 * (fl + fr);
    io.rotationAxis = (fl - fr) / (fl - fr).length();
    io.levelSetVoxelMm = envelope->voxelSize()[0];
    io.bodyLevelSet = envelope;
    io.ufuName = o.modelName;
    io.refineEdgeMm = 0.0;  // the envelope is already a fine mesh of its level set
    res.insertion = body::insertUfu(envelopeBefore, lm, ufu, &lm, io, nullptr, interrupter);
    const body::InsertResult& r = res.insertion;
    if (!r.report.converged)
        throw SolverError(Subject::file(o.modelName),
                          "the abdominal wall did not reach equilibrium under the "
                          "turned UFU in " +
                              std::to_string(io.maxSteps) + " iterations");
    phaseDone(&PostureTiming::insertion);
    // The muscle follows the FFD; with a fat layer it settles again standing.
    openvdb::FloatGrid::Ptr muscleAfter =
        r.report.deformed
            ? sim::pullBackLevelSet(*muscle, r.lattice, r.nodePositions, {}, nullptr, interrupter)
            : muscle->deepCopy();
    muscleAfter->setName(muscle->getName());
    muscleAfter->insertMeta(*muscle);
    phaseDone(&PostureTiming::musclePullBack);
    TriangleMesh finalEnvelope = r.mesh;
    openvdb::FloatGrid::Ptr envelopeAfter = r.levelSet;
    if (layered) {
        FatOptions fo = o.fat;
        fo.modelName = o.modelName;
        const Vec3d dg = gravityOf(Posture::Standing) - gravityOf(o.from);
        LayerSettling s = settleLayer(*muscleAfter, *r.levelSet, r.mesh, {}, dg, fo, interrupter);
        phaseDone(&PostureTiming::fatSettling);
        finalEnvelope = s.outer;
        envelopeAfter = openvdb::tools::csgUnionCopy(
            *levelSetFromMesh(s.outer, muscleAfter->transform(), 3.0f), *muscleAfter);
        rep.fatSettling = PostureFatSettling{.layer = s.report, .loadChangeMmS2 = dg};
        openvdb::FloatGrid::Ptr skin, fat;
        skinAndFat(*envelopeAfter, *muscleAfter, o.skinMm, skin, fat);
        res.grids = {muscleAfter, fat, skin};
        finalEnvelope = meshFromLevelSet(*envelopeAfter);
    } else {
        envelopeAfter->setName(muscle->getName());
        envelopeAfter->insertMeta(*muscle);
        res.grids = {envelopeAfter};
    }
    for (const auto& g : r.ufuGrids) res.grids.push_back(g);
    res.envelopeMesh = finalEnvelope;
    phaseDone(&PostureTiming::layers);

    // The report.
    const Eigen::Matrix3d R =
        rotationBetween(ufu.front()->transform(), r.ufuGrids.front()->transform());
    const Eigen::AngleAxisd aa(R);
    const Eigen::Vector3d axis(io.rotationAxis[0], io.rotationAxis[1], io.rotationAxis[2]);
    const double about = aa.angle() * (aa.axis().dot(axis) >= 0.0 ? 1.0 : -1.0) * 180.0 / M_PI;
    const double deviation = std::acos(std::min(1.0, std::abs(aa.axis().dot(axis)))) * 180.0 / M_PI;
    for (std::size_t i = 0; i < ufu.size(); ++i)
        if (tissueIdOf(*ufu[i]) == tissue::kFetalBody) {
            const auto fb = openvdb::gridPtrCast<openvdb::FloatGrid>(ufu[i]);
            const auto fa = openvdb::gridPtrCast<openvdb::FloatGrid>(r.ufuGrids[i]);
            if (!fb || !fa) break;
            // The turned fetus is the same tree under the turned transform: its surface is the
            // supine one mapped through both transforms, not meshed again.
            const TriangleMesh supine = meshFromLevelSet(*fb);
            TriangleMesh standing = supine;
            tbb::parallel_for(std::size_t(0), standing.points.size(), [&](std::size_t k) {
                standing.points[k] = openvdb::Vec3s(
                    fa->indexToWorld(fb->worldToIndex(openvdb::Vec3d(supine.points[k]))));
            });
            const double b = leastDistance(envelopeBefore, supine);
            const double a = leastDistance(finalEnvelope, standing);
            rep.fetusToSkinMm = PostureFetusToSkin{.beforeMm = b, .afterMm = a};
            break;
        }
    rep.angleDeg = o.angleDeg;
    rep.axis = io.rotationAxis;
    rep.pivot = io.rotationPivot;
    rep.ufuRotation = {.angleDeg = aa.angle() * 180.0 / M_PI,
                       .aboutAxisDeg = about,
                       .axisDeviationDeg = deviation};
    rep.leastWallMarginMm = r.report.leastWallMarginMm;
    rep.bodyVolumeBeforeMl = enclosedVolume(envelopeBefore) * 1e-3;
    rep.bodyVolumeAfterMl = enclosedVolume(finalEnvelope) * 1e-3;
    rep.envelopeClosed = analyzeMesh(finalEnvelope).closed;
    rep.layered = layered;
    rep.insertion = r.report;
    phaseDone(&PostureTiming::measurements);
    rep.seconds = secondsSince(t0);
    return res;
}

nlohmann::json toJson(const PostureReport& r) {
    nlohmann::json fetus = nullptr, fat = nullptr;
    if (const auto& f = r.fetusToSkinMm)
        fetus = {
            {"before", f->beforeMm}, {"after", f->afterMm}, {"change", f->afterMm - f->beforeMm}};
    if (const auto& f = r.fatSettling) {
        fat = toJson(f->layer);
        fat["load_change_mm_s2"] = io::vec3Json(f->loadChangeMmS2);
    }
    const PostureTiming& t = r.timingSeconds;
    nlohmann::json timing = {{"envelope", t.envelope},
                             {"insertion", t.insertion},
                             {"muscle_pull_back", t.musclePullBack},
                             {"layers", t.layers},
                             {"measurements", t.measurements}};
    if (t.fatSettling) timing["fat_settling"] = *t.fatSettling;
    return {{"angle_deg", r.angleDeg},
            {"axis", io::vec3Json(r.axis)},
            {"pivot", io::vec3Json(r.pivot)},
            {"sign_convention",
             "right-handed about the axis from the right to the left femoral "
             "head: the fundus moves anteriorly and inferiorly"},
            {"ufu_rotation",
             {{"angle_deg", r.ufuRotation.angleDeg},
              {"about_axis_deg", r.ufuRotation.aboutAxisDeg},
              {"axis_deviation_deg", r.ufuRotation.axisDeviationDeg}}},
            {"least_wall_margin_mm", r.leastWallMarginMm},
            {"fetus_to_skin_mm", fetus},
            {"body_volume_ml", {{"before", r.bodyVolumeBeforeMl}, {"after", r.bodyVolumeAfterMl}}},
            {"envelope_closed", r.envelopeClosed},
            {"layered", r.layered},
            {"fat_settling", fat},
            {"insertion", body::toJson(r.insertion)},
            {"timing_seconds", timing},
            {"seconds", r.seconds}};
}

}  // namespace femo::fat
