// femo mesh LABELS [--method pss|hermite|poisson|naive] [--voxel MM] [--labels IDS] [-k K]
//           [--support MM] [--hermite L] --out DIR
// -> DIR/<tissue>.ply, DIR/surfaces.vdb, DIR/report.json (section IV of the method)
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
#include <sstream>

#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/surface/reconstruct.h"
#include "libfemo/surface/report.h"
#include "steps.h"

namespace femo::pipeline {
namespace {

/// Labels asked for: @c listed were named one by one (absent = error), @c ranged came from a
/// range such as 20-28 (absent ones are skipped with a note).
struct LabelRequest {
    std::vector<int> listed, ranged;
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
            throw ParameterError(Subject::parameter("labels"),
                                 "bad label list '" + s + "' (e.g. 20,21 or 20-28)");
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
        if (!g) throw IoError(Subject::file(path), "no Int32 label grid in the file");
        return g;
    }
    if (!io::isImagePath(path))
        throw IoError(Subject::file(path),
                      "not a label image (.nii, .nii.gz, .nrrd, .mha, .mhd) or .vdb");
    return io::readLabelImage(path);
}

class MeshStep final : public Step {
  public:
    MeshStep() {
        param("input", &input_, "Label map (.nii.gz, .nrrd, .mha, or .vdb with a 'labels' grid)")
            .need()
            .asPositional()
            .input();
        param("method", &method_,
              "pss (point set surface, --hermite sets lambda), hermite (lambda = 1), poisson "
              "(screened Poisson), naive (marching cubes on the mask)");
        param("voxel", &voxel_, "Output level-set voxel, mm (independent of the input)")
            .field("voxelMm");
        param("labels", &labels_, "Labels to mesh, e.g. 20,21 or 20-28 (default: all)");
        param("k", &options_.neighbours, "Neighbours of the PCA normals and plane fits (50-120)")
            .field("neighbours");
        param("support", &support_,
              "Wendland support h, mm (0 = 1.75 x the largest spacing, at least 2.5 x the "
              "smallest)")
            .field("supportMm");
        param("hermite", &hermite_,
              "lambda: 0 = simple PSS, 1 = Hermite PSS; 0.5 cancels their opposite curvature "
              "biases")
            .field("pss.hermite");
        param("no-outliers", &noOutliers_, "Skip the plane-fit outlier removal");
        param("no-smoothing", &noSmoothing_, "Skip the projection smoothing of the samples");
        param("no-merge-faces", &noMergeFaces_,
              "One sample per boundary face (default: faces smaller than the largest are merged "
              "into blocks of about its area)");
        param("no-auto-poisson", &noAutoPoisson_,
              "Never fall back to Poisson when the PSS volume disagrees with the mask's");
        param("no-clamp", &noClamp_,
              "Do not clamp nested labels by their parent's level set (CSG intersection)");
        param("out", &out_, "Output folder").need().outputFolder();
    }
    std::string name() const override { return "mesh"; }
    std::string description() const override {
        return "Smooth closed surfaces of the labels of a label map (section IV)";
    }

    StepOutcome run(const StepContext& ctx) override {
        const auto t0 = std::chrono::steady_clock::now();
        surface::ReconstructOptions o = options_;
        if (method_ == "pss" || method_ == "hermite") {
            o.method = surface::Method::Pss;
        } else if (method_ == "poisson") {
            o.method = surface::Method::Poisson;
        } else if (method_ == "naive") {
            o.method = surface::Method::Naive;
        } else {
            throw ParameterError(Subject::parameter("method"),
                                 "unknown method '" + method_ + "' (pss, hermite, poisson, naive)");
        }
        o.voxelMm = float(voxel_);
        o.supportMm = float(support_);
        o.pss.hermite = hermite_;
        o.removeOutliers = !noOutliers_;
        o.smooth = !noSmoothing_;
        o.mergeSmallFaces = !noMergeFaces_;
        o.clampToParent = !noClamp_;
        o.autoPoisson = !noAutoPoisson_;
        surface::validate(o);  // a bad hermite is reported whatever the method
        // hermite is the PSS's lambda: the method hermite sets it to 1, and Poisson and naive
        // smooth their samples with the default.
        if (method_ == "hermite")
            o.pss.hermite = 1.0;
        else if (o.method != surface::Method::Pss)
            o.pss.hermite = options_.pss.hermite;

        auto labels = readLabels(input_);
        const TissueTable& table = *ctx.tissues;
        // Labels: explicitly listed ones must be present; absent labels of a range are skipped.
        const LabelRequest req = parseIds(labels_);
        std::vector<int> ids = req.listed;
        std::vector<surface::SkippedLabel> skipped;
        if (!req.ranged.empty()) {
            const auto counts = labelVoxelCounts(*labels);
            for (int id : req.ranged) {
                if (counts.count(id)) {
                    ids.push_back(id);
                } else if (std::find(req.listed.begin(), req.listed.end(), id) ==
                           req.listed.end()) {
                    if (!ctx.quiet)
                        ctx.tell("femo: note: " + input_ + ": label " + std::to_string(id) +
                                 " of the range is absent, skipped");
                    skipped.push_back({id, "absent (in a range)"});
                }
            }
            if (ids.empty())
                throw InvalidInput(Subject::file(input_),
                                   "no label of '" + labels_ + "' is present");
        }
        std::vector<surface::LabelSurface> result;
        try {
            result = surface::reconstructLabels(*labels, ids, table, o, ctx.bar());
        } catch (const InvalidInput& e) {
            if (e.subject().isParameter()) throw;
            throw InvalidInput(Subject::file(input_), e.what());
        }

        if (std::none_of(result.begin(), result.end(),
                         [](const surface::LabelSurface& x) { return x.error.empty(); })) {
            std::string why;
            for (const auto& x : result)
                why += (why.empty() ? "" : "; ") +
                       ("label " + std::to_string(x.label) + ": " + x.error);
            throw InvalidInput(Subject::file(input_),
                               "no surface could be reconstructed (" + why + ")");
        }
        io::makeDirectories(out_);
        // The meshes side by side (each file is written atomically; an error is rethrown here).
        tbb::parallel_for(std::size_t(0), result.size(), [&](std::size_t n) {
            const auto& s = result[n];
            if (s.error.empty())
                io::writeMesh(out_ + "/" + surface::meshFileName(s.label, table), s.mesh);
        });
        openvdb::GridPtrVec grids;
        for (const auto& s : result) {
            if (s.error.empty()) {
                grids.push_back(s.levelSet);
            } else {
                ctx.tell("femo: warning: " + input_ + ": label " + std::to_string(s.label) + " (" +
                         table.nameOf(s.label) + ") skipped: " + s.error);
            }
        }
        openvdb::MetaMap fileMeta;
        fileMeta.insertMeta(meta::kSource, openvdb::StringMetadata("femo mesh"));
        io::writeVdb(out_ + "/surfaces.vdb", grids, fileMeta);
        const double secs = secondsSince(t0);
        nlohmann::json report = surface::toJson(result, o, table, skipped);
        report["command"] = "mesh";
        report["input"] = input_;
        report["femo_version"] = version();
        report["parameters"]["method"] = method_;
        report["seconds"] = secs;
        io::writeJson(out_ + "/report.json", report);
        return {report,
                formatted("femo mesh: %zu surfaces (%zu skipped), %.1f s -> %s",
                          report["surfaces"].size(), report["skipped"].size(), secs, out_.c_str())};
    }

  private:
    std::string input_, method_ = "pss", labels_, out_;
    surface::ReconstructOptions options_;  ///< the library's defaults; k is parsed into it
    /// voxel and support are parsed as doubles into the options' floats; hermite applies to
    /// the PSS only.
    double voxel_ = options_.voxelMm, support_ = options_.supportMm,
           hermite_ = options_.pss.hermite;
    bool noOutliers_ = false, noSmoothing_ = false, noClamp_ = false, noAutoPoisson_ = false,
         noMergeFaces_ = false;
};

}  // namespace

std::unique_ptr<Step> makeMeshStep() {
    return std::make_unique<MeshStep>();
}

}  // namespace femo::pipeline
