// The whole model's rasterization against a plain OpenVDB sparse labelling of the same level
// sets, side by side in one run (docs/performance.md, "The whole model in one command").
//
//   bench_raster_whole MODEL.vdb [VOXEL_MM] [REPEATS]
//     (MODEL.vdb: the model.vdb of `femo run`, of `femo insert`, fat or posture)
//
// femo: raster::rasterize without fractions, then with fractions and the thin-structure
// report. Plain OpenVDB: each level set resampled onto the output transform
// (tools::resampleToMatch, trilinear), its interior taken by tools::sdfInteriorMask, and the
// masks composed by priority in an Int32 tree (lowest priority first, so a higher one
// overwrites; interior tiles stay tiles). Both use every core (TBB). The best of REPEATS
// (default 3) runs of each is printed, with the label agreement of the two maps.
#include <openvdb/openvdb.h>
#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/LevelSetUtil.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "libfemo/core/tissue.h"
#include "libfemo/raster/model.h"
#include "libfemo/raster/rasterize.h"

namespace {

double now() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
        .count();
}

/// The plain OpenVDB labelling of @a model on the transform of @a like.
openvdb::Int32Grid::Ptr plainLabels(const femo::raster::Model& model,
                                    const openvdb::math::Transform& like) {
    std::vector<const femo::raster::ModelTissue*> order;
    for (const auto& t : model.tissues()) order.push_back(&t);
    std::stable_sort(order.begin(), order.end(),
                     [](auto* a, auto* b) { return a->priority < b->priority; });
    auto labels = openvdb::Int32Grid::create(0);
    labels->setTransform(like.copy());
    for (const auto* t : order) {
        auto resampled = openvdb::FloatGrid::create(t->levelSet->background());
        resampled->setTransform(like.copy());
        resampled->setGridClass(openvdb::GRID_LEVEL_SET);
        openvdb::tools::resampleToMatch<openvdb::tools::BoxSampler>(*t->levelSet, *resampled);
        const auto mask = openvdb::tools::sdfInteriorMask(*resampled);
        auto& tree = labels->tree();
        for (auto it = mask->cbeginValueOn(); it; ++it) {
            if (it.isVoxelValue()) {
                tree.setValueOn(it.getCoord(), t->id);
            } else {
                openvdb::CoordBBox box;
                it.getBoundingBox(box);
                tree.fill(box, t->id, true);
            }
        }
    }
    return labels;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: bench_raster_whole MODEL.vdb [VOXEL_MM] [REPEATS]\n");
        return 2;
    }
    openvdb::initialize();
    const std::string path = argv[1];
    const double voxel = argc > 2 ? std::stod(argv[2]) : 2.0;
    const int repeats = argc > 3 ? std::max(1, std::stoi(argv[3])) : 3;
    const auto& table = femo::TissueTable::builtin();
    std::vector<std::string> warnings;
    const femo::raster::Model model = femo::raster::loadModel(path, table, {}, &warnings);

    femo::raster::RasterOptions plain;
    plain.voxelMm = voxel;
    plain.fractions = false;
    plain.thinStructures = false;
    femo::raster::RasterOptions full = plain;
    full.fractions = true;
    full.thinStructures = true;

    double femoBest = 1e30, femoFullBest = 1e30, vdbBest = 1e30;
    femo::raster::RasterResult result;
    openvdb::Int32Grid::Ptr vdb;
    for (int r = 0; r < repeats; ++r) {
        double t = now();
        result = femo::raster::rasterize(model, plain);
        femoBest = std::min(femoBest, now() - t);
        t = now();
        vdb = plainLabels(model, result.labels->transform());
        vdbBest = std::min(vdbBest, now() - t);
        t = now();
        femo::raster::rasterize(model, full);
        femoFullBest = std::min(femoFullBest, now() - t);
    }
    // Agreement: voxels whose labels differ, over the voxels either labels.
    std::int64_t either = 0, differ = 0;
    auto a = result.labels->getConstAccessor();
    auto b = vdb->getConstAccessor();
    openvdb::CoordBBox box = result.labels->evalActiveVoxelBoundingBox();
    box.expand(vdb->evalActiveVoxelBoundingBox());
    for (auto c = box.begin(); c != box.end(); ++c) {
        const int x = a.getValue(*c), y = b.getValue(*c);
        if (x == 0 && y == 0) continue;
        ++either;
        if (x != y) ++differ;
    }
    nlohmann::json out = {{"model", path},
                          {"voxel_mm", voxel},
                          {"tissues", model.tissues().size()},
                          {"labelled_voxels", either},
                          {"femo_s", femoBest},
                          {"plain_openvdb_s", vdbBest},
                          {"plain_over_femo", vdbBest / femoBest},
                          {"femo_fractions_thin_s", femoFullBest},
                          {"fractions_thin_over_plain_openvdb", femoFullBest / vdbBest},
                          {"labels_differing_percent", 100.0 * double(differ) / double(either)},
                          {"repeats", repeats}};
    std::printf("%s\n", out.dump().c_str());
    return 0;
}
