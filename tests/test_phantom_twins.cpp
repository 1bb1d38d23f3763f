// Twins, determinism and segmentation-realism degradations.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/phantom/fetus_shape.h"
#include "libfemo/phantom/growth.h"
#include "libfemo/phantom/phantom.h"
#include "libfemo/shape/implicit.h"
#include "libfemo/shape/level_set.h"
#include "libfemo/shape/measure.h"
#include "tests/phantom_test_support.h"
#include "tests/test_support.h"

using namespace femo;
using namespace femo::phantom;
using namespace femo::shape;
using namespace femo::phantom_test;

TEST(Phantom, DeterministicAndSeeded) {
    PhantomOptions o;
    o.gaWeeks = 26;
    o.seed = 11;
    o.spacingMm = openvdb::Vec3d(2, 2, 4);
    o.realism.boundaryNoise = 0.2;
    o.realism.islands = 5;
    o.realism.holes = 3;
    o.realism.missingSlab = 2;
    const Phantom a = buildPhantom(o, table()), b = buildPhantom(o, table());
    auto la = sampleLabels(a), lb = sampleLabels(b);
    const auto before = labelVoxelCounts(*la);
    const auto ra = applyRealism(*la, a), rb = applyRealism(*lb, b);
    EXPECT_EQ(ra.dump(), rb.dump());
    EXPECT_GT(ra["boundary_noise_voxels"].get<int>(), 0);
    EXPECT_EQ(ra["islands"].size(), 5u);
    EXPECT_EQ(ra["holes"].size(), 3u);
    EXPECT_GT(ra["missing_slab"]["voxels_removed"].get<int>(), 0);
    EXPECT_EQ(la->activeVoxelCount(), lb->activeVoxelCount());
    auto acc = lb->getConstAccessor();
    for (auto it = la->cbeginValueOn(); it; ++it) ASSERT_EQ(acc.getValue(it.getCoord()), *it);
    EXPECT_NE(labelVoxelCounts(*la), before);
    // the missing slab is empty
    const int k0 = ra["missing_slab"]["first_slice"].get<int>();
    for (auto it = la->cbeginValueOn(); it; ++it) {
        ASSERT_TRUE(it.getCoord().z() < k0 || it.getCoord().z() >= k0 + 2);
    }
    o.seed = 12;
    const Phantom c = buildPhantom(o, table());
    EXPECT_NE(c.report["biometry"].dump(), a.report["biometry"].dump());
}

namespace {

/// Points of a grid of step @a h over @a shape's bounds that lie inside it.
std::vector<Vec3d> interiorPoints(const Shape& shape, double h) {
    std::vector<Vec3d> pts;
    const BBoxd b = shape.bounds();
    for (double z = b.min()[2] + 0.5 * h; z < b.max()[2]; z += h) {
        for (double y = b.min()[1] + 0.5 * h; y < b.max()[1]; y += h) {
            for (double x = b.min()[0] + 0.5 * h; x < b.max()[0]; x += h) {
                if (shape.distance(Vec3d(x, y, z)) < 0.0) pts.emplace_back(x, y, z);
            }
        }
    }
    return pts;
}

/// @brief The connected regions (6-connected on a grid of step @a h) of the inside of
/// @a shape: regionOf(p) is the region of the grid node nearest @a p, -1 outside.
class Regions {
  public:
    Regions(const Shape& shape, double h) : h_(h), box_(shape.bounds()) {
        for (int k = 0; k < 3; ++k) n_[k] = static_cast<int>(std::ceil(box_.extents()[k] / h)) + 1;
        std::vector<char> inside(total(), 0);
        for (int k = 0; k < n_[2]; ++k)
            for (int j = 0; j < n_[1]; ++j)
                for (int i = 0; i < n_[0]; ++i)
                    inside[index(i, j, k)] = shape.distance(node(i, j, k)) < 0.0;
        region_.assign(total(), -1);
        std::vector<std::size_t> stack;
        for (std::size_t s = 0; s < total(); ++s) {
            if (!inside[s] || region_[s] >= 0) continue;
            region_[s] = count_;
            stack.push_back(s);
            while (!stack.empty()) {
                const std::size_t c = stack.back();
                stack.pop_back();
                const int i = static_cast<int>(c % n_[0]), j = static_cast<int>(c / n_[0] % n_[1]),
                          k = static_cast<int>(c / n_[0] / n_[1]);
                const int nb[6][3] = {{i + 1, j, k}, {i - 1, j, k}, {i, j + 1, k},
                                      {i, j - 1, k}, {i, j, k + 1}, {i, j, k - 1}};
                for (const auto& q : nb) {
                    if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] >= n_[0] || q[1] >= n_[1] ||
                        q[2] >= n_[2])
                        continue;
                    const std::size_t d = index(q[0], q[1], q[2]);
                    if (!inside[d] || region_[d] >= 0) continue;
                    region_[d] = count_;
                    stack.push_back(d);
                }
            }
            ++count_;
        }
    }
    int count() const { return count_; }
    int regionOf(const Vec3d& p) const {
        int ijk[3];
        for (int k = 0; k < 3; ++k) {
            ijk[k] = static_cast<int>(std::lround((p[k] - box_.min()[k]) / h_));
            if (ijk[k] < 0 || ijk[k] >= n_[k]) return -1;
        }
        return region_[index(ijk[0], ijk[1], ijk[2])];
    }

  private:
    std::size_t total() const { return std::size_t(n_[0]) * n_[1] * n_[2]; }
    std::size_t index(int i, int j, int k) const {
        return (std::size_t(k) * n_[1] + j) * n_[0] + i;
    }
    Vec3d node(int i, int j, int k) const { return box_.min() + Vec3d(i, j, k) * h_; }
    double h_;
    BBoxd box_;
    int n_[3];
    std::vector<int> region_;
    int count_ = 0;
};

}  // namespace

TEST(Phantom, TwinsHaveTwoFetusesInTheirOwnSacs) {
    PhantomOptions o;
    o.gaWeeks = 30;
    o.twins = true;
    o.seed = 2;
    const Phantom ph = buildPhantom(o, table());
    const int body1 = tissue::kFetalBody, body2 = tissue::kFetalBody + tissue::kSecondFetusOffset;
    EXPECT_TRUE(ph.landmarks.has("fetus2_cortex_center"));
    EXPECT_EQ(ph.labelAt(ph.landmarks.at("fetus2_cortex_center")),
              tissue::kFetalBrain + tissue::kSecondFetusOffset);
    EXPECT_EQ(ph.labelAt(ph.landmarks.at("cortex_center")), tissue::kFetalBrain);
    // the two fetal bodies do not overlap: each one's landmarks are outside the other
    const TissueShape* f1 = ph.tissue(body1);
    const TissueShape* f2 = ph.tissue(body2);
    const TissueShape* wall = ph.tissue(tissue::kUterineWall);
    const TissueShape* placenta = ph.tissue(tissue::kPlacenta);
    ASSERT_TRUE(f1 && f2 && wall && placenta);
    for (const char* n : io::kFetalLandmarks) {
        EXPECT_GT(f2->shape->distance(ph.landmarks.at(n)), 0.0) << n;
        EXPECT_GT(f1->shape->distance(ph.landmarks.at(std::string("fetus2_") + n)), 0.0) << n;
    }
    // MRI twins share one uterine cavity; their sacs are its two halves across the plane
    // through the uterus centre normal to the maternal left-right axis (a cephalic lie:
    // anteversion turns about that axis), each with its own placenta. Every point of a fetus
    // lies in the uterus and in its own half (fetus 1 on the left, +x), none in the other's.
    const auto& c = ph.report["uterus"]["centre_mm"];
    const Vec3d centre(c[0].get<double>(), c[1].get<double>(), c[2].get<double>());
    const Vec3d leftRight(1.0, 0.0, 0.0);
    const std::pair<const TissueShape*, double> fetuses[2] = {{f1, 1.0}, {f2, -1.0}};
    for (const auto& [fetus, side] : fetuses) {
        const auto pts = interiorPoints(*fetus->shape, 3.0);
        ASSERT_GT(pts.size(), 1000u) << fetus->name;
        for (const Vec3d& p : pts) {
            ASSERT_LT(wall->shape->distance(p), 0.0) << fetus->name << " outside the uterus " << p;
            ASSERT_GT(side * (p - centre).dot(leftRight), 0.0)
                << fetus->name << " point " << p << " in the other twin's sac";
        }
    }
    int placentaSides[2] = {0, 0};
    for (const Vec3d& p : interiorPoints(*placenta->shape, 3.0))
        ++placentaSides[(p - centre).dot(leftRight) > 0.0 ? 0 : 1];
    EXPECT_GT(placentaSides[0], 20) << "no placenta in the first twin's sac";
    EXPECT_GT(placentaSides[1], 20) << "no placenta in the second twin's sac";
}

TEST(Phantom, UltrasoundTwinsEachInTheirOwnAmnion) {
    PhantomOptions o;
    o.modality = Modality::Us;
    o.gaWeeks = 10;
    o.twins = true;
    o.seed = 3;
    const Phantom ph = buildPhantom(o, table());
    // first-trimester twins: one gestational sac, one amnion (amniotic fluid) per embryo. The
    // amniotic fluid is then two separate regions; each embryo lies wholly in one of them, and
    // the two embryos in different ones.
    const TissueShape* fluid = ph.tissue(tissue::kAmnioticFluid);
    const TissueShape* sac = ph.tissue(tissue::kGestationalSac);
    const TissueShape* e1 = ph.tissue(tissue::kFetalBody);
    const TissueShape* e2 = ph.tissue(tissue::kFetalBody + tissue::kSecondFetusOffset);
    ASSERT_TRUE(fluid && sac && e1 && e2);
    const Regions regions(*fluid->shape, 0.2);
    EXPECT_EQ(regions.count(), 2) << "amniotic fluid regions";
    int regionOfEmbryo[2] = {-1, -1};
    const TissueShape* embryos[2] = {e1, e2};
    for (int f = 0; f < 2; ++f) {
        const auto pts = interiorPoints(*embryos[f]->shape, 0.3);
        ASSERT_GT(pts.size(), 1000u) << embryos[f]->name;
        regionOfEmbryo[f] = regions.regionOf(pts.front());
        for (const Vec3d& p : pts) {
            ASSERT_LT(fluid->shape->distance(p), 0.0) << embryos[f]->name << " outside its amnion";
            ASSERT_LT(sac->shape->distance(p), 0.0) << embryos[f]->name << " outside the sac";
            ASSERT_EQ(regions.regionOf(p), regionOfEmbryo[f])
                << embryos[f]->name << " point " << p << " in another amnion";
        }
    }
    EXPECT_GE(regionOfEmbryo[0], 0);
    EXPECT_NE(regionOfEmbryo[0], regionOfEmbryo[1]) << "both embryos in one amnion";
}
