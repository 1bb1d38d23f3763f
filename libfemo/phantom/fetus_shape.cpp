#include "libfemo/phantom/fetus_shape.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "libfemo/phantom/growth.h"
#include "libfemo/shape/measure.h"

namespace femo::phantom {

using namespace femo::shape;

namespace {

double solveSemiAxisForPerimeter(double a, double perimeter, double ratioLo, double ratioHi) {
    double lo = a * ratioLo, hi = a * ratioHi;
    for (int i = 0; i < 100; ++i) {
        const double mid = 0.5 * (lo + hi);
        if (ellipsePerimeter(a, mid) < perimeter) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    return 0.5 * (lo + hi);
}

// The spine: a planar arc (x = 0) from the sacrum (t = 0) to C1 (t = 1), convex dorsally.
struct SpineCurve {
    std::vector<Vec3d> pos;
    double theta = 1.0;
    int n = 256;
    SpineCurve(double length, double flexionRad) : theta(flexionRad) {
        pos.resize(n + 1);
        pos[0] = Vec3d(0.0);
        const double ds = length / n;
        for (int i = 0; i < n; ++i) {
            const double t = (i + 0.5) / n;
            pos[i + 1] = pos[i] + tangent(t) * ds;
        }
    }
    Vec3d tangent(double t) const {
        const double psi = theta * (0.5 - t);
        return Vec3d(0.0, std::sin(psi), std::cos(psi));
    }
    // anterior (ventral) normal
    Vec3d normal(double t) const {
        const double psi = theta * (0.5 - t);
        return Vec3d(0.0, -std::cos(psi), std::sin(psi));
    }
    Vec3d at(double t) const {
        const double u = std::clamp(t, 0.0, 1.0) * n;
        const int i = std::min(n - 1, static_cast<int>(u));
        const double f = u - i;
        return pos[i] * (1.0 - f) + pos[i + 1] * f;
    }
};

// Frame with local z = tangent, local y = dorsal (-normal), local x = fetal left.
Mat3d sectionFrame(const Vec3d& tangent, const Vec3d& normal) {
    const Vec3d z = tangent, y = -normal;
    return matrixFromColumns(y.cross(z), y, z);
}

}  // namespace

FetusGeometry buildFetus(const FetusParams& P, const Rigid& W) {
    FetusGeometry G;
    const double s = P.softScale, lam = P.limbLengthScale, fl = P.fl;
    const Vec3d X(1.0, 0.0, 0.0);

    // Head: outer BPD across, occipito-frontal semi-axis solved so that the central section
    // has perimeter HC (Ramanujan), vertical semi-axis 0.82 of the occipito-frontal one.
    const double hx = 0.5 * P.bpd;
    const double hy = solveSemiAxisForPerimeter(hx, P.hc, 0.8, 3.0);
    const double hz = 0.82 * hy;

    // Abdomen: central section with perimeter AC, antero-posterior / lateral ratio 0.92.
    double aAb = P.ac / (2.0 * M_PI);
    for (int i = 0; i < 60; ++i) aAb *= P.ac / ellipsePerimeter(aAb, 0.92 * aAb);
    const double bAb = 0.92 * aAb;

    const double L = P.spineLength;
    const SpineCurve sp(L, P.flexionDeg * M_PI / 180.0);
    const double spineR = std::max(0.6, 0.055 * P.bpd);
    const double inset = spineR + 0.10 * bAb;

    auto ell = [&](const Vec3d& c, const Mat3d& r, const Vec3d& e) {
        return ellipsoid(W.apply(c), W.rotation * r, e);
    };
    auto cone = [&](const Vec3d& a, const Vec3d& b, double ra, double rb) {
        return roundCone(W.apply(a), W.apply(b), ra, rb);
    };

    // Trunk sections
    const double ta = 0.22, tt = 0.62;
    const Vec3d Ta = sp.tangent(ta), Na = sp.normal(ta);
    const double cAb = std::min(0.45, 0.33 * s) * L;
    const Vec3d abC = sp.at(ta) + Na * (bAb - inset);
    const Mat3d abR = sectionFrame(Ta, Na);

    const double aTh = 0.95 * aAb * std::sqrt(s), bTh = 0.92 * bAb, cTh = 0.30 * L;
    const Vec3d Tt = sp.tangent(tt), Nt = sp.normal(tt);
    const Vec3d thC = sp.at(tt) + Nt * (bTh - inset);
    const Mat3d thR = sectionFrame(Tt, Nt);

    const double aPv = 0.90 * aAb * std::sqrt(s), bPv = 0.90 * bAb, cPv = 0.18 * L;
    const Vec3d Tp = sp.tangent(0.0), Np = sp.normal(0.0);
    const Vec3d pvC = sp.at(0.0) + Np * (bPv - inset) - Tp * (0.05 * L);
    const Mat3d pvR = sectionFrame(Tp, Np);

    const double neckR = 0.34 * hx * s;
    const double insetN = spineR + 0.15 * neckR;
    const Vec3d c7 = sp.at(0.80), c1 = sp.at(1.0);
    const Vec3d neckA = c7 + sp.normal(0.80) * (neckR - insetN);
    const Vec3d neckB = c1 + sp.normal(1.0) * (neckR - insetN);

    // Head frame: the spine's end frame flexed a further 20 degrees (chin towards chest).
    const double phi = 20.0 * M_PI / 180.0;
    const Vec3d T1 = sp.tangent(1.0), N1 = sp.normal(1.0);
    const Vec3d zH = T1 * std::cos(phi) + N1 * std::sin(phi);
    const Vec3d yH = -(N1 * std::cos(phi) - T1 * std::sin(phi));
    const Vec3d xH = yH.cross(zH);
    Mat3d hR;
    for (int i = 0; i < 3; ++i) {
        hR(i, 0) = xH[i];
        hR(i, 1) = yH[i];
        hR(i, 2) = zH[i];
    }
    const Vec3d H = c1 - yH * (0.30 * hy) + zH * (0.72 * hz);
    const Vec3d faceC = H - yH * (0.50 * hy) - zH * (0.55 * hz);

    auto head = ell(H, hR, Vec3d(hx, hy, hz));
    auto face = ell(faceC, hR, Vec3d(0.62 * hx, 0.5 * hy, 0.5 * hz));
    auto neck = cone(neckA, neckB, neckR, neckR * 1.05);
    auto thorax = ell(thC, thR, Vec3d(aTh, bTh, cTh));
    auto abdomen = ell(abC, abR, Vec3d(aAb, bAb, cAb));
    auto pelvis = ell(pvC, pvR, Vec3d(aPv, bPv, cPv));

    // Limbs. Joint-centre distances from the bone lengths: thigh = 1.10 FL (femoral diaphysis
    // plus epiphyses), leg = 0.97 FL (tibia ~0.88 FL), foot = 0.75 FL (fetal foot length ~ FL,
    // Mercer et al. 1987), upper arm = 1.02 FL (humerus ~0.93 FL), forearm = 0.88 FL (ulna
    // ~0.82 FL), hand = 0.40 FL.
    const double thighL = 1.10 * fl * lam, legL = 0.97 * fl * lam, footL = 0.75 * fl * lam;
    const double uaL = 1.02 * fl * lam, faL = 0.88 * fl * lam, handL = 0.40 * fl * lam;
    const double rs = s * std::max(0.35, std::sqrt(lam));  // limb-bud thickness
    const double tS = 0.74;
    const Vec3d Ts = sp.tangent(tS), Ns = sp.normal(tS);

    std::vector<ShapePtr> parts{head, face, neck, thorax, abdomen, pelvis};
    std::map<std::string, Vec3d> lm;
    for (int side = 0; side < 2; ++side) {
        const double sg = side == 0 ? 1.0 : -1.0;  // left = +x
        const std::string suf = side == 0 ? "_l" : "_r";
        const Vec3d Xs = X * sg;
        // arm: upper arm down and forward, forearm across the chest, hand towards the chin
        const Vec3d sh = sp.at(tS) + Ns * (bTh - inset) + Xs * (0.75 * aTh);
        const Vec3d el = sh + (Ts * -0.70 + Ns * 0.62 + Xs * 0.25).unitSafe() * uaL;
        const double fwd = side == 0 ? 0.50 : 0.36;  // forearms cross at different depths
        const Vec3d wr = el + (Ts * 0.55 + Ns * fwd + Xs * -0.70).unitSafe() * faL;
        const Vec3d handDir = (Ts * 0.75 + Ns * 0.35 + Xs * -0.30).unitSafe();
        const Vec3d mc = wr + handDir * handL;
        parts.push_back(cone(sh, el, 0.18 * fl * rs, 0.13 * fl * rs));
        parts.push_back(cone(el, wr, 0.13 * fl * rs, 0.09 * fl * rs));
        const Mat3d handR = frameFromAxes(W.applyDir(handDir), W.applyDir(Xs));
        parts.push_back(
            ellipsoid(W.apply(wr + handDir * (0.55 * handL)), handR,
                      Vec3d(0.12 * fl * rs, 0.06 * fl * rs, 0.75 * handL + 0.05 * fl * rs)));
        // leg: hip flexed, knee flexed, foot forward and medial
        const Vec3d hip = pvC + Xs * (0.60 * aPv) + Np * (0.25 * bPv) - Tp * (0.10 * cPv);
        const Vec3d kn = hip + (Tp * 0.35 + Np * 0.92 + Xs * 0.18).unitSafe() * thighL;
        const Vec3d an = kn + (Tp * -0.92 + Np * -0.15 + Xs * 0.05).unitSafe() * legL;
        const Vec3d footDir = (Tp * 0.15 + Np * 0.80 + Xs * -0.45).unitSafe();
        const Vec3d mt = an + footDir * footL;
        parts.push_back(cone(hip, kn, 0.27 * fl * rs, 0.16 * fl * rs));
        parts.push_back(cone(kn, an, 0.16 * fl * rs, 0.10 * fl * rs));
        parts.push_back(cone(an, mt + footDir * (0.12 * footL), 0.09 * fl * rs, 0.08 * fl * rs));
        lm["humeral_head" + suf] = sh;
        lm["elbow" + suf] = el;
        lm["wrist" + suf] = wr;
        lm["metacarpus" + suf] = mc;
        lm["femoral_head" + suf] = hip;
        lm["knee" + suf] = kn;
        lm["ankle" + suf] = an;
        lm["metatarsus" + suf] = mt;
    }
    G.body = smoothUnion(parts, P.blendMm);
    G.head = smoothUnion({head, face}, P.blendMm);
    G.trunk = smoothUnion({neck, thorax, abdomen, pelvis}, P.blendMm);

    // Organs
    const double ts = 1.0 + 0.06 * hx;  // scalp + skull
    const double tc = 0.5 + 0.05 * hx;  // subarachnoid CSF
    const Vec3d Hb = H + yH * (0.03 * hy) + zH * (0.05 * hz);
    if (P.organs) {
        G.organs["csf"] = ell(H, hR, Vec3d(hx - ts, hy - ts, hz - ts));
        G.organs["brain"] =
            ell(Hb, hR, Vec3d(hx - ts - tc, hy - ts - tc - 0.03 * hy, hz - ts - tc - 0.05 * hz));
        const double re = 0.085 * P.bpd;
        std::vector<ShapePtr> eyes;
        for (double sg : {1.0, -1.0}) {
            eyes.push_back(sphere(
                W.apply(H + xH * (0.36 * hx * sg) - yH * (0.72 * hy) - zH * (0.40 * hz)), re));
        }
        G.organs["eyes"] = unite(eyes);
        std::vector<ShapePtr> vert;
        const int segs = 10;
        for (int i = 0; i < segs; ++i) {
            vert.push_back(capsule(W.apply(sp.at(double(i) / segs)),
                                   W.apply(sp.at(double(i + 1) / segs)), spineR));
        }
        G.organs["spine"] = unite(vert);
        std::vector<ShapePtr> lungs;
        for (double sg : {1.0, -1.0}) {
            lungs.push_back(ell(thC + X * (0.42 * aTh * sg) - Nt * (0.05 * bTh) + Tt * (0.05 * cTh),
                                thR, Vec3d(0.40 * aTh, 0.62 * bTh, 0.62 * cTh)));
        }
        G.organs["lungs"] = unite(lungs);
        G.organs["heart"] = ell(thC + X * (0.10 * aTh) + Nt * (0.28 * bTh) - Tt * (0.12 * cTh), thR,
                                Vec3d(0.38 * aTh, 0.40 * bTh, 0.38 * cTh));
        G.organs["stomach"] = ell(abC + X * (0.38 * aAb) + Na * (0.05 * bAb) + Ta * (0.35 * cAb),
                                  abR, Vec3d(0.22 * aAb, 0.20 * bAb, 0.28 * cAb));
    }
    const Vec3d bladderC = pvC + Np * (0.40 * bPv) + Tp * (0.15 * cPv);
    if (P.organs) G.organs["bladder"] = sphere(W.apply(bladderC), 0.28 * bPv);

    lm["cortex_center"] = Hb;
    lm["c1"] = c1;
    lm["c7"] = c7;
    lm["t10"] = sp.at(0.38);
    lm["sacrum"] = sp.at(0.0);
    lm["bladder"] = bladderC;
    for (auto& [name, p] : lm) G.landmarks[name] = W.apply(p);

    G.headCentre = W.apply(H);
    G.headX = W.applyDir(xH);
    G.headY = W.applyDir(yH);
    G.headZ = W.applyDir(zH);
    G.abdomenCentre = W.apply(abC);
    G.abdomenX = W.applyDir(column(abR, 0));
    G.abdomenY = W.applyDir(column(abR, 1));
    G.umbilicus = W.apply(abC + Na * (0.85 * bAb) - Ta * (0.10 * cAb));
    G.ventral = W.applyDir(Na);
    // CRL end points: the vertex along the body axis and the bottom of the pelvis
    const double rc = rayToSurface(*G.body, G.headCentre, G.headZ, 4.0 * hz);
    G.crown = G.headCentre + G.headZ * rc;
    const Vec3d down = W.applyDir(-Tp);
    const double rr = rayToSurface(*G.body, W.apply(pvC), down, 4.0 * cPv + 10.0);
    G.rump = W.apply(pvC) + down * rr;
    return G;
}

}  // namespace femo::phantom
