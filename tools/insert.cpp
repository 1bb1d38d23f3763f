// femo insert --body DIR|MESH [--frame F --landmarks JSON] --ufu SURFACES.vdb
//             [--ufu-landmarks JSON] [--margin MM] [--cell MM] [--maternal LABELS] ... --out DIR
// -> DIR/landmarks.json, DIR/body.ply, DIR/model.vdb, DIR/lattice.vtu, DIR/report.json
//    (+ DIR/maternal.nii.gz with --maternal); not converged: the same under DIR/unconverged/
// (Bibin et al., IEEE TBME 2010, sec. V.A; the algorithm is in libfemo/body/insertion.h)
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <optional>

#include "libfemo/body/body_mesh.h"
#include "libfemo/body/insertion.h"
#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/sim/hex_lattice.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct InsertArgs {
    std::string body, frame, landmarks, ufu, ufuLandmarks, maternal, method = "method",
                                                                     solver = "cholmod", out;
    body::InsertOptions options;
};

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

void run(InsertArgs a) {
    const auto t0 = std::chrono::steady_clock::now();
    if (a.out.empty()) throw UsageError("--out", "an output folder is required");
    if (a.method == "method") {
        a.options.registration.method = body::RegistrationMethod::Method;
    } else if (a.method == "least-squares") {
        a.options.registration.method = body::RegistrationMethod::LeastSquares;
    } else {
        throw UsageError("--method", "must be method or least-squares, not '" + a.method + "'");
    }
    if (a.solver == "cholmod") {
        a.options.linearSolver = sim::LinearSolverKind::Cholmod;
    } else if (a.solver == "ldlt") {
        a.options.linearSolver = sim::LinearSolverKind::SimplicialLDLT;
    } else if (a.solver == "cg") {
        a.options.linearSolver = sim::LinearSolverKind::ConjugateGradient;
    } else {
        throw UsageError("--solver", "must be cholmod, ldlt or cg, not '" + a.solver + "'");
    }
    // The body: a `femo body` folder or a mesh with its frame and landmarks.
    std::string meshPath = a.body, lmPath = a.landmarks;
    if (std::filesystem::is_directory(a.body)) {
        meshPath = a.body + "/body.ply";
        if (lmPath.empty()) lmPath = a.body + "/landmarks.json";
    } else if (lmPath.empty()) {
        throw UsageError("--landmarks", "--body MESH needs --landmarks JSON");
    }
    io::requireFile(meshPath);
    io::requireFile(lmPath);
    const io::Frame frame = io::Frame::parse(a.frame.empty() ? "lps" : a.frame);
    const body::BodyMesh b = body::loadBodyMesh(meshPath, frame, lmPath);
    // A femo body folder holds the level set of its mesh: reused when its voxel matches.
    const std::string vdbPath = a.body + "/body.vdb";
    if (std::filesystem::is_directory(a.body) && std::filesystem::exists(vdbPath)) {
        for (const auto& g : io::readVdb(vdbPath))
            if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
                f && f->getGridClass() == openvdb::GRID_LEVEL_SET)
                a.options.bodyLevelSet = f;
    }
    const openvdb::GridPtrVec ufu = io::readVdb(a.ufu);
    std::optional<io::Landmarks> ufuLm;
    if (!a.ufuLandmarks.empty()) ufuLm = io::readLandmarks(a.ufuLandmarks);
    a.options.ufuName = a.ufu;
    a.options.registration.ufuName = a.ufuLandmarks;
    a.options.registration.bodyName = lmPath;

    body::MaternalTissues maternal;
    if (!a.maternal.empty()) {
        maternal.labels = io::readLabelImage(a.maternal);
        maternal.name = a.maternal;
    }

    auto progress = makeProgress();
    auto* intr = globalOptions().quiet ? nullptr : &progress;
    if (intr) intr->start("insert: register and enlarge the abdomen");
    body::InsertResult r =
        body::insertUfu(b.mesh, b.landmarks, ufu, ufuLm ? &*ufuLm : nullptr, a.options,
                        a.maternal.empty() ? nullptr : &maternal, intr);
    if (intr) intr->end();

    nlohmann::json report = r.report;
    report["command"] = "insert";
    report["femo_version"] = version();
    report["inputs"] = {{"body", meshPath},
                        {"landmarks", lmPath},
                        {"ufu", a.ufu},
                        {"ufu_landmarks", a.ufuLandmarks},
                        {"maternal", a.maternal}};
    report["peak_memory_mb"] = peakMemoryMb();
    report["seconds_total"] =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!r.converged) {
        const std::string dir = a.out + "/unconverged";
        writeOutputs(dir, r, b.landmarks, report);
        throw SolverError(a.ufu, "the abdomen enlargement did not converge in " +
                                     std::to_string(a.options.maxSteps) +
                                     " iterations (Y = " + report["final_y_mm3"].dump() +
                                     " mm^3); the last state is in " + dir);
    }
    writeOutputs(a.out, r, b.landmarks, report);
    if (!globalOptions().quiet) {
        std::printf(
            "femo insert: %zu iterations, Y %.3g mm^3, least wall margin %.1f mm, %.1f s -> %s\n",
            r.iterations.size(), report["final_y_mm3"].get<double>(),
            report["least_wall_margin_mm"].get<double>(), report["seconds_total"].get<double>(),
            a.out.c_str());
    }
}

void setupInsert(CLI::App& parent) {
    auto a = std::make_shared<InsertArgs>();
    auto* cmd = parent.add_subcommand(
        "insert",
        "Register the UFU into the body on the 3 pelvic landmarks and enlarge the abdomen until "
        "it holds the UFU (section V.A)");
    cmd->add_option("--body", a->body,
                    "A `femo body` folder (body.ply + landmarks.json) or a closed body mesh")
        ->required();
    cmd->add_option("--frame", a->frame, "Frame of a --body mesh (default lps)");
    cmd->add_option("--landmarks", a->landmarks, "Landmarks JSON of a --body mesh");
    cmd->add_option("--ufu", a->ufu, "The UFU's level sets (surfaces.vdb of femo mesh)")
        ->required();
    cmd->add_option("--ufu-landmarks", a->ufuLandmarks,
                    "The maternal landmarks in the UFU images' frame (without: the default "
                    "first-trimester placement in the pelvis, no deformation)");
    auto& o = a->options;
    cmd->add_option("--margin", o.marginMm,
                    "Least depth of the UFU under the skin, mm (default 10)");
    cmd->add_option("--cell", o.cellMm, "FFD lattice cell, mm (default 10)");
    cmd->add_option("--maternal", a->maternal,
                    "Label map of the body's internal tissues (body frame), warped with the "
                    "abdomen -> maternal.nii.gz");
    cmd->add_option("--method", a->method,
                    "Registration: method (the paper's) or least-squares (Kabsch)");
    cmd->add_option("--max-residual", o.registration.maxResidualMm,
                    "Largest registration residual accepted, mm (default 15)");
    cmd->add_option("--trunk-below", o.trunkBelowMm,
                    "Trunk region starts this far below the femoral heads, mm (default 60)");
    cmd->add_option("--shoulder-fraction", o.shoulderFraction,
                    "Trunk region top, as a fraction of the stature (default 0.80)");
    cmd->add_option(
        "--trunk-half-width", o.trunkHalfWidthMm,
        "Trunk region half width, mm (default 0: 1.8 x half the femoral-head distance)");
    cmd->add_option("--spine-offset", o.spineOffsetMm,
                    "Posterior region: behind the L3/L4 disc's y minus this, mm (default 10)");
    cmd->add_option("--posterior-stiffness", o.posteriorStiffness,
                    "Young's modulus factor of the posterior region (default 0: held fixed)");
    cmd->add_option("--young", o.youngKPa, "Young's modulus of the trunk, kPa (default 15)");
    cmd->add_option("--poisson", o.poisson, "Poisson ratio of the trunk (default 0.45)");
    cmd->add_option("--start-scale", o.startScale,
                    "Initial UFU scale in [0.3, 1] (default 0: the largest that fits)");
    cmd->add_option("--growth-steps", o.growthSteps,
                    "Scale increments from the start scale to 1 (default 6)");
    cmd->add_option("--max-steps", o.maxSteps, "Iteration cap (default 40)");
    cmd->add_flag("--free-ufu", o.freeUfu,
                  "Let the UFU move as a rigid body, tethered to its registered pose");
    cmd->add_option("--tether", o.tetherNPerMm,
                    "Stiffness of each landmark tether of --free-ufu, N/mm (default 50)");
    cmd->add_option("--solver", a->solver, "FEM linear solver: cholmod (default), ldlt or cg");
    cmd->add_option("--out", a->out, "Output folder")->required();
    nameFlags(cmd, {{"marginMm", "--margin"},
                    {"cellMm", "--cell"},
                    {"maxSteps", "--max-steps"},
                    {"trunkBelowMm", "--trunk-below"},
                    {"shoulderFraction", "--shoulder-fraction"},
                    {"trunkHalfWidthMm", "--trunk-half-width"},
                    {"posteriorStiffness", "--posterior-stiffness"},
                    {"youngKPa", "--young"},
                    {"poisson", "--poisson"},
                    {"startScale", "--start-scale"},
                    {"growthSteps", "--growth-steps"},
                    {"maxResidualMm", "--max-residual"},
                    {"tetherNPerMm", "--tether"}});
    cmd->callback([a] { run(*a); });
}

CommandRegistrar reg("insert", 55, &setupInsert);

}  // namespace
}  // namespace femo::tools
