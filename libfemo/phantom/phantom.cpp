// buildPhantom(): validation, the seeded draws, the modality's uterofetal unit, the
// acquisition over it and the report; the option parsers and the Phantom queries.
#include "libfemo/phantom/phantom.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/text.h"
#include "libfemo/phantom/phantom_build.h"

namespace femo::phantom {

using namespace femo::shape;

// ---- parsing -------------------------------------------------------------------------------
Modality parseModality(const std::string& s) {
    if (s == "mri") return Modality::Mri;
    if (s == "us") return Modality::Us;
    throw InvalidInput(Subject::parameter("modality"),
                       "unknown modality '" + s + "' (expected mri or us)");
}
Presentation parsePresentation(const std::string& s) {
    if (s == "cephalic") return Presentation::Cephalic;
    if (s == "breech") return Presentation::Breech;
    if (s == "transverse") return Presentation::Transverse;
    throw InvalidInput(
        Subject::parameter("presentation"),
        "unknown presentation '" + s + "' (expected cephalic, breech or transverse)");
}
PlacentaSite parsePlacentaSite(const std::string& s) {
    if (s == "anterior") return PlacentaSite::Anterior;
    if (s == "posterior") return PlacentaSite::Posterior;
    if (s == "fundal") return PlacentaSite::Fundal;
    if (s == "left") return PlacentaSite::Left;
    if (s == "right") return PlacentaSite::Right;
    throw InvalidInput(
        Subject::parameter("placenta"),
        "unknown placenta site '" + s + "' (expected anterior, posterior, fundal, left or right)");
}
BladderState parseBladderState(const std::string& s) {
    if (s == "empty") return BladderState::Empty;
    if (s == "full") return BladderState::Full;
    throw InvalidInput(Subject::parameter("maternalBladder"),
                       "unknown bladder state '" + s + "' (expected empty or full)");
}
std::string toString(Modality m) {
    return m == Modality::Mri ? "mri" : "us";
}
std::string toString(Presentation p) {
    return p == Presentation::Cephalic ? "cephalic"
           : p == Presentation::Breech ? "breech"
                                       : "transverse";
}
std::string toString(PlacentaSite p) {
    switch (p) {
        case PlacentaSite::Anterior:
            return "anterior";
        case PlacentaSite::Posterior:
            return "posterior";
        case PlacentaSite::Fundal:
            return "fundal";
        case PlacentaSite::Left:
            return "left";
        case PlacentaSite::Right:
            return "right";
    }
    return "anterior";
}
std::string toString(BladderState b) {
    return b == BladderState::Empty ? "empty" : "full";
}

// ---- Phantom queries -----------------------------------------------------------------------
int Phantom::labelAt(const Vec3d& p) const {
    return labelAtExcluding(p, -1);
}

int Phantom::labelAtExcluding(const Vec3d& p, int excluded) const {
    if (fieldOfView && fieldOfView->distance(p) > 0.0) return 0;
    for (const auto& t : tissues) {
        if (t.id == excluded) continue;
        if (distanceToBox(t.shape->bounds(), p) > 0.0) continue;
        if (t.shape->distance(p) < 0.0) return t.id;
    }
    return 0;
}

const TissueShape* Phantom::tissue(int id) const {
    for (const auto& t : tissues) {
        if (t.id == id) return &t;
    }
    return nullptr;
}

// ---- building ------------------------------------------------------------------------------
namespace {

using nlohmann::json;

/// @throw femo::InvalidInput naming the PhantomOptions field that is out of range
void validate(const PhantomOptions& o) {
    if (!std::isfinite(o.gaWeeks))
        throw InvalidInput(Subject::parameter("gaWeeks"), "gestational age is not a number");
    if (o.modality == Modality::Mri && (o.gaWeeks < 24.0 || o.gaWeeks > 40.0)) {
        throw InvalidInput(Subject::parameter("gaWeeks"),
                           "gestational age " + formatNumber(o.gaWeeks) +
                               " weeks is outside the MRI range 24-40 weeks");
    }
    if (o.modality == Modality::Us && (o.gaWeeks < 6.0 || o.gaWeeks > 13.0)) {
        throw InvalidInput(Subject::parameter("gaWeeks"),
                           "gestational age " + formatNumber(o.gaWeeks) +
                               " weeks is outside the ultrasound range 6-13 weeks");
    }
    if (!(o.variation >= 0.0 && o.variation <= 2.0)) {
        throw InvalidInput(Subject::parameter("variation"),
                           "must be between 0 and 2 (chart z-score SD)");
    }
    for (int k = 0; k < 3; ++k) {
        if (o.spacingMm[k] < 0.0 || (o.spacingMm[k] > 0.0 && o.spacingMm[k] < 0.05) ||
            o.spacingMm[k] > 20.0) {
            throw InvalidInput(Subject::parameter("spacingMm"),
                               "spacing must be 0 (default) or between 0.05 and 20 mm");
        }
    }
    if (std::abs(o.obliqueXDeg) > 60.0)
        throw InvalidInput(Subject::parameter("obliqueXDeg"),
                           "oblique angles must be within +/-60 degrees");
    if (std::abs(o.obliqueYDeg) > 60.0)
        throw InvalidInput(Subject::parameter("obliqueYDeg"),
                           "oblique angles must be within +/-60 degrees");
    if (!(o.truthVoxelMm >= 0.05 && o.truthVoxelMm <= 5.0) || o.truthMaxVoxelMm < o.truthVoxelMm) {
        throw InvalidInput(Subject::parameter("truthVoxelMm"),
                           "truth voxel must be 0.05-5 mm and not above the maximum");
    }
    if (o.truthHalfWidthVoxels < 3.0f)
        throw InvalidInput(Subject::parameter("truthHalfWidthVoxels"),
                           "narrow band must be >= 3 voxels");
    if (o.fovMarginMm < 0.0 || o.fovMarginMm > 200.0)
        throw InvalidInput(Subject::parameter("fovMarginMm"), "must be 0-200 mm");
    const auto& r = o.realism;
    if (!(r.boundaryNoise >= 0.0 && r.boundaryNoise <= 1.0)) {
        throw InvalidInput(Subject::parameter("realism.boundaryNoise"),
                           "boundary noise is a probability (0-1)");
    }
    if (r.islands < 0 || r.islands > 10000)
        throw InvalidInput(Subject::parameter("realism.islands"), "the count must be 0-10000");
    if (r.holes < 0 || r.holes > 10000)
        throw InvalidInput(Subject::parameter("realism.holes"), "the count must be 0-10000");
    if (r.missingSlab < 0 || r.missingSlab > 1000)
        throw InvalidInput(Subject::parameter("realism.missingSlab"),
                           "the slab must be 0-1000 slices");
}

/// The report's "parameters": the options as given.
json parametersJson(const PhantomOptions& o) {
    return {{"ga_weeks", o.gaWeeks},
            {"modality", toString(o.modality)},
            {"presentation", toString(o.presentation)},
            {"placenta", toString(o.placenta)},
            {"maternal_bladder", toString(o.maternalBladder)},
            {"twins", o.twins},
            {"seed", o.seed},
            {"variation_z_sd", o.variation},
            {"oblique_deg", {o.obliqueXDeg, o.obliqueYDeg}},
            {"fov_margin_mm", o.fovMarginMm},
            {"truth_voxel_mm", o.truthVoxelMm},
            {"truth_max_voxel_mm", o.truthMaxVoxelMm},
            {"truth_max_band_voxels", o.truthMaxBandVoxels},
            {"truth_half_width_voxels", o.truthHalfWidthVoxels},
            {"realism",
             {{"boundary_noise", o.realism.boundaryNoise},
              {"islands", o.realism.islands},
              {"holes", o.realism.holes},
              {"missing_slab", o.realism.missingSlab}}}};
}

}  // namespace

Phantom buildPhantom(const PhantomOptions& o, const TissueTable& table) {
    validate(o);
    Phantom ph;
    ph.options = o;
    json rep;
    rep["format"] = "femo phantom 1";
    rep["parameters"] = parametersJson(o);

    const detail::MaternalPelvis pelvis;
    ph.landmarks.points["femoral_head_left"] = pelvis.femoralHeadLeft;
    ph.landmarks.points["femoral_head_right"] = pelvis.femoralHeadRight;
    ph.landmarks.points["l3_l4_disc"] = pelvis.l3l4Disc;

    detail::ZScoreDraws draws(o.seed, o.variation);
    const BBoxd fovRegion = o.modality == Modality::Mri
                                ? detail::buildMriUnit(o, table, pelvis, draws, ph, rep)
                                : detail::buildUsUnit(o, table, draws, ph, rep);

    // order: priority (highest first), then id
    std::stable_sort(ph.tissues.begin(), ph.tissues.end(),
                     [](const TissueShape& a, const TissueShape& b) {
                         return a.priority != b.priority ? a.priority > b.priority : a.id < b.id;
                     });

    detail::Acquisition acq = detail::acquisitionGeometry(o, fovRegion);
    ph.geometry = acq.geometry;
    ph.fieldOfView = std::move(acq.fieldOfView);
    rep["geometry"] = detail::geometryJson(ph.geometry);
    json tj = json::array();
    for (const auto& t : ph.tissues)
        tj.push_back({{"id", t.id}, {"name", t.name}, {"priority", t.priority}});
    rep["tissues"] = tj;
    // the maternal landmarks must lie inside the field of view (MRI; the first-trimester
    // field of view covers the sac only)
    if (o.modality == Modality::Mri) {
        for (const char* n : io::kMaternalLandmarks) {
            const Vec3d& p = ph.landmarks.at(n);
            if (ph.fieldOfView->distance(p) > 0.0)
                throw SolverError(Subject::object("phantom"), std::string(n) + " outside the FOV");
        }
    }
    ph.report = rep;
    return ph;
}

}  // namespace femo::phantom
