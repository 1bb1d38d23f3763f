// femo's surface reconstruction side by side with a packaged peer, CGAL's Poisson surface
// reconstruction (Kazhdan, Bolitho, Hoppe, "Poisson surface reconstruction", SGP 2006, as
// implemented in CGAL 5.x: the implicit function solved on a refined 3D Delaunay triangulation,
// contoured by Delaunay refinement; CGAL/poisson_surface_reconstruction.h), on the SAME oriented
// samples: femo's filtered samples (sampleBoundary -> removeSmallComponents -> estimateNormals ->
// smoothByProjection -> removeOutliers, the order and parameters of reconstructMask in
// libfemo/surface/reconstruct.cpp). Analytic shapes (tests/test_surface_shapes.h) sampled into
// 1 x 1 x 4 mm oblique label maps as bench/bench_surface.cpp does; distances by
// femo::surface::compareToTruth. Prints JSON on stdout, a table on stderr.
//
//   build-peer/bench/bench_peer_cgal [--shapes sphere,torus,capsule,shell]
//                                    [--grids mri-oblique,mri-axial,us] [--repeat N]
//
// Built only with -DFEMO_BUILD_PEERS=ON (needs Debian's libcgal-dev); CGAL headers are used
// here only, never in libfemo.
#include <openvdb/openvdb.h>

// CGAL after OpenVDB (both pull in Boost; this order is the tested one).
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Random.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/compute_average_spacing.h>
#include <CGAL/poisson_surface_reconstruction.h>
#include <CGAL/property_map.h>
#include <CGAL/version.h>
#include <tbb/info.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "bench/bench_args.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/mesh.h"
#include "libfemo/core/tissue.h"
#include "libfemo/surface/filtering.h"
#include "libfemo/surface/metrics.h"
#include "libfemo/surface/normals.h"
#include "libfemo/surface/reconstruct.h"
#include "libfemo/surface/sampling.h"
#include "tests/test_surface_shapes.h"

using namespace femo;
using femo::bench::split;
using femo::bench::wanted;

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Vector = Kernel::Vector_3;
using PointNormal = std::pair<Point, Vector>;
using CgalMesh = CGAL::Surface_mesh<Point>;

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
    return std::chrono::duration<double>(Clock::now() - t0).count();
}

/// CGAL's Surface_mesh as femo's TriangleMesh (faces are triangles: the Poisson output is).
TriangleMesh toFemo(const CgalMesh& m) {
    TriangleMesh out;
    std::map<CgalMesh::Vertex_index, unsigned> index;
    for (auto v : m.vertices()) {
        const Point& p = m.point(v);
        index[v] = unsigned(out.points.size());
        out.points.emplace_back(float(p.x()), float(p.y()), float(p.z()));
    }
    for (auto f : m.faces()) {
        unsigned tri[3], n = 0;
        for (auto v : CGAL::vertices_around_face(m.halfedge(f), m)) {
            if (n < 3) tri[n] = index[v];
            ++n;
        }
        if (n == 3) out.triangles.emplace_back(tri[0], tri[1], tri[2]);
    }
    return out;
}

/// What orientComponents found and did.
struct ComponentStats {
    int components = 0;
    int flipped = 0;               ///< components turned to agree with the sample normals
    std::size_t largestFaces = 0;  ///< faces of the largest component
    int small = 0;                 ///< components with fewer than 1 % of the faces
    std::size_t smallFaces = 0;    ///< faces in those
};

/// @brief Orient every connected component of @a mesh (faces sharing a vertex) outward as the
/// oriented samples say: a component whose area-weighted face normals disagree, on the sum,
/// with the normals of the samples nearest to its face centroids is flipped. CGAL's
/// facets_in_complex_2_to_triangle_mesh orients each component consistently but picks each
/// one's side on its own, so a cavity's inner surface can come out facing the cavity.
ComponentStats orientComponents(TriangleMesh& mesh, const surface::PointSamples& samples) {
    ComponentStats st;
    const std::size_t nv = mesh.points.size(), nf = mesh.triangles.size();
    std::vector<std::uint32_t> parent(nv);
    for (std::size_t i = 0; i < nv; ++i) parent[i] = std::uint32_t(i);
    auto find = [&](std::uint32_t x) {
        while (parent[x] != x) x = parent[x] = parent[parent[x]];
        return x;
    };
    for (const auto& t : mesh.triangles) {
        parent[find(t[1])] = find(t[0]);
        parent[find(t[2])] = find(t[0]);
    }
    std::map<std::uint32_t, int> compOf;
    std::vector<int> faceComp(nf);
    for (std::size_t f = 0; f < nf; ++f) {
        const auto root = find(mesh.triangles[f][0]);
        auto it = compOf.emplace(root, int(compOf.size())).first;
        faceComp[f] = it->second;
    }
    st.components = int(compOf.size());
    std::vector<double> agreement(compOf.size(), 0.0);
    std::vector<std::size_t> faces(compOf.size(), 0);
    const surface::PointIndex index(samples.points);
    std::vector<std::uint32_t> nn;
    std::vector<double> d2;
    for (std::size_t f = 0; f < nf; ++f) {
        const auto& t = mesh.triangles[f];
        const openvdb::Vec3d a(mesh.points[t[0]]), b(mesh.points[t[1]]), c(mesh.points[t[2]]);
        const openvdb::Vec3d areaNormal = 0.5 * (b - a).cross(c - a);
        index.knn((a + b + c) / 3.0, 1, nn, d2);
        if (!nn.empty()) agreement[faceComp[f]] += areaNormal.dot(samples.normals[nn[0]]);
        ++faces[faceComp[f]];
    }
    for (std::size_t f = 0; f < nf; ++f) {
        auto& t = mesh.triangles[f];
        if (agreement[faceComp[f]] < 0.0) std::swap(t[1], t[2]);
    }
    for (std::size_t k = 0; k < faces.size(); ++k) {
        if (agreement[k] < 0.0) ++st.flipped;
        st.largestFaces = std::max(st.largestFaces, faces[k]);
        if (faces[k] * 100 < nf) {
            ++st.small;
            st.smallFaces += faces[k];
        }
    }
    return st;
}

struct Measured {
    surface::SurfaceDistance d;
    MeshReport report;
    double volErr = 0.0;
};
Measured measure(const TriangleMesh& mesh, const test::Shape& shape, const TriangleMesh& truth) {
    Measured m;
    m.report = analyzeMesh(mesh);
    m.d = surface::compareToTruth(
        mesh, truth, shape.sdf, [&](const openvdb::Vec3d& p) { return shape.normal(p); }, 100000);
    m.volErr = 100.0 * (m.report.volumeMm3 - shape.volume) / shape.volume;
    return m;
}
nlohmann::json toJson(const Measured& m) {
    return {{"mean", m.d.mean},
            {"rms", m.d.rms},
            {"p95", m.d.p95},
            {"max", m.d.max},
            {"volume_error_percent", m.volErr},
            {"normal_mean_deg", m.d.normalMeanDeg},
            {"closed", m.report.closed},
            {"components", m.report.components},
            {"genus", m.report.genus()},
            {"boundary_edges", m.report.boundaryEdges},
            {"non_manifold_edges", m.report.nonManifoldEdges},
            {"faces", m.report.faces}};
}
nlohmann::json stagesJson(const std::vector<std::pair<std::string, double>>& stages) {
    nlohmann::json j = nlohmann::json::object();
    for (const auto& [n, t] : stages) j[n] = t;
    return j;
}
double sumStages(const std::vector<std::pair<std::string, double>>& stages,
                 const std::vector<std::string>& names) {
    double s = 0.0;
    for (const auto& [n, t] : stages)
        if (std::find(names.begin(), names.end(), n) != names.end()) s += t;
    return s;
}
constexpr unsigned kCgalSeed = 42;
const std::vector<std::string> kFilterStages = {"sampling", "sample islands", "PCA normals",
                                                "MLS projection", "outlier removal"};

}  // namespace

int main(int argc, char** argv) {
    openvdb::initialize();
    std::string shapes = "sphere,torus,capsule,shell", grids = "mri-oblique";
    int repeat = 1;
    for (int i = 1; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--shapes") && i + 1 < argc)
            shapes = argv[++i];
        else if (!std::strcmp(argv[i], "--grids") && i + 1 < argc)
            grids = argv[++i];
        else if (!std::strcmp(argv[i], "--repeat") && i + 1 < argc)
            repeat = std::max(1, std::stoi(argv[++i]));
        else {
            std::fprintf(stderr,
                         "usage: bench_peer_cgal [--shapes LIST] [--grids LIST] [--repeat N]\n");
            return 2;
        }
    }
    const auto wantShapes = split(shapes), wantGrids = split(grids);

    nlohmann::json results = nlohmann::json::array();
    std::fprintf(stderr, "%-21s | %-17s | %-17s | %-37s | %s\n", "", "femo pss (default)",
                 "femo poisson", "CGAL poisson (defaults)", "CGAL poisson (fine)");
    std::fprintf(stderr,
                 "%-8s %-12s | %8s %8s | %8s %8s | %8s %8s %6s %6s %3s %5s | %8s %8s %6s %6s %3s "
                 "%5s\n",
                 "shape", "grid", "rms mm", "s", "rms mm", "s", "rms mm", "s*", "rms/p", "t/p",
                 "cl", "faces", "rms mm", "s*", "rms/p", "t/p", "cl", "faces");
    test::forEachBenchCase(
        [&](const std::string& n) { return wanted(wantShapes, n); },
        [&](const std::string& n) { return wanted(wantGrids, n); },
        [&](const test::Shape& shape, const TriangleMesh& truth, const test::BenchGrid& g,
            const openvdb::Int32Grid::Ptr& labels) {
            nlohmann::json row = {{"shape", shape.name}, {"grid", g.name}};

            // femo end to end (reconstructLabels: sampling, filtering, surface, mesh).
            struct FemoRun {
                std::string name;
                surface::Method method;
                Measured m;
                double seconds = 1e300;
                std::vector<std::pair<std::string, double>> stages;
                std::string used;
            };
            std::vector<FemoRun> femoRuns = {{"femo_pss", surface::Method::Pss},
                                             {"femo_poisson", surface::Method::Poisson}};
            std::size_t femoFinalSamples = 0;
            for (auto& run : femoRuns) {
                surface::ReconstructOptions o;  // defaults (hermite 0.5, autoPoisson on)
                o.method = run.method;
                for (int r = 0; r < repeat; ++r) {
                    const auto t0 = Clock::now();
                    auto result =
                        surface::reconstructLabels(*labels, {20}, TissueTable::builtin(), o);
                    const double secs = since(t0);
                    const auto& s = result.at(0);
                    if (!s.error.empty()) {
                        std::fprintf(stderr, "%s %s %s: %s\n", shape.name.c_str(), g.name.c_str(),
                                     run.name.c_str(), s.error.c_str());
                        break;
                    }
                    if (secs < run.seconds) {
                        run.seconds = secs;
                        run.stages = s.report.stageSeconds;
                    }
                    if (r == 0) {
                        run.m = measure(s.mesh, shape, truth);
                        run.used = s.report.method;
                        femoFinalSamples =
                            s.report.samples - s.report.outliersRemoved - s.report.outsideDomain;
                    }
                }
                nlohmann::json j = toJson(run.m);
                j["method_used"] = run.used;
                j["seconds"] = run.seconds;
                j["seconds_covers"] =
                    "reconstructLabels end to end: label mask, sampling, islands, PCA normals, "
                    "MLS projection, outlier removal, " +
                    std::string(run.method == surface::Method::Pss
                                    ? "PSS level set, component filter, hole test"
                                    : "screened Poisson") +
                    ", mesh extraction + analysis";
                j["filter_seconds"] = sumStages(run.stages, kFilterStages);
                j["stage_seconds"] = stagesJson(run.stages);
                row[run.name] = j;
            }

            // The same filtered samples (surface::filterSamples, as reconstructMask makes them),
            // handed to CGAL.
            surface::ReconstructOptions o;
            auto mask = labelMask(*labels, 20);
            surface::SurfaceReport filterReport;  // the library's own steps 1-3, timed
            const surface::PointSamples samples =
                surface::filterSamples(*mask, o, &filterReport).samples;
            const auto& filterStages = filterReport.stageSeconds;
            const std::size_t raw = filterReport.samples;
            const double filterSecs = sumStages(filterStages, kFilterStages);
            std::vector<PointNormal> pn;
            pn.reserve(samples.size());
            for (std::size_t i = 0; i < samples.size(); ++i) {
                const auto& p = samples.points[i];
                const auto& n = samples.normals[i];
                pn.emplace_back(Point(p[0], p[1], p[2]), Vector(n[0], n[1], n[2]));
            }
            double checksum = 0.0;  // tells identical sample sets apart from almost identical
            for (std::size_t i = 0; i < samples.size(); ++i)
                checksum += samples.points[i].dot(openvdb::Vec3d(1.0, 1e-3, 1e-6)) +
                            samples.normals[i].dot(openvdb::Vec3d(1.0, 1e-3, 1e-6));
            row["samples"] = {{"raw", raw},
                              {"checksum", checksum},
                              {"filtered", samples.size()},
                              {"femo_reconstruct_filtered", femoFinalSamples},
                              {"filter_seconds", filterSecs},
                              {"filter_stage_seconds", stagesJson(filterStages)}};
            const auto& fp = femoRuns[0];
            const auto& fq = femoRuns[1];
            const double femoPoissonSolve = sumStages(fq.stages, {"screened Poisson", "mesh"});

            // CGAL twice: its documented defaults (facets sized by the sample spacing: Delaunay
            // balls up to 30 spacings, centre distance 0.375 spacing), and a fine setting whose
            // facets match femo's 0.5 mm output voxel (balls up to 0.5 mm, centre distance
            // 0.05 mm), which separates the implicit function's error from the mesher's.
            struct CgalVariant {
                std::string name;
                double radiusMm, distanceMm;  // <= 0: CGAL's defaults (relative to spacing)
            };
            const std::vector<CgalVariant> variants = {{"cgal_poisson", 0.0, 0.0},
                                                       {"cgal_poisson_fine", 0.5, 0.05}};
            std::string line;
            for (const auto& v : variants) {
                double spacingSecs = 1e300, poissonSecs = 1e300, avgSpacing = 0.0;
                double smRadius = 30.0, smDistance = 0.375;
                bool ok = false;
                std::string failure;
                CgalMesh out;
                for (int r = 0; r < repeat; ++r) {
                    auto t0 = Clock::now();
                    avgSpacing = CGAL::compute_average_spacing<CGAL::Sequential_tag>(
                        pn, 6,
                        CGAL::parameters::point_map(
                            CGAL::First_of_pair_property_map<PointNormal>()));
                    spacingSecs = std::min(spacingSecs, since(t0));
                    if (v.radiusMm > 0.0) {
                        smRadius = v.radiusMm / avgSpacing;
                        smDistance = v.distanceMm / avgSpacing;
                    }
                    CgalMesh m;
                    // CGAL's default generator is seeded by the clock (CGAL/Random_impl.h); the
                    // surface mesher draws its initial points from it. A fixed seed makes the
                    // runs repeatable.
                    CGAL::get_default_random() = CGAL::Random(kCgalSeed);
                    t0 = Clock::now();
                    try {
                        ok = CGAL::poisson_surface_reconstruction_delaunay(
                            pn.begin(), pn.end(), CGAL::First_of_pair_property_map<PointNormal>(),
                            CGAL::Second_of_pair_property_map<PointNormal>(), m, avgSpacing, 20.0,
                            smRadius, smDistance);
                    } catch (const std::exception& e) {
                        // CGAL 5.5's surface mesher can fail its own assertion ("... is already
                        // inserted on surface"): a failed run, reported, not a crashed bench.
                        ok = false;
                        failure = e.what();
                        m.clear();
                    }
                    poissonSecs = std::min(poissonSecs, since(t0));
                    if (!ok) {
                        if (failure.empty()) failure = "CGAL returned false";
                        break;
                    }
                    if (r == 0) out = std::move(m);
                }
                TriangleMesh cgalMesh = toFemo(out);
                const ComponentStats comps = orientComponents(cgalMesh, samples);
                Measured cm;
                if (ok && !cgalMesh.empty()) cm = measure(cgalMesh, shape, truth);
                const double cgalSecs = spacingSecs + poissonSecs;
                nlohmann::json cj = toJson(cm);
                cj["succeeded"] = ok;
                if (!ok) cj["failure"] = failure;
                cj["components_flipped_to_outward"] = comps.flipped;
                cj["largest_component_faces"] = comps.largestFaces;
                cj["small_components"] = comps.small;
                cj["small_components_note"] = "components with under 1 % of the faces";
                cj["small_component_faces"] = comps.smallFaces;
                cj["average_spacing_mm"] = avgSpacing;
                cj["random_seed"] = kCgalSeed;
                cj["sm_angle_deg"] = 20.0;
                cj["sm_radius_spacings"] = smRadius;
                cj["sm_distance_spacings"] = smDistance;
                cj["seconds"] = cgalSecs;
                cj["seconds_covers"] =
                    "CGAL only: compute_average_spacing (6 neighbours, sequential) + "
                    "poisson_surface_reconstruction_delaunay (implicit function on a refined "
                    "Delaunay triangulation, Eigen CG solve, Delaunay-refinement surface mesher)";
                cj["spacing_seconds"] = spacingSecs;
                cj["poisson_seconds"] = poissonSecs;
                cj["with_femo_filtering_seconds"] = filterSecs + cgalSecs;
                cj["ratios"] = {
                    {"rms_over_femo_pss", cm.d.rms / fp.m.d.rms},
                    {"rms_over_femo_poisson", cm.d.rms / fq.m.d.rms},
                    {"time_with_filtering_over_femo_pss", (filterSecs + cgalSecs) / fp.seconds},
                    {"time_with_filtering_over_femo_poisson", (filterSecs + cgalSecs) / fq.seconds},
                    {"time_over_femo_poisson_solve_and_mesh", cgalSecs / femoPoissonSolve}};
                row[v.name] = cj;
                char buf[160];
                std::snprintf(buf, sizeof buf, " | %8.3f %8.2f %6.2f %6.2f %-3s %5zu", cm.d.rms,
                              filterSecs + cgalSecs, cm.d.rms / fp.m.d.rms,
                              (filterSecs + cgalSecs) / fp.seconds, cm.report.closed ? "yes" : "no",
                              cm.report.faces);
                line += buf;
            }
            row["ratios_note"] =
                "rms ratios: CGAL RMS over femo's; time ratios: CGAL's seconds plus the same "
                "sampling + filtering femo runs, over femo's end-to-end seconds "
                "(time_over_femo_poisson_solve_and_mesh: CGAL alone over femo's screened "
                "Poisson + mesh stages)";
            results.push_back(row);
            std::fprintf(stderr, "%-8s %-12s | %8.3f %8.2f | %8.3f %8.2f%s\n", shape.name.c_str(),
                         g.name.c_str(), fp.m.d.rms, fp.seconds, fq.m.d.rms, fq.seconds,
                         line.c_str());
        });
    std::fprintf(stderr,
                 "s*: CGAL seconds + femo's sampling and filtering; rms/p, t/p: over femo pss; "
                 "cl: closed\n");
    nlohmann::json doc = {
        {"bench", "bench_peer_cgal"},
        {"peer",
         std::string("CGAL ") + CGAL_VERSION_STR + " poisson_surface_reconstruction_delaunay"},
        {"threads_femo", tbb::info::default_concurrency()},
        {"threads_cgal", 1},
        {"repeat", repeat},
        {"times", "wall seconds, minimum over repeats; accuracy from the first run"},
        {"results", results}};
    std::cout << doc.dump(2) << "\n";
    return 0;
}
