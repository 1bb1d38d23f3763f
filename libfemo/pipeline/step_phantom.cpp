// femo phantom --ga WEEKS [--modality mri|us] [--presentation ...] [--twins] [--placenta ...]
//              [--maternal-bladder empty|full] [--seed N] [--no-truth] --out DIR
// -> DIR/labels.nii.gz, DIR/landmarks.json, DIR/truth.vdb, DIR/phantom.json
#include <algorithm>
#include <chrono>

#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/phantom/phantom.h"
#include "steps.h"

namespace femo::pipeline {
namespace {

class PhantomStep final : public Step {
  public:
    PhantomStep() {
        param("ga", &ga_, "Gestational age, weeks (MRI 24-40, US 6-13)").field("gaWeeks").need();
        param("modality", &modality_, "mri (SSFP, 1x1x4 mm) or us (3-D ultrasound, 0.6 mm)");
        param("presentation", &presentation_, "cephalic, breech or transverse");
        param("twins", &twins_, "Two fetuses, each in its own sac");
        param("placenta", &placenta_, "anterior, posterior, fundal, left or right");
        param("maternal-bladder", &bladder_, "empty or full").field("maternalBladder");
        param("seed", &seed_, "Seed of every random draw (same seed, same bytes)");
        param("variation", &variation_, "SD of the biometry draws in chart z-scores (0 = medians)");
        param("spacing", &spacing_, "Voxel spacing X,Y,Z mm (default MRI 1,1,4; US 0.6)")
            .field("spacingMm");
        param("oblique", &oblique_, "Tilt of the slice direction about x and y, degrees (AX,AY)")
            .field("obliqueXDeg")
            .field("obliqueYDeg");
        param("fov-margin", &fovMargin_, "Field-of-view margin, mm").field("fovMarginMm");
        param("truth-voxel", &truthVoxel_, "Finest truth level-set voxel, mm")
            .field("truthVoxelMm");
        param("truth-max-voxel", &truthMaxVoxel_, "Coarsest truth voxel, mm");
        param("truth-max-band", &truthMaxBand_, "Narrow-band voxel budget per tissue");
        param("no-truth", &noTruth_,
              "Skip the analytic truth level sets (truth.vdb: benchmark material, not a model "
              "input)");
        param("noise", &noise_, "Boundary label noise: flip probability of a boundary voxel")
            .field("realism.boundaryNoise");
        param("islands", &islands_, "Number of isolated outlier islands").field("realism.islands");
        param("holes", &holes_, "Number of small holes").field("realism.holes");
        param("missing-slab", &missingSlab_, "Slices emptied through the uterus")
            .field("realism.missingSlab");
        param("out", &out_, "Output folder").need().outputFolder();
    }
    std::string name() const override { return "phantom"; }
    std::string description() const override {
        return "Growth-chart-driven uterofetal-unit phantom with analytic truth";
    }

    StepOutcome run(const StepContext& ctx) override {
        const auto t0 = std::chrono::steady_clock::now();
        phantom::PhantomOptions o;
        o.gaWeeks = ga_;
        o.modality = phantom::parseModality(modality_);
        o.presentation = phantom::parsePresentation(presentation_);
        o.placenta = phantom::parsePlacentaSite(placenta_);
        o.maternalBladder = phantom::parseBladderState(bladder_);
        o.twins = twins_;
        o.seed = seed_;
        o.variation = variation_;
        if (!spacing_.empty()) {
            if (spacing_.size() == 1) {
                o.spacingMm = openvdb::Vec3d(spacing_[0]);
            } else if (spacing_.size() == 3) {
                o.spacingMm = openvdb::Vec3d(spacing_[0], spacing_[1], spacing_[2]);
            } else {
                throw ParameterError(Subject::parameter("spacing"),
                                     "give one value or three (X,Y,Z mm)");
            }
        }
        if (!oblique_.empty()) {
            if (oblique_.size() != 2)
                throw ParameterError(Subject::parameter("oblique"),
                                     "give two angles (about x, about y), degrees");
            o.obliqueXDeg = oblique_[0];
            o.obliqueYDeg = oblique_[1];
        }
        o.fovMarginMm = fovMargin_;
        o.truthVoxelMm = truthVoxel_;
        o.truthMaxVoxelMm = std::max(truthMaxVoxel_, truthVoxel_);
        o.truthMaxBandVoxels = truthMaxBand_;
        o.realism.boundaryNoise = noise_;
        o.realism.islands = islands_;
        o.realism.holes = holes_;
        o.realism.missingSlab = missingSlab_;
        if (out_.empty())
            throw ParameterError(Subject::parameter("out"), "an output folder is required");

        const TissueTable& table = *ctx.tissues;
        auto* intr = ctx.bar();
        // everything is computed before anything is written: a bad input writes nothing
        const phantom::Phantom ph = phantom::buildPhantom(o, table);
        auto labels = phantom::sampleLabels(ph, intr);
        std::vector<phantom::TruthInfo> info;
        openvdb::GridPtrVec truth;
        if (!noTruth_) truth = phantom::truthLevelSets(ph, &info, intr);
        const auto counts = labelVoxelCounts(*labels);  // before degradation: the truth's match
        const nlohmann::json realism = phantom::applyRealism(*labels, ph);
        const auto countsAfter = labelVoxelCounts(*labels);

        nlohmann::json report = ph.report;
        const double vv = ph.geometry.voxelVolume();
        nlohmann::json lab = nlohmann::json::array();
        for (const auto& [id, n] : countsAfter) {
            lab.push_back({{"id", id},
                           {"tissue", table.nameOf(id)},
                           {"voxels", n},
                           {"volume_ml", n * vv / 1000.0}});
        }
        report["labels"] = lab;
        nlohmann::json tr = nlohmann::json::array();
        for (const auto& t : info) {
            const auto it = counts.find(t.id);
            const double lv = it == counts.end() ? 0.0 : it->second * vv / 1000.0;
            tr.push_back({{"id", t.id},
                          {"tissue", t.name},
                          {"voxel_mm", t.voxelMm},
                          {"volume_ml", t.volumeMl},
                          {"label_volume_ml", lv},
                          {"active_voxels", t.activeVoxels},
                          {"clipped_by_fov", t.clippedByFov}});
        }
        report["truth"] = tr;
        report["truth_note"] =
            "each grid is the labelled region of the tissue (its shape minus higher-priority "
            "shapes, clipped to the field of view), sampled from the analytic distance; "
            "label_volume_ml is the label map's volume before any realism degradation";
        report["realism_applied"] = realism;
        report["outputs"] = {{"labels", "labels.nii.gz"},
                             {"landmarks", "landmarks.json"},
                             {"report", "phantom.json"}};
        if (!noTruth_) report["outputs"]["truth"] = "truth.vdb";

        io::makeDirectories(out_);
        io::writeLabelImage(out_ + "/labels.nii.gz", *labels, ph.geometry);
        io::writeLandmarks(out_ + "/landmarks.json", ph.landmarks,
                           {{"source", "femo phantom"},
                            {"notes",
                             "maternal pelvis landmarks and the 22 fetal armature landmarks "
                             "(twins: fetus2_ prefix), LPS mm"}});
        if (!noTruth_) {
            openvdb::MetaMap fileMeta;
            fileMeta.insertMeta(meta::kSource, openvdb::StringMetadata("femo phantom"));
            io::writeVdb(out_ + "/truth.vdb", truth, fileMeta);
        }
        io::writeJson(out_ + "/phantom.json", report);
        return {report,
                formatted("femo phantom: %s, %.1f weeks, %d x %d x %d voxels, %zu truth grids, "
                          "%.1f s -> %s",
                          modality_.c_str(), ga_, ph.geometry.size[0], ph.geometry.size[1],
                          ph.geometry.size[2], truth.size(), secondsSince(t0), out_.c_str())};
    }

  private:
    double ga_ = 0.0;
    std::string modality_ = "mri", presentation_ = "cephalic", placenta_ = "anterior",
                bladder_ = "empty";
    bool twins_ = false, noTruth_ = false;
    std::uint64_t seed_ = 1;
    double variation_ = 0.5;
    std::vector<double> spacing_, oblique_;
    double fovMargin_ = 25.0;
    double truthVoxel_ = 0.25, truthMaxVoxel_ = 1.0;
    std::int64_t truthMaxBand_ = 8'000'000;
    double noise_ = 0.0;
    int islands_ = 0, holes_ = 0, missingSlab_ = 0;
    std::string out_;
};

}  // namespace

std::unique_ptr<Step> makePhantomStep() {
    return std::make_unique<PhantomStep>();
}

}  // namespace femo::pipeline
