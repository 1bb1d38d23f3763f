// Tests of the rigid registration of the UFU into a body on the maternal pelvic landmarks.
#include <gtest/gtest.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "libfemo/body/registration.h"
#include "libfemo/core/error.h"
#include "libfemo/shape/implicit.h"
#include "test_support.h"

using namespace femo;
using body::RegistrationMethod;
using shape::Mat3d;
using shape::Rigid;
using shape::Vec3d;

namespace {

const char* kL = "femoral_head_left";
const char* kR = "femoral_head_right";
const char* kD = "l3_l4_disc";

io::Landmarks pelvis(const Vec3d& l, const Vec3d& r, const Vec3d& d) {
    io::Landmarks lm;
    lm.points[kL] = l;
    lm.points[kR] = r;
    lm.points[kD] = d;
    return lm;
}

/// The femo phantom's maternal landmarks (heads 170 mm apart, L3/L4 140 mm above, 35 mm behind).
io::Landmarks phantomPelvis() {
    return pelvis(Vec3d(85, 0, 0), Vec3d(-85, 0, 0), Vec3d(0, 35, 140));
}

/// A plausible pelvis in some image frame: the phantom's, each point moved by up to 10 mm, the
/// whole shifted by up to 300 mm.
io::Landmarks randomPelvis(std::mt19937& rng) {
    std::uniform_real_distribution<double> n(-10.0, 10.0), s(-300.0, 300.0);
    const Vec3d shift(s(rng), s(rng), s(rng));
    io::Landmarks lm = phantomPelvis();
    for (auto& [name, p] : lm.points) p += Vec3d(n(rng), n(rng), n(rng)) + shift;
    return lm;
}

Vec3d randomUnit(std::mt19937& rng) {
    std::normal_distribution<double> g;
    return Vec3d(g(rng), g(rng), g(rng)).unit();
}

Rigid randomRigid(std::mt19937& rng, double angle) {
    std::uniform_real_distribution<double> s(-500.0, 500.0);
    return Rigid{shape::rotationAbout(randomUnit(rng), angle), Vec3d(s(rng), s(rng), s(rng))};
}

double maxDiff(const Mat3d& a, const Mat3d& b) {
    double m = 0.0;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) m = std::max(m, std::abs(a(i, j) - b(i, j)));
    return m;
}

/// |R^T R - I|_max and det R.
void expectProperRotation(const Mat3d& r, double tol = 1e-12) {
    EXPECT_LT(maxDiff(r.transpose() * r, Mat3d::identity()), tol);
    EXPECT_NEAR(r.det(), 1.0, tol);
}

Vec3d col(const Mat3d& m, int j) {
    return Vec3d(m(0, j), m(1, j), m(2, j));
}

body::RegistrationOptions with(RegistrationMethod m, double maxResidualMm = 15.0) {
    body::RegistrationOptions o;
    o.method = m;
    o.maxResidualMm = maxResidualMm;
    return o;
}

using test::invalidInput;

const RegistrationMethod kBoth[] = {RegistrationMethod::Method, RegistrationMethod::LeastSquares};

}  // namespace

TEST(Registration, MinimalRotationIsRodriguesAndMapsExactlyNearAntiparallel) {
    std::mt19937 rng(7);
    for (int k = 0; k < 200; ++k) {
        const Vec3d a = randomUnit(rng), b = randomUnit(rng);
        const Mat3d r = body::minimalRotation(a, b);
        expectProperRotation(r);
        EXPECT_LT((r * a - b).length(), 1e-15);
        // the minimal one: about a x b by the angle between them (rotationAbout is Rodrigues)
        const Mat3d ref =
            shape::rotationAbout(a.cross(b), std::acos(std::clamp(a.dot(b), -1., 1.)));
        EXPECT_LT(maxDiff(r, ref), 1e-12);
    }
    // (near-)antiparallel: still a proper rotation taking a onto b to rounding
    for (double eps : {1e-3, 1e-6, 1e-8, 1e-10, 1e-13, 0.0}) {
        const Vec3d a = randomUnit(rng);
        const Vec3d b =
            (-a + eps * body::minimalRotation(Vec3d(0, 0, 1), a) * Vec3d(1, 0, 0)).unit();
        const Mat3d r = body::minimalRotation(a, b);
        expectProperRotation(r);
        EXPECT_LT((r * a - b).length(), 1e-15) << "eps " << eps;
    }
    EXPECT_LT(maxDiff(body::minimalRotation(Vec3d(1, 0, 0), Vec3d(1, 0, 0)), Mat3d::identity()),
              1e-16);
}

// (1) + (4): both estimators recover a known rigid motion of three landmarks exactly, for
// random rotations and rotations of (nearly) a half turn, including half turns that make the
// femoral-head axes antiparallel.
TEST(Registration, RecoversAKnownRigidMotionExactly) {
    std::mt19937 rng(2024);
    std::vector<Rigid> motions;
    for (int k = 0; k < 20; ++k)
        motions.push_back(randomRigid(rng, std::uniform_real_distribution<double>(0, M_PI)(rng)));
    for (double e : {1e-2, 1e-5, 1e-8, 1e-11, 0.0}) motions.push_back(randomRigid(rng, M_PI - e));
    for (const Vec3d axis : {Vec3d(0, 0, 1), Vec3d(0, 1, 0), Vec3d(0, 1, 1)})
        for (double e : {1e-4, 1e-8, 1e-12, 0.0})  // about an axis across the heads' axis
            motions.push_back(Rigid{shape::rotationAbout(axis, M_PI - e), Vec3d(10, -20, 30)});
    for (unsigned seed = 0; seed < motions.size(); ++seed) {
        std::mt19937 r2(seed);
        const io::Landmarks ufu = randomPelvis(r2);
        const Rigid& truth = motions[seed];
        const io::Landmarks bod = body::transformLandmarks(ufu, truth);
        for (RegistrationMethod m : kBoth) {
            const body::Registration reg = body::registerLandmarks(ufu, bod, with(m));
            SCOPED_TRACE("motion " + std::to_string(seed) + " " + reg.method);
            EXPECT_LT(maxDiff(reg.transform.rotation, truth.rotation), 1e-9);
            EXPECT_LT((reg.transform.translation - truth.translation).length(), 1e-9);
            expectProperRotation(reg.transform.rotation);
            for (const char* n : io::kMaternalLandmarks) EXPECT_LT(reg.residualMm.at(n), 1e-9);
            EXPECT_LT(reg.maxResidualMm, 1e-9);
            EXPECT_LT(reg.rmsMm, 1e-9);
        }
    }
}

// (2): congruent triangles give the same map from both estimators.
TEST(Registration, MethodEqualsLeastSquaresOnCongruentTriangles) {
    std::mt19937 rng(11);
    for (int k = 0; k < 30; ++k) {
        const io::Landmarks ufu = randomPelvis(rng);
        const io::Landmarks bod = body::transformLandmarks(
            ufu, randomRigid(rng, std::uniform_real_distribution<double>(0, M_PI)(rng)));
        const auto a = body::registerLandmarks(ufu, bod, with(RegistrationMethod::Method));
        const auto b = body::registerLandmarks(ufu, bod, with(RegistrationMethod::LeastSquares));
        EXPECT_LT(maxDiff(a.transform.rotation, b.transform.rotation), 1e-9);
        EXPECT_LT((a.transform.translation - b.transform.translation).length(), 1e-9);
        EXPECT_EQ(a.method, "method");
        EXPECT_EQ(b.method, "least_squares");
    }
}

// (3) + (4): on different pelves the least-squares RMS is never above the method's; the method
// maps the femoral-head midpoint exactly and the axis direction onto the body's, and brings
// the L3/L4 point into the body's half-plane (its rotation is the map of the pelvic frames).
TEST(Registration, NonCongruentTrianglesLeastSquaresFitsBestMethodKeepsTheHeads) {
    std::mt19937 rng(5);
    for (int k = 0; k < 40; ++k) {
        const io::Landmarks ufu = randomPelvis(rng);
        // another woman's pelvis, somewhere else, turned any way
        io::Landmarks bod =
            body::transformLandmarks(randomPelvis(rng), randomRigid(rng, k * M_PI / 40.0));
        const auto me = body::registerLandmarks(ufu, bod, with(RegistrationMethod::Method, 1e3));
        const auto ls =
            body::registerLandmarks(ufu, bod, with(RegistrationMethod::LeastSquares, 1e3));
        expectProperRotation(me.transform.rotation);
        expectProperRotation(ls.transform.rotation);
        EXPECT_GT(me.rmsMm, 1e-3);  // really not congruent
        EXPECT_LE(ls.rmsMm, me.rmsMm + 1e-12);
        const Vec3d mu = 0.5 * (ufu.at(kL) + ufu.at(kR)), mb = 0.5 * (bod.at(kL) + bod.at(kR));
        EXPECT_LT((me.transform.apply(mu) - mb).length(), 1e-9);
        const Vec3d au = (ufu.at(kL) - ufu.at(kR)).unit(), ab = (bod.at(kL) - bod.at(kR)).unit();
        EXPECT_LT((me.transform.applyDir(au) - ab).length(), 1e-12);
        // both heads are off by the same amount (the midpoint and the axis are matched)
        EXPECT_NEAR(me.residualMm.at(kL), me.residualMm.at(kR), 1e-9);
        // the L3/L4 point lands in the body's half-plane, not the opposite one
        const Vec3d du = me.transform.apply(ufu.at(kD)) - mb, db = bod.at(kD) - mb;
        const Vec3d pu = du - ab * du.dot(ab), pb = db - ab * db.dot(ab);
        EXPECT_LT(pu.unit().cross(pb.unit()).length(), 1e-12);
        EXPECT_GT(pu.dot(pb), 0.0);
        EXPECT_LT(maxDiff(me.transform.rotation,
                          body::pelvicFrame(bod) * body::pelvicFrame(ufu).transpose()),
                  1e-12);
        // residuals are what they say
        for (const char* n : io::kMaternalLandmarks)
            EXPECT_NEAR(ls.residualMm.at(n), (ls.transform.apply(ufu.at(n)) - bod.at(n)).length(),
                        1e-12);
    }
}

// The least-squares optimum: no small rotation or translation lowers its RMS residual.
TEST(Registration, LeastSquaresIsALocalMinimum) {
    std::mt19937 rng(9);
    const io::Landmarks ufu = randomPelvis(rng);
    const io::Landmarks bod = body::transformLandmarks(randomPelvis(rng), randomRigid(rng, 2.0));
    const auto ls = body::registerLandmarks(ufu, bod, with(RegistrationMethod::LeastSquares, 1e3));
    auto rms = [&](const Rigid& t) {
        double s = 0.0;
        for (const char* n : io::kMaternalLandmarks)
            s += (t.apply(ufu.at(n)) - bod.at(n)).lengthSqr();
        return std::sqrt(s / 3.0);
    };
    EXPECT_NEAR(rms(ls.transform), ls.rmsMm, 1e-12);
    for (int k = 0; k < 50; ++k) {
        Rigid t = ls.transform;
        t.rotation = shape::rotationAbout(randomUnit(rng), 1e-3) * t.rotation;
        t.translation += 0.05 * randomUnit(rng);
        EXPECT_GE(rms(t), ls.rmsMm);
    }
}

TEST(Registration, ReportJson) {
    const io::Landmarks ufu = phantomPelvis();
    const Rigid t{shape::rotationAbout(Vec3d(0, 0, 1), 0.3), Vec3d(1, 2, 3)};
    const auto reg = body::registerLandmarks(ufu, body::transformLandmarks(ufu, t));
    const nlohmann::json j = reg.toJson();
    EXPECT_EQ(j["method"], "method");
    EXPECT_NEAR(j["rotation"][0][1].get<double>(), t.rotation(0, 1), 1e-12);
    EXPECT_NEAR(j["translation_mm"][2].get<double>(), 3.0, 1e-9);
    EXPECT_EQ(j["residual_mm"].size(), 3u);
    EXPECT_LT(j["max_residual_mm"].get<double>(), 1e-9);
    EXPECT_TRUE(j.contains("rms_mm"));
}

// (5): each bad input is one InvalidInput naming the landmark set and the problem.
TEST(Registration, BadInputsSayWhatIsWrong) {
    const io::Landmarks good = phantomPelvis();
    for (RegistrationMethod m : kBoth) {
        body::RegistrationOptions o = with(m);
        o.ufuName = "images/landmarks.json";
        o.bodyName = "body/landmarks.json";
        // a missing landmark, in either set
        io::Landmarks missing = good;
        missing.points.erase(kD);
        InvalidInput e = invalidInput([&] { body::registerLandmarks(missing, good, o); });
        EXPECT_EQ(e.subject(), Subject::file("images/landmarks.json"));
        EXPECT_NE(e.reason().find("'l3_l4_disc' is missing"), std::string::npos) << e.reason();
        missing = good;
        missing.points.erase(kR);
        e = invalidInput([&] { body::registerLandmarks(good, missing, o); });
        EXPECT_EQ(e.subject(), Subject::file("body/landmarks.json"));
        EXPECT_NE(e.reason().find("'femoral_head_right' is missing"), std::string::npos);
        // a landmark clicked twice
        io::Landmarks dup = good;
        dup.points[kD] = good.at(kL) + Vec3d(0.3, 0.4, 0.0);
        e = invalidInput([&] { body::registerLandmarks(good, dup, o); });
        EXPECT_EQ(e.subject(), Subject::file("body/landmarks.json"));
        EXPECT_NE(e.reason().find("'femoral_head_left' and 'l3_l4_disc' are 0.5 mm apart"),
                  std::string::npos)
            << e.reason();
        EXPECT_NE(e.reason().find("duplicated"), std::string::npos);
        // three points on a line (L3/L4 0.5 mm from the heads' axis: area 42.5 mm^2)
        io::Landmarks line = good;
        line.points[kD] = Vec3d(30, 0.5, 0);
        e = invalidInput([&] { body::registerLandmarks(line, good, o); });
        EXPECT_EQ(e.subject(), Subject::file("images/landmarks.json"));
        EXPECT_NE(e.reason().find("collinear: triangle area 42.5 mm^2 < minTriangleAreaMm2 100"),
                  std::string::npos)
            << e.reason();
        // another pelvis: 30% wider than the images' is too far for a rigid fit
        io::Landmarks wide = good;
        wide.points[kL] *= 1.3;
        wide.points[kR] *= 1.3;
        e = invalidInput([&] { body::registerLandmarks(good, wide, o); });
        EXPECT_EQ(e.subject(), Subject::file("images/landmarks.json"));
        EXPECT_NE(e.reason().find("differ too much for a rigid fit"), std::string::npos);
        EXPECT_NE(e.reason().find("femoral_head_"), std::string::npos) << e.reason();
        EXPECT_NE(e.reason().find("25.5 mm off"), std::string::npos) << e.reason();
        EXPECT_NE(e.reason().find("tolerance maxResidualMm 15 mm"), std::string::npos);
        // ... and accepted with a larger tolerance, the residual reported
        o.maxResidualMm = 30.0;
        const auto reg = body::registerLandmarks(good, wide, o);
        EXPECT_GT(reg.maxResidualMm, 15.0);
        // options out of range name the option
        o.maxResidualMm = -1.0;
        EXPECT_EQ(invalidInput([&] { body::registerLandmarks(good, good, o); }).subject(),
                  Subject::parameter("maxResidualMm"));
        o.maxResidualMm = 15.0;
        o.minTriangleAreaMm2 = std::nan("");
        EXPECT_EQ(invalidInput([&] { body::registerLandmarks(good, good, o); }).subject(),
                  Subject::parameter("minTriangleAreaMm2"));
        // with the collinearity check off, an exactly degenerate triangle is a SolverError
        o.minTriangleAreaMm2 = 0.0;
        line.points[kD] = Vec3d(30, 0, 0);
        EXPECT_THROW(body::registerLandmarks(line, good, o), SolverError);
    }
    // the default names
    io::Landmarks missing = good;
    missing.points.erase(kL);
    EXPECT_EQ(invalidInput([&] { body::registerLandmarks(missing, good); }).subject(),
              Subject::file("ufuLandmarks"));
    EXPECT_EQ(invalidInput([&] { body::registerLandmarks(good, missing); }).subject(),
              Subject::file("bodyLandmarks"));
}

TEST(Registration, TransformLandmarksKeepsNamesAndDistances) {
    io::Landmarks lm = phantomPelvis();
    lm.points["extra"] = Vec3d(1, 2, 3);
    std::mt19937 rng(3);
    const Rigid t = randomRigid(rng, 1.0);
    const io::Landmarks out = body::transformLandmarks(lm, t);
    ASSERT_EQ(out.points.size(), 4u);
    for (const auto& [n, p] : lm.points) {
        EXPECT_LT((out.at(n) - (t.rotation * p + t.translation)).length(), 1e-12);
        EXPECT_NEAR((out.at(n) - out.at(kL)).length(), (p - lm.at(kL)).length(), 1e-9);
    }
}

// (6): a rigid map composed onto a level set's transform moves its zero crossing (and its
// whole distance field) with it; index lookups are unchanged.
TEST(Registration, ApplyRigidMovesALevelSet) {
    const double radius = 10.0, voxel = 0.5;
    const Vec3d centre(3.0, -4.0, 5.0);
    // a band wider than the radius, so the centre's voxel holds -radius
    auto grid = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        float(radius), openvdb::Vec3f(centre), float(voxel), float(radius / voxel + 4));
    const openvdb::math::Transform before = grid->transform();
    std::mt19937 rng(17);
    const Rigid t = randomRigid(rng, 2.5);
    const auto shared = grid->transformPtr();
    body::applyRigid(*grid, t);
    EXPECT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);
    EXPECT_NE(grid->transformPtr(), shared);  // its own transform; the old one is untouched
    EXPECT_LT((shared->indexToWorld(Vec3d(1, 2, 3)) - before.indexToWorld(Vec3d(1, 2, 3))).length(),
              1e-12);
    EXPECT_TRUE(grid->hasUniformVoxels());
    EXPECT_NEAR(grid->voxelSize()[0], voxel, 1e-12);
    for (int k = 0; k < 20; ++k) {
        const Vec3d x = centre + 15.0 * randomUnit(rng);
        EXPECT_LT((grid->transform().worldToIndex(t.apply(x)) - before.worldToIndex(x)).length(),
                  1e-9);
    }
    openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> s(*grid);
    EXPECT_NEAR(s.wsSample(t.apply(centre)), -radius, 0.05);
    for (int k = 0; k < 20; ++k) {
        const Vec3d d = randomUnit(rng);
        EXPECT_NEAR(s.wsSample(t.apply(centre + radius * d)), 0.0, 0.05);
        EXPECT_NEAR(s.wsSample(t.apply(centre + (radius - 3.0) * d)), -3.0, 0.05);
        EXPECT_NEAR(s.wsSample(t.apply(centre + (radius + 1.0) * d)), 1.0, 0.05);
    }
    // the old centre is no longer inside
    if ((t.apply(centre) - centre).length() > 2.0 * radius) {
        EXPECT_GT(s.wsSample(centre), 0.0);
    }
}

// (7): the first-trimester default puts the UFU centroid where the header says, turned to the
// body's pelvic frame, and moves with the body.
TEST(Registration, DefaultPelvicPlacement) {
    const io::Landmarks bod = phantomPelvis();
    const Vec3d centroid(12.0, -7.0, 30.0);
    const Rigid p = body::defaultPelvicPlacement(bod, centroid);
    expectProperRotation(p.rotation);
    // the phantom's first-trimester uterus centre, 45 mm above and 20 mm in front of the heads
    EXPECT_LT((p.apply(centroid) - Vec3d(0.0, -20.0, 45.0)).length(), 0.4);
    // the documented point: M + 0.27 (D - M) - 0.18 w y, y the posterior axis
    const Vec3d y = Vec3d(0, 140, -35).unit();  // perpendicular to the heads' axis and M -> D
    EXPECT_LT((p.apply(centroid) - (0.27 * Vec3d(0, 35, 140) - 0.18 * 170.0 * y)).length(), 1e-9);
    // the images' left axis goes onto the heads' axis; superior tips back by atan(35 / 140)
    EXPECT_LT((col(p.rotation, 0) - Vec3d(1, 0, 0)).length(), 1e-12);
    EXPECT_NEAR(std::acos(col(p.rotation, 2).dot(Vec3d(0, 0, 1))), std::atan2(35.0, 140.0), 1e-12);
    EXPECT_GT(col(p.rotation, 2)[1], 0.0);
    // options move the point as documented
    body::PelvicPlacementOptions o;
    o.superiorFraction = 0.5;
    o.anteriorFraction = 0.0;
    EXPECT_LT((body::defaultPelvicPlacement(bod, centroid, o).apply(centroid) - Vec3d(0, 17.5, 70))
                  .length(),
              1e-9);
    // equivariant: placing into T(body) is T o (placing into body)
    std::mt19937 rng(23);
    for (int k = 0; k < 10; ++k) {
        const io::Landmarks any = randomPelvis(rng);
        const Rigid t = randomRigid(rng, 0.3 * k);
        const Rigid a = body::defaultPelvicPlacement(any, centroid);
        const Rigid b = body::defaultPelvicPlacement(body::transformLandmarks(any, t), centroid);
        EXPECT_LT(maxDiff(b.rotation, t.rotation * a.rotation), 1e-12);
        EXPECT_LT((b.apply(centroid) - t.apply(a.apply(centroid))).length(), 1e-9);
    }
    // bad body landmarks
    io::Landmarks missing = bod;
    missing.points.erase(kD);
    const InvalidInput e = invalidInput([&] { body::defaultPelvicPlacement(missing, centroid); });
    EXPECT_EQ(e.subject(), Subject::file("bodyLandmarks"));
    EXPECT_NE(e.reason().find("l3_l4_disc"), std::string::npos);
}
