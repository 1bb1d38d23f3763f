#include "libfemo/phantom/growth.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <utility>

namespace femo::phantom::growth {

namespace {

constexpr double kZ95 = 1.6448536269514722;  // standard normal quantile of 0.95

// Piecewise-linear interpolation in a (x, y) table, clamped at the ends.
template <std::size_t N>
double interp(const std::array<std::pair<double, double>, N>& t, double x) {
    if (x <= t.front().first) return t.front().second;
    if (x >= t.back().first) return t.back().second;
    for (std::size_t i = 1; i < N; ++i) {
        if (x <= t[i].first) {
            const double u = (x - t[i - 1].first) / (t[i].first - t[i - 1].first);
            return t[i - 1].second + u * (t[i].second - t[i - 1].second);
        }
    }
    return t.back().second;
}

// Hadlock FP, Deter RL, Harrist RB, Park SK. Estimating fetal age: computer-assisted analysis
// of multiple fetal growth parameters. Radiology 1984;152:497-501. Mean parameter (cm) as a
// function of menstrual age MA (weeks):
//   BPD = -3.08 + 0.41 MA - 0.000061 MA^3
//   HC  = -11.48 + 1.56 MA - 0.0002548 MA^3
//   AC  = -13.3 + 1.61 MA - 0.00998 MA^2
//   FL  = -3.91 + 0.427 MA - 0.0034 MA^2
// (consistent with the paper's inverse age formulas, e.g. MA = 10.35 + 2.460 FL + 0.170 FL^2).
double hadlockBpdCm(double ma) {
    return -3.08 + 0.41 * ma - 0.000061 * ma * ma * ma;
}
double hadlockHcCm(double ma) {
    return -11.48 + 1.56 * ma - 0.0002548 * ma * ma * ma;
}
double hadlockAcCm(double ma) {
    return -13.3 + 1.61 * ma - 0.00998 * ma * ma;
}
double hadlockFlCm(double ma) {
    return -3.91 + 0.427 * ma - 0.0034 * ma * ma;
}

// The variability Hadlock et al. report is the +/- 2 SD error of the age predicted from one
// parameter, per 6-week interval (12-18, 18-24, 24-30, 30-36, 36-42 weeks). The percentile
// band of the parameter at age MA is taken as the median curve at MA -/+ 1.645 SD (the age
// spread mapped through the growth curve). The 2 SD values below are approximately those of
// the paper's table (weeks).
double hadlockTwoSdWeeks(const std::array<double, 5>& twoSd, double ma) {
    const std::array<std::pair<double, double>, 5> t{
        {{15.0, twoSd[0]}, {21.0, twoSd[1]}, {27.0, twoSd[2]}, {33.0, twoSd[3]}, {39.0, twoSd[4]}}};
    return interp(t, ma);
}

ChartValue hadlockBand(double (*f)(double), const std::array<double, 5>& twoSd, double ma) {
    const double sd = 0.5 * hadlockTwoSdWeeks(twoSd, ma);
    ChartValue v;
    v.median = 10.0 * f(ma);
    v.p5 = 10.0 * f(ma - kZ95 * sd);
    v.p95 = 10.0 * f(ma + kZ95 * sd);
    if (v.p5 > v.p95) std::swap(v.p5, v.p95);
    return v;
}

}  // namespace

ChartValue crownRumpLength(double ga) {
    // Robinson HP, Fleming JEE. A critical evaluation of sonar "crown-rump length"
    // measurements. Br J Obstet Gynaecol 1975;82:702-710:
    //   GA (days) = 8.052 sqrt(CRL mm) + 23.73,
    // with 95% confidence limits of +/- 4.7 days for one measurement (SD ~ 2.4 days).
    auto crl = [](double days) {
        const double r = std::max(0.0, (days - 23.73) / 8.052);
        return r * r;
    };
    const double days = ga * 7.0, sd = 4.7 / 1.96;
    return {crl(days), crl(days - kZ95 * sd), crl(days + kZ95 * sd)};
}

double gaFromCrownRump(double crlMm) {
    return (8.052 * std::sqrt(std::max(0.0, crlMm)) + 23.73) / 7.0;
}

ChartValue biparietalDiameter(double ga) {
    return hadlockBand(&hadlockBpdCm, {1.2, 1.7, 2.2, 3.1, 3.2}, ga);
}
ChartValue headCircumference(double ga) {
    return hadlockBand(&hadlockHcCm, {1.3, 1.6, 2.3, 2.7, 3.4}, ga);
}
ChartValue abdominalCircumference(double ga) {
    return hadlockBand(&hadlockAcCm, {1.7, 2.1, 2.2, 3.0, 2.5}, ga);
}
ChartValue femurLength(double ga) {
    return hadlockBand(&hadlockFlCm, {1.4, 1.8, 2.1, 2.5, 3.1}, ga);
}

ChartValue fetalWeight(double ga) {
    // Hadlock FP, Harrist RB, Martinez-Poyer J. In utero analysis of fetal growth: a
    // sonographic weight standard. Radiology 1991;181:129-133:
    //   ln(weight g) = 0.578 + 0.332 GA - 0.00354 GA^2   (1559 g at 30 weeks, 3619 g at 40)
    // with a standard deviation of about 12.7% of the predicted weight.
    const double m = std::exp(0.578 + 0.332 * ga - 0.00354 * ga * ga);
    return {m, m * (1.0 - kZ95 * 0.127), m * (1.0 + kZ95 * 0.127)};
}

double hadlockEfw(double hcMm, double acMm, double flMm) {
    // Hadlock FP, Harrist RB, Sharman RS, Deter RL, Park SK. Estimation of fetal weight with
    // the use of head, body, and femur measurements - a prospective study. Am J Obstet
    // Gynecol 1985;151:333-337 (HC, AC, FL in cm):
    //   log10(EFW g) = 1.326 - 0.00326 AC FL + 0.0107 HC + 0.0438 AC + 0.158 FL
    const double hc = hcMm / 10.0, ac = acMm / 10.0, fl = flMm / 10.0;
    return std::pow(10.0, 1.326 - 0.00326 * ac * fl + 0.0107 * hc + 0.0438 * ac + 0.158 * fl);
}

ChartValue amnioticFluidVolume(double ga) {
    // Brace RA, Wolf EJ. Normal amniotic fluid volume changes throughout pregnancy. Am J
    // Obstet Gynecol 1989;161:382-388 (705 measurements by dye dilution / at hysterotomy):
    // about 30 ml at 10 weeks, 190 ml at 16 weeks, a plateau of ~700-800 ml between 22 and 39
    // weeks and a decline near term. The means below are read from their figure at 2-week
    // steps (approximate); the 5th-95th range is very wide, modelled as log-normal with
    // sigma 0.45 (about x0.48 / x2.1 around the median, as in their percentile curves).
    static const std::array<std::pair<double, double>, 18> t{{{8, 15},
                                                              {10, 30},
                                                              {12, 60},
                                                              {14, 110},
                                                              {16, 190},
                                                              {18, 290},
                                                              {20, 400},
                                                              {22, 510},
                                                              {24, 600},
                                                              {26, 670},
                                                              {28, 730},
                                                              {30, 770},
                                                              {32, 790},
                                                              {34, 790},
                                                              {36, 760},
                                                              {38, 720},
                                                              {40, 640},
                                                              {42, 500}}};
    const double m = interp(t, ga);
    return {m, m * std::exp(-kZ95 * 0.45), m * std::exp(kZ95 * 0.45)};
}

ChartValue placentalWeight(double ga) {
    // Approximate means of trimmed singleton placental weight by age (Pinar H, Sung CJ,
    // Oyer CE, Singer DB. Reference values for singleton and twin placental weights. Pediatr
    // Pathol Lab Med 1996;16:901-907), interpolated; spread +/- 25% for the 5th-95th band.
    // Before 20 weeks the placenta is extrapolated linearly towards ~20 g at 10 weeks.
    static const std::array<std::pair<double, double>, 8> t{
        {{10, 20}, {16, 90}, {20, 170}, {24, 230}, {28, 300}, {32, 370}, {36, 440}, {40, 500}}};
    const double m = interp(t, ga);
    return {m, 0.75 * m, 1.25 * m};
}

double placentalThickness(double ga) {
    // Sonographic rule: placental thickness in mm is about the GA in weeks (Hoddick WK,
    // Mahony BS, Callen PW, Filly RA. Placental thickness. J Ultrasound Med 1985;4:479-482),
    // normally below 40 mm.
    return std::clamp(ga, 4.0, 40.0);
}

ChartValue meanSacDiameter(double ga) {
    // Mean sac diameter rule: GA (days) = MSD (mm) + 30 (Hellman LM et al., Am J Obstet
    // Gynecol 1969;103:789; used in transvaginal practice up to ~12 weeks). MSD grows ~1 mm a
    // day; the 5th-95th band is taken as +/- 9 mm (about +/- 9 days of the rule).
    const double m = std::max(2.0, ga * 7.0 - 30.0);
    return {m, std::max(1.0, m - 9.0), m + 9.0};
}

ChartValue yolkSacDiameter(double ga) {
    // Lindsay DJ, Lovett IS, Lyons EA, et al. Yolk sac diameter and shape at endovaginal US:
    // predictors of pregnancy outcome in the first trimester. Radiology 1992;183:115-118:
    // the diameter grows from ~3 mm at 5-6 weeks to ~5.5-6 mm at 10 weeks, then regresses.
    static const std::array<std::pair<double, double>, 9> t{{{5, 3.0},
                                                             {6, 3.5},
                                                             {7, 4.0},
                                                             {8, 4.5},
                                                             {9, 5.0},
                                                             {10, 5.5},
                                                             {11, 5.2},
                                                             {12, 4.6},
                                                             {13, 4.0}}};
    const double m = interp(t, ga);
    return {m, m - 1.5, m + 1.5};
}

double uterineWallThickness(double ga) {
    // Approximate myometrial thickness: ~12-14 mm in the first trimester, thinning as the
    // uterus stretches to ~5-6 mm at term (textbook ranges of fundal/corporal myometrium).
    static const std::array<std::pair<double, double>, 5> t{
        {{6, 14.0}, {13, 12.0}, {20, 9.0}, {30, 7.0}, {40, 5.5}}};
    return interp(t, ga);
}

double crownHeelLength(double ga) {
    // Haase's rule (lunar months m = GA / 4): length = m^2 cm for m <= 5, 5 m cm after.
    const double m = ga / 4.0;
    return m <= 5.0 ? 10.0 * m * m : 50.0 * m;
}

double cordDiameter(double ga) {
    // Approximate umbilical-cord diameter: ~2 mm at 8 weeks, ~10 mm at 24 weeks, ~15 mm from
    // 32 weeks (cord cross-section grows until ~32 weeks, Weissman A et al., Obstet Gynecol
    // 1994;83:945; diameter ~1.5-2 cm at term).
    return std::clamp(0.55 * ga - 2.5, 2.0, 16.0);
}

ChartValue symphysisFundalHeight(double ga) {
    // McDonald's rule: SFH in cm ~ GA in weeks from 20 to 36 weeks, +/- 3 cm.
    const double m = 10.0 * ga;
    return {m, m - 30.0, m + 30.0};
}

}  // namespace femo::phantom::growth
