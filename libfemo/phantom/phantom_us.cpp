// The first-trimester (3-D ultrasound, 6-13 weeks) unit: the gestational sac sized by the mean
// sac diameter, its trophoblast, decidua and myometrium, the placenta, one amnion and embryo
// per fetus sized by the crown-rump length, the cords, the yolk sac, and the report.
#include <cmath>
#include <string>

#include "libfemo/io/json_io.h"
#include "libfemo/phantom/fetus_shape.h"
#include "libfemo/phantom/phantom_build.h"
#include "libfemo/shape/measure.h"

namespace femo::phantom::detail {

using namespace femo::shape;

namespace {

/// @brief The embryo of crown-rump length @a crl at @a ga weeks: head, abdomen and femur in
/// fixed proportions of the CRL, limb-length scale (GA - 6.5) / 5.5 within 0.2-1 (full at 12
/// weeks), the flexion opening from 150 to 105 degrees over 6-13 weeks, and the spine length
/// rescaled 6 times by CRL / measured so that the straight crown-rump distance of the built
/// embryo is @a crl.
FetusParams sizeEmbryo(double ga, double crl) {
    FetusParams p;
    p.bpd = 0.30 * crl;
    p.hc = ellipsePerimeter(0.15 * crl, 0.19 * crl);
    p.ac = 0.80 * crl;
    p.fl = 0.16 * crl;
    p.limbLengthScale = std::clamp((ga - 6.5) / 5.5, 0.2, 1.0);
    p.flexionDeg = 150.0 - 45.0 * std::clamp((ga - 6.0) / 7.0, 0.0, 1.0);
    p.organs = false;
    p.blendMm = std::max(0.3, 0.04 * crl);
    p.spineLength = 0.6 * crl;
    for (int it = 0; it < 6; ++it) {
        const FetusGeometry g = buildFetus(p);
        const double m = (g.crown - g.rump).length();
        p.spineLength = std::max(0.5, p.spineLength * crl / m);
    }
    return p;
}

/// A ball: centre and radius.
struct Ball {
    Vec3d centre;
    double radius = 0.0;
};

/// @brief An approximate smallest ball holding @a points: from their mean, 200 Badoiu-Clarkson
/// steps towards the farthest point, the k-th by 1/(k+2) of the way (M. Badoiu, K. L.
/// Clarkson, "Smaller core-sets for balls", SODA 2003); the radius reaches the farthest point.
Ball enclosingBall(const std::vector<Vec3d>& points) {
    Vec3d c(0.0);
    for (const Vec3d& p : points) c += p;
    c /= std::max<std::size_t>(1, points.size());
    for (int it = 0; it < 200; ++it) {
        std::size_t far = 0;
        for (std::size_t i = 0; i < points.size(); ++i) {
            if ((points[i] - c).lengthSqr() > (points[far] - c).lengthSqr()) far = i;
        }
        c += (points[far] - c) * (1.0 / (it + 2.0));
    }
    double r = 0.0;
    for (const Vec3d& p : points) r = std::max(r, (p - c).length());
    return {c, r};
}

/// The gestational sac's contents in the sac frame (origin at the sac centre).
struct SacLayout {
    Vec3d sacSemi;                     ///< semi-axes of the (grown) sac
    std::vector<Vec3d> amnionCentres;  ///< one per embryo
    Vec3d yolkCentre;
};

/// @brief Put the amnions (radius @a rA; twins side by side across @a sideAxis) and the yolk
/// sac (diameter @a ys) along the yolk axis @a dY inside the sac of semi-axes @a sacSemi,
/// growing the sac by 3% at a time (at most 200 times) until they fit with 0.5 mm (amnions)
/// and 0.4 mm (yolk sac) to spare.
SacLayout layOutSac(Vec3d sacSemi, int nFetus, bool twins, double rA, double ys, const Vec3d& dY,
                    const Vec3d& sideAxis) {
    SacLayout s;
    s.amnionCentres.resize(nFetus);
    for (int grow = 0; grow < 200; ++grow) {
        auto sac = ellipsoid(Vec3d(0.0), Mat3d::identity(), sacSemi);
        const double shift = std::max(
            0.0, rA + 2.0 * ys * 0.5 + 1.5 -
                     sacSemi.dot(Vec3d(std::abs(dY[0]), std::abs(dY[1]), std::abs(dY[2]))));
        bool ok = true;
        for (int f = 0; f < nFetus; ++f) {
            s.amnionCentres[f] = -dY * shift;
            if (twins) s.amnionCentres[f] += sideAxis * ((f == 0 ? 1.0 : -1.0) * (rA + 0.3));
            if (sac->distance(s.amnionCentres[f]) > -(rA + 0.5)) ok = false;
        }
        s.yolkCentre = -dY * shift + dY * (rA + 0.5 * ys + 0.5);
        if (sac->distance(s.yolkCentre) > -(0.5 * ys + 0.4)) ok = false;
        if (ok) break;
        sacSemi *= 1.03;
    }
    s.sacSemi = sacSemi;
    return s;
}

/// @brief The point of the ellipsoid surface (semi-axes @a semi, centred at the origin) hit by
/// the ray from the centre along @a d, and the outward unit normal there.
void ellipsoidWallPoint(const Vec3d& semi, const Vec3d& d, Vec3d& point, Vec3d& normal) {
    const Vec3d u = d.unitSafe();
    double q = 0.0;
    for (int k = 0; k < 3; ++k) q += (u[k] / semi[k]) * (u[k] / semi[k]);
    point = u / std::sqrt(q);
    normal = Vec3d(point[0] / (semi[0] * semi[0]), point[1] / (semi[1] * semi[1]),
                   point[2] / (semi[2] * semi[2]))
                 .unitSafe();
}

/// Quadratic Bezier tube of radius @a r through a -> c -> b, as a union of @a segs capsules.
ShapePtr cordTube(const Vec3d& a, const Vec3d& c, const Vec3d& b, double r, int segs = 16) {
    std::vector<ShapePtr> caps;
    auto at = [&](double t) {
        return a * ((1 - t) * (1 - t)) + c * (2 * t * (1 - t)) + b * (t * t);
    };
    for (int i = 0; i < segs; ++i)
        caps.push_back(capsule(at(double(i) / segs), at(double(i + 1) / segs), r));
    return unite(caps);
}

}  // namespace

BBoxd buildUsUnit(const PhantomOptions& o, const TissueTable& table, ZScoreDraws& draws,
                  Phantom& ph, json& rep) {
    const double ga = o.gaWeeks;
    const int nFetus = o.twins ? 2 : 1;
    const Vec3d dP = placentaDirection(o.placenta);

    // ---- draws: per embryo the CRL, then the mean sac and yolk-sac diameters ----------------
    const auto cCrl = growth::crownRumpLength(ga);
    const auto cMsd = growth::meanSacDiameter(ga);
    const auto cYs = growth::yolkSacDiameter(ga);
    std::vector<FetusParams> embryos(nFetus);
    std::vector<double> crlTarget(nFetus);
    for (int f = 0; f < nFetus; ++f) {
        crlTarget[f] = atZ(cCrl, draws.next());
        embryos[f] = sizeEmbryo(ga, crlTarget[f]);
    }
    const double msd = atZ(cMsd, draws.next());
    const double ys = std::max(1.5, atZ(cYs, draws.next()));

    // ---- the sac (axes in the proportions 1.15 : 1 : 0.87 with the drawn MSD) and its layers
    const double mean = (1.15 + 1.0 + 0.87) / 3.0;
    const Vec3d sacSemi0 = Vec3d(1.15, 1.0, 0.87) * (0.5 * msd / mean);
    const double tTr = 2.0 + 0.3 * (ga - 6.0);  // trophoblast
    const double tDec = 8.0;                    // decidua (endometrium)
    const double wall = growth::uterineWallThickness(ga);
    const double plThick = std::clamp(3.0 + 1.5 * (ga - 7.0), 3.0, 12.0);

    // ---- amnions: each holds its embryo (twins: one amnion each, side by side), at least
    // 0.45-0.92 of the sac's mean radius from 6 to 13 weeks
    const Vec3d dY = std::abs(dP[0]) > 0.5 ? Vec3d(0, 0, -1) : Vec3d(1, 0, 0);  // yolk axis
    double rA = 0.0;
    std::vector<Vec3d> centreOffset(nFetus, Vec3d(0.0));
    for (int f = 0; f < nFetus; ++f) {
        const FetusGeometry local = buildFetus(embryos[f]);
        const Ball ball =
            enclosingBall(surfacePoints(*local.body, std::max(0.15, crlTarget[f] / 40.0)));
        centreOffset[f] = ball.centre;
        rA = std::max(rA, ball.radius + 0.3 + crlTarget[f] / 60.0);
    }
    const double frac = 0.45 + 0.47 * std::clamp((ga - 6.0) / 7.0, 0.0, 1.0);
    rA = std::max(rA, frac * 0.5 * msd);
    // amnion centres: off the yolk-sac side; twins side by side along the yolk axis normal
    const Vec3d sideAxis = std::abs(dY[0]) > 0.5 ? Vec3d(0, 0, 1) : Vec3d(1, 0, 0);
    const SacLayout layout = layOutSac(sacSemi0, nFetus, o.twins, rA, ys, dY, sideAxis);
    const Vec3d& sacSemi = layout.sacSemi;

    // ---- world: the uterus anteverted 25 degrees -------------------------------------------
    const double alpha = 25.0 * M_PI / 180.0;
    const Mat3d uterusRot = rotationAbout(Vec3d(1, 0, 0), alpha);
    const Vec3d uterusCentre(0.0, -20.0, 45.0);
    const Rigid toWorld{uterusRot, uterusCentre};
    auto sac = ellipsoid(uterusCentre, uterusRot, sacSemi);
    auto tropho = offset(sac, tTr);
    auto endo = offset(sac, tTr + tDec);
    auto myo = offset(sac, tTr + tDec + wall);
    // placenta: a lens on the requested wall, outside the sac
    Vec3d wp, wn;
    ellipsoidWallPoint(sacSemi, dP, wp, wn);
    const double plR = 0.75 * std::min({sacSemi[0], sacSemi[1], sacSemi[2]}) + 2.0;
    auto lens =
        ellipsoid(toWorld.apply(wp), frameFromAxes(uterusRot * wn, uterusRot * Vec3d(1, 0, 0)),
                  Vec3d(plR, plR, tTr + plThick));
    auto placenta = subtract(lens, {sac});
    // each embryo centred in its amnion, its cord from the placenta
    std::vector<ShapePtr> amnions, cords;
    std::vector<FetusGeometry> world(nFetus);
    for (int f = 0; f < nFetus; ++f) {
        const Vec3d amnionCentre = toWorld.apply(layout.amnionCentres[f]);
        amnions.push_back(sphere(amnionCentre, rA));
        Rigid w;
        w.rotation = uterusRot * presentationRotation(o.presentation);
        w.translation = amnionCentre - w.rotation * centreOffset[f];
        world[f] = buildFetus(embryos[f], w);
        const Vec3d a = toWorld.apply(wp - wn * 0.5);
        const Vec3d b = world[f].umbilicus;
        const Vec3d ctrl = amnionCentre + (a - amnionCentre) * 0.3;
        cords.push_back(cordTube(a, ctrl, b, std::max(0.4, 0.5 * growth::cordDiameter(ga))));
    }
    addTissue(ph, table, tissue::kUterineWall, myo);
    addTissue(ph, table, tissue::kEndometrium, endo);
    addTissue(ph, table, tissue::kPlacenta, placenta);
    addTissue(ph, table, tissue::kTrophoblast, tropho);
    addTissue(ph, table, tissue::kGestationalSac, sac);
    addTissue(ph, table, tissue::kAmnioticFluid, unite(amnions));
    addTissue(ph, table, tissue::kUmbilicalCord, unite(cords));
    addTissue(ph, table, tissue::kYolkSac, sphere(toWorld.apply(layout.yolkCentre), 0.5 * ys));
    for (int f = 0; f < nFetus; ++f) addTissue(ph, table, fetalBodyId(f), world[f].body);

    // ---- landmarks, biometry and the report -------------------------------------------------
    json bio = json::object();
    for (int f = 0; f < nFetus; ++f) {
        const std::string pre = fetusLandmarkPrefix(f);
        for (const auto& [name, p] : world[f].landmarks) ph.landmarks.points[pre + name] = p;
        const double crl = (world[f].crown - world[f].rump).length();
        json b;
        b["crl_mm"] = chartJson(crl, cCrl, "Robinson & Fleming 1975");
        b["ga_from_crl_weeks"] = growth::gaFromCrownRump(crl);
        b["embryo_volume_ml"] = sampledVolume(*world[f].body, std::max(0.1, crl / 60.0)) / 1000.0;
        b["spine_length_mm"] = embryos[f].spineLength;
        bio[fetusKey(f)] = b;
    }
    rep["biometry"] = bio;
    const double msdMeas = 2.0 * (sacSemi[0] + sacSemi[1] + sacSemi[2]) / 3.0;
    rep["gestational_sac"] = {
        {"mean_sac_diameter_mm", chartJson(msdMeas, cMsd, "GA(days) = MSD + 30")},
        {"semi_axes_mm", io::vec3Json(sacSemi)},
        {"amnion_radius_mm", rA},
        {"yolk_sac_diameter_mm", chartJson(ys, cYs, "Lindsay et al. 1992")},
        {"trophoblast_mm", tTr},
        {"decidua_mm", tDec},
        {"myometrium_mm", wall},
        {"placenta_thickness_mm", plThick}};
    rep["uterus"] = {{"centre_mm", io::vec3Json(uterusCentre)}, {"anteversion_deg", 25.0}};

    // ---- field of view: the sac with the decidua and half the myometrium -------------------
    const BBoxd sb = sac->bounds();
    const double m = tTr + tDec + 0.5 * wall;
    return BBoxd(sb.min() - Vec3d(m), sb.max() + Vec3d(m));
}

}  // namespace femo::phantom::detail
