// Accuracy and speed of femo's surface reconstruction (section IV) against analytic truth:
// sphere, torus, capsule oblique to the slices and a 7 mm spherical shell, sampled into
// 1 x 1 x 4 mm label maps (axial and oblique) and 0.6 mm isotropic (ultrasound-like) maps;
// methods naive, pss (simple), pss-0.5, hermite, poisson. Prints a table and, with --json, JSON.
//
//   build-x/bench/bench_surface [--json] [--shapes sphere,torus,...] [--methods naive,hermite]
//   [--no-merge-faces]
#include <openvdb/openvdb.h>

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
#include "libfemo/surface/metrics.h"
#include "libfemo/surface/reconstruct.h"
#include "libfemo/surface/sampling.h"
#include "tests/test_surface_shapes.h"

using namespace femo;
using femo::bench::split;
using femo::bench::wanted;

namespace {
struct MethodSpec {
    std::string name;
    surface::Method method;
    double hermite;  // lambda (PssParameters::hermite)
};
}  // namespace

int main(int argc, char** argv) {
    openvdb::initialize();
    bool json = false, stages = false, merge = true;
    std::string shapes = "sphere,torus,capsule,shell",
                methods = "naive,pss,pss-0.5,hermite,poisson", grids = "mri-axial,mri-oblique,us";
    float supportFactor = 0.f, voxel = 0.5f;
    for (int i = 1; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--json"))
            json = true;
        else if (!std::strcmp(argv[i], "--stages"))
            stages = true;
        else if (!std::strcmp(argv[i], "--no-merge-faces"))
            merge = false;
        else if (!std::strcmp(argv[i], "--shapes") && i + 1 < argc)
            shapes = argv[++i];
        else if (!std::strcmp(argv[i], "--methods") && i + 1 < argc)
            methods = argv[++i];
        else if (!std::strcmp(argv[i], "--grids") && i + 1 < argc)
            grids = argv[++i];
        else if (!std::strcmp(argv[i], "--support-factor") && i + 1 < argc)
            supportFactor = std::stof(argv[++i]);
        else if (!std::strcmp(argv[i], "--voxel") && i + 1 < argc)
            voxel = std::stof(argv[++i]);
    }
    std::vector<MethodSpec> allMethods = {{"naive", surface::Method::Naive, 1.0},
                                          {"pss", surface::Method::Pss, 0.0},
                                          {"pss-0.5", surface::Method::Pss, 0.5},
                                          {"hermite", surface::Method::Pss, 1.0},
                                          {"poisson", surface::Method::Poisson, 0.5}};
    const auto wantShapes = split(shapes), wantMethods = split(methods), wantGrids = split(grids);
    nlohmann::json results = nlohmann::json::array();
    if (!json) {
        std::printf("%-8s %-12s %-8s %8s %8s %8s %8s %9s %8s %6s %7s %5s\n", "shape", "grid",
                    "method", "mean", "rms", "p95", "max", "vol_err%", "normdeg", "genus",
                    "seconds", "comps");
    }
    test::forEachBenchCase(
        [&](const std::string& n) { return wanted(wantShapes, n); },
        [&](const std::string& n) { return wanted(wantGrids, n); },
        [&](const test::Shape& shape, const TriangleMesh& truth, const test::BenchGrid& g,
            const openvdb::Int32Grid::Ptr& labels) {
            for (const auto& m : allMethods) {
                if (!wanted(wantMethods, m.name)) continue;
                surface::ReconstructOptions o;
                o.method = m.method;
                o.pss.hermite = m.hermite;
                o.voxelMm = voxel;
                if (supportFactor > 0.f) o.supportFactor = supportFactor;
                o.autoPoisson = false;
                o.mergeSmallFaces = merge;
                const auto t0 = std::chrono::steady_clock::now();
                auto result = surface::reconstructLabels(*labels, {20}, TissueTable::builtin(), o);
                const double secs =
                    std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
                const auto& s = result.at(0);
                if (!s.error.empty()) {
                    std::fprintf(stderr, "%s %s %s: %s\n", shape.name.c_str(), g.name.c_str(),
                                 m.name.c_str(), s.error.c_str());
                    continue;
                }
                const auto d = surface::compareToTruth(
                    s.mesh, truth, shape.sdf,
                    [&](const openvdb::Vec3d& p) { return shape.normal(p); }, 100000);
                const double volErr =
                    100.0 * (s.meshReport.volumeMm3 - shape.volume) / shape.volume;
                if (json) {
                    results.push_back({{"shape", shape.name},
                                       {"grid", g.name},
                                       {"method", m.name},
                                       {"mean", d.mean},
                                       {"rms", d.rms},
                                       {"p95", d.p95},
                                       {"max", d.max},
                                       {"volume_error_percent", volErr},
                                       {"normal_mean_deg", d.normalMeanDeg},
                                       {"genus", s.meshReport.genus()},
                                       {"components", s.meshReport.components},
                                       {"closed", s.meshReport.closed},
                                       {"seconds", secs},
                                       {"samples", s.report.samples},
                                       {"outliers", s.report.outliersRemoved},
                                       {"support_mm", s.report.supportMm}});
                } else {
                    std::printf(
                        "%-8s %-12s %-8s %8.3f %8.3f %8.3f %8.3f %9.2f %8.2f %6d %7.2f %5d\n",
                        shape.name.c_str(), g.name.c_str(), m.name.c_str(), d.mean, d.rms, d.p95,
                        d.max, volErr, d.normalMeanDeg, s.meshReport.genus(), secs,
                        s.meshReport.components);
                    if (stages) {
                        for (const auto& [n, t] : s.report.stageSeconds)
                            std::printf("    %-24s %.3f s\n", n.c_str(), t);
                        std::printf("    samples %zu outliers %zu evaluations %zu support %.1f\n",
                                    s.report.samples, s.report.outliersRemoved,
                                    s.report.evaluations, s.report.supportMm);
                    }
                    std::fflush(stdout);
                }
            }
        });
    if (json) std::cout << results.dump(2) << "\n";
    return 0;
}
