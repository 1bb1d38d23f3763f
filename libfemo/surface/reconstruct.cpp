#include "libfemo/surface/reconstruct.h"

#include <openvdb/tools/Composite.h>
#include <openvdb/tools/Prune.h>
#include <openvdb/tree/LeafManager.h>
#include <tbb/combinable.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/progress.h"
#include "libfemo/core/text.h"
#include "libfemo/core/transform.h"
#include "libfemo/surface/components.h"
#include "libfemo/surface/naive.h"
#include "libfemo/surface/normals.h"
#include "libfemo/surface/pss.h"
#include "libfemo/surface/pss_level_set.h"

namespace femo::surface {

namespace {
/// Length of the diagonal of one voxel of @a xf, mm.
double maskVoxelDiagonal(const openvdb::math::Transform& xf) {
    return (xf.indexToWorld(openvdb::Vec3d(1.0)) - xf.indexToWorld(openvdb::Vec3d(0.0))).length();
}
/// The scope of one start()/end() pair of an interrupter, timed into the report.
struct Task {
    openvdb::util::NullInterrupter* i;
    SurfaceReport* report;
    std::string name;
    std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
    Task(openvdb::util::NullInterrupter* in, const char* n, SurfaceReport* r = nullptr)
        : i(in), report(r), name(n) {
        if (i) i->start(n);
    }
    ~Task() {
        if (i) i->end();
        if (report) {
            report->stageSeconds.emplace_back(name, secondsSince(t0));
        }
    }
};
}  // namespace

void validate(const ReconstructOptions& o) {
    if (!(o.voxelMm > 0.f)) throw InvalidInput(Subject::parameter("voxelMm"), "must be positive");
    if (o.neighbours < 3 || o.neighbours > 1000)
        throw InvalidInput(Subject::parameter("neighbours"),
                           "must lie in 3-1000 (the method uses 50-120)");
    if (o.supportMm < 0.f)
        throw InvalidInput(Subject::parameter("supportMm"), "must not be negative");
    if (!(o.supportFactor > 0.f))
        throw InvalidInput(Subject::parameter("supportFactor"), "must be positive");
    if (!(o.minSupportFactor >= 0.f))
        throw InvalidInput(Subject::parameter("minSupportFactor"), "must not be negative");
    if (!(o.pss.hermite >= 0.0 && o.pss.hermite <= 1.0))
        throw InvalidInput(Subject::parameter("pss.hermite"), "must lie in [0, 1]");
    if (o.pss.maxSteps < 1)
        throw InvalidInput(Subject::parameter("pss.maxSteps"), "must be at least 1");
}

FilteredSamples filterSamples(const openvdb::BoolGrid& mask, const ReconstructOptions& options,
                              SurfaceReport* reportOut,
                              openvdb::util::NullInterrupter* interrupter) {
    validate(options);
    SurfaceReport local;
    SurfaceReport& report = reportOut ? *reportOut : local;
    FilteredSamples out;
    PointSamples& samples = out.samples;
    // 1. Samples and PCA normals.
    SamplingOptions so;
    so.confidenceWeights = options.confidenceWeights;
    {
        Task task(interrupter, "sampling", &report);
        samples = sampleBoundary(mask, so);
    }
    report.boundaryFaces = report.samples = samples.size();
    const std::size_t k = std::size_t(options.neighbours);
    if (samples.size() < k + 1) {
        throw InvalidInput(Subject::none(),
                           "only " + std::to_string(samples.size()) +
                               " boundary samples, fewer than k + 1 = " + std::to_string(k + 1) +
                               " (lower -k, or use --method naive)");
    }
    const openvdb::Vec2d spacing = spacingRange(mask.transform());
    if (options.removeOutliers) {
        // Islands: sample components smaller than k cannot carry a PCA normal of their own.
        Task task(interrupter, "sample islands", &report);
        report.outliersRemoved += removeSmallComponents(samples, spacing[1] * 1.01 + 1e-6, k);
        if (samples.size() < k + 1) {
            throw InvalidInput(Subject::none(),
                               "only " + std::to_string(samples.size()) +
                                   " boundary samples outside islands, fewer than k + 1 = " +
                                   std::to_string(k + 1));
        }
    }
    // The raw face centres and the inside voxel centres behind them: the band's seeds and the
    // points that tell a sampled component from a spurious one.
    out.faceCentres = samples.points;
    out.insidePoints.resize(samples.size());
    out.outsidePoints.resize(samples.size());
    {
        const auto& xf = mask.transform();
        for (std::size_t i = 0; i < samples.size(); ++i) {
            // The face centre is half an index step from the inside voxel's centre.
            const openvdb::Vec3d idx = xf.worldToIndex(samples.points[i]);
            const openvdb::Vec3d step =
                xf.worldToIndex(samples.points[i] - samples.reference[i] * 1e-3) - idx;
            openvdb::Vec3d in = idx, outside = idx;
            for (int a = 0; a < 3; ++a) {
                if (std::abs(step[a]) > 0.3 * step.length()) {
                    in[a] += step[a] > 0 ? 0.5 : -0.5;
                    outside[a] -= step[a] > 0 ? 0.5 : -0.5;
                }
            }
            out.insidePoints[i] = xf.indexToWorld(in);
            out.outsidePoints[i] = xf.indexToWorld(outside);
        }
    }
    if (options.mergeSmallFaces) {
        Task task(interrupter, "face merging", &report);
        samples = mergeSmallFaces(samples, mask.transform());
        report.samples = samples.size();
        if (samples.size() < k + 1) {
            throw InvalidInput(Subject::none(),
                               "only " + std::to_string(samples.size()) +
                                   " samples after merging the small faces, fewer than k + "
                                   "1 = " +
                                   std::to_string(k + 1) + " (lower -k)");
        }
    }
    PssParameters& pp = out.parameters;
    pp = options.pss;
    pp.support = options.supportMm > 0.f ? options.supportMm
                                         : std::max(options.supportFactor * spacing[1],
                                                    options.minSupportFactor * spacing[0]);
    report.supportMm = pp.support;
    // One neighbour list per sample serves the PCA normals and, followed through the smoothing
    // (samples move by about a millimetre, so their neighbours stay theirs), the outlier passes.
    NeighbourLists lists;
    {
        Task task(interrupter, "PCA normals", &report);
        lists = sheetNeighbourLists(
            samples, options.removeOutliers ? outlierListWidth(int(k)) : std::size_t(k) - 1);
        estimateNormals(samples, int(k), &lists);
    }
    checkInterrupt(interrupter);

    // 2-3. Smoothing by projection, then plane-fit outlier removal (normals re-estimated).
    if (options.smooth) {
        Task task(interrupter, "MLS projection", &report);
        const SmoothingStats st = smoothByProjection(samples, pp, interrupter);
        report.outsideDomain = st.dropped;
        report.meanIterations = st.meanSteps;
        report.maxIterations = st.maxSteps;
        lists.keep(st.kept);
        if (samples.size() < k + 1) {
            throw InvalidInput(Subject::none(),
                               "only " + std::to_string(samples.size()) +
                                   " samples in the surface's domain, fewer than k + 1");
        }
        // Normals of the smoothed samples: every outlier pass refits them on its surviving
        // neighbourhood (the same k nearest, oriented the same way), so only without it.
        if (!options.removeOutliers || options.outliers.iterations < 1) {
            estimateNormals(samples, int(k), &lists);
        }
    }
    if (options.removeOutliers) {
        Task task(interrupter, "outlier removal", &report);
        OutlierOptions oo = options.outliers;
        oo.neighbours = int(k);
        report.outliersRemoved += removeOutliers(samples, oo, interrupter, &lists);
    }
    checkInterrupt(interrupter);

    return out;
}

openvdb::FloatGrid::Ptr reconstructMask(const openvdb::BoolGrid& mask,
                                        const ReconstructOptions& options, SurfaceReport* reportOut,
                                        openvdb::util::NullInterrupter* interrupter) {
    validate(options);
    const auto t0 = std::chrono::steady_clock::now();
    SurfaceReport local;
    SurfaceReport& report = reportOut ? *reportOut : local;
    report.maskVoxels = mask.activeVoxelCount();
    report.maskVolumeMl = double(report.maskVoxels) * femo::voxelVolume(mask.transform()) / 1000.0;
    if (report.maskVoxels == 0) throw InvalidInput(Subject::none(), "empty label");
    if (report.maskVoxels == 1)
        throw InvalidInput(Subject::none(), "single-voxel label: no surface to reconstruct");
    const double voxel = options.voxelMm;
    const float hw = std::max(options.halfWidthVoxels, 3.f);

    openvdb::FloatGrid::Ptr grid;
    if (options.method == Method::Naive) {
        report.method = "naive";
        Task task(interrupter, "naive marching cubes", &report);
        const TriangleMesh mesh = naiveMesh(mask);
        grid = levelSetWithCavities(mesh, voxel, hw);
        report.seconds = secondsSince(t0);
        return grid;
    }

    // 1-3. Samples, PCA normals, smoothing, outlier removal.
    FilteredSamples filtered = filterSamples(mask, options, &report, interrupter);
    PointSamples& samples = filtered.samples;
    const PssParameters& pp = filtered.parameters;
    const std::vector<openvdb::Vec3d>& faceCentres = filtered.faceCentres;
    std::vector<openvdb::Vec3d>& insidePoints = filtered.insidePoints;
    std::vector<openvdb::Vec3d>& outsidePoints = filtered.outsidePoints;

    auto poisson = [&](const std::string& why) {
        Task task(interrupter, "screened Poisson", &report);
        PoissonOptions po = options.poisson;
        po.outputVoxelMm = voxel;
        po.halfWidthVoxels = hw;
        report.method = "poisson";
        if (!why.empty()) report.note += (report.note.empty() ? "" : "; ") + why;
        return screenedPoisson(samples, po, nullptr, interrupter);
    };

    if (options.method == Method::Poisson) {
        grid = poisson("");
    } else {
        // 4. The PSS of the filtered samples on a narrow band (stages timed apart, so that the
        // report's stage seconds add up).
        report.method = pp.hermite == 0.0 ? "pss" : (pp.hermite == 1.0 ? "hermite" : "pss-hermite");
        const PointSetSurface pss(samples, pp);
        PssLevelSetOptions co;
        co.voxelMm = voxel;
        co.halfWidthVoxels = hw;
        // The mask decides the sign farther than its voxel's half diagonal from the surface; the
        // band covers that distance around every boundary face centre (itself within half a face
        // diagonal of the mask's boundary).
        const double halfDiag = 0.5 * maskVoxelDiagonal(mask.transform());
        co.mask = &mask;
        co.signToleranceMm = halfDiag + voxel;
        co.seedRadiusMm = co.signToleranceMm + halfDiag;
        co.insideCentres = &insidePoints;
        co.outsideCentres = &outsidePoints;
        PssLevelSetStats cs;
        {
            Task task(interrupter, "PSS level set", &report);
            grid = pssLevelSet(pss, faceCentres, co, &cs, interrupter);
        }
        report.evaluations = cs.evaluations;
        {
            Task t2(interrupter, "component filter", &report);
            report.componentsRemoved = keepSampledComponents(grid, insidePoints, outsidePoints);
        }
        // Hole test: a band that does not separate inside from outside leaks in the flood fill,
        // and the enclosed volume no longer matches the mask's.
        double ratio = 0.0;
        {
            Task t3(interrupter, "hole test", &report);
            const double vol = femo::levelSetVolume(*grid) / 1000.0;
            ratio = report.maskVolumeMl > 0 ? vol / report.maskVolumeMl : 0.0;
        }
        if (options.autoPoisson && (cs.activeVoxels == 0 || ratio < 0.7 || ratio > 1.4)) {
            grid = poisson("PSS band has holes (volume ratio " + formatNumber(ratio) +
                           "), Poisson chosen");
        }
    }
    report.seconds = secondsSince(t0);
    return grid;
}

std::map<int, int> nestingParents(const openvdb::Int32Grid& labels, const TissueTable& table) {
    // Face adjacency counts between labels (0 = background), over both sides of every face.
    using Counts = std::map<std::pair<int, int>, std::int64_t>;
    openvdb::Int32Tree tree(labels.tree());
    tree.voxelizeActiveTiles();
    openvdb::tree::LeafManager<const openvdb::Int32Tree> leaves(tree);
    tbb::combinable<Counts> perThread;
    tbb::parallel_for(leaves.leafRange(), [&](const auto& range) {
        openvdb::tree::ValueAccessor<const openvdb::Int32Tree> acc(tree);
        Counts& c = perThread.local();
        const openvdb::Coord steps[6] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},
                                         {0, -1, 0}, {0, 0, 1},  {0, 0, -1}};
        for (auto leaf = range.begin(); leaf; ++leaf) {
            for (auto it = leaf->cbeginValueOn(); it; ++it) {
                const int a = *it;
                if (a == 0) continue;
                for (const auto& s : steps) {
                    const int b = acc.getValue(it.getCoord() + s);
                    if (b != a) ++c[{a, b}];
                }
            }
        }
    });
    Counts adj;
    perThread.combine_each([&](const Counts& c) {
        for (const auto& [k, v] : c) adj[k] += v;
    });
    std::map<int, std::int64_t> total;
    std::set<int> present;
    for (const auto& [k, v] : adj) {
        total[k.first] += v;
        present.insert(k.first);
    }
    std::map<int, int> parent;
    auto descendants = [&](int t) {
        std::set<int> d;
        bool grew = true;
        while (grew) {
            grew = false;
            for (const auto& [u, p] : parent) {
                if ((p == t || d.count(p)) && !d.count(u)) {
                    d.insert(u);
                    grew = true;
                }
            }
        }
        return d;
    };
    for (int pass = 0; pass < 3; ++pass) {
        std::map<int, int> next;
        for (int u : present) {
            const std::set<int> du = descendants(u);
            std::int64_t own = 0;
            for (int x : du) {
                auto it = adj.find({u, x});
                if (it != adj.end()) own += it->second;
            }
            const std::int64_t denom = total[u] - own;
            if (denom <= 0) continue;
            int best = 0;
            for (int t : present) {
                if (t == u || du.count(t) || table.priorityOf(t) >= table.priorityOf(u)) continue;
                std::set<int> group = descendants(t);
                group.insert(t);
                std::int64_t faces = 0;
                for (int x : group) {
                    if (du.count(x) || x == u) continue;
                    auto it = adj.find({u, x});
                    if (it != adj.end()) faces += it->second;
                }
                // The innermost (highest-priority) label enclosing at least half of U's boundary:
                // an outer label's group holds the inner ones, so "most faces" would pick the
                // outermost.
                const double frac = double(faces) / double(denom);
                if (frac >= 0.5 && (best == 0 || table.priorityOf(t) > table.priorityOf(best)))
                    best = t;
            }
            if (best != 0) next[u] = best;
        }
        parent = std::move(next);
    }
    return parent;
}

openvdb::FloatGrid::Ptr reconstructLabel(const openvdb::Int32Grid& labels, int label,
                                         const ReconstructOptions& options, SurfaceReport* report,
                                         openvdb::util::NullInterrupter* interrupter) {
    auto mask = femo::labelMask(labels, label);
    if (mask->activeVoxelCount() == 0)
        throw InvalidInput(Subject::none(), "label " + std::to_string(label) + " is absent");
    SurfaceReport local;
    SurfaceReport& r = report ? *report : local;
    r.label = label;
    r.members = {label};
    r.touchesBorder = touchesImageBorder(*mask, labels);
    auto grid = reconstructMask(*mask, options, &r, interrupter);
    grid->setName("label_" + std::to_string(label));
    return grid;
}

std::vector<LabelSurface> reconstructLabels(const openvdb::Int32Grid& labels, std::vector<int> ids,
                                            const TissueTable& table,
                                            const ReconstructOptions& options,
                                            openvdb::util::NullInterrupter* interrupter) {
    validate(options);
    const auto counts = femo::labelVoxelCounts(labels);
    if (ids.empty()) {
        for (const auto& [l, n] : counts) ids.push_back(l);
    }
    for (int id : ids) {
        if (!counts.count(id))
            throw InvalidInput(Subject::none(), "label " + std::to_string(id) + " is absent");
    }
    const std::map<int, int> parents = nestingParents(labels, table);
    auto depth = [&](int l) {
        int d = 0;
        for (auto it = parents.find(l); it != parents.end(); it = parents.find(it->second)) ++d;
        return d;
    };
    std::sort(ids.begin(), ids.end(), [&](int a, int b) {
        const int da = depth(a), db = depth(b);
        return da != db ? da < db : a < b;
    });
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());

    // Every tissue's mask first, then, parents first, the nesting clamp, then the meshes.
    std::vector<LabelSurface> out(ids.size());
    auto timed = [](auto&& f) {
        const auto t0 = std::chrono::steady_clock::now();
        f();
        return secondsSince(t0);
    };
    // Tissues side by side (TBB nests their own parallel loops): the serial parts of one
    // (sampling, tree assembly, component filter) overlap the parallel parts of another. The
    // interrupter is polled from several threads: serialised, tasks not forwarded.
    SerialInterrupter serial(interrupter);
    std::atomic<bool> interrupted{false};
    std::atomic<std::size_t> finished{0};
    if (interrupter) interrupter->start("surfaces");
    tbb::parallel_for(std::size_t(0), ids.size(), std::size_t(1), [&](std::size_t n) {
        if (interrupted) return;
        const int id = ids[n];
        LabelSurface& s = out[n];
        s.label = id;
        SurfaceReport& r = s.report;
        r.label = id;
        const auto pit = parents.find(id);
        r.parent = pit == parents.end() ? 0 : pit->second;
        // The mask: the label and every label nested in it.
        std::set<int> members{id};
        for (bool grew = true; grew;) {
            grew = false;
            for (const auto& [u, p] : parents) {
                if (members.count(p) && !members.count(u) && counts.count(u))
                    grew = members.insert(u).second || grew;
            }
        }
        r.members.assign(members.begin(), members.end());
        try {
            auto mask = labelSetMask(labels, members);
            r.touchesBorder = touchesImageBorder(*mask, labels);
            s.levelSet = reconstructMask(*mask, options, &r, interrupter ? &serial : nullptr);
        } catch (const Interrupted&) {
            interrupted = true;
        } catch (const InvalidInput& e) {
            s.error = e.reason();
        } catch (const SolverError& e) {
            s.error = e.reason();
        }
        serial.setPercent(int(100 * ++finished / ids.size()));
    });
    if (interrupted) throw Interrupted("", "interrupted");  // no "done" line for the task
    if (interrupter) interrupter->end();

    std::map<int, std::size_t> done;  // label -> index in out, in depth order
    for (std::size_t n = 0; n < out.size(); ++n) {
        LabelSurface& s = out[n];
        if (!s.levelSet) continue;
        SurfaceReport& r = s.report;
        r.seconds += timed([&] {
            auto dit = done.find(r.parent);
            if (options.clampToParent && r.parent != 0 && dit != done.end()) {
                // Nesting rule: phi = max(phi, phi_parent) (CSG intersection).
                auto parentCopy = out[dit->second].levelSet->deepCopy();
                openvdb::tools::csgIntersection(*s.levelSet, *parentCopy);
                r.clamped = true;
            }
        });
        auto& grid = *s.levelSet;
        grid.setName(table.nameOf(s.label));
        grid.setGridClass(openvdb::GRID_LEVEL_SET);
        femo::stampTissueMetadata(grid, s.label, table.priorityOf(s.label));
        grid.insertMeta(meta::kSource, openvdb::StringMetadata("femo mesh (" + r.method + ")"));
        if (r.touchesBorder) {
            r.note += std::string(r.note.empty() ? "" : "; ") +
                      "touches the image border: surface closed there";
        }
        done[s.label] = n;
    }
    if (interrupter) interrupter->start("meshes");
    tbb::parallel_for(std::size_t(0), out.size(), [&](std::size_t n) {
        LabelSurface& s = out[n];
        if (!s.levelSet) return;
        const double t = timed([&] {
            s.mesh = femo::meshFromLevelSet(*s.levelSet);
            s.meshReport = femo::analyzeMesh(s.mesh);
        });
        s.report.seconds += t;
        s.report.stageSeconds.emplace_back("mesh", t);
    });
    if (interrupter) interrupter->end();
    return out;
}

}  // namespace femo::surface
