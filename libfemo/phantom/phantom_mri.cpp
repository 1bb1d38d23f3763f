// The second/third-trimester (MRI, 24-40 weeks) uterofetal unit: fetuses sized from the
// Hadlock charts, a uterine cavity that wraps them and holds the charted amniotic fluid and
// placenta, the placentas, umbilical cords, maternal body and bladder, and the report.
#include <cmath>
#include <string>

#include "libfemo/io/json_io.h"
#include "libfemo/phantom/fetus_shape.h"
#include "libfemo/phantom/phantom_build.h"
#include "libfemo/shape/measure.h"

namespace femo::phantom::detail {

using namespace femo::shape;

namespace {

/// A fetal organ of FetusGeometry::organs and the first fetus's tissue id for it.
struct FetalOrgan {
    const char* name;
    int id;
};
constexpr FetalOrgan kFetalOrgans[] = {
    {"brain", tissue::kFetalBrain},     {"csf", tissue::kFetalCsf},
    {"spine", tissue::kFetalSpine},     {"eyes", tissue::kFetalEyes},
    {"lungs", tissue::kFetalLungs},     {"heart", tissue::kFetalHeart},
    {"stomach", tissue::kFetalStomach}, {"bladder", tissue::kFetalBladder}};

/// The biometry z-scores of one fetus.
struct MriDraw {
    double zHc, zBpd, zAc, zFl;
};

/// @brief Size one fetus from its z-scores on the Hadlock 1984 charts and fit its soft-tissue
/// thickness so that its mass (volume x @a densityGml) meets the Hadlock 1985 EFW of the drawn
/// HC, AC and FL.
FetusParams sizeMriFetus(double ga, const MriDraw& z, double densityGml) {
    const auto cBpd = growth::biparietalDiameter(ga), cHc = growth::headCircumference(ga);
    const auto cAc = growth::abdominalCircumference(ga), cFl = growth::femurLength(ga);
    FetusParams p;
    p.hc = atZ(cHc, z.zHc);
    p.bpd = atZ(cBpd, z.zBpd);
    p.ac = atZ(cAc, z.zAc);
    p.fl = atZ(cFl, z.zFl);
    p.flexionDeg = 60.0;
    p.organs = true;
    p.blendMm = std::clamp(0.05 * p.bpd, 1.5, 5.0);
    // trunk: crown-rump ~ 0.67 crown-heel (Haase's rule) less the head above C1 (1.72 hz, hz
    // about the head's vertical semi-axis: 0.82 x an occipito-frontal semi-axis of 0.6 HC / pi),
    // then / 1.21 from that length to the sacrum-C1 arc
    const double hz = 0.82 * 0.5 * (p.hc / M_PI * 1.2);
    p.spineLength = std::max(40.0, (0.67 * growth::crownHeelLength(ga) - 1.72 * hz) / 1.21);
    // thickness fit: fetal mass (volume x density) = Hadlock 1985 EFW of the drawn biometry;
    // the volume grows about as the thickness scale to the power 1.7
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
    return p;
}

/// @brief Draw and size the fetuses: per fetus z(HC), z(BPD) correlated with it (0.8), z(AC),
/// z(FL), in that order.
std::vector<FetusParams> drawMriFetuses(const PhantomOptions& o, int nFetus, ZScoreDraws& draws,
                                        double densityGml) {
    std::vector<FetusParams> fetuses(nFetus);
    for (int f = 0; f < nFetus; ++f) {
        MriDraw z;
        z.zHc = draws.next();
        z.zBpd = std::clamp(0.8 * z.zHc + 0.6 * draws.next(), -1.2, 1.2);
        z.zAc = draws.next();
        z.zFl = draws.next();
        fetuses[f] = sizeMriFetus(o.gaWeeks, z, densityGml);
    }
    return fetuses;
}

/// Where the fetuses and placentas go in the uterus frame (x maternal left, y posterior, z the
/// long axis, origin at the centre of the cavity's ellipsoid).
struct UterineLayout {
    Vec3d ratio;                       ///< proportions of the cavity's ellipsoid
    Vec3d split;                       ///< twins: normal of the plane between the two sacs
    std::vector<Vec3d> placentaDirs;   ///< one per sac, towards the wall it sits on
    std::vector<Rigid> fetusToUterus;  ///< fetal frame -> uterus frame, per fetus
    double fetalVolumeMl = 0.0;        ///< the fetuses' sampled volume
};

/// @brief Orient each fetus by the presentation and set it off the placental wall by the
/// placenta and a fluid layer; twins face each other across the split plane, each one's
/// surface 3 mm clear of it, each with its own placenta.
UterineLayout layOutUterus(const PhantomOptions& o, const std::vector<FetusParams>& fetuses,
                           double plThick) {
    const int nFetus = static_cast<int>(fetuses.size());
    const Vec3d dP = placentaDirection(o.placenta);
    UterineLayout u;
    const bool transverse = o.presentation == Presentation::Transverse;
    u.ratio = transverse ? Vec3d(1.0, 0.70, 0.80) : Vec3d(0.72, 0.62, 1.0);
    if (o.twins) u.ratio = transverse ? Vec3d(1.0, 0.80, 1.0) : Vec3d(1.0, 0.78, 1.0);
    const Vec3d split = transverse ? Vec3d(0, 0, 1) : Vec3d(1, 0, 0);
    u.split = split;
    const Mat3d rp = presentationRotation(o.presentation);
    // placenta caps: one per sac, on the requested wall (twins: either side of the split
    // plane, or on its two sides when the requested wall is across it)
    if (!o.twins) {
        u.placentaDirs.push_back(dP);
    } else if (std::abs(dP.dot(split)) > 0.5) {
        u.placentaDirs.push_back(split);
        u.placentaDirs.push_back(-split);
    } else {
        u.placentaDirs.push_back((dP + split * 0.55).unitSafe());
        u.placentaDirs.push_back((dP - split * 0.55).unitSafe());
    }
    u.fetusToUterus.resize(nFetus);
    for (int f = 0; f < nFetus; ++f) {
        const FetusGeometry g0 = buildFetus(fetuses[f]);
        u.fetalVolumeMl += sampledVolume(*g0.body, std::max(1.0, fetuses[f].bpd / 28.0)) / 1000.0;
        const BBoxd b = g0.body->bounds();
        const Vec3d c = (b.min() + b.max()) * 0.5;
        Vec3d off = -dP * (plThick + std::max(4.0, 0.10 * fetuses[f].bpd));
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
            for (const Vec3d& p : surfacePoints(*g0.body, std::max(1.0, fetuses[f].bpd / 15.0))) {
                const double v = (rf * (p - c)).dot(split);
                lo = std::min(lo, v);
                hi = std::max(hi, v);
            }
            off =
                off - split * split.dot(off) + (f == 0 ? split * (3.0 - lo) : split * (-3.0 - hi));
        }
        u.fetusToUterus[f].rotation = rf;
        u.fetusToUterus[f].translation = off - rf * c;
    }
    return u;
}

/// @brief The uterine cavity as a real uterus wraps the fetus: the smooth union of an
/// ellipsoid of the layout's proportions, scaled by s, with each fetus dilated by a fluid
/// margin.
class CavityModel {
  public:
    CavityModel(const std::vector<FetusParams>& fetuses, const UterineLayout& layout)
        : fetuses_(fetuses),
          layout_(layout),
          fluidMargin_(std::max(4.0, 0.10 * fetuses[0].bpd)),
          blend_(0.35 * fetuses[0].bpd) {
        for (std::size_t f = 0; f < fetuses.size(); ++f) {
            const FetusGeometry inUterus = buildFetus(fetuses[f], layout.fetusToUterus[f]);
            wrapped_.push_back(offset(inUterus.body, fluidMargin_));
        }
    }
    double fluidMargin() const { return fluidMargin_; }
    double blend() const { return blend_; }
    /// The cavity of scale @a s in the uterus frame.
    ShapePtr local(double s) const {
        std::vector<ShapePtr> parts{ellipsoid(Vec3d(0.0), Mat3d::identity(), layout_.ratio * s)};
        for (const auto& w : wrapped_) parts.push_back(w);
        return smoothUnion(parts, blend_);
    }
    /// The cavity of scale @a s mapped by @a toWorld.
    ShapePtr placed(double s, const Rigid& toWorld) const {
        std::vector<ShapePtr> parts{
            ellipsoid(toWorld.translation, toWorld.rotation, layout_.ratio * s)};
        for (std::size_t f = 0; f < fetuses_.size(); ++f) {
            const Rigid& fu = layout_.fetusToUterus[f];
            Rigid wf{toWorld.rotation * fu.rotation,
                     toWorld.rotation * fu.translation + toWorld.translation};
            parts.push_back(offset(buildFetus(fetuses_[f], wf).body, fluidMargin_));
        }
        return smoothUnion(parts, blend_);
    }
    /// @brief The scale at which the cavity's sampled volume (step @a h) meets @a targetMl:
    /// the volume of the bare ellipsoid as the upper bound, raised by 20% until the cavity
    /// holds the target, then 10 bisections (the upper end is returned).
    double fitScale(double targetMl, double h) const {
        const Vec3d& r = layout_.ratio;
        const double s0 = std::cbrt(targetMl * 1000.0 / (4.0 / 3.0 * M_PI * r[0] * r[1] * r[2]));
        double lo = 0.25 * s0, hi = s0;
        while (sampledVolume(*local(hi), h) / 1000.0 < targetMl) hi *= 1.2;
        for (int i = 0; i < 10; ++i) {
            const double mid = 0.5 * (lo + hi);
            (sampledVolume(*local(mid), h) / 1000.0 < targetMl ? lo : hi) = mid;
        }
        return hi;
    }

  private:
    const std::vector<FetusParams>& fetuses_;
    const UterineLayout& layout_;
    double fluidMargin_, blend_;
    std::vector<ShapePtr> wrapped_;  ///< the fetuses dilated by the fluid margin, uterus frame
};

/// @brief The uterus's world placement: anteverted 12 degrees, its wall against the anterior
/// face of the lumbar vertebral bodies (20 mm in front of the L3/L4 disc centre), its lowest
/// point 20 mm below the femoral heads (the cervix in the true pelvis).
Rigid placeUterus(const Shape& localOuter, double h, const MaternalPelvis& pelvis) {
    const double alpha = 12.0 * M_PI / 180.0;
    const Mat3d rot = rotationAbout(Vec3d(1, 0, 0), alpha);
    double yMax = -1e30, zMin = 1e30;
    for (const Vec3d& p : surfacePoints(localOuter, h)) {
        const Vec3d q = rot * p;
        yMax = std::max(yMax, q[1]);
        zMin = std::min(zMin, q[2]);
    }
    const double yLimit = pelvis.l3l4Disc[1] - 20.0;
    return Rigid{rot, Vec3d(0.0, yLimit - yMax, -20.0 - zMin)};
}

/// The placentas and where their cords insert.
struct Placentas {
    std::vector<ShapePtr> shapes;    ///< one per sac
    std::vector<Vec3d> cordOrigins;  ///< inside each placenta, 0.6 of its thickness deep
};

/// @brief One placenta per direction: a lens (plano-convex cap, thickness @a plThick) centred
/// where the ray from the uterus centre meets the cavity wall, cut by the cavity; the common
/// radius is corrected four times so that the total volume meets @a plTargetMl.
Placentas placePlacentas(const ShapePtr& cavity, const Rigid& toWorld,
                         const std::vector<Vec3d>& directions, double plTargetMl, double plThick,
                         const Vec3d& ellSemi) {
    Placentas out;
    const double perPl = plTargetMl / directions.size();
    // radius of a spherical cap of height plThick holding perPl (V ~ 2/3 pi r^2 h), +15%
    double plRadius = std::sqrt(3.0 * perPl * 1000.0 / (2.0 * M_PI * plThick)) * 1.15;
    for (int pass = 0; pass < 5; ++pass) {
        out.shapes.clear();
        out.cordOrigins.clear();
        double vol = 0.0;
        for (const Vec3d& dl : directions) {
            const Vec3d d = toWorld.rotation * dl;
            const double r = rayToSurface(*cavity, toWorld.translation, d, 3.0 * ellSemi.length());
            const Vec3d wp = toWorld.translation + d * r;
            Vec3d n;
            for (int k = 0; k < 3; ++k) {
                Vec3d a = wp, b = wp;
                a[k] += 0.01;
                b[k] -= 0.01;
                n[k] = cavity->distance(a) - cavity->distance(b);
            }
            n.normalize();
            auto lens =
                ellipsoid(wp, frameFromAxes(n, Vec3d(1, 0, 0)), Vec3d(plRadius, plRadius, plThick));
            out.shapes.push_back(intersect({lens, cavity}));
            out.cordOrigins.push_back(wp - n * (0.6 * plThick));
            vol += sampledVolume(*out.shapes.back(), plThick / 8.0) / 1000.0;
        }
        if (pass < 4 && vol > 0.0) plRadius *= std::pow(plTargetMl / vol, 0.7);
    }
    return out;
}

/// @brief The umbilical cord from @a origin (in the placenta) to the fetus's umbilicus: a
/// cubic Bezier whose last leg leaves the belly along its normal (as far as the cavity allows)
/// and whose first control point is, of 26 directions, the one whose curve crosses the fewest
/// fetal or extra-cavity samples (then the shortest); 24 capsules of radius @a cordR.
ShapePtr umbilicalCord(const Vec3d& origin, const FetusGeometry& fetus, const Shape& cavity,
                       const Vec3d& uterusCentre, double cordR) {
    const Vec3d a = origin;
    const Vec3d b = fetus.umbilicus;
    const double D = (b - a).length();
    double tb = 0.0;
    for (double t = 2.0; t < 0.6 * D; t += 2.0) {
        if (cavity.distance(b + fetus.ventral * t) > -(cordR + 1.0)) break;
        tb = t;
    }
    const Vec3d p2 = b + fetus.ventral * tb;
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
                    const Vec3d q = a * (u * u * u) + c1 * (3 * u * u * t) + p2 * (3 * u * t * t) +
                                    b * (t * t * t);
                    len += (q - prev).length();
                    prev = q;
                    if (i < 44 && fetus.body->distance(q) < cordR) bad += 1.0;
                    if (cavity.distance(q) > -cordR) bad += 1.0;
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
        return a * (u * u * u) + p1 * (3 * u * u * t) + p2 * (3 * u * t * t) + b * (t * t * t);
    };
    const int segs = 24;
    for (int i = 0; i < segs; ++i)
        caps.push_back(capsule(at(double(i) / segs), at(double(i + 1) / segs), cordR));
    return unite(caps);
}

/// The maternal bladder and its semi-axes.
struct Bladder {
    ShapePtr shape;
    Vec3d semi;
};

/// @brief The maternal bladder, an ellipsoid (empty 60 x 36 x 36 mm, full 120 x 80 x 80 mm)
/// antero-inferior to the lowest point of the uterus.
Bladder maternalBladder(BladderState state, const Shape& outer, const Rigid& toWorld,
                        const Vec3d& ellSemi) {
    const bool full = state == BladderState::Full;
    Bladder bl;
    bl.semi = full ? Vec3d(60.0, 40.0, 40.0) : Vec3d(30.0, 18.0, 18.0);
    const Vec3d d = toWorld.rotation * Vec3d(0, 0, -1);
    const Vec3d low = toWorld.translation +
                      d * rayToSurface(outer, toWorld.translation, d, 4.0 * ellSemi.length());
    const Vec3d centre = low + Vec3d(0.0, -(bl.semi[1] + 8.0), -0.3 * bl.semi[2] + 5.0);
    bl.shape = ellipsoid(centre, Mat3d::identity(), bl.semi);
    return bl;
}

/// @brief The maternal body: a superquadric trunk (rounded-rectangle cross-sections) smoothly
/// joined to the belly, the uterus under a 20 mm abdominal wall.
ShapePtr maternalBody(const ShapePtr& outer) {
    auto trunk = superquadric(Vec3d(0.0, 10.0, 150.0), Mat3d::identity(),
                              Vec3d(165.0, 110.0, 420.0), 0.25, 0.7);
    auto belly = offset(outer, 20.0);
    return smoothUnion({trunk, belly}, 40.0);
}

/// @brief The biometry of one placed fetus against its charts: BPD, OFD and HC on the central
/// section of the head, AC on the trunk section at the abdomen centre, FL as the hip-knee
/// distance / 1.10, the Hadlock 1985 EFW of those, and the mass of body and organs with the
/// table's densities.
json fetalBiometry(const FetusGeometry& g, const FetusParams& p, const TissueTable& table,
                   double ga) {
    const Section head = measureSection(*g.head, g.headCentre, g.headX, g.headY, 2.5 * p.bpd);
    const Section abd =
        measureSection(*g.trunk, g.abdomenCentre, g.abdomenX, g.abdomenY, 1.5 * p.ac / M_PI);
    const double flMeas =
        (g.landmarks.at("femoral_head_l") - g.landmarks.at("knee_l")).length() / 1.10;
    const double efw = growth::hadlockEfw(head.perimeter, abd.perimeter, flMeas);
    // mass: the fetal body and organs with their table densities
    const double hv = std::max(0.6, p.bpd / 40.0);
    const double vBody = sampledVolume(*g.body, hv) / 1000.0;
    double mass = 0.0, vOrg = 0.0;
    for (const FetalOrgan& organ : kFetalOrgans) {
        const double v = sampledVolume(*g.organs.at(organ.name), hv) / 1000.0;
        mass += v * tissueDensity(table, organ.id);
        vOrg += v;
    }
    mass += std::max(0.0, vBody - vOrg) * tissueDensity(table, tissue::kFetalBody);
    json b;
    b["bpd_mm"] = chartJson(head.diameterU, growth::biparietalDiameter(ga), "Hadlock 1984");
    b["ofd_mm"] = head.diameterV;
    b["hc_mm"] = chartJson(head.perimeter, growth::headCircumference(ga), "Hadlock 1984");
    b["ac_mm"] = chartJson(abd.perimeter, growth::abdominalCircumference(ga), "Hadlock 1984");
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
    return b;
}

}  // namespace

BBoxd buildMriUnit(const PhantomOptions& o, const TissueTable& table, const MaternalPelvis& pelvis,
                   ZScoreDraws& draws, Phantom& ph, json& rep) {
    const double ga = o.gaWeeks;
    const int nFetus = o.twins ? 2 : 1;

    // ---- fetuses and the charted volumes --------------------------------------------------
    const std::vector<FetusParams> fetuses =
        drawMriFetuses(o, nFetus, draws, tissueDensity(table, tissue::kFetalBody));
    const double zAf = draws.next();
    const auto cAf = growth::amnioticFluidVolume(ga);
    const double afTarget = atZ(cAf, zAf) * nFetus;  // ml (twins: per sac)
    const auto cPl = growth::placentalWeight(ga);
    const double plTarget = cPl.median * nFetus / tissueDensity(table, tissue::kPlacenta);  // ml
    const double plThick = growth::placentalThickness(ga);
    const double wall = growth::uterineWallThickness(ga);

    // ---- uterus: the cavity holds fetus + amniotic fluid (chart) + placenta (chart) ---------
    const UterineLayout layout = layOutUterus(o, fetuses, plThick);
    const CavityModel cavityModel(fetuses, layout);
    const double cavTarget = layout.fetalVolumeMl + afTarget + plTarget;  // ml
    const double hv = std::max(2.0, fetuses[0].bpd / 15.0);
    const double sc = cavityModel.fitScale(cavTarget, hv);
    const Vec3d ellSemi = layout.ratio * sc;
    const Rigid toWorld = placeUterus(*offset(cavityModel.local(sc), wall), hv, pelvis);
    const Vec3d& uterusCentre = toWorld.translation;
    auto cavity = cavityModel.placed(sc, toWorld);
    auto outer = offset(cavity, wall);
    const Placentas placentas =
        placePlacentas(cavity, toWorld, layout.placentaDirs, plTarget, plThick, ellSemi);

    // ---- fetuses in the world and their cords ---------------------------------------------
    std::vector<FetusGeometry> world(nFetus);
    for (int f = 0; f < nFetus; ++f) {
        const Rigid& fu = layout.fetusToUterus[f];
        Rigid w;
        w.rotation = toWorld.rotation * fu.rotation;
        w.translation = toWorld.rotation * fu.translation + uterusCentre;
        world[f] = buildFetus(fetuses[f], w);
    }
    const double cordR = 0.5 * growth::cordDiameter(ga);
    std::vector<ShapePtr> cords;
    for (int f = 0; f < nFetus; ++f) {
        const std::size_t pi = std::min<std::size_t>(f, placentas.cordOrigins.size() - 1);
        cords.push_back(
            umbilicalCord(placentas.cordOrigins[pi], world[f], *cavity, uterusCentre, cordR));
    }

    // ---- maternal body and bladder ----------------------------------------------------------
    auto maternal = maternalBody(outer);
    const Bladder bladder = maternalBladder(o.maternalBladder, *outer, toWorld, ellSemi);

    // ---- tissues ------------------------------------------------------------------------------
    addTissue(ph, table, tissue::kMaternalBody, maternal);
    addTissue(ph, table, tissue::kMaternalBladder, bladder.shape);
    addTissue(ph, table, tissue::kUterineWall, outer);
    addTissue(ph, table, tissue::kPlacenta, unite(placentas.shapes));
    addTissue(ph, table, tissue::kAmnioticFluid, subtract(cavity, placentas.shapes));
    addTissue(ph, table, tissue::kUmbilicalCord, unite(cords));
    for (int f = 0; f < nFetus; ++f) {
        const int offsetId = f * tissue::kSecondFetusOffset;
        addTissue(ph, table, fetalBodyId(f), world[f].body);
        for (const FetalOrgan& organ : kFetalOrgans)
            addTissue(ph, table, organ.id + offsetId, world[f].organs.at(organ.name));
    }

    // ---- landmarks, biometry and the report -------------------------------------------------
    json bio = json::object();
    for (int f = 0; f < nFetus; ++f) {
        const std::string pre = fetusLandmarkPrefix(f);
        for (const auto& [name, p] : world[f].landmarks) ph.landmarks.points[pre + name] = p;
        bio[fetusKey(f)] = fetalBiometry(world[f], fetuses[f], table, ga);
    }
    rep["biometry"] = bio;
    const double cavMl = sampledVolume(*cavity, hv * 0.75) / 1000.0;
    const double h = std::max(1.0, plThick / 6.0);
    double plMl = 0.0;
    for (const auto& pl : placentas.shapes) plMl += sampledVolume(*pl, h) / 1000.0;
    double fetMl = 0.0;
    for (const auto& b : bio) fetMl += b["fetal_volume_ml"].get<double>();
    const double fundus = uterusCentre[2] + rayToSurface(*outer, uterusCentre, Vec3d(0, 0, 1),
                                                         4.0 * ellSemi.length());
    rep["uterus"] = {
        {"ellipsoid_semi_axes_mm", io::vec3Json(ellSemi)},
        {"fluid_margin_mm", cavityModel.fluidMargin()},
        {"blend_mm", cavityModel.blend()},
        {"wall_thickness_mm", wall},
        {"centre_mm", io::vec3Json(uterusCentre)},
        {"anteversion_deg", 12.0},
        {"cavity_volume_ml", cavMl},
        {"cavity_target_ml", cavTarget},
        {"cavity_model", "smooth union of an ellipsoid and the fetus dilated by the fluid margin"},
        {"symphysis_fundal_height_estimate_mm",
         chartJson(fundus + 25.0, growth::symphysisFundalHeight(ga),
                   "McDonald's rule; vertical fundus height above the symphysis "
                   "(taken 25 mm below the femoral heads), a straight-line estimate")}};
    const Vec3d& bSemi = bladder.semi;
    rep["volumes_ml"] = {
        {"amniotic_fluid", chartJson((cavMl - plMl - fetMl) / nFetus, cAf,
                                     "Brace & Wolf 1989 (approximate means); per sac")},
        {"amniotic_fluid_note", "cavity minus placenta and fetal volume (cord not subtracted)"},
        {"placenta",
         chartJson(plMl / nFetus, cPl, "Pinar et al. 1996 placental weight (per placenta)")},
        {"placenta_thickness_mm", plThick},
        {"maternal_bladder", 4.0 / 3.0 * M_PI * bSemi[0] * bSemi[1] * bSemi[2] / 1000.0}};
    rep["cord"] = {{"diameter_mm", 2.0 * cordR}};

    // ---- field of view: uterus, bladder and the maternal landmarks, with the margin ----------
    BBoxd fovRegion = outer->bounds();
    fovRegion.expand(bladder.shape->bounds());
    for (const auto& n : {pelvis.femoralHeadLeft, pelvis.femoralHeadRight, pelvis.l3l4Disc})
        fovRegion.expand(BBoxd(n - Vec3d(20.0), n + Vec3d(20.0)));
    return BBoxd(fovRegion.min() - Vec3d(o.fovMarginMm), fovRegion.max() + Vec3d(o.fovMarginMm));
}

}  // namespace femo::phantom::detail
