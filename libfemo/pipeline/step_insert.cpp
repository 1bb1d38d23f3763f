// femo insert --body DIR|MESH [--frame F --landmarks JSON] --ufu SURFACES.vdb
//             [--ufu-landmarks JSON] [--margin MM] [--cell MM] [--maternal LABELS] ... --out DIR
// -> DIR/landmarks.json, DIR/body.ply, DIR/model.vdb, DIR/lattice.vtu, DIR/report.json
//    (+ DIR/maternal.nii.gz with --maternal); not converged: the same under DIR/unconverged/
// (Bibin et al., IEEE TBME 2010, sec. V.A; the algorithm is in libfemo/body/insertion.h)
#include <chrono>
#include <filesystem>
#include <optional>

#include "libfemo/body/body_mesh.h"
#include "libfemo/body/insertion.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/process.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/sim/hex_lattice.h"
#include "steps.h"

namespace femo::pipeline {
namespace {

/// Write every output of @a r into @a dir (each file atomically).
void writeOutputs(const std::string& dir, const body::InsertResult& r,
                  const io::Landmarks& bodyLandmarks, const nlohmann::json& report) {
    io::makeDirectories(dir);
    io::writeLandmarks(dir + "/landmarks.json", bodyLandmarks,
                       {{"source", "femo insert (the body's maternal landmarks)"}});
    io::writeMesh(dir + "/body.ply", r.mesh);
    openvdb::GridPtrVec grids{r.levelSet};
    for (const auto& g : r.ufuGrids) grids.push_back(g);
    openvdb::MetaMap fileMeta;
    fileMeta.insertMeta(meta::kSource, openvdb::StringMetadata("femo insert"));
    io::storeModelLandmarks(fileMeta, bodyLandmarks);  // the later steps' (fat, posture)
    io::writeVdb(dir + "/model.vdb", grids, fileMeta);
    sim::writeVtu(dir + "/lattice.vtu", r.lattice, r.nodePositions);
    if (r.maternalLabels)
        io::writeLabelImage(dir + "/maternal.nii.gz", *r.maternalLabels,
                            geometryOfGrid(*r.maternalLabels));
    io::writeJson(dir + "/report.json", report);
}

class InsertStep final : public Step {
  public:
    InsertStep() {
        auto& o = options_;
        param("body", &body_,
              "A `femo body` folder (body.ply + landmarks.json) or a closed body "
              "mesh")
            .need()
            .input();
        param("frame", &frame_, "Frame of a --body mesh (default lps)");
        param("landmarks", &landmarks_, "Landmarks JSON of a --body mesh").input();
        param("ufu", &ufu_, "The UFU's level sets (surfaces.vdb of femo mesh)").need().input();
        param("ufu-landmarks", &ufuLandmarks_,
              "The maternal landmarks in the UFU images' frame (without: the default "
              "first-trimester placement in the pelvis, no deformation)")
            .input();
        param("margin", &o.marginMm, "Least depth of the UFU under the skin, mm (default 10)")
            .field("marginMm");
        param("cell", &o.cellMm, "FFD lattice cell, mm (default 10)").field("cellMm");
        param("maternal", &maternal_,
              "Label map of the body's internal tissues (body frame), warped with the abdomen "
              "-> maternal.nii.gz")
            .input();
        param("method", &method_, "Registration: method (the paper's) or least-squares (Kabsch)");
        param("max-residual", &o.registration.maxResidualMm,
              "Largest registration residual accepted, mm (default 15)")
            .field("maxResidualMm");
        param("trunk-below", &o.trunkBelowMm,
              "Trunk region starts this far below the femoral heads, mm (default 60)")
            .field("trunkBelowMm");
        param("bottom-clearance", &o.bottomClearanceMm,
              "Lower the trunk region's bottom, where needed, to this far below the UFU plus the "
              "margin, mm (default 0: never; e.g. a full maternal bladder meshed with the UFU)")
            .field("bottomClearanceMm");
        param("shoulder-fraction", &o.shoulderFraction,
              "Trunk region top, as a fraction of the stature (default 0.80)")
            .field("shoulderFraction");
        param("trunk-half-width", &o.trunkHalfWidthMm,
              "Trunk region half width, mm (default 0: 1.8 x half the femoral-head distance)")
            .field("trunkHalfWidthMm");
        param("spine-offset", &o.spineOffsetMm,
              "Posterior region: behind the L3/L4 disc's y minus this, mm (default 10)")
            .field("spineOffsetMm");
        param("posterior-stiffness", &o.posteriorStiffness,
              "Young's modulus factor of the posterior region (default 0: held fixed)")
            .field("posteriorStiffness");
        param("young", &o.youngKPa, "Young's modulus of the trunk, kPa (default 15)")
            .field("youngKPa");
        param("poisson", &o.poisson, "Poisson ratio of the trunk (default 0.45)");
        param("start-scale", &o.startScale,
              "Initial UFU scale in [0.3, 1] (default 0: the largest that fits)")
            .field("startScale");
        param("growth-steps", &o.growthSteps,
              "Scale increments from the start scale to 1 (default 6)")
            .field("growthSteps");
        param("max-steps", &o.maxSteps, "Iteration cap (default 40)").field("maxSteps");
        param("motion-tolerance", &o.motionToleranceMm,
              "Converged when the largest node motion of an iteration is at most this, mm "
              "(default 0.05)")
            .field("motionToleranceMm");
        param("free-ufu", &o.freeUfu,
              "Let the UFU move as a rigid body, tethered to its registered pose");
        param("tether", &o.tetherNPerMm,
              "Stiffness of each landmark tether of --free-ufu, N/mm (default 50)")
            .field("tetherNPerMm");
        param("solver", &solver_,
              "FEM linear solver: multigrid (default: CG preconditioned by geometric multigrid), "
              "cholmod (direct, its factor reused by the chord method), cholmod-cg (CG on a "
              "reused CHOLMOD factor), ldlt or cg");
        param("out", &out_, "Output folder").need().outputFolder();
    }
    std::string name() const override { return "insert"; }
    std::string description() const override {
        return "Register the UFU into the body on the 3 pelvic landmarks and enlarge the abdomen "
               "until it holds the UFU (section V.A)";
    }

    StepOutcome run(const StepContext& ctx) override {
        const auto t0 = std::chrono::steady_clock::now();
        if (out_.empty())
            throw ParameterError(Subject::parameter("out"), "an output folder is required");
        body::InsertOptions o = options_;
        if (method_ == "method") {
            o.registration.method = body::RegistrationMethod::Method;
        } else if (method_ == "least-squares") {
            o.registration.method = body::RegistrationMethod::LeastSquares;
        } else {
            throw ParameterError(Subject::parameter("method"),
                                 "must be method or least-squares, not '" + method_ + "'");
        }
        if (solver_ == "multigrid") {
            o.linearSolver = sim::LinearSolverKind::MultigridCG;
        } else if (solver_ == "cholmod-cg") {
            o.linearSolver = sim::LinearSolverKind::CholmodCG;
        } else if (solver_ == "cholmod") {
            o.linearSolver = sim::LinearSolverKind::Cholmod;
        } else if (solver_ == "ldlt") {
            o.linearSolver = sim::LinearSolverKind::SimplicialLDLT;
        } else if (solver_ == "cg") {
            o.linearSolver = sim::LinearSolverKind::ConjugateGradient;
        } else {
            throw ParameterError(
                Subject::parameter("solver"),
                "must be multigrid, cholmod-cg, cholmod, ldlt or cg, not '" + solver_ + "'");
        }
        body::validate(o);  // a bad flag is refused before the inputs are read or a bar drawn
        // The body: a `femo body` folder or a mesh with its frame and landmarks.
        std::string meshPath = body_, lmPath = landmarks_;
        if (std::filesystem::is_directory(body_)) {
            meshPath = body_ + "/body.ply";
            if (lmPath.empty()) lmPath = body_ + "/landmarks.json";
        } else if (lmPath.empty()) {
            throw ParameterError(Subject::parameter("landmarks"),
                                 "a body mesh needs its landmarks JSON");
        }
        io::requireFile(meshPath);
        io::requireFile(lmPath);
        const io::Frame frame = io::Frame::parse(frame_.empty() ? "lps" : frame_);
        const body::BodyMesh b = body::loadBodyMesh(meshPath, frame, lmPath);
        // A femo body folder holds the level set of its mesh: reused when its voxel matches.
        const std::string vdbPath = body_ + "/body.vdb";
        if (std::filesystem::is_directory(body_) && std::filesystem::exists(vdbPath)) {
            for (const auto& g : io::readVdb(vdbPath))
                if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g); f && isLevelSet(*f))
                    o.bodyLevelSet = f;
        }
        const openvdb::GridPtrVec ufu = io::readVdb(ufu_);
        std::optional<io::Landmarks> ufuLm;
        if (!ufuLandmarks_.empty()) ufuLm = io::readLandmarks(ufuLandmarks_);
        o.ufuName = ufu_;
        o.registration.ufuName = ufuLandmarks_;
        o.registration.bodyName = lmPath;

        body::MaternalTissues maternal;
        if (!maternal_.empty()) {
            maternal.labels = io::readLabelImage(maternal_);
            maternal.name = maternal_;
        }

        auto* intr = ctx.bar();
        if (intr) intr->start("insert: register and enlarge the abdomen");
        body::InsertResult r = body::insertUfu(b.mesh, b.landmarks, ufu, ufuLm ? &*ufuLm : nullptr,
                                               o, maternal_.empty() ? nullptr : &maternal, intr);
        if (intr) intr->end();

        nlohmann::json report = body::toJson(r.report);
        report["command"] = "insert";
        report["femo_version"] = version();
        report["inputs"] = {{"body", meshPath},
                            {"landmarks", lmPath},
                            {"ufu", ufu_},
                            {"ufu_landmarks", ufuLandmarks_},
                            {"maternal", maternal_}};
        report["peak_memory_mb"] = peakMemoryMb();
        const double secondsTotal = secondsSince(t0);
        report["seconds_total"] = secondsTotal;
        if (!r.report.converged) {
            const std::string dir = out_ + "/unconverged";
            writeOutputs(dir, r, b.landmarks, report);
            throw SolverError(Subject::file(ufu_),
                              "the abdomen enlargement did not converge in " +
                                  std::to_string(o.maxSteps) +
                                  " iterations (Y = " + nlohmann::json(r.report.finalYMm3).dump() +
                                  " mm^3); the last state is in " + dir);
        }
        writeOutputs(out_, r, b.landmarks, report);
        return {report, formatted("femo insert: %zu iterations, Y %.3g mm^3, least wall margin "
                                  "%.1f mm, %.1f s -> %s",
                                  r.report.iterations.size(), r.report.finalYMm3,
                                  r.report.leastWallMarginMm, secondsTotal, out_.c_str())};
    }

  private:
    std::string body_, frame_, landmarks_, ufu_, ufuLandmarks_, maternal_,
        method_ = "method", solver_ = "multigrid", out_;
    body::InsertOptions options_;
};

}  // namespace

std::unique_ptr<Step> makeInsertStep() {
    return std::make_unique<InsertStep>();
}

}  // namespace femo::pipeline
