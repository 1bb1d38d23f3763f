// Accuracy of femo's surfaces on `femo phantom` data against the phantom's truth level sets
// (truth.vdb, one grid per tissue): two-sided area-sampled distance, volume error, normal
// deviation and time, per tissue and method. Prints JSON.
//
//   femo phantom --ga 30 --out p30
//   build-x/bench/bench_surface_phantom p30/labels.nii.gz p30/truth.vdb [--tissues 20,21,25]
//                                       [--methods naive,pss,pss-0.5,hermite,poisson]
//                                       [--support MM]
#include <openvdb/openvdb.h>
#include <openvdb/tools/Composite.h>
#include <openvdb/tools/GridTransformer.h>
#include <openvdb/tools/Interpolation.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "bench/bench_args.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/surface/metrics.h"
#include "libfemo/surface/reconstruct.h"

using namespace femo;
using femo::bench::split;

int main(int argc, char** argv) {
    openvdb::initialize();
    if (argc < 3) {
        std::fprintf(stderr,
                     "usage: %s LABELS TRUTH.vdb [--tissues IDS] [--methods M,...] [--support "
                     "MM]\n",
                     argv[0]);
        return 2;
    }
    std::string tissues = "20,21,25,11", methods = "naive,pss,pss-0.5,hermite,poisson";
    float support = 0.f;  // 0: the default (ReconstructOptions::supportFactor)
    for (int i = 3; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--tissues") && i + 1 < argc) tissues = argv[++i];
        if (!std::strcmp(argv[i], "--methods") && i + 1 < argc) methods = argv[++i];
        if (!std::strcmp(argv[i], "--support") && i + 1 < argc) support = std::stof(argv[++i]);
    }
    auto labels = io::readLabelImage(argv[1]);
    const auto truthGrids = io::readVdb(argv[2]);
    const TissueTable& table = TissueTable::builtin();
    nlohmann::json results = nlohmann::json::array();
    for (const auto& t : split(tissues)) {
        const int id = std::stoi(t);
        const std::string name = table.nameOf(id);
        auto truth = io::findGrid<openvdb::FloatGrid>(truthGrids, name);
        if (!truth) {
            std::fprintf(stderr, "no truth grid '%s'\n", name.c_str());
            continue;
        }
        // A femo surface encloses its label and every label nested in it (reconstruct.h), while
        // each truth grid is only its tissue's own labelled region: compare against the CSG
        // union of the members' truth grids, resampled to the finest of their voxels.
        {
            surface::ReconstructOptions probe;
            probe.method = surface::Method::Naive;
            const auto members =
                surface::reconstructLabels(*labels, {id}, table, probe).at(0).report.members;
            std::vector<openvdb::FloatGrid::Ptr> parts;
            for (int member : members) {
                if (auto g = io::findGrid<openvdb::FloatGrid>(truthGrids, table.nameOf(member)))
                    parts.push_back(g);
            }
            if (parts.size() > 1) {
                auto finest =
                    *std::min_element(parts.begin(), parts.end(), [](const auto& a, const auto& b) {
                        return a->voxelSize()[0] < b->voxelSize()[0];
                    });
                auto united = finest->deepCopy();
                for (const auto& part : parts) {
                    if (part == finest) continue;
                    auto resampled = openvdb::FloatGrid::create(united->background());
                    resampled->setTransform(united->transform().copy());
                    resampled->setGridClass(openvdb::GRID_LEVEL_SET);
                    openvdb::tools::resampleToMatch<openvdb::tools::BoxSampler>(*part, *resampled);
                    openvdb::tools::csgUnion(*united, *resampled);
                }
                truth = united;
                std::fprintf(stderr, "%s: truth = union of %zu member grids\n", name.c_str(),
                             parts.size());
            }
        }
        const TriangleMesh truthMesh = meshFromLevelSet(*truth);
        const double truthVolume = enclosedVolume(truthMesh);
        openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> sampler(*truth);
        const double e = truth->voxelSize()[0];
        auto dist = [&](const openvdb::Vec3d& p) { return double(sampler.wsSample(p)); };
        auto normal = [&](const openvdb::Vec3d& p) {
            openvdb::Vec3d g;
            for (int a = 0; a < 3; ++a) {
                openvdb::Vec3d d(0.0);
                d[a] = e;
                g[a] = dist(p + d) - dist(p - d);
            }
            return g.unitSafe();
        };
        for (const auto& m : split(methods)) {
            surface::ReconstructOptions o;
            o.autoPoisson = false;
            o.supportMm = support;
            if (m == "naive") {
                o.method = surface::Method::Naive;
            } else if (m == "poisson") {
                o.method = surface::Method::Poisson;
            } else {
                o.method = surface::Method::Pss;
                o.pss.hermite = m == "pss" ? 0.0 : (m == "hermite" ? 1.0 : 0.5);
            }
            const auto t0 = std::chrono::steady_clock::now();
            auto out = surface::reconstructLabels(*labels, {id}, table, o);
            const double secs =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            const auto& s = out.at(0);
            if (!s.error.empty()) {
                std::fprintf(stderr, "%s %s: %s\n", name.c_str(), m.c_str(), s.error.c_str());
                continue;
            }
            const auto d = surface::compareToTruth(s.mesh, truthMesh, dist, normal, 50000);
            results.push_back({{"tissue", name},
                               {"method", m},
                               {"mean", d.mean},
                               {"rms", d.rms},
                               {"p95", d.p95},
                               {"max", d.max},
                               {"volume_error_percent",
                                100.0 * (s.meshReport.volumeMm3 - truthVolume) / truthVolume},
                               {"normal_mean_deg", d.normalMeanDeg},
                               {"closed", s.meshReport.closed},
                               {"components", s.meshReport.components},
                               {"seconds", secs}});
            std::fprintf(stderr, "%s %s rms %.3f max %.2f vol %.2f%% %.1f s\n", name.c_str(),
                         m.c_str(), d.rms, d.max,
                         100.0 * (s.meshReport.volumeMm3 - truthVolume) / truthVolume, secs);
        }
    }
    std::cout << results.dump(2) << "\n";
    return 0;
}
