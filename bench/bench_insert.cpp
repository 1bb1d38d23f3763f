// bench_insert BODY_MESH BODY_LANDMARKS FRAME SURFACES.vdb UFU_LANDMARKS.json CELL_MM [BODY.vdb]
// One body::insertUfu run (the library call of `femo insert`) on a body mesh with its landmarks
// and a `femo mesh` surfaces.vdb, printing one JSON object: the time (total and per
// iteration), the peak memory of the process, the lattice size and the checks of the issue's
// goal (UFU inside with the margin, envelope closed and free of self-intersections, limbs and
// head not moved, largest bend). bench/insert.sh makes the inputs (a 30 WG phantom, the default
// body, the MakeHuman body when ../shared has it) and runs it for 20, 10 and 5 mm cells.
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <string>

#include "libfemo/body/body_mesh.h"
#include "libfemo/body/insertion.h"
#include "libfemo/core/error.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/vdb_io.h"

int main(int argc, char** argv) {
    using namespace femo;
    if (argc < 7) {
        std::fprintf(stderr,
                     "usage: bench_insert BODY_MESH BODY_LANDMARKS FRAME SURFACES.vdb "
                     "UFU_LANDMARKS.json CELL_MM [BODY.vdb]\n");
        return 2;
    }
    try {
        openvdb::initialize();
        const auto b = body::loadBodyMesh(argv[1], io::Frame::parse(argv[3]), argv[2]);
        const auto ufu = io::readVdb(argv[4]);
        const auto lm = io::readLandmarks(argv[5]);
        body::InsertOptions o;
        o.cellMm = std::stod(argv[6]);
        if (argc > 7)
            for (const auto& g : io::readVdb(argv[7]))
                if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g)) o.bodyLevelSet = f;
        const auto t0 = std::chrono::steady_clock::now();
        const auto r = body::insertUfu(b.mesh, b.landmarks, ufu, &lm, o);
        const double secs =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        rusage ru{};
        getrusage(RUSAGE_SELF, &ru);
        double iterSecs = 0.0;
        const body::InsertReport& rep = r.report;
        for (const auto& it : rep.iterations) iterSecs += it.seconds;
        nlohmann::json out = {
            {"bench", "insert"},
            {"body", argv[1]},
            {"cell_mm", o.cellMm},
            {"seconds", secs},
            {"iterations", rep.iterations.size()},
            {"seconds_per_iteration",
             rep.iterations.empty() ? 0.0 : iterSecs / rep.iterations.size()},
            {"timing_seconds", body::toJson(rep.timingSeconds)},
            {"peak_rss_mb", double(ru.ru_maxrss) / 1024.0},
            {"converged", rep.converged},
            {"least_wall_margin_mm", rep.leastWallMarginMm},
            {"final_y_exact_mm3", rep.finalYExactMm3},
            {"outside_region_max_displacement_mm", rep.outsideRegionMaxDisplacementMm},
            {"deformed_mesh", body::toJson(rep.deformedMesh)},
            {"lattice", body::toJson(rep.lattice)},
            {"body_mesh", body::toJson(rep.bodyMesh)},
            {"start_scale", rep.startScale},
            {"body_volume_ml",
             {{"before", rep.bodyVolumeBeforeMl}, {"after", rep.bodyVolumeAfterMl}}},
            {"registration_max_residual_mm", rep.registration.maxResidualMm}};
        std::printf("%s\n", out.dump().c_str());
        return rep.converged ? 0 : 1;
    } catch (const Error& e) {
        std::fprintf(stderr, "bench_insert: error: %s\n", e.what());
        return 1;
    }
}
