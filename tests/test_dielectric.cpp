// Gabriel 1996 Cole-Cole properties, tissue properties and the Debye fit.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <numbers>

#include "libfemo/core/dielectric.h"
#include "libfemo/core/error.h"
#include "tests/test_support.h"

using namespace femo;

namespace {

const ColeCole& row(const std::string& name) {
    const ColeCole* r = ColeColeTable::builtin().find(name);
    if (!r) throw std::runtime_error("missing row " + name);
    return *r;
}

Dielectric at(const ColeCole& m, double f) {
    return dielectricFromPermittivity(m.permittivity(f), f);
}

}  // namespace

TEST(Dielectric, MuscleAndFatAt900MHzMatchPublishedValues) {
    // Published (Gabriel 1996 model, IFAC-CNR tables): muscle 55.0 / 0.943 S/m; fat (not
    // infiltrated) 5.46 / 0.051 S/m at 900 MHz.
    const auto muscle = at(row("Muscle"), 900e6);
    EXPECT_NEAR(muscle.epsR, 55.0, 0.05);
    EXPECT_NEAR(muscle.sigma, 0.943, 0.001);
    const auto fat = at(row("Fat (Not Infiltrated)"), 900e6);
    EXPECT_NEAR(fat.epsR, 5.46, 0.005);
    EXPECT_NEAR(fat.sigma, 0.051, 0.0005);
}

// The tests' own Cole-Cole sum (test_support.cpp) against the values IFAC-CNR publishes for
// Gabriel's model (niremf.ifac.cnr.it/tissprop), and femo's table against it at both
// frequencies the exports are tested at.
TEST(Dielectric, IndependentColeColeSumMatchesPublishedValues) {
    const struct {
        const char* tissue;
        double f, epsR, sigma;
    } published[] = {{"Muscle", 900e6, 55.032, 0.94296},
                     {"Fat (Not Infiltrated)", 900e6, 5.4620, 0.051044},
                     {"Brain (Grey Matter)", 900e6, 52.725, 0.94229},
                     {"Cerebro Spinal Fluid", 900e6, 68.638, 2.4126},
                     {"Muscle", 2.45e9, 52.729, 1.7388},
                     {"Fat (Not Infiltrated)", 2.45e9, 5.2801, 0.10452},
                     {"Brain (Grey Matter)", 2.45e9, 48.911, 1.8078},
                     {"Cerebro Spinal Fluid", 2.45e9, 66.243, 3.4578}};
    for (const auto& p : published) {
        const test::Gabriel g = test::gabriel1996(p.tissue, p.f);
        EXPECT_NEAR(g.epsR, p.epsR, 1e-4 * p.epsR) << p.tissue << " at " << p.f;
        EXPECT_NEAR(g.sigma, p.sigma, 1e-4 * p.sigma) << p.tissue << " at " << p.f;
        const Dielectric d = at(row(p.tissue), p.f);
        EXPECT_NEAR(d.epsR, g.epsR, 1e-9 * g.epsR) << p.tissue << " at " << p.f;
        EXPECT_NEAR(d.sigma, g.sigma, 1e-9 * g.sigma) << p.tissue << " at " << p.f;
    }
}

TEST(Dielectric, TableHasAllGabrielRowsWithUnitsConverted) {
    const auto& t = ColeColeTable::builtin();
    EXPECT_EQ(t.rows().size(), 44u);
    const ColeCole& m = row("muscle");  // case-insensitive lookup
    EXPECT_DOUBLE_EQ(m.epsInf, 4.0);
    EXPECT_NEAR(m.tau[0], 7.234e-12, 1e-18);   // ps
    EXPECT_NEAR(m.tau[1], 353.678e-9, 1e-15);  // ns
    EXPECT_NEAR(m.tau[2], 318.310e-6, 1e-12);  // us
    EXPECT_NEAR(m.tau[3], 2.274e-3, 1e-9);     // ms
    EXPECT_EQ(t.find("no such tissue"), nullptr);
}

TEST(Dielectric, SinglePoleWithoutBroadeningIsDebye) {
    ColeCole m;
    m.epsInf = 5.0;
    m.deltaEps = {70.0, 0.0, 0.0, 0.0};
    m.tau = {8e-12, 1e-9, 1e-6, 1e-3};
    m.alpha = {0.0, 0.0, 0.0, 0.0};
    m.sigmaIonic = 0.5;
    for (double f : {1e6, 1e8, 1e9, 2e10}) {
        const double w = 2 * std::numbers::pi * f;
        const std::complex<double> expected = 5.0 + 70.0 / std::complex<double>(1.0, w * 8e-12) +
                                              0.5 / std::complex<double>(0.0, w * kEpsilon0);
        const auto got = m.permittivity(f);
        EXPECT_NEAR(got.real(), expected.real(), 1e-9 * std::abs(expected));
        EXPECT_NEAR(got.imag(), expected.imag(), 1e-9 * std::abs(expected));
    }
}

TEST(Dielectric, DispersionIsPhysical) {
    // eps_r falls and sigma rises with frequency (a passive relaxation medium).
    for (const char* name : {"Muscle", "Fat (Not Infiltrated)", "Blood", "Uterus"}) {
        double lastEps = 1e30, lastSigma = 0.0;
        for (double f = 1e3; f <= 1e11; f *= 3.0) {
            const auto d = at(row(name), f);
            EXPECT_LT(d.epsR, lastEps) << name << " at " << f;
            EXPECT_GT(d.sigma, lastSigma) << name << " at " << f;
            lastEps = d.epsR;
            lastSigma = d.sigma;
        }
    }
}

TEST(Dielectric, FrequencyOutsideValidityRangeIsRefused) {
    EXPECT_THROW(row("Muscle").permittivity(5.0), InvalidInput);
    EXPECT_THROW(row("Muscle").permittivity(2e11), InvalidInput);
    EXPECT_THROW(checkFrequency(std::nan("")), InvalidInput);
    EXPECT_NO_THROW(checkFrequency(10.0));
    EXPECT_NO_THROW(checkFrequency(100e9));
    // The error names the parameter it is given.
    EXPECT_THAT([] { checkFrequency(5.0, "frequencyHz"); },
                testing::Throws<InvalidInput>(testing::AllOf(
                    testing::Property(&Error::subject, Subject::parameter("frequencyHz")),
                    testing::Property(&Error::reason,
                                      "frequency 5 Hz is outside the validity range of the "
                                      "Gabriel 1996 model (10 Hz - 100 GHz)"))));
}

TEST(Dielectric, MaterialsOfLabelsComeFromTheTable) {
    const auto& table = TissueTable::builtin();
    // At a frequency: each label's tissueProperties(), in the order of the ids.
    const auto at900 = materialsFor({21, 1}, 900e6, table);
    ASSERT_EQ(at900.size(), 2u);
    const struct {
        int id;
        const char *name, *gabriel;
    } expected[] = {{21, "fetal_brain", "Brain (Grey Matter)"}, {1, "maternal_body", "Muscle"}};
    for (int i = 0; i < 2; ++i) {
        // Gabriel's model evaluated by the test's own Cole-Cole sum (test_support.cpp).
        const test::Gabriel p = test::gabriel1996(expected[i].gabriel, 900e6);
        EXPECT_EQ(at900[i].id, expected[i].id);
        EXPECT_EQ(at900[i].name, expected[i].name);
        EXPECT_EQ(at900[i].model, std::string("gabriel1996:") + expected[i].gabriel);
        EXPECT_NEAR(at900[i].epsR, p.epsR, 1e-9 * p.epsR);
        EXPECT_NEAR(at900[i].sigma, p.sigma, 1e-9 * p.sigma);
    }
    // Without: name, density and stand-in only; an id the table lacks is "unknown".
    const auto plain = materialsFor({1, 999}, 0.0, table);
    ASSERT_EQ(plain.size(), 2u);
    EXPECT_EQ(plain[0].name, "maternal_body");
    EXPECT_DOUBLE_EQ(plain[0].densityKgM3, test::itisDensityKgM3("Muscle"));
    EXPECT_EQ(plain[0].standIn, table.byId(1)->standIn);
    EXPECT_DOUBLE_EQ(plain[0].epsR, 1.0);
    EXPECT_EQ(plain[1].id, 999);
    EXPECT_EQ(plain[1].name, "label_999");
    EXPECT_EQ(plain[1].model, "unknown");
    // With a frequency, an id the table lacks has no properties.
    EXPECT_THAT(
        [&] {
            materialsFor({1, 999}, 900e6, table);
        },
        testing::Throws<InvalidInput>(testing::Property(
            &Error::reason, "label 999 is not in the tissue table: no dielectric properties")));
}

TEST(Dielectric, TissuePropertiesComeFromTheTable) {
    const auto& table = TissueTable::builtin();
    const auto body = tissueProperties(*table.byId(1), 900e6);  // maternal body: muscle
    EXPECT_NEAR(body.epsR, 55.03, 0.02);
    EXPECT_EQ(body.model, "gabriel1996:Muscle");
    EXPECT_FALSE(body.standIn.empty());
    EXPECT_NEAR(body.densityKgM3, 1090.4, 1e-9);
    const auto air = tissueProperties(*table.byId(0), 900e6);  // constant
    EXPECT_DOUBLE_EQ(air.epsR, 1.0);
    EXPECT_DOUBLE_EQ(air.sigma, 0.0);
    EXPECT_EQ(air.model, "constant");
    const auto amniotic = tissueProperties(*table.byId(12), 900e6);  // CSF stand-in
    EXPECT_NEAR(amniotic.epsR, test::gabriel1996("Cerebro Spinal Fluid", 900e6).epsR,
                1e-9 * amniotic.epsR);
    EXPECT_NEAR(amniotic.densityKgM3, test::itisDensityKgM3("Cerebrospinal Fluid"), 1e-9);
    Tissue bogus;
    bogus.name = "bogus";
    bogus.gabriel = "Unobtainium";
    EXPECT_THROW(tissueProperties(bogus, 900e6), InvalidInput);
}

TEST(Dielectric, DebyeFitRecoversAnExactDebyeMedium) {
    // A 3-pole Debye medium written as Cole-Cole terms with alpha = 0: the fit must find it.
    ColeCole m;
    m.epsInf = 4.0;
    m.deltaEps = {50.0, 20.0, 8.0, 0.0};
    m.tau = {7e-12, 1.5e-10, 2e-9, 1e-3};
    m.alpha = {0.0, 0.0, 0.0, 0.0};
    m.sigmaIonic = 0.3;
    DebyeFitOptions o;
    o.minHz = 50e6;
    o.maxHz = 20e9;
    o.iterations = 1500;
    const DebyeFit fit = fitDebye(m, o);
    EXPECT_LT(fit.maxEpsRelError, 0.01);
    EXPECT_LT(fit.maxSigmaRelError, 0.01);
    EXPECT_NEAR(fit.epsInf, 4.0, 0.3);
    EXPECT_NEAR(fit.sigma, 0.3, 0.03);
}

TEST(Dielectric, DebyeFitOfMuscleOverAnFdtdBand) {
    DebyeFitOptions o;  // 100 MHz - 6 GHz
    const DebyeFit fit = fitDebye(row("Muscle"), o);
    EXPECT_GE(fit.epsInf, 1.0);
    EXPECT_GE(fit.sigma, 0.0);
    for (int k = 0; k < 3; ++k) EXPECT_GE(fit.deltaEps[k], 0.0);
    EXPECT_LT(fit.tau[0], fit.tau[1]);
    EXPECT_LT(fit.tau[1], fit.tau[2]);
    EXPECT_LT(fit.maxEpsRelError, 0.03);
    EXPECT_LT(fit.maxSigmaRelError, 0.05);
    // Between the fit samples, at 900 MHz, the fit reproduces the published values.
    const auto d = dielectricFromPermittivity(fit.permittivity(900e6), 900e6);
    EXPECT_NEAR(d.epsR, 55.0, 1.0);
    EXPECT_NEAR(d.sigma, 0.943, 0.03);
    DebyeFitOptions bad;
    bad.minHz = 1e9;
    bad.maxHz = 1e8;
    EXPECT_THROW(fitDebye(row("Muscle"), bad), InvalidInput);
}

TEST(Dielectric, MalformedTableIsAnIoError) {
    femo::test::ScratchDir dir("dielectric");
    const std::string path = dir.file("bad.tsv");
    {
        std::ofstream f(path);
        f << "tissue\teps_inf\td_eps1\ttau1_ps\talpha1\td_eps2\ttau2_ns\talpha2\tsigma_ionic\t"
             "d_eps3\ttau3_us\talpha3\td_eps4\ttau4_ms\talpha4\n";
        f << "Thing\t4\tfifty\t7\t0.1\t1\t1\t0\t0.2\t0\t1\t0\t0\t1\t0\n";
    }
    EXPECT_THROW(ColeColeTable::load(path), IoError);
    EXPECT_THROW(ColeColeTable::load(dir.file("missing.tsv")), IoError);
}
