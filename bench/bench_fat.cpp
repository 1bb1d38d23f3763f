// The goals of the fat layer and the standing posture (docs/performance.md, "Fat layer and standing
// posture"): on an inserted model (femo insert's model.vdb), the preset (default average):
// stuffing + settling time, the worst dihedral angle, the fat volume against the preset's
// sculpted target; then the standing rotation of 20 degrees: time, least wall margin, the
// envelope closed and free of self-intersections. Prints one JSON line.
// Usage: bench_fat MODEL.vdb [PRESET]   (bench/fat.sh makes the model)
#include <chrono>
#include <cstdio>
#include <iostream>

#include "libfemo/core/mesh_quality.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/fat/body_regions.h"
#include "libfemo/fat/fat_layer.h"
#include "libfemo/fat/posture.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/vdb_io.h"

using namespace femo;

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: bench_fat MODEL.vdb [PRESET]\n");
        return 2;
    }
    try {
        io::initialize();
        openvdb::MetaMap meta;
        const auto grids = io::readVdb(argv[1], &meta);
        const io::Landmarks lm = io::modelLandmarks(meta, argv[1]);
        openvdb::FloatGrid::Ptr body;
        for (const auto& g : grids)
            if (tissueIdOf(*g) == tissue::kMaternalBody)
                body = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        const fat::StrokeSet strokes = fat::readFatPreset(argc > 2 ? argv[2] : "average");
        const fat::FatResult f = fat::buildFatLayer(*body, lm, strokes);
        const fat::FatReport& rep = f.report;
        const sim::TetQuality& quality = rep.layer.stuffing.quality;
        nlohmann::json out;
        out["preset"] = strokes.name;
        out["stuffing_seconds"] = rep.timingSeconds.stuffing;
        out["settling_seconds"] = rep.timingSeconds.settling;
        out["stuffing_plus_settling_seconds"] =
            rep.timingSeconds.stuffing + rep.timingSeconds.settling;
        out["fat_seconds_total"] = rep.seconds;
        out["timing_seconds"] = fat::toJson(rep)["timing_seconds"];
        out["elements"] = quality.elements;
        out["min_dihedral_deg"] = quality.minDihedralDeg;
        out["max_dihedral_deg"] = quality.maxDihedralDeg;
        out["slivers_below_5_deg"] = quality.slivers;
        out["outside_paper_bounds"] = quality.belowBound;
        out["layer_ml"] = rep.volumesMl.layer;
        out["target_ml"] = rep.volumesMl.layerSculpted;
        out["first_order_target_ml"] = rep.volumesMl.firstOrderTarget;
        out["volume_change_percent"] = rep.volumesMl.changePercent;
        if (rep.layer.settling)
            out["settling_max_mm"] = rep.layer.settling->envelopeMaxDisplacementMm;
        out["thickness_median_mm"] = nlohmann::json::object();
        for (const auto& r : fat::kRegions)
            out["thickness_median_mm"][r] = rep.thicknessMm.at(r).median;

        // The standing posture of the layered model.
        openvdb::GridPtrVec layered;
        for (const auto& g : grids)
            if (tissueIdOf(*g) != tissue::kMaternalFat && tissueIdOf(*g) != tissue::kMaternalSkin)
                layered.push_back(g);
        layered.push_back(f.fat);
        layered.push_back(f.skin);
        fat::PostureOptions po;
        const auto t0 = std::chrono::steady_clock::now();
        const fat::PostureResult p = fat::standingPosture(layered, lm, po);
        out["posture_seconds"] =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const nlohmann::json posture = fat::toJson(p.report);
        out["posture_rotation_deg"] = p.report.ufuRotation.aboutAxisDeg;
        out["posture_least_wall_margin_mm"] = p.report.leastWallMarginMm;
        out["posture_fetus_to_skin_mm"] = posture["fetus_to_skin_mm"];
        out["posture_envelope_closed"] = p.report.envelopeClosed;
        out["posture_self_intersections"] = findSelfIntersections(p.envelopeMesh).pairs;
        out["posture_iterations"] = p.report.insertion.iterations.size();
        out["posture_timing_seconds"] = body::toJson(p.report.insertion.timingSeconds);
        out["posture_phase_seconds"] = posture["timing_seconds"];
        std::cout << out.dump() << std::endl;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "bench_fat: %s\n", e.what());
        return 1;
    }
    return 0;
}
