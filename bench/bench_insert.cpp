// bench_insert BODY_DIR SURFACES.vdb UFU_LANDMARKS.json [cell_mm]
// Runs body::insertUfu on a `femo body` folder and a `femo mesh` surfaces.vdb (e.g. a 30 WG
// phantom: femo phantom --ga 30 --out P; femo mesh P/labels.nii.gz --labels 10-28 --out M;
// femo body --out B; bench_insert B M/surfaces.vdb P/landmarks.json) and prints one JSON object:
// time, iterations, Y, least wall margin, displacement outside the trunk region.
#include <chrono>
#include <cstdio>
#include <string>

#include "libfemo/body/body_mesh.h"
#include "libfemo/body/insertion.h"
#include "libfemo/core/error.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"

int main(int argc, char** argv) {
    using namespace femo;
    if (argc < 4) {
        std::fprintf(stderr,
                     "usage: bench_insert BODY_DIR SURFACES.vdb UFU_LANDMARKS.json [cell]\n");
        return 2;
    }
    try {
        const std::string dir = argv[1];
        const auto b =
            body::loadBodyMesh(dir + "/body.ply", io::Frame::parse("lps"), dir + "/landmarks.json");
        const auto ufu = io::readVdb(argv[2]);
        const auto lm = io::readLandmarks(argv[3]);
        body::InsertOptions o;
        if (argc > 4) o.cellMm = std::stod(argv[4]);
        const auto t0 = std::chrono::steady_clock::now();
        const auto r = body::insertUfu(b.mesh, b.landmarks, ufu, lm, o);
        const double secs =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        nlohmann::json out = {
            {"bench", "insert"},
            {"seconds", secs},
            {"iterations", r.iterations.size()},
            {"converged", r.converged},
            {"final_y_mm3", r.report["final_y_mm3"]},
            {"least_wall_margin_mm", r.report["least_wall_margin_mm"]},
            {"outside_region_max_displacement_mm", r.report["outside_region_max_displacement_mm"]},
            {"lattice", r.report["lattice"]},
            {"start_scale", r.report["start_scale"]},
            {"body_volume_ml", r.report["body_volume_ml"]}};
        std::printf("%s\n", out.dump(2).c_str());
        return r.converged ? 0 : 1;
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_insert: error: %s\n", e.what());
        return 1;
    }
}
