// femo mesh LABELS [--method pss|hermite|poisson|naive] [--voxel MM] [--labels IDS] [-k K]
//           [--support MM] [--hermite L] --out DIR
// -> DIR/<tissue>.ply, DIR/surfaces.vdb, DIR/report.json (section IV of the method)
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <sstream>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/surface/reconstruct.h"
#include "libfemo/surface/report.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct MeshArgs {
    std::string input, method = "pss", labels, out;
    surface::ReconstructOptions options;  ///< the library's defaults; -k is parsed into it
    /// --voxel and --support are parsed as doubles into the options' floats; --hermite applies
    /// to the PSS only.
    double voxel = options.voxelMm, support = options.supportMm, hermite = options.pss.hermite;
    bool noOutliers = false, noSmoothing = false, noClamp = false, noAutoPoisson = false,
         noMergeFaces = false;
};

/// Labels asked for: @c listed were named one by one (absent = error), @c ranged came from a
/// range such as 20-28 (absent ones are skipped with a note).
struct LabelRequest {
    std::vector<int> listed, ranged;
    bool empty() const { return listed.empty() && ranged.empty(); }
};

LabelRequest parseIds(const std::string& s) {
    LabelRequest r;
    std::stringstream ss(s);
    std::string item;
    while (std::getline(ss, item, ',')) {
        if (item.empty()) continue;
        try {
            std::size_t used = 0;
            const auto dash = item.find('-', 1);
            if (dash == std::string::npos) {
                r.listed.push_back(std::stoi(item, &used));
                if (used != item.size()) throw std::invalid_argument("trailing");
            } else {
                const std::string lo = item.substr(0, dash), hi = item.substr(dash + 1);
                std::size_t u1 = 0, u2 = 0;
                const int a = std::stoi(lo, &u1), b = std::stoi(hi, &u2);
                if (u1 != lo.size() || u2 != hi.size() || b < a || b - a > 10000)
                    throw std::invalid_argument("range");
                for (int i = a; i <= b; ++i) r.ranged.push_back(i);
            }
        } catch (const std::exception&) {
            throw UsageError("--labels", "bad label list '" + s + "' (e.g. 20,21 or 20-28)");
        }
    }
    return r;
}

openvdb::Int32Grid::Ptr readLabels(const std::string& path) {
    if (path.size() > 4 && path.substr(path.size() - 4) == ".vdb") {
        const auto grids = io::readVdb(path);
        auto g = io::findGrid<openvdb::Int32Grid>(grids, "labels");
        if (!g) {
            for (const auto& x : grids)
                if ((g = openvdb::gridPtrCast<openvdb::Int32Grid>(x))) break;
        }
        if (!g) throw IoError(path, "no Int32 label grid in the file");
        return g;
    }
    if (!io::isImagePath(path))
        throw IoError(path, "not a label image (.nii, .nii.gz, .nrrd, .mha, .mhd) or .vdb");
    return io::readLabelImage(path);
}

void run(const MeshArgs& a) {
    const auto t0 = std::chrono::steady_clock::now();
    surface::ReconstructOptions o = a.options;
    if (a.method == "pss" || a.method == "hermite") {
        o.method = surface::Method::Pss;
    } else if (a.method == "poisson") {
        o.method = surface::Method::Poisson;
    } else if (a.method == "naive") {
        o.method = surface::Method::Naive;
    } else {
        throw UsageError("--method",
                         "unknown method '" + a.method + "' (pss, hermite, poisson, naive)");
    }
    o.voxelMm = float(a.voxel);
    o.supportMm = float(a.support);
    o.pss.hermite = a.hermite;
    o.removeOutliers = !a.noOutliers;
    o.smooth = !a.noSmoothing;
    o.mergeSmallFaces = !a.noMergeFaces;
    o.clampToParent = !a.noClamp;
    o.autoPoisson = !a.noAutoPoisson;
    surface::validate(o);  // a bad --hermite is reported whatever the method
    // --hermite is the PSS's lambda: --method hermite sets it to 1, and Poisson and naive smooth
    // their samples with the default.
    if (a.method == "hermite")
        o.pss.hermite = 1.0;
    else if (o.method != surface::Method::Pss)
        o.pss.hermite = a.options.pss.hermite;

    auto labels = readLabels(a.input);
    const TissueTable& table = activeTissueTable();
    auto progress = makeProgress();
    auto* intr = globalOptions().quiet ? nullptr : &progress;
    // Labels: explicitly listed ones must be present; absent labels of a range are skipped.
    const LabelRequest req = parseIds(a.labels);
    std::vector<int> ids = req.listed;
    std::vector<surface::SkippedLabel> skipped;
    if (!req.ranged.empty()) {
        const auto counts = labelVoxelCounts(*labels);
        for (int id : req.ranged) {
            if (counts.count(id)) {
                ids.push_back(id);
            } else if (std::find(req.listed.begin(), req.listed.end(), id) == req.listed.end()) {
                if (!globalOptions().quiet)
                    std::fprintf(stderr,
                                 "femo: note: %s: label %d of the range is absent, skipped\n",
                                 a.input.c_str(), id);
                skipped.push_back({id, "absent (in a range)"});
            }
        }
        if (ids.empty()) throw InvalidInput(a.input, "no label of '" + a.labels + "' is present");
    }
    std::vector<surface::LabelSurface> result;
    try {
        result = surface::reconstructLabels(*labels, ids, table, o, intr);
    } catch (const InvalidInput& e) {
        if (!e.file().empty()) throw;  // a parameter's name
        throw InvalidInput(a.input, e.reason());
    }

    if (std::none_of(result.begin(), result.end(),
                     [](const surface::LabelSurface& x) { return x.error.empty(); })) {
        std::string why;
        for (const auto& x : result)
            why +=
                (why.empty() ? "" : "; ") + ("label " + std::to_string(x.label) + ": " + x.error);
        throw InvalidInput(a.input, "no surface could be reconstructed (" + why + ")");
    }
    io::makeDirectories(a.out);
    // The meshes side by side (each file is written atomically; an error is rethrown here).
    tbb::parallel_for(std::size_t(0), result.size(), [&](std::size_t n) {
        const auto& s = result[n];
        if (s.error.empty())
            io::writeMesh(a.out + "/" + surface::meshFileName(s.label, table), s.mesh);
    });
    openvdb::GridPtrVec grids;
    for (const auto& s : result) {
        if (s.error.empty()) {
            grids.push_back(s.levelSet);
        } else {
            std::fprintf(stderr, "femo: warning: %s: label %d (%s) skipped: %s\n", a.input.c_str(),
                         s.label, table.nameOf(s.label).c_str(), s.error.c_str());
        }
    }
    openvdb::MetaMap fileMeta;
    fileMeta.insertMeta(meta::kSource, openvdb::StringMetadata("femo mesh"));
    io::writeVdb(a.out + "/surfaces.vdb", grids, fileMeta);
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    nlohmann::json report = surface::toJson(result, o, table, skipped);
    report["command"] = "mesh";
    report["input"] = a.input;
    report["femo_version"] = version();
    report["parameters"]["method"] = a.method;
    report["seconds"] = secs;
    io::writeJson(a.out + "/report.json", report);
    if (!globalOptions().quiet) {
        std::printf("femo mesh: %zu surfaces (%zu skipped), %.1f s -> %s\n",
                    report["surfaces"].size(), report["skipped"].size(), secs, a.out.c_str());
    }
}

void setupMesh(CLI::App& parent) {
    auto a = std::make_shared<MeshArgs>();
    auto* cmd = parent.add_subcommand(
        "mesh", "Smooth closed surfaces of the labels of a label map (section IV)");
    cmd->add_option("LABELS", a->input,
                    "Label map (.nii.gz, .nrrd, .mha, or .vdb with a 'labels' grid)")
        ->required();
    cmd->add_option("--method", a->method,
                    "pss (point set surface, --hermite sets lambda), hermite (lambda = 1), poisson "
                    "(screened Poisson), naive (marching cubes on the mask)");
    cmd->add_option("--voxel", a->voxel, "Output level-set voxel, mm (independent of the input)");
    cmd->add_option("--labels", a->labels, "Labels to mesh, e.g. 20,21 or 20-28 (default: all)");
    cmd->add_option("-k", a->options.neighbours,
                    "Neighbours of the PCA normals and plane fits (50-120)");
    cmd->add_option("--support", a->support,
                    "Wendland support h, mm (0 = 1.75 x the largest spacing, at least 2.5 x the "
                    "smallest)");
    cmd->add_option(
        "--hermite", a->hermite,
        "lambda: 0 = simple PSS, 1 = Hermite PSS; 0.5 cancels their opposite curvature biases");
    cmd->add_flag("--no-outliers", a->noOutliers, "Skip the plane-fit outlier removal");
    cmd->add_flag("--no-smoothing", a->noSmoothing, "Skip the projection smoothing of the samples");
    cmd->add_flag("--no-merge-faces", a->noMergeFaces,
                  "One sample per boundary face (default: faces smaller than the largest are "
                  "merged into blocks of about its area)");
    cmd->add_flag("--no-auto-poisson", a->noAutoPoisson,
                  "Never fall back to Poisson when the PSS volume disagrees with the mask's");
    cmd->add_flag("--no-clamp", a->noClamp,
                  "Do not clamp nested labels by their parent's level set (CSG intersection)");
    cmd->add_option("--out", a->out, "Output folder")->required();
    // The library names a bad value by its ReconstructOptions field: report the flag instead.
    nameFlags(cmd, {{"voxelMm", "--voxel"},
                    {"neighbours", "-k"},
                    {"supportMm", "--support"},
                    {"pss.hermite", "--hermite"}});
    cmd->callback([a] { run(*a); });
}

CommandRegistrar reg("mesh", 50, &setupMesh);

}  // namespace
}  // namespace femo::tools
