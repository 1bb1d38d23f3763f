#include "libfemo/phantom/phantom.h"

#include <openvdb/tools/Prune.h>
#include <openvdb/tools/SignedFloodFill.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <set>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "libfemo/phantom/fetus_shape.h"
#include "libfemo/phantom/growth.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/shape/measure.h"

namespace femo::phantom {

using namespace femo::shape;

namespace {

using nlohmann::json;
using openvdb::Coord;

// ---- deterministic random numbers (portable: no std:: distributions) ------------------------
std::uint64_t splitmix(std::uint64_t& s) {
    std::uint64_t z = (s += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}
struct Rng {
    std::uint64_t state;
    explicit Rng(std::uint64_t seed) : state(seed * 0x2545F4914F6CDD1DULL + 12345) {}
    double uniform() { return static_cast<double>(splitmix(state) >> 11) * 0x1.0p-53; }
    /// Box-Muller standard normal.
    double normal() {
        double u1 = uniform();
        if (u1 < 1e-300) u1 = 1e-300;
        const double u2 = uniform();
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
    }
    int below(int n) { return static_cast<int>(uniform() * n) % std::max(1, n); }
};
std::uint64_t hashCoord(std::uint64_t seed, const Coord& c, std::uint64_t salt) {
    std::uint64_t s = seed ^ (salt * 0x9E3779B97F4A7C15ULL);
    s ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(c.x())) * 0xC2B2AE3D27D4EB4FULL;
    splitmix(s);
    s ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(c.y())) * 0x165667B19E3779F9ULL;
    splitmix(s);
    s ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(c.z())) * 0x27D4EB2F165667C5ULL;
    return splitmix(s);
}
double hashUniform(std::uint64_t seed, const Coord& c, std::uint64_t salt) {
    return static_cast<double>(hashCoord(seed, c, salt) >> 11) * 0x1.0p-53;
}

// chart value at z-score z (asymmetric bands)
double atZ(const growth::ChartValue& v, double z) {
    return z >= 0.0 ? v.median + z * (v.p95 - v.median) / 1.6448536269514722
                    : v.median + z * (v.median - v.p5) / 1.6448536269514722;
}
json chartJson(double value, const growth::ChartValue& c, const char* source) {
    return json{{"value", value},     {"chart_median", c.median},           {"chart_p5", c.p5},
                {"chart_p95", c.p95}, {"within_p5_p95", c.contains(value)}, {"source", source}};
}
json vecJson(const Vec3d& v) {
    return json::array({v[0], v[1], v[2]});
}

double supportAlong(const Mat3d& r, const Vec3d& semi, const Vec3d& n) {
    // support function of an ellipsoid (rotation r, semi-axes) in the world direction n
    double s = 0.0;
    for (int k = 0; k < 3; ++k) {
        const double c = (n[0] * r(0, k) + n[1] * r(1, k) + n[2] * r(2, k)) * semi[k];
        s += c * c;
    }
    return std::sqrt(s);
}

// point of the ellipsoid surface hit by the ray from its centre along the local direction d,
// and the outward normal there (local frame)
void ellipsoidWallPoint(const Vec3d& semi, const Vec3d& d, Vec3d& point, Vec3d& normal) {
    const Vec3d u = d.unitSafe();
    double q = 0.0;
    for (int k = 0; k < 3; ++k) q += (u[k] / semi[k]) * (u[k] / semi[k]);
    point = u / std::sqrt(q);
    normal = Vec3d(point[0] / (semi[0] * semi[0]), point[1] / (semi[1] * semi[1]),
                   point[2] / (semi[2] * semi[2]))
                 .unitSafe();
}

Vec3d placentaDirection(PlacentaSite s) {
    switch (s) {
        case PlacentaSite::Anterior:
            return Vec3d(0, -1, 0);
        case PlacentaSite::Posterior:
            return Vec3d(0, 1, 0);
        case PlacentaSite::Fundal:
            return Vec3d(0, 0, 1);
        case PlacentaSite::Left:
            return Vec3d(1, 0, 0);
        case PlacentaSite::Right:
            return Vec3d(-1, 0, 0);
    }
    return Vec3d(0, -1, 0);
}

// fetus local (x left, y dorsal, z cranial) -> uterus local (x maternal left, y posterior,
// z long axis) for a presentation
Mat3d presentationRotation(Presentation p) {
    Vec3d xf, yf, zf;
    const double c = std::cos(M_PI / 6.0), s = std::sin(M_PI / 6.0);
    switch (p) {
        case Presentation::Cephalic:  // vertex down, back to the mother's left-anterior (LOA)
            zf = Vec3d(0, 0, -1);
            yf = Vec3d(c, -s, 0);
            break;
        case Presentation::Breech:  // head in the fundus, back left-anterior
            zf = Vec3d(0, 0, 1);
            yf = Vec3d(c, -s, 0);
            break;
        case Presentation::Transverse:  // head to the mother's left, back anterior
            zf = Vec3d(1, 0, 0);
            yf = Vec3d(0, -1, 0);
            break;
    }
    xf = yf.cross(zf);
    Mat3d m;
    for (int i = 0; i < 3; ++i) {
        m(i, 0) = xf[i];
        m(i, 1) = yf[i];
        m(i, 2) = zf[i];
    }
    return m;
}

// points on the surface of a shape, about @a h apart: grid points of the narrow band projected
// onto the zero set along the (numerical) gradient (for containment fits)
std::vector<Vec3d> surfacePoints(const Shape& shape, double h) {
    std::vector<Vec3d> pts;
    const BBoxd b = shape.bounds();
    const double e = 1e-3 * h;
    for (double z = b.min()[2] + 0.5 * h; z < b.max()[2]; z += h) {
        for (double y = b.min()[1] + 0.5 * h; y < b.max()[1]; y += h) {
            for (double x = b.min()[0] + 0.5 * h; x < b.max()[0]; x += h) {
                Vec3d p(x, y, z);
                double d = shape.distance(p);
                if (std::abs(d) > 0.5 * h) continue;
                for (int it = 0; it < 3 && std::abs(d) > 1e-4 * h; ++it) {
                    Vec3d g;
                    for (int k = 0; k < 3; ++k) {
                        Vec3d a = p, c = p;
                        a[k] += e;
                        c[k] -= e;
                        g[k] = (shape.distance(a) - shape.distance(c)) / (2 * e);
                    }
                    const double gl = g.lengthSqr();
                    if (gl < 1e-12) break;
                    p -= g * (d / gl);
                    d = shape.distance(p);
                }
                pts.push_back(p);
            }
        }
    }
    return pts;
}

// Quadratic Bezier tube of radius r through a -> c -> b, as a union of capsules.
ShapePtr cordTube(const Vec3d& a, const Vec3d& c, const Vec3d& b, double r, int segs = 16) {
    std::vector<ShapePtr> caps;
    auto at = [&](double t) {
        return a * ((1 - t) * (1 - t)) + c * (2 * t * (1 - t)) + b * (t * t);
    };
    for (int i = 0; i < segs; ++i)
        caps.push_back(capsule(at(double(i) / segs), at(double(i + 1) / segs), r));
    return unite(caps);
}

const std::array<const char*, 9> kOrganNames{"body",  "brain", "csf",     "spine",  "eyes",
                                             "lungs", "heart", "stomach", "bladder"};

struct FetusBuild {
    FetusParams params;
    FetusGeometry geom;
    json biometry;
    double massG = 0.0;
    double volumeMl = 0.0;
};

// draws of one fetus' biometry (MRI ages)
struct MriDraw {
    double zHc, zBpd, zAc, zFl;
};

}  // namespace

// ---- parsing -------------------------------------------------------------------------------
Modality parseModality(const std::string& s) {
    if (s == "mri") return Modality::Mri;
    if (s == "us") return Modality::Us;
    throw InvalidInput("--modality", "unknown modality '" + s + "' (expected mri or us)");
}
Presentation parsePresentation(const std::string& s) {
    if (s == "cephalic") return Presentation::Cephalic;
    if (s == "breech") return Presentation::Breech;
    if (s == "transverse") return Presentation::Transverse;
    throw InvalidInput("--presentation", "unknown presentation '" + s +
                                             "' (expected cephalic, breech or transverse)");
}
PlacentaSite parsePlacentaSite(const std::string& s) {
    if (s == "anterior") return PlacentaSite::Anterior;
    if (s == "posterior") return PlacentaSite::Posterior;
    if (s == "fundal") return PlacentaSite::Fundal;
    if (s == "left") return PlacentaSite::Left;
    if (s == "right") return PlacentaSite::Right;
    throw InvalidInput("--placenta", "unknown placenta site '" + s +
                                         "' (expected anterior, posterior, fundal, left or right)");
}
BladderState parseBladderState(const std::string& s) {
    if (s == "empty") return BladderState::Empty;
    if (s == "full") return BladderState::Full;
    throw InvalidInput("--maternal-bladder",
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

void validate(const PhantomOptions& o) {
    if (!std::isfinite(o.gaWeeks)) throw InvalidInput("--ga", "gestational age is not a number");
    if (o.modality == Modality::Mri && (o.gaWeeks < 24.0 || o.gaWeeks > 40.0)) {
        throw InvalidInput("--ga", "gestational age " + std::to_string(o.gaWeeks) +
                                       " weeks is outside the MRI range 24-40 weeks");
    }
    if (o.modality == Modality::Us && (o.gaWeeks < 6.0 || o.gaWeeks > 13.0)) {
        throw InvalidInput("--ga", "gestational age " + std::to_string(o.gaWeeks) +
                                       " weeks is outside the ultrasound range 6-13 weeks");
    }
    if (!(o.variation >= 0.0 && o.variation <= 2.0)) {
        throw InvalidInput("--variation", "must be between 0 and 2 (chart z-score SD)");
    }
    for (int k = 0; k < 3; ++k) {
        if (o.spacingMm[k] < 0.0 || (o.spacingMm[k] > 0.0 && o.spacingMm[k] < 0.05) ||
            o.spacingMm[k] > 20.0) {
            throw InvalidInput("--spacing",
                               "spacing must be 0 (default) or between 0.05 and 20 mm");
        }
    }
    if (std::abs(o.obliqueXDeg) > 60.0 || std::abs(o.obliqueYDeg) > 60.0) {
        throw InvalidInput("--oblique", "oblique angles must be within +/-60 degrees");
    }
    if (!(o.truthVoxelMm >= 0.05 && o.truthVoxelMm <= 5.0) || o.truthMaxVoxelMm < o.truthVoxelMm) {
        throw InvalidInput("--truth-voxel",
                           "truth voxel must be 0.05-5 mm and not above the maximum");
    }
    if (o.truthHalfWidthVoxels < 3.0f)
        throw InvalidInput("--truth-band", "narrow band must be >= 3 voxels");
    if (o.fovMarginMm < 0.0 || o.fovMarginMm > 200.0)
        throw InvalidInput("--fov-margin", "must be 0-200 mm");
    const auto& r = o.realism;
    if (!(r.boundaryNoise >= 0.0 && r.boundaryNoise <= 1.0)) {
        throw InvalidInput("--noise", "boundary noise is a probability (0-1)");
    }
    if (r.islands < 0 || r.islands > 10000 || r.holes < 0 || r.holes > 10000 || r.missingSlab < 0 ||
        r.missingSlab > 1000) {
        throw InvalidInput("--islands/--holes/--missing-slab",
                           "counts must be 0-10000 (slab 0-1000)");
    }
}

void addTissue(Phantom& ph, const TissueTable& table, int id, ShapePtr shape) {
    const Tissue* t = table.byId(id);
    if (!t) throw InvalidInput(table.source(), "tissue table lacks id " + std::to_string(id));
    ph.tissues.push_back({id, t->name, t->priority, std::move(shape)});
}

double tissueDensity(const TissueTable& table, int id) {
    const Tissue* t = table.byId(id);
    return t ? t->densityKgM3 / 1000.0 : 1.0;  // g/ml
}

// Sizes one fetus (MRI ages) and fits its thickness to the Hadlock 1985 weight.
FetusBuild sizeMriFetus(double ga, const MriDraw& z, bool organs, double densityGml) {
    FetusBuild fb;
    const auto cBpd = growth::biparietalDiameter(ga), cHc = growth::headCircumference(ga);
    const auto cAc = growth::abdominalCircumference(ga), cFl = growth::femurLength(ga);
    FetusParams& p = fb.params;
    p.gaWeeks = ga;
    p.hc = atZ(cHc, z.zHc);
    p.bpd = atZ(cBpd, z.zBpd);
    p.ac = atZ(cAc, z.zAc);
    p.fl = atZ(cFl, z.zFl);
    p.flexionDeg = 60.0;
    p.organs = organs;
    p.blendMm = std::clamp(0.05 * p.bpd, 1.5, 5.0);
    // trunk: crown-rump ~ 0.67 crown-heel (Haase) minus the head above C1 and the rump
    const double hz = 0.82 * 0.5 * (p.hc / M_PI * 1.2);  // rough, refined below by CRL check
    p.spineLength = std::max(40.0, (0.67 * growth::crownHeelLength(ga) - 1.72 * hz) / 1.21);
    // thickness fit: fetal mass (volume x density) = Hadlock 1985 EFW of the drawn biometry
    const double target = growth::hadlockEfw(p.hc, p.ac, p.fl) / densityGml;  // ml
    const double h = std::max(1.0, p.bpd / 24.0);
    double s = 1.0;
    for (int it = 0; it < 4; ++it) {
        p.softScale = s;
        const FetusGeometry g = buildFetus(p);
        const double v = sampledVolume(*g.body, h) / 1000.0;
        const double next = std::clamp(s * std::pow(target / v, 1.0 / 1.7), 0.8, 1.6);
        if (std::abs(next - s) < 1e-3) break;
        s = next;
    }
    p.softScale = s;
    return fb;
}

}  // namespace

Phantom buildPhantom(const PhantomOptions& o, const TissueTable& table) {
    validate(o);
    Phantom ph;
    ph.options = o;
    Rng rng(o.seed);
    auto draw = [&] { return std::clamp(rng.normal() * o.variation, -1.2, 1.2); };
    const double ga = o.gaWeeks;
    const int nFetus = o.twins ? 2 : 1;
    json rep;
    rep["format"] = "femo phantom 1";
    rep["parameters"] = {{"ga_weeks", ga},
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

    // Maternal pelvis landmarks (world LPS mm; origin between the femoral heads). Femoral-head
    // centres ~170 mm apart; L3/L4 disc ~140 mm above and 35 mm behind them.
    const Vec3d fhL(85.0, 0.0, 0.0), fhR(-85.0, 0.0, 0.0), l34(0.0, 35.0, 140.0);
    ph.landmarks.points["femoral_head_left"] = fhL;
    ph.landmarks.points["femoral_head_right"] = fhR;
    ph.landmarks.points["l3_l4_disc"] = l34;

    const int fetalBase[2] = {20, 40};
    const Vec3d dP = placentaDirection(o.placenta);
    BBoxd fovRegion;
    Vec3d uterusCentre;
    Mat3d uterusRot;

    if (o.modality == Modality::Mri) {
        // ---- fetuses ----------------------------------------------------------------------
        std::vector<FetusBuild> fetuses(nFetus);
        const double rho = tissueDensity(table, 20);
        for (int f = 0; f < nFetus; ++f) {
            MriDraw z;
            z.zHc = draw();
            z.zBpd = std::clamp(0.8 * z.zHc + 0.6 * draw(), -1.2, 1.2);
            z.zAc = draw();
            z.zFl = draw();
            fetuses[f] = sizeMriFetus(ga, z, true, rho);
        }
        const double zAf = draw();
        const auto cAf = growth::amnioticFluidVolume(ga);
        const double afTarget = atZ(cAf, zAf) * nFetus;  // ml (twins: per sac)
        const auto cPl = growth::placentalWeight(ga);
        const double plTarget = cPl.median * nFetus / tissueDensity(table, 11);  // ml
        const double plThick = growth::placentalThickness(ga);
        const double wall = growth::uterineWallThickness(ga);

        // ---- uterus -------------------------------------------------------------------------
        // The cavity wraps the fetus as a real uterus does: the smooth union of an ellipsoid of
        // the preferred proportions with the fetus dilated by a fluid margin, the ellipsoid
        // sized so that the cavity holds fetus + amniotic fluid (chart) + placenta (chart).
        const bool transverse = o.presentation == Presentation::Transverse;
        Vec3d ratio = transverse ? Vec3d(1.0, 0.70, 0.80) : Vec3d(0.72, 0.62, 1.0);
        if (o.twins) ratio = transverse ? Vec3d(1.0, 0.80, 1.0) : Vec3d(1.0, 0.78, 1.0);
        const Vec3d split = transverse ? Vec3d(0, 0, 1) : Vec3d(1, 0, 0);
        const Mat3d rp = presentationRotation(o.presentation);
        // placenta caps (uterus frame): one per sac, on the requested wall
        auto placentaDirs = [&]() {
            std::vector<Vec3d> dirs;
            if (!o.twins) {
                dirs.push_back(dP);
            } else if (std::abs(dP.dot(split)) > 0.5) {
                dirs.push_back(split);
                dirs.push_back(-split);
            } else {
                dirs.push_back((dP + split * 0.55).unitSafe());
                dirs.push_back((dP - split * 0.55).unitSafe());
            }
            return dirs;
        }();
        std::vector<Rigid> placeU(nFetus);
        std::vector<FetusGeometry> inU(nFetus);  // fetuses in the uterus frame
        double fetalVolume = 0.0;
        for (int f = 0; f < nFetus; ++f) {
            const FetusGeometry g0 = buildFetus(fetuses[f].params);
            fetalVolume +=
                sampledVolume(*g0.body, std::max(1.0, fetuses[f].params.bpd / 28.0)) / 1000.0;
            const BBoxd b = g0.body->bounds();
            const Vec3d c = (b.min() + b.max()) * 0.5;
            Vec3d off = -dP * (plThick + std::max(4.0, 0.10 * fetuses[f].params.bpd));
            // twins face each other: the second fetus is the mirror image of the first's
            // orientation across the split plane (its back to the other side)
            Mat3d rf = rp;
            if (o.twins && f == 1) {
                const Mat3d mirror =
                    Mat3d::identity() -
                    2.0 * Mat3d(split[0] * split[0], split[0] * split[1], split[0] * split[2],
                                split[1] * split[0], split[1] * split[1], split[1] * split[2],
                                split[2] * split[0], split[2] * split[1], split[2] * split[2]);
                rf = mirror * rp;
                for (int i = 0; i < 3; ++i) rf(i, 0) = -rf(i, 0);  // keep it a rotation
            }
            if (o.twins) {
                // each fetus in its own half: its surface 3 mm clear of the split plane
                double lo = 1e30, hi = -1e30;
                for (const Vec3d& p :
                     surfacePoints(*g0.body, std::max(1.0, fetuses[f].params.bpd / 15.0))) {
                    const double v = (rf * (p - c)).dot(split);
                    lo = std::min(lo, v);
                    hi = std::max(hi, v);
                }
                off = off - split * split.dot(off) +
                      (f == 0 ? split * (3.0 - lo) : split * (-3.0 - hi));
            }
            placeU[f].rotation = rf;
            placeU[f].translation = off - rf * c;
            inU[f] = buildFetus(fetuses[f].params, placeU[f]);
        }
        const double cavTarget = fetalVolume + afTarget + plTarget;  // ml
        const double fluidMargin = std::max(4.0, 0.10 * fetuses[0].params.bpd);
        const double blend = 0.35 * fetuses[0].params.bpd;
        std::vector<ShapePtr> wrapped;
        for (int f = 0; f < nFetus; ++f) wrapped.push_back(offset(inU[f].body, fluidMargin));
        auto cavityAt = [&](double sc, const Rigid& w) {
            std::vector<ShapePtr> parts{ellipsoid(w.translation, w.rotation, ratio * sc)};
            for (int f = 0; f < nFetus; ++f) {
                Rigid wf{w.rotation * placeU[f].rotation,
                         w.rotation * placeU[f].translation + w.translation};
                parts.push_back(offset(buildFetus(fetuses[f].params, wf).body, fluidMargin));
            }
            return smoothUnion(parts, blend);
        };
        auto localCavity = [&](double sc) {
            std::vector<ShapePtr> parts{ellipsoid(Vec3d(0.0), Mat3d::identity(), ratio * sc)};
            for (const auto& w : wrapped) parts.push_back(w);
            return smoothUnion(parts, blend);
        };
        const double hv = std::max(2.0, fetuses[0].params.bpd / 15.0);
        const double s0 =
            std::cbrt(cavTarget * 1000.0 / (4.0 / 3.0 * M_PI * ratio[0] * ratio[1] * ratio[2]));
        double lo = 0.25 * s0, hi = s0;
        while (sampledVolume(*localCavity(hi), hv) / 1000.0 < cavTarget) hi *= 1.2;
        for (int i = 0; i < 10; ++i) {
            const double mid = 0.5 * (lo + hi);
            (sampledVolume(*localCavity(mid), hv) / 1000.0 < cavTarget ? lo : hi) = mid;
        }
        const double sc = hi;
        const Vec3d ellSemi = ratio * sc;

        // ---- world placement: anteverted 12 degrees, against the spine, lowest point 20 mm
        // below the femoral heads (cervix in the true pelvis)
        const double alpha = 12.0 * M_PI / 180.0;
        uterusRot = rotationAbout(Vec3d(1, 0, 0), alpha);
        {
            auto outerL = offset(localCavity(sc), wall);
            double yMax = -1e30, zMin = 1e30;
            for (const Vec3d& p : surfacePoints(*outerL, hv)) {
                const Vec3d q = uterusRot * p;
                yMax = std::max(yMax, q[1]);
                zMin = std::min(zMin, q[2]);
            }
            const double yLimit = l34[1] - 20.0;  // anterior face of the lumbar vertebral bodies
            uterusCentre = Vec3d(0.0, yLimit - yMax, -20.0 - zMin);
        }
        const Rigid toWorld{uterusRot, uterusCentre};
        auto cavity = cavityAt(sc, toWorld);
        auto outer = offset(cavity, wall);
        // placenta: a lens (plano-convex cap) centred on the wall in the requested direction,
        // its radius corrected once so that its volume meets the chart
        std::vector<ShapePtr> placentas;
        std::vector<Vec3d> plInner;
        const double perPl = plTarget / placentaDirs.size();
        double plRadius = std::sqrt(3.0 * perPl * 1000.0 / (2.0 * M_PI * plThick)) * 1.15;
        for (int pass = 0; pass < 5; ++pass) {
            placentas.clear();
            plInner.clear();
            double vol = 0.0;
            for (const Vec3d& dl : placentaDirs) {
                const Vec3d d = uterusRot * dl;
                const double r = rayToSurface(*cavity, uterusCentre, d, 3.0 * ellSemi.length());
                const Vec3d wp = uterusCentre + d * r;
                Vec3d n;
                for (int k = 0; k < 3; ++k) {
                    Vec3d a = wp, b = wp;
                    a[k] += 0.01;
                    b[k] -= 0.01;
                    n[k] = cavity->distance(a) - cavity->distance(b);
                }
                n.normalize();
                auto lens = ellipsoid(wp, frameFromAxes(n, Vec3d(1, 0, 0)),
                                      Vec3d(plRadius, plRadius, plThick));
                placentas.push_back(intersect({lens, cavity}));
                plInner.push_back(wp - n * (0.6 * plThick));
                vol += sampledVolume(*placentas.back(), plThick / 8.0) / 1000.0;
            }
            if (pass < 4 && vol > 0.0) plRadius *= std::pow(plTarget / vol, 0.7);
        }

        // fetuses in the world
        std::vector<FetusGeometry> world(nFetus);
        for (int f = 0; f < nFetus; ++f) {
            Rigid w;
            w.rotation = uterusRot * placeU[f].rotation;
            w.translation = uterusRot * placeU[f].translation + uterusCentre;
            world[f] = buildFetus(fetuses[f].params, w);
        }
        // cords: a cubic Bezier from the placenta into the cavity, then out of the belly
        // along its normal to the umbilicus (stays in the fluid where the cavity allows)
        const double cordR = 0.5 * growth::cordDiameter(ga);
        std::vector<ShapePtr> cords;
        for (int f = 0; f < nFetus; ++f) {
            const std::size_t pi = std::min<std::size_t>(f, plInner.size() - 1);
            const Vec3d a = plInner[pi];
            const Vec3d b = world[f].umbilicus;
            const double D = (b - a).length();
            double tb = 0.0;
            for (double t = 2.0; t < 0.6 * D; t += 2.0) {
                if (cavity->distance(b + world[f].ventral * t) > -(cordR + 1.0)) break;
                tb = t;
            }
            const Vec3d p2 = b + world[f].ventral * tb;
            // first control point: of 26 directions, the one whose curve crosses the fewest
            // fetal or extra-cavity samples (then the shortest)
            Vec3d p1 = a + (uterusCentre - a).unitSafe() * (0.3 * D);
            double best = 1e30;
            for (int dx = -1; dx <= 1; ++dx) {
                for (int dy = -1; dy <= 1; ++dy) {
                    for (int dz = -1; dz <= 1; ++dz) {
                        if (!dx && !dy && !dz) continue;
                        const Vec3d c1 = a + Vec3d(dx, dy, dz).unitSafe() * (0.4 * D);
                        double bad = 0.0, len = 0.0;
                        Vec3d prev = a;
                        for (int i = 1; i <= 48; ++i) {
                            const double t = i / 48.0, u = 1.0 - t;
                            const Vec3d q = a * (u * u * u) + c1 * (3 * u * u * t) +
                                            p2 * (3 * u * t * t) + b * (t * t * t);
                            len += (q - prev).length();
                            prev = q;
                            if (i < 44 && world[f].body->distance(q) < cordR) bad += 1.0;
                            if (cavity->distance(q) > -cordR) bad += 1.0;
                        }
                        const double score = bad * 1e4 + len;
                        if (score < best) {
                            best = score;
                            p1 = c1;
                        }
                    }
                }
            }
            std::vector<ShapePtr> caps;
            auto at = [&](double t) {
                const double u = 1.0 - t;
                return a * (u * u * u) + p1 * (3 * u * u * t) + p2 * (3 * u * t * t) +
                       b * (t * t * t);
            };
            const int segs = 24;
            for (int i = 0; i < segs; ++i)
                caps.push_back(capsule(at(double(i) / segs), at(double(i + 1) / segs), cordR));
            cords.push_back(unite(caps));
        }

        // maternal body: a superquadric trunk (rounded-rectangle cross-sections) smoothly
        // joined to the belly (the uterus under a 20 mm abdominal wall)
        auto trunk = superquadric(Vec3d(0.0, 10.0, 150.0), Mat3d::identity(),
                                  Vec3d(165.0, 110.0, 420.0), 0.25, 0.7);
        auto belly = offset(outer, 20.0);
        auto maternal = smoothUnion({trunk, belly}, 40.0);
        // maternal bladder, antero-inferior to the lower uterine segment
        const bool full = o.maternalBladder == BladderState::Full;
        const Vec3d bSemi = full ? Vec3d(60.0, 40.0, 40.0) : Vec3d(30.0, 18.0, 18.0);
        Vec3d low;
        {
            const Vec3d d = uterusRot * Vec3d(0, 0, -1);
            low = uterusCentre + d * rayToSurface(*outer, uterusCentre, d, 4.0 * ellSemi.length());
        }
        const Vec3d bC = low + Vec3d(0.0, -(bSemi[1] + 8.0), -0.3 * bSemi[2] + 5.0);
        auto bladder = ellipsoid(bC, Mat3d::identity(), bSemi);

        // ---- tissues (ids of DESIGN.md) ----------------------------------------------------
        addTissue(ph, table, 1, maternal);
        addTissue(ph, table, 4, bladder);
        addTissue(ph, table, 10, outer);
        addTissue(ph, table, 11, unite(placentas));
        addTissue(ph, table, 12, subtract(cavity, placentas));
        addTissue(ph, table, 13, unite(cords));
        for (int f = 0; f < nFetus; ++f) {
            const int base = fetalBase[f];
            addTissue(ph, table, base, world[f].body);
            for (int k = 1; k < 9; ++k)
                addTissue(ph, table, base + k, world[f].organs.at(kOrganNames[k]));
        }

        // ---- landmarks and biometry --------------------------------------------------------
        json bio = json::object();
        for (int f = 0; f < nFetus; ++f) {
            const std::string pre = f == 0 ? "" : "fetus2_";
            for (const auto& [name, p] : world[f].landmarks) ph.landmarks.points[pre + name] = p;
            const FetusGeometry& g = world[f];
            const FetusParams& p = fetuses[f].params;
            const Section head =
                measureSection(*g.head, g.headCentre, g.headX, g.headY, 2.5 * p.bpd);
            const Section abd = measureSection(*g.trunk, g.abdomenCentre, g.abdomenX, g.abdomenY,
                                               1.5 * p.ac / M_PI);
            const double flMeas =
                (g.landmarks.at("femoral_head_l") - g.landmarks.at("knee_l")).length() / 1.10;
            const double efw = growth::hadlockEfw(head.perimeter, abd.perimeter, flMeas);
            // mass: the fetal body and organs with their table densities
            const double hv = std::max(0.6, p.bpd / 40.0);
            const double vBody = sampledVolume(*g.body, hv) / 1000.0;
            double mass = 0.0, vOrg = 0.0;
            for (int k = 1; k < 9; ++k) {
                const double v = sampledVolume(*g.organs.at(kOrganNames[k]), hv) / 1000.0;
                mass += v * tissueDensity(table, fetalBase[0] + k);
                vOrg += v;
            }
            mass += std::max(0.0, vBody - vOrg) * tissueDensity(table, 20);
            json b;
            b["bpd_mm"] = chartJson(head.diameterU, growth::biparietalDiameter(ga), "Hadlock 1984");
            b["ofd_mm"] = head.diameterV;
            b["hc_mm"] = chartJson(head.perimeter, growth::headCircumference(ga), "Hadlock 1984");
            b["ac_mm"] =
                chartJson(abd.perimeter, growth::abdominalCircumference(ga), "Hadlock 1984");
            b["fl_mm"] = chartJson(flMeas, growth::femurLength(ga), "Hadlock 1984");
            b["efw_g"] = chartJson(efw, growth::fetalWeight(ga),
                                   "Hadlock 1985 (HC, AC, FL) vs Hadlock 1991 weight standard");
            b["fetal_volume_ml"] = vBody;
            b["fetal_mass_g"] = mass;
            b["mass_vs_efw"] = mass / efw;
            b["soft_tissue_scale"] = p.softScale;
            b["spine_length_mm"] = p.spineLength;
            b["measured_on"] =
                "BPD/OFD/HC: central section of the head ellipsoid (with the face) in "
                "the plane of the head's transverse axes; AC: trunk section at the "
                "abdomen centre; FL: hip-knee joint distance / 1.10";
            bio[f == 0 ? "fetus1" : "fetus2"] = b;
        }
        rep["biometry"] = bio;
        const double cavMl = sampledVolume(*cavity, hv * 0.75) / 1000.0;
        const double h = std::max(1.0, plThick / 6.0);
        double plMl = 0.0;
        for (const auto& pl : placentas) plMl += sampledVolume(*pl, h) / 1000.0;
        double fetMl = 0.0;
        for (const auto& b : bio) fetMl += b["fetal_volume_ml"].get<double>();
        const double fundus = uterusCentre[2] + rayToSurface(*outer, uterusCentre, Vec3d(0, 0, 1),
                                                             4.0 * ellSemi.length());
        rep["uterus"] = {
            {"ellipsoid_semi_axes_mm", vecJson(ellSemi)},
            {"fluid_margin_mm", fluidMargin},
            {"blend_mm", blend},
            {"wall_thickness_mm", wall},
            {"centre_mm", vecJson(uterusCentre)},
            {"anteversion_deg", 12.0},
            {"cavity_volume_ml", cavMl},
            {"cavity_target_ml", cavTarget},
            {"cavity_model",
             "smooth union of an ellipsoid and the fetus dilated by the fluid margin"},
            {"symphysis_fundal_height_estimate_mm",
             chartJson(fundus + 25.0, growth::symphysisFundalHeight(ga),
                       "McDonald's rule; vertical fundus height above the symphysis "
                       "(taken 25 mm below the femoral heads), a straight-line estimate")}};
        rep["volumes_ml"] = {
            {"amniotic_fluid", chartJson((cavMl - plMl - fetMl) / nFetus, cAf,
                                         "Brace & Wolf 1989 (approximate means); per sac")},
            {"amniotic_fluid_note", "cavity minus placenta and fetal volume (cord not subtracted)"},
            {"placenta",
             chartJson(plMl / nFetus, cPl, "Pinar et al. 1996 placental weight (per placenta)")},
            {"placenta_thickness_mm", plThick},
            {"maternal_bladder", 4.0 / 3.0 * M_PI * bSemi[0] * bSemi[1] * bSemi[2] / 1000.0}};
        rep["cord"] = {{"diameter_mm", 2.0 * cordR}};

        // ---- field of view: uterus, bladder and the maternal landmarks --------------------
        fovRegion = outer->bounds();
        fovRegion.expand(bladder->bounds());
        for (const auto& n : {fhL, fhR, l34})
            fovRegion.expand(BBoxd(n - Vec3d(20.0), n + Vec3d(20.0)));
        fovRegion =
            BBoxd(fovRegion.min() - Vec3d(o.fovMarginMm), fovRegion.max() + Vec3d(o.fovMarginMm));
    } else {
        // ---- first trimester (3-D ultrasound) ----------------------------------------------
        const auto cCrl = growth::crownRumpLength(ga);
        const auto cMsd = growth::meanSacDiameter(ga);
        const auto cYs = growth::yolkSacDiameter(ga);
        std::vector<FetusBuild> embryos(nFetus);
        std::vector<double> crlTarget(nFetus);
        for (int f = 0; f < nFetus; ++f) {
            crlTarget[f] = atZ(cCrl, draw());
            FetusParams& p = embryos[f].params;
            const double crl = crlTarget[f];
            p.gaWeeks = ga;
            p.bpd = 0.30 * crl;
            p.hc = ellipsePerimeter(0.15 * crl, 0.19 * crl);
            p.ac = 0.80 * crl;
            p.fl = 0.16 * crl;
            p.limbLengthScale = std::clamp((ga - 6.5) / 5.5, 0.2, 1.0);
            p.flexionDeg = 150.0 - 45.0 * std::clamp((ga - 6.0) / 7.0, 0.0, 1.0);
            p.organs = false;
            p.blendMm = std::max(0.3, 0.04 * crl);
            // spine length so that the measured (straight) CRL meets the chart
            p.spineLength = 0.6 * crl;
            for (int it = 0; it < 6; ++it) {
                const FetusGeometry g = buildFetus(p);
                const double m = (g.crown - g.rump).length();
                p.spineLength = std::max(0.5, p.spineLength * crl / m);
            }
        }
        const double msd = atZ(cMsd, draw());
        const double ys = std::max(1.5, atZ(cYs, draw()));
        const double mean = (1.15 + 1.0 + 0.87) / 3.0;
        Vec3d sacSemi = Vec3d(1.15, 1.0, 0.87) * (0.5 * msd / mean);
        const double tTr = 2.0 + 0.3 * (ga - 6.0);
        const double tDec = 8.0;
        const double wall = growth::uterineWallThickness(ga);
        const double plThick = std::clamp(3.0 + 1.5 * (ga - 7.0), 3.0, 12.0);
        // amnion: holds the embryo (both embryos for twins: one amnion each, side by side)
        const Vec3d dY = std::abs(dP[0]) > 0.5 ? Vec3d(0, 0, -1) : Vec3d(1, 0, 0);
        std::vector<FetusGeometry> local(nFetus);
        double rA = 0.0;
        std::vector<Vec3d> centreOffset(nFetus, Vec3d(0.0));
        for (int f = 0; f < nFetus; ++f) {
            local[f] = buildFetus(embryos[f].params);
            // amnion: the smallest sphere about the surface points' centre that holds them
            const auto sp = surfacePoints(*local[f].body, std::max(0.15, crlTarget[f] / 40.0));
            Vec3d c(0.0);
            for (const Vec3d& p : sp) c += p;
            c /= std::max<std::size_t>(1, sp.size());
            for (int it = 0; it < 200; ++it) {  // Badoiu-Clarkson iterations towards the centre
                std::size_t far = 0;
                for (std::size_t i = 0; i < sp.size(); ++i) {
                    if ((sp[i] - c).lengthSqr() > (sp[far] - c).lengthSqr()) far = i;
                }
                c += (sp[far] - c) * (1.0 / (it + 2.0));
            }
            centreOffset[f] = c;
            double r = 0.0;
            for (const Vec3d& p : sp) r = std::max(r, (p - c).length());
            rA = std::max(rA, r + 0.3 + crlTarget[f] / 60.0);
        }
        const double frac = 0.45 + 0.47 * std::clamp((ga - 6.0) / 7.0, 0.0, 1.0);
        rA = std::max(rA, frac * 0.5 * msd);
        // amnion centres: off the yolk-sac side; twins side by side along the yolk axis normal
        const Vec3d sideAxis = std::abs(dY[0]) > 0.5 ? Vec3d(0, 0, 1) : Vec3d(1, 0, 0);
        std::vector<Vec3d> amC(nFetus);
        Vec3d yolkC;
        for (int grow = 0; grow < 200; ++grow) {
            auto sac = ellipsoid(Vec3d(0.0), Mat3d::identity(), sacSemi);
            const double shift = std::max(
                0.0, rA + 2.0 * ys * 0.5 + 1.5 -
                         sacSemi.dot(Vec3d(std::abs(dY[0]), std::abs(dY[1]), std::abs(dY[2]))));
            bool ok = true;
            for (int f = 0; f < nFetus; ++f) {
                amC[f] = -dY * shift;
                if (o.twins) amC[f] += sideAxis * ((f == 0 ? 1.0 : -1.0) * (rA + 0.3));
                if (sac->distance(amC[f]) > -(rA + 0.5)) ok = false;
            }
            yolkC = -dY * shift + dY * (rA + 0.5 * ys + 0.5);
            if (sac->distance(yolkC) > -(0.5 * ys + 0.4)) ok = false;
            if (ok) break;
            sacSemi *= 1.03;
        }
        const double alpha = 25.0 * M_PI / 180.0;
        uterusRot = rotationAbout(Vec3d(1, 0, 0), alpha);
        uterusCentre = Vec3d(0.0, -20.0, 45.0);
        const Rigid toWorld{uterusRot, uterusCentre};
        auto sac = ellipsoid(uterusCentre, uterusRot, sacSemi);
        auto tropho = offset(sac, tTr);
        auto endo = offset(sac, tTr + tDec);
        auto myo = offset(sac, tTr + tDec + wall);
        Vec3d wp, wn;
        ellipsoidWallPoint(sacSemi, dP, wp, wn);
        const double plR = 0.75 * std::min({sacSemi[0], sacSemi[1], sacSemi[2]}) + 2.0;
        auto lens =
            ellipsoid(toWorld.apply(wp), frameFromAxes(uterusRot * wn, uterusRot * Vec3d(1, 0, 0)),
                      Vec3d(plR, plR, tTr + plThick));
        auto placenta = subtract(lens, {sac});
        std::vector<ShapePtr> amnions, cords;
        std::vector<FetusGeometry> world(nFetus);
        for (int f = 0; f < nFetus; ++f) {
            amnions.push_back(sphere(toWorld.apply(amC[f]), rA));
            Rigid w;
            w.rotation = uterusRot * presentationRotation(o.presentation);
            w.translation = toWorld.apply(amC[f]) - w.rotation * centreOffset[f];
            world[f] = buildFetus(embryos[f].params, w);
            const Vec3d a = toWorld.apply(wp - wn * 0.5);
            const Vec3d b = world[f].umbilicus;
            const Vec3d ctrl = toWorld.apply(amC[f]) + (a - toWorld.apply(amC[f])) * 0.3;
            cords.push_back(cordTube(a, ctrl, b, std::max(0.4, 0.5 * growth::cordDiameter(ga))));
        }
        addTissue(ph, table, 10, myo);
        addTissue(ph, table, 14, endo);
        addTissue(ph, table, 11, placenta);
        addTissue(ph, table, 15, tropho);
        addTissue(ph, table, 17, sac);
        addTissue(ph, table, 12, unite(amnions));
        addTissue(ph, table, 13, unite(cords));
        addTissue(ph, table, 16, sphere(toWorld.apply(yolkC), 0.5 * ys));
        for (int f = 0; f < nFetus; ++f) addTissue(ph, table, fetalBase[f], world[f].body);

        json bio = json::object();
        for (int f = 0; f < nFetus; ++f) {
            const std::string pre = f == 0 ? "" : "fetus2_";
            for (const auto& [name, p] : world[f].landmarks) ph.landmarks.points[pre + name] = p;
            const double crl = (world[f].crown - world[f].rump).length();
            json b;
            b["crl_mm"] = chartJson(crl, cCrl, "Robinson & Fleming 1975");
            b["ga_from_crl_weeks"] = growth::gaFromCrownRump(crl);
            b["embryo_volume_ml"] =
                sampledVolume(*world[f].body, std::max(0.1, crl / 60.0)) / 1000.0;
            b["spine_length_mm"] = embryos[f].params.spineLength;
            bio[f == 0 ? "fetus1" : "fetus2"] = b;
        }
        rep["biometry"] = bio;
        const double msdMeas = 2.0 * (sacSemi[0] + sacSemi[1] + sacSemi[2]) / 3.0;
        rep["gestational_sac"] = {
            {"mean_sac_diameter_mm", chartJson(msdMeas, cMsd, "GA(days) = MSD + 30")},
            {"semi_axes_mm", vecJson(sacSemi)},
            {"amnion_radius_mm", rA},
            {"yolk_sac_diameter_mm", chartJson(ys, cYs, "Lindsay et al. 1992")},
            {"trophoblast_mm", tTr},
            {"decidua_mm", tDec},
            {"myometrium_mm", wall},
            {"placenta_thickness_mm", plThick}};
        rep["uterus"] = {{"centre_mm", vecJson(uterusCentre)}, {"anteversion_deg", 25.0}};
        // field of view: the sac with the decidua and half the myometrium
        const BBoxd sb = sac->bounds();
        const double m = tTr + tDec + 0.5 * wall;
        fovRegion = BBoxd(sb.min() - Vec3d(m), sb.max() + Vec3d(m));
    }

    // order: priority (highest first), then id
    std::stable_sort(ph.tissues.begin(), ph.tissues.end(),
                     [](const TissueShape& a, const TissueShape& b) {
                         return a.priority != b.priority ? a.priority > b.priority : a.id < b.id;
                     });

    // ---- acquisition geometry ---------------------------------------------------------------
    Vec3d spacing = o.spacingMm;
    const Vec3d def = o.modality == Modality::Mri ? Vec3d(1.0, 1.0, 4.0) : Vec3d(0.6, 0.6, 0.6);
    for (int k = 0; k < 3; ++k) {
        if (spacing[k] <= 0.0) spacing[k] = def[k];
    }
    const Mat3d dir = rotationAbout(Vec3d(0, 1, 0), o.obliqueYDeg * M_PI / 180.0) *
                      rotationAbout(Vec3d(1, 0, 0), o.obliqueXDeg * M_PI / 180.0);
    Vec3d lmin(1e30), lmax(-1e30);
    for (int c = 0; c < 8; ++c) {
        const Vec3d w((c & 1) ? fovRegion.max()[0] : fovRegion.min()[0],
                      (c & 2) ? fovRegion.max()[1] : fovRegion.min()[1],
                      (c & 4) ? fovRegion.max()[2] : fovRegion.min()[2]);
        const Vec3d l = dir.transpose() * w;
        lmin = openvdb::math::minComponent(lmin, l);
        lmax = openvdb::math::maxComponent(lmax, l);
    }
    ImageGeometry geo;
    geo.spacing = spacing;
    geo.direction = dir;
    Coord size;
    for (int k = 0; k < 3; ++k)
        size[k] = static_cast<int>(std::ceil((lmax[k] - lmin[k]) / spacing[k])) + 1;
    geo.size = size;
    geo.origin = dir * lmin;
    ph.geometry = geo;
    Vec3d half, centreL;
    for (int k = 0; k < 3; ++k) {
        half[k] = 0.5 * size[k] * spacing[k];
        centreL[k] = lmin[k] + 0.5 * (size[k] - 1) * spacing[k];
    }
    ph.fieldOfView = orientedBox(dir * centreL, dir, half);

    rep["geometry"] = {{"size", {size[0], size[1], size[2]}},
                       {"spacing_mm", vecJson(spacing)},
                       {"origin_mm", vecJson(geo.origin)},
                       {"direction",
                        {vecJson(Vec3d(dir(0, 0), dir(1, 0), dir(2, 0))),
                         vecJson(Vec3d(dir(0, 1), dir(1, 1), dir(2, 1))),
                         vecJson(Vec3d(dir(0, 2), dir(1, 2), dir(2, 2)))}},
                       {"frame", "LPS mm; direction lists the image axes (ITK direction columns)"}};
    json tj = json::array();
    for (const auto& t : ph.tissues)
        tj.push_back({{"id", t.id}, {"name", t.name}, {"priority", t.priority}});
    rep["tissues"] = tj;
    // maternal landmarks must lie inside the maternal tissue (MRI) and inside the FOV
    if (o.modality == Modality::Mri) {
        for (const char* n : io::kMaternalLandmarks) {
            const Vec3d& p = ph.landmarks.at(n);
            if (ph.fieldOfView->distance(p) > 0.0)
                throw SolverError("phantom", std::string(n) + " outside the FOV");
        }
    }
    ph.report = rep;
    return ph;
}

// ---- label sampling ---------------------------------------------------------------------------
openvdb::Int32Grid::Ptr sampleLabels(const Phantom& ph,
                                     openvdb::util::NullInterrupter* interrupter) {
    const ImageGeometry& g = ph.geometry;
    auto grid = openvdb::Int32Grid::create(0);
    grid->setName("labels");
    grid->setTransform(makeTransform(g));
    grid->setGridClass(openvdb::GRID_UNKNOWN);
    stampCommonMetadata(*grid);
    grid->insertMeta(meta::kImageSize,
                     openvdb::Vec3IMetadata(openvdb::Vec3i(g.size[0], g.size[1], g.size[2])));
    grid->insertMeta(meta::kSource, openvdb::StringMetadata("femo phantom"));

    const int nb[3] = {(g.size[0] + 7) / 8, (g.size[1] + 7) / 8, (g.size[2] + 7) / 8};
    const double halfDiag =
        0.5 * std::sqrt(std::pow(7 * g.spacing[0], 2) + std::pow(7 * g.spacing[1], 2) +
                        std::pow(7 * g.spacing[2], 2));
    const std::size_t nTissue = ph.tissues.size();
    std::vector<BBoxd> boxes(nTissue);
    for (std::size_t t = 0; t < nTissue; ++t) boxes[t] = ph.tissues[t].shape->bounds();
    using LeafT = openvdb::Int32Tree::LeafNodeType;

    if (interrupter) interrupter->start("sampling labels");
    for (int bz = 0; bz < nb[2]; ++bz) {
        checkInterrupt(interrupter, static_cast<int>(100.0 * bz / nb[2]));
        std::vector<LeafT*> leaves(static_cast<std::size_t>(nb[0]) * nb[1], nullptr);
        tbb::parallel_for(
            tbb::blocked_range<std::size_t>(0, leaves.size()),
            [&](const tbb::blocked_range<std::size_t>& r) {
                std::vector<int> cand;
                for (std::size_t b = r.begin(); b < r.end(); ++b) {
                    const int bx = static_cast<int>(b % nb[0]), by = static_cast<int>(b / nb[0]);
                    const Coord o(bx * 8, by * 8, bz * 8);
                    const Vec3d c = g.indexToWorld(Vec3d(o.x() + 3.5, o.y() + 3.5, o.z() + 3.5));
                    cand.clear();
                    int fill = 0;
                    for (std::size_t t = 0; t < nTissue; ++t) {
                        if (distanceToBox(boxes[t], c) > halfDiag) continue;
                        const Shape& s = *ph.tissues[t].shape;
                        const double d = s.distance(c), L = s.lipschitz();
                        if (d > L * halfDiag) continue;
                        if (d < -L * halfDiag) {
                            fill = ph.tissues[t].id;
                            break;
                        }
                        cand.push_back(static_cast<int>(t));
                    }
                    if (cand.empty() && fill == 0) continue;
                    auto* leaf = new LeafT(o, 0, false);
                    for (int i = 0; i < 8; ++i) {
                        for (int j = 0; j < 8; ++j) {
                            for (int k = 0; k < 8; ++k) {
                                const Coord ijk(o.x() + i, o.y() + j, o.z() + k);
                                if (ijk.x() >= g.size[0] || ijk.y() >= g.size[1] ||
                                    ijk.z() >= g.size[2])
                                    continue;
                                int label = fill;
                                if (!cand.empty()) {
                                    const Vec3d p =
                                        g.indexToWorld(Vec3d(ijk.x(), ijk.y(), ijk.z()));
                                    for (int t : cand) {
                                        if (distanceToBox(boxes[t], p) > 0.0) continue;
                                        if (ph.tissues[t].shape->distance(p) < 0.0) {
                                            label = ph.tissues[t].id;
                                            break;
                                        }
                                    }
                                }
                                if (label != 0) leaf->setValueOn(ijk, label);
                            }
                        }
                    }
                    if (leaf->isEmpty()) {
                        delete leaf;
                    } else {
                        leaves[b] = leaf;
                    }
                }
            });
        for (auto* leaf : leaves) {
            if (leaf) grid->tree().addLeaf(leaf);
        }
    }
    if (interrupter) interrupter->end();
    return grid;
}

// ---- realism -------------------------------------------------------------------------------
json applyRealism(openvdb::Int32Grid& labels, const Phantom& ph) {
    const RealismOptions& r = ph.options.realism;
    json out = json::object();
    if (!r.any()) return out;
    const ImageGeometry& g = ph.geometry;
    const std::uint64_t seed = ph.options.seed;
    auto inImage = [&](const Coord& c) {
        return c.x() >= 0 && c.y() >= 0 && c.z() >= 0 && c.x() < g.size[0] && c.y() < g.size[1] &&
               c.z() < g.size[2];
    };
    auto setLabel = [&](openvdb::Int32Grid::Accessor& acc, const Coord& c, int v) {
        if (v == 0) {
            acc.setValueOff(c, 0);
        } else {
            acc.setValueOn(c, v);
        }
    };
    // labels present, in a stable order
    std::set<int> present;
    for (auto it = labels.cbeginValueOn(); it; ++it) present.insert(*it);
    std::vector<int> presentV(present.begin(), present.end());

    if (r.boundaryNoise > 0.0) {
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
                if (!inImage(q)) continue;
                const int w = src.getValue(q);
                if (w != v) diff[nd++] = w;
            }
            if (nd == 0) continue;
            if (hashUniform(seed, c, 1) >= r.boundaryNoise) continue;
            changes.emplace_back(c, diff[hashCoord(seed, c, 2) % nd]);
        }
        auto acc = labels.getAccessor();
        for (const auto& [c, v] : changes) setLabel(acc, c, v);
        out["boundary_noise_voxels"] = changes.size();
    }
    Rng rng(seed ^ 0xA5A5A5A5ULL);
    auto randomVoxel = [&]() {
        return Coord(rng.below(g.size[0]), rng.below(g.size[1]), rng.below(g.size[2]));
    };
    auto ball = [&](openvdb::Int32Grid::Accessor& acc, const Coord& c, int rad, int v) {
        int n = 0;
        for (int i = -rad; i <= rad; ++i) {
            for (int j = -rad; j <= rad; ++j) {
                for (int k = -rad; k <= rad; ++k) {
                    if (i * i + j * j + k * k > rad * rad) continue;
                    const Coord q = c + Coord(i, j, k);
                    if (!inImage(q)) continue;
                    setLabel(acc, q, v);
                    ++n;
                }
            }
        }
        return n;
    };
    if (r.islands > 0 && !presentV.empty()) {
        auto acc = labels.getAccessor();
        json list = json::array();
        for (int i = 0, tries = 0; i < r.islands && tries < 100 * r.islands + 1000; ++tries) {
            const Coord c = randomVoxel();
            const int here = acc.getValue(c);
            if (here == 0) continue;  // islands inside the imaged body, not in the air
            int v = presentV[rng.below(static_cast<int>(presentV.size()))];
            if (v == here) continue;
            const int rad = 1 + rng.below(2);
            ball(acc, c, rad, v);
            list.push_back({{"ijk", {c.x(), c.y(), c.z()}}, {"label", v}, {"radius_voxels", rad}});
            ++i;
        }
        out["islands"] = list;
    }
    if (r.holes > 0) {
        auto acc = labels.getAccessor();
        json list = json::array();
        for (int i = 0, tries = 0; i < r.holes && tries < 1000 * r.holes + 1000; ++tries) {
            const Coord c = randomVoxel();
            const int here = acc.getValue(c);
            const TissueShape* t = ph.tissue(here);
            if (!t || t->priority < 45) continue;  // holes in the UFU structures
            const Vec3d p = g.indexToWorld(Vec3d(c.x(), c.y(), c.z()));
            const int v = ph.labelAtExcluding(p, here);
            const int rad = 1 + rng.below(2);
            ball(acc, c, rad, v);
            list.push_back({{"ijk", {c.x(), c.y(), c.z()}},
                            {"label", here},
                            {"filled_with", v},
                            {"radius_voxels", rad}});
            ++i;
        }
        out["holes"] = list;
    }
    if (r.missingSlab > 0) {
        // slices through the middle of the uterus (index axis 2)
        const TissueShape* u = ph.tissue(12);
        Vec3d c(0.0);
        if (u) {
            const BBoxd b = u->shape->bounds();
            c = (b.min() + b.max()) * 0.5;
        }
        const int k0 = static_cast<int>(std::lround(g.worldToIndex(c)[2])) - r.missingSlab / 2;
        std::vector<Coord> off;
        for (auto it = labels.cbeginValueOn(); it; ++it) {
            const int k = it.getCoord().z();
            if (k >= k0 && k < k0 + r.missingSlab) off.push_back(it.getCoord());
        }
        auto acc = labels.getAccessor();
        for (const auto& q : off) acc.setValueOff(q, 0);
        out["missing_slab"] = {
            {"first_slice", k0}, {"slices", r.missingSlab}, {"voxels_removed", off.size()}};
    }
    openvdb::tools::pruneInactive(labels.tree());
    return out;
}

openvdb::GridPtrVec truthLevelSets(const Phantom& ph, std::vector<TruthInfo>* info,
                                   openvdb::util::NullInterrupter* interrupter) {
    const PhantomOptions& o = ph.options;
    openvdb::GridPtrVec grids;
    if (interrupter) interrupter->start("truth level sets");
    for (std::size_t t = 0; t < ph.tissues.size(); ++t) {
        checkInterrupt(interrupter, static_cast<int>(100.0 * t / ph.tissues.size()));
        const TissueShape& ts = ph.tissues[t];
        if (!o.truthIds.empty() &&
            std::find(o.truthIds.begin(), o.truthIds.end(), ts.id) == o.truthIds.end())
            continue;
        const BBoxd b = ts.shape->bounds();
        std::vector<ShapePtr> higher;
        for (std::size_t u = 0; u < t; ++u) {
            const BBoxd ub = ph.tissues[u].shape->bounds();
            if (ub.hasOverlap(b)) higher.push_back(ph.tissues[u].shape);
        }
        bool clipped = false;
        for (int c = 0; c < 8; ++c) {
            const Vec3d corner((c & 1) ? b.max()[0] : b.min()[0], (c & 2) ? b.max()[1] : b.min()[1],
                               (c & 4) ? b.max()[2] : b.min()[2]);
            if (ph.fieldOfView->distance(corner) > 0.0) clipped = true;
        }
        auto region = intersect({subtract(ts.shape, higher), ph.fieldOfView});
        double h = o.truthVoxelMm;
        while (h * 2.0 <= o.truthMaxVoxelMm + 1e-9 &&
               narrowBandBlocks(*region, h, o.truthHalfWidthVoxels) * 512 > o.truthMaxBandVoxels) {
            h *= 2.0;
        }
        auto grid = levelSetOfShape(*region, h, o.truthHalfWidthVoxels, nullptr);
        if (grid->activeVoxelCount() == 0) continue;  // hidden by higher tissues or outside
        grid->setName(ts.name);
        stampTissueMetadata(*grid, ts.id, ts.priority);
        grid->insertMeta(meta::kSource, openvdb::StringMetadata("femo phantom analytic truth"));
        grid->insertMeta("femo:voxel_mm", openvdb::DoubleMetadata(h));
        if (info) {
            TruthInfo ti;
            ti.id = ts.id;
            ti.name = ts.name;
            ti.voxelMm = h;
            ti.volumeMl = levelSetVolume(*grid) / 1000.0;
            ti.activeVoxels = static_cast<std::int64_t>(grid->activeVoxelCount());
            ti.clippedByFov = clipped;
            info->push_back(ti);
        }
        grids.push_back(grid);
    }
    if (interrupter) interrupter->end();
    return grids;
}

}  // namespace femo::phantom
