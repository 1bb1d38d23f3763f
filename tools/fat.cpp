// femo fat MODEL.vdb (--preset NAME | --strokes FILE) [--thickness MM] [--skin MM]
//          [--lattice MM] [--posture supine|standing] [--landmarks JSON] [--no-settle] --out DIR
// -> DIR/model.vdb (every grid of MODEL.vdb, the body now the muscle, plus maternal_fat and
//    maternal_skin), DIR/envelope.ply, DIR/fat.vtu, DIR/report.json
// (Bibin et al., IEEE TBME 2010, sec. V.B; the algorithm is in libfemo/fat/fat_layer.h)
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/tissue.h"
#include "libfemo/fat/fat_layer.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"
#include "tools/command.h"

namespace femo::tools {
namespace {

struct FatArgs {
    std::string model, preset, strokes, landmarks, posture = "supine", out;
    double thickness = -1.0;
    bool thicknessSet = false, noSettle = false;
    fat::FatOptions options;
};

void run(FatArgs a) {
    const auto t0 = std::chrono::steady_clock::now();
    if (a.preset.empty() == a.strokes.empty())
        throw UsageError("--preset", "give --preset NAME or --strokes FILE (one of them)");
    if (a.thicknessSet) a.options.baseThicknessMm = a.thickness;
    a.options.posture = fat::postureFromName(a.posture);
    a.options.settle = !a.noSettle;
    a.options.modelName = a.model;
    const fat::StrokeSet strokes =
        a.preset.empty() ? fat::readStrokes(a.strokes) : fat::readFatPreset(a.preset);

    // A folder: femo insert's (model.vdb) or femo body's (body.vdb + landmarks.json).
    std::string folderLandmarks;
    if (std::filesystem::is_directory(a.model)) {
        const std::string dir = a.model;
        a.model = dir + (std::filesystem::exists(dir + "/model.vdb") ? "/model.vdb" : "/body.vdb");
        if (std::filesystem::exists(dir + "/landmarks.json"))
            folderLandmarks = dir + "/landmarks.json";
        a.options.modelName = a.model;
    }
    io::requireFile(a.model);
    openvdb::MetaMap fileMeta;
    const openvdb::GridPtrVec grids = io::readVdb(a.model, &fileMeta);
    openvdb::FloatGrid::Ptr body;
    for (const auto& g : grids)
        if (auto f = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
            f && f->getGridClass() == openvdb::GRID_LEVEL_SET &&
            tissueIdOf(*f, f->getName() == "body" ? tissue::kMaternalBody : -1) ==
                tissue::kMaternalBody)
            body = f;
    if (!body)
        throw InvalidInput(a.model,
                           "no body level set (tissue 1) in the model: give the "
                           "model.vdb of femo insert");
    io::Landmarks lm = a.landmarks.empty() ? io::modelLandmarks(fileMeta, a.model)
                                           : io::readLandmarks(a.landmarks);
    if (lm.points.empty() && !folderLandmarks.empty()) lm = io::readLandmarks(folderLandmarks);
    if (lm.points.empty())
        throw InvalidInput(a.model, "the model carries no maternal landmarks: give --landmarks");

    auto progress = makeProgress();
    auto* intr = globalOptions().quiet ? nullptr : &progress;
    if (intr) intr->start("fat: sculpt, stuff, settle and skin the fat layer");
    fat::FatResult r = fat::buildFatLayer(*body, lm, strokes, a.options, intr);
    if (intr) intr->end();

    nlohmann::json report = r.report;
    report["command"] = "fat";
    report["femo_version"] = version();
    report["inputs"] = {{"model", a.model},
                        {"preset", a.preset},
                        {"strokes", a.strokes},
                        {"landmarks", a.landmarks}};

    // Every grid of the input (a fat or skin grid it had is replaced), then fat and skin.
    openvdb::GridPtrVec out;
    for (const auto& g : grids) {
        const int id = tissueIdOf(*g);
        if (id == tissue::kMaternalFat || id == tissue::kMaternalSkin) continue;
        out.push_back(g);
    }
    out.push_back(r.fat);
    out.push_back(r.skin);
    replaceMeta(fileMeta, meta::kSource, openvdb::StringMetadata("femo fat"));
    replaceMeta(fileMeta, "femo:posture",
                openvdb::StringMetadata(fat::postureName(a.options.posture)));
    replaceMeta(fileMeta, "femo:skin_mm", openvdb::DoubleMetadata(a.options.skinMm));
    io::storeModelLandmarks(fileMeta, lm);
    io::makeDirectories(a.out);
    io::writeVdb(a.out + "/model.vdb", out, fileMeta);
    io::writeMesh(a.out + "/envelope.ply", r.envelopeMesh);
    sim::writeTetVtu(a.out + "/fat.vtu", r.tets, r.settled, r.fixed);
    report["peak_memory_mb"] = peakMemoryMb();
    report["seconds_total"] =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    io::writeJson(a.out + "/report.json", report);
    if (!globalOptions().quiet)
        std::printf(
            "femo fat: %s, layer %.0f ml (abdomen median %.1f mm), %zu tetrahedra "
            "(min dihedral %.1f deg), %.1f s -> %s\n",
            strokes.name.c_str(), report["volumes_ml"]["layer"].get<double>(),
            report["thickness_mm"]["abdomen"].value("median", 0.0), r.tets.tets.size(),
            report["stuffing"]["min_dihedral_deg"].get<double>(),
            report["seconds_total"].get<double>(), a.out.c_str());
}

void setupFat(CLI::App& parent) {
    auto a = std::make_shared<FatArgs>();
    auto* cmd = parent.add_subcommand(
        "fat",
        "Sculpt the subcutaneous fat layer, let it settle under gravity and add the skin "
        "(sec. V.B)");
    cmd->add_option("model", a->model,
                    "A model.vdb with a body level set (femo insert's), or a femo insert or "
                    "femo body folder")
        ->required();
    cmd->add_option("--preset", a->preset,
                    "slim, average, obese, or an emphasis: abdomen, back, hips, thighs, arms, "
                    "chest");
    cmd->add_option("--strokes", a->strokes, "A stroke file (JSON; see docs/design.md)");
    cmd->add_option("--thickness", a->thickness,
                    "Base thickness of the layer, mm (default the preset's)")
        ->each([a](const std::string&) { a->thicknessSet = true; });
    auto& o = a->options;
    cmd->add_option("--skin", o.skinMm, "Skin thickness, mm (default 1.5)");
    cmd->add_option("--lattice", o.stuffing.latticeMm,
                    "Isosurface-stuffing lattice spacing, mm (default 6)");
    cmd->add_option("--posture", a->posture,
                    "supine (default) or standing: the direction of gravity");
    cmd->add_option("--young", o.fem.youngKPa, "Young's modulus of fat, kPa (default 3.25)");
    cmd->add_option("--poisson", o.fem.poisson, "Poisson ratio of fat (default 0.45)");
    cmd->add_option("--landmarks", a->landmarks,
                    "Maternal landmarks (default: those the model carries)");
    cmd->add_flag("--no-settle", a->noSettle, "Keep the sculpted layer (no gravity)");
    cmd->add_option("--out", a->out, "Output folder")->required();
    nameFlags(cmd, {{"baseThicknessMm", "--thickness"},
                    {"skinMm", "--skin"},
                    {"latticeMm", "--lattice"},
                    {"youngKPa", "--young"},
                    {"poisson", "--poisson"},
                    {"posture", "--posture"}});
    cmd->callback([a] { run(*a); });
}

CommandRegistrar reg("fat", 58, &setupFat);

}  // namespace
}  // namespace femo::tools
