// femo phantom --ga WEEKS [--modality mri|us] [--presentation ...] [--twins] [--placenta ...]
//              [--maternal-bladder empty|full] [--seed N] --out DIR
// -> DIR/labels.nii.gz, DIR/landmarks.json, DIR/truth.vdb, DIR/phantom.json
#include "libfemo/phantom/phantom.h"

#include <chrono>
#include <cstdio>
#include <map>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/vdb_io.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct PhantomArgs {
    double ga = 0.0;
    std::string modality = "mri", presentation = "cephalic", placenta = "anterior",
                bladder = "empty";
    bool twins = false;
    std::uint64_t seed = 1;
    double variation = 0.5;
    std::vector<double> spacing, oblique;
    double fovMargin = 25.0;
    double truthVoxel = 0.25, truthMaxVoxel = 1.0;
    std::int64_t truthMaxBand = 8'000'000;
    double noise = 0.0;
    int islands = 0, holes = 0, missingSlab = 0;
    std::string out;
};

void run(const PhantomArgs& a) {
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    phantom::PhantomOptions o;
    o.gaWeeks = a.ga;
    o.modality = phantom::parseModality(a.modality);
    o.presentation = phantom::parsePresentation(a.presentation);
    o.placenta = phantom::parsePlacentaSite(a.placenta);
    o.maternalBladder = phantom::parseBladderState(a.bladder);
    o.twins = a.twins;
    o.seed = a.seed;
    o.variation = a.variation;
    if (!a.spacing.empty()) {
        if (a.spacing.size() == 1) {
            o.spacingMm = openvdb::Vec3d(a.spacing[0]);
        } else if (a.spacing.size() == 3) {
            o.spacingMm = openvdb::Vec3d(a.spacing[0], a.spacing[1], a.spacing[2]);
        } else {
            throw UsageError("--spacing", "give one value or three (X,Y,Z mm)");
        }
    }
    if (!a.oblique.empty()) {
        if (a.oblique.size() != 2)
            throw UsageError("--oblique", "give two angles (about x, about y), degrees");
        o.obliqueXDeg = a.oblique[0];
        o.obliqueYDeg = a.oblique[1];
    }
    o.fovMarginMm = a.fovMargin;
    o.truthVoxelMm = a.truthVoxel;
    o.truthMaxVoxelMm = std::max(a.truthMaxVoxel, a.truthVoxel);
    o.truthMaxBandVoxels = a.truthMaxBand;
    o.realism.boundaryNoise = a.noise;
    o.realism.islands = a.islands;
    o.realism.holes = a.holes;
    o.realism.missingSlab = a.missingSlab;
    if (a.out.empty()) throw UsageError("--out", "an output folder is required");

    const TissueTable& table = activeTissueTable();
    auto progress = makeProgress();
    auto* intr = globalOptions().quiet ? nullptr : &progress;

    // everything is computed before anything is written: a bad input writes nothing
    const phantom::Phantom ph = phantom::buildPhantom(o, table);
    auto labels = phantom::sampleLabels(ph, intr);
    std::vector<phantom::TruthInfo> info;
    auto truth = phantom::truthLevelSets(ph, &info, intr);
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
        "each grid is the labelled region of the tissue (its shape minus higher-priority shapes, "
        "clipped to the field of view), sampled from the analytic distance; label_volume_ml is "
        "the label map's volume before any realism degradation";
    report["realism_applied"] = realism;
    report["outputs"] = {{"labels", "labels.nii.gz"},
                         {"landmarks", "landmarks.json"},
                         {"truth", "truth.vdb"},
                         {"report", "phantom.json"}};

    io::makeDirectories(a.out);
    io::writeLabelImage(a.out + "/labels.nii.gz", *labels, ph.geometry);
    io::writeLandmarks(a.out + "/landmarks.json", ph.landmarks,
                       {{"source", "femo phantom"},
                        {"notes",
                         "maternal pelvis landmarks and the 22 fetal armature landmarks (twins: "
                         "fetus2_ prefix), LPS mm"}});
    openvdb::MetaMap fileMeta;
    fileMeta.insertMeta(meta::kSource, openvdb::StringMetadata("femo phantom"));
    io::writeVdb(a.out + "/truth.vdb", truth, fileMeta);
    io::writeJson(a.out + "/phantom.json", report);
    if (!globalOptions().quiet) {
        const double secs = std::chrono::duration<double>(clock::now() - t0).count();
        std::printf(
            "femo phantom: %s, %.1f weeks, %d x %d x %d voxels, %zu truth grids, %.1f s -> %s\n",
            a.modality.c_str(), a.ga, ph.geometry.size[0], ph.geometry.size[1], ph.geometry.size[2],
            truth.size(), secs, a.out.c_str());
    }
}

void setupPhantom(CLI::App& parent) {
    auto a = std::make_shared<PhantomArgs>();
    auto* cmd = parent.add_subcommand(
        "phantom", "Growth-chart-driven uterofetal-unit phantom with analytic truth");
    cmd->add_option("--ga", a->ga, "Gestational age, weeks (MRI 24-40, US 6-13)")->required();
    cmd->add_option("--modality", a->modality,
                    "mri (SSFP, 1x1x4 mm) or us (3-D ultrasound, 0.6 mm)");
    cmd->add_option("--presentation", a->presentation, "cephalic, breech or transverse");
    cmd->add_flag("--twins", a->twins, "Two fetuses, each in its own sac");
    cmd->add_option("--placenta", a->placenta, "anterior, posterior, fundal, left or right");
    cmd->add_option("--maternal-bladder", a->bladder, "empty or full");
    cmd->add_option("--seed", a->seed, "Seed of every random draw (same seed, same bytes)");
    cmd->add_option("--variation", a->variation,
                    "SD of the biometry draws in chart z-scores (0 = medians)");
    cmd->add_option("--spacing", a->spacing, "Voxel spacing X,Y,Z mm (default MRI 1,1,4; US 0.6)")
        ->delimiter(',');
    cmd->add_option("--oblique", a->oblique,
                    "Tilt of the slice direction about x and y, degrees (AX,AY)")
        ->delimiter(',');
    cmd->add_option("--fov-margin", a->fovMargin, "Field-of-view margin, mm");
    cmd->add_option("--truth-voxel", a->truthVoxel, "Finest truth level-set voxel, mm");
    cmd->add_option("--truth-max-voxel", a->truthMaxVoxel, "Coarsest truth voxel, mm");
    cmd->add_option("--truth-max-band", a->truthMaxBand, "Narrow-band voxel budget per tissue");
    cmd->add_option("--noise", a->noise,
                    "Boundary label noise: flip probability of a boundary voxel");
    cmd->add_option("--islands", a->islands, "Number of isolated outlier islands");
    cmd->add_option("--holes", a->holes, "Number of small holes");
    cmd->add_option("--missing-slab", a->missingSlab, "Slices emptied through the uterus");
    cmd->add_option("--out", a->out, "Output folder")->required();
    // the library's errors name PhantomOptions fields; report them under these flags
    nameFlags(cmd, {{"gaWeeks", "--ga"},
                    {"modality", "--modality"},
                    {"presentation", "--presentation"},
                    {"placenta", "--placenta"},
                    {"maternalBladder", "--maternal-bladder"},
                    {"variation", "--variation"},
                    {"spacingMm", "--spacing"},
                    {"obliqueXDeg", "--oblique"},
                    {"obliqueYDeg", "--oblique"},
                    {"fovMarginMm", "--fov-margin"},
                    {"truthVoxelMm", "--truth-voxel"},
                    {"realism.boundaryNoise", "--noise"},
                    {"realism.islands/holes/missingSlab", "--islands/--holes/--missing-slab"}});
    cmd->callback([a] { run(*a); });
}

CommandRegistrar reg("phantom", 30, &setupPhantom);

}  // namespace
}  // namespace femo::tools
