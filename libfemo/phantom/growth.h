/// @file growth.h
/// @brief Public growth charts by gestational age (GA, menstrual weeks) that size the phantoms.
///
/// Every function gives the chart's median and, where the source reports a spread, a 5th-95th
/// percentile band. The formulas and their sources are in growth.cpp beside each function.
/// Lengths are in millimetres, volumes in millilitres, weights in grams.
#pragma once

namespace femo::phantom::growth {

/// A chart value: median and 5th / 95th percentiles.
struct ChartValue {
    double median = 0.0;
    double p5 = 0.0;
    double p95 = 0.0;
    bool contains(double v) const { return v >= p5 && v <= p95; }
};

/// Crown-rump length (Robinson & Fleming 1975), valid 6-14 weeks.
ChartValue crownRumpLength(double gaWeeks);
/// Gestational age (weeks) from a crown-rump length (Robinson & Fleming 1975).
double gaFromCrownRump(double crlMm);
/// Biparietal diameter (Hadlock 1984), 14-42 weeks.
ChartValue biparietalDiameter(double gaWeeks);
/// Head circumference (Hadlock 1984).
ChartValue headCircumference(double gaWeeks);
/// Abdominal circumference (Hadlock 1984).
ChartValue abdominalCircumference(double gaWeeks);
/// Femur length (Hadlock 1984).
ChartValue femurLength(double gaWeeks);
/// Estimated fetal weight chart by age (Hadlock 1991 in-utero weight standard), grams.
ChartValue fetalWeight(double gaWeeks);
/// @brief Hadlock 1985 estimated fetal weight (grams) from HC, AC and FL in millimetres.
double hadlockEfw(double hcMm, double acMm, double flMm);
/// Amniotic fluid volume (Brace & Wolf 1989), millilitres, 8-42 weeks.
ChartValue amnioticFluidVolume(double gaWeeks);
/// Placental weight (grams) by age (approximate, see growth.cpp).
ChartValue placentalWeight(double gaWeeks);
/// Placental thickness (mm): about the GA in weeks, capped at 40 mm (see growth.cpp).
double placentalThickness(double gaWeeks);
/// Mean gestational-sac diameter (mm) for 5-13 weeks: MSD = GA(days) - 30.
ChartValue meanSacDiameter(double gaWeeks);
/// Yolk-sac inner diameter (mm), 5-12 weeks (Lindsay et al. 1992), shrinking after 11 weeks.
ChartValue yolkSacDiameter(double gaWeeks);
/// Myometrial (uterine wall) thickness (mm) by age (approximate, see growth.cpp).
double uterineWallThickness(double gaWeeks);
/// Crown-heel length (mm) by Haase's rule, used for the trunk length after 14 weeks.
double crownHeelLength(double gaWeeks);
/// Umbilical cord diameter (mm) by age (approximate, see growth.cpp).
double cordDiameter(double gaWeeks);
/// Symphysis-fundal height (mm), McDonald's rule (about GA cm from 20 weeks), +/- 30 mm.
ChartValue symphysisFundalHeight(double gaWeeks);

}  // namespace femo::phantom::growth
