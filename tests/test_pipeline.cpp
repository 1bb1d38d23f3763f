// The pipeline stage: step parameters read from JSON, pipeline files checked, and `femo run`
// end to end on a coarse model (the label map against the report, the anatomy's nesting, a
// second run that re-runs nothing, a changed export that re-runs only the export, a killed run
// that resumes).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/json_io.h"
#include "libfemo/io/vdb_io.h"
#include "libfemo/pipeline/html_report.h"
#include "libfemo/pipeline/model_report.h"
#include "libfemo/pipeline/pipeline.h"
#include "libfemo/pipeline/step.h"
#include "test_support.h"

namespace fs = std::filesystem;
using femo::test::runFemo;
using femo::test::ScratchDir;
using nlohmann::json;
namespace pl = femo::pipeline;

namespace {

/// @brief The reason of the InvalidInput that @a f throws (fails the test if none).
template <typename F>
std::string invalidReason(F&& f) {
    try {
        f();
    } catch (const femo::InvalidInput& e) {
        return e.what();
    }
    ADD_FAILURE() << "no InvalidInput thrown";
    return {};
}

void writeText(const std::string& path, const std::string& text) {
    std::ofstream(path) << text;
}

}  // namespace

TEST(PipelineParams, JsonSetsTheStepsOwnParametersByTheirFlagNames) {
    auto step = pl::makeStep("insert");
    pl::applyJson(step->params(),
                  json{{"margin", 12.5}, {"max-steps", 7}, {"free-ufu", true}, {"solver", "cg"}},
                  "p.json");
    const json v = pl::valuesJson(step->params());
    EXPECT_DOUBLE_EQ(v["margin"].get<double>(), 12.5);
    EXPECT_EQ(v["max-steps"].get<int>(), 7);
    EXPECT_TRUE(v["free-ufu"].get<bool>());
    EXPECT_EQ(v["solver"], "cg");
    // A flag's spelling: dashes for options, one for a letter, none for a positional.
    auto mesh = pl::makeStep("mesh");
    EXPECT_EQ(pl::flagOf(*pl::findParam(mesh->params(), "neighbours")), "-k");
    EXPECT_EQ(pl::flagOf(*pl::findParam(mesh->params(), "voxelMm")), "--voxel");
    EXPECT_EQ(pl::flagOf(*pl::findParam(mesh->params(), "input")), "input");
    // A vector takes an array or one number; an optional takes null.
    auto phantom = pl::makeStep("phantom");
    pl::applyJson(phantom->params(), json{{"spacing", {1, 1, 2}}}, "p.json");
    EXPECT_EQ(pl::valuesJson(phantom->params())["spacing"], json({1.0, 1.0, 2.0}));
    auto fat = pl::makeStep("fat");
    EXPECT_TRUE(pl::valuesJson(fat->params())["thickness"].is_null());
    pl::applyJson(fat->params(), json{{"thickness", 9}}, "p.json");
    EXPECT_DOUBLE_EQ(pl::valuesJson(fat->params())["thickness"].get<double>(), 9.0);
    // The posture turns the UFU inside the trunk region femo insert used: the region's keys
    // exist on both steps with the same defaults (a widened region, as the twins', is given to
    // both).
    const json insertValues = pl::valuesJson(pl::makeStep("insert")->params());
    const json postureValues = pl::valuesJson(pl::makeStep("posture")->params());
    for (const char* key : {"trunk-below", "shoulder-fraction", "trunk-half-width", "margin"}) {
        ASSERT_TRUE(postureValues.contains(key)) << key;
        EXPECT_EQ(postureValues[key], insertValues[key]) << key;
    }
    // The lattice is the posture's own: 15 mm cells against the insertion's 10 (posture.h).
    EXPECT_DOUBLE_EQ(postureValues["cell"].get<double>(), 15.0);
    EXPECT_DOUBLE_EQ(insertValues["cell"].get<double>(), 10.0);
    // The region's bottom is lowered under the turned UFU by the posture only (posture.h).
    EXPECT_DOUBLE_EQ(postureValues["bottom-clearance"].get<double>(), 30.0);
    EXPECT_DOUBLE_EQ(insertValues["bottom-clearance"].get<double>(), 0.0);
}

TEST(PipelineParams, UnknownKeysAndWrongTypesNameTheKey) {
    auto step = pl::makeStep("insert");
    EXPECT_THAT(invalidReason([&] {
                    pl::applyJson(step->params(), json{{"marign", 1}}, "p.json");
                }),
                ::testing::StartsWith("p.json: unknown key 'marign' (keys: body, frame, "));
    EXPECT_EQ(invalidReason([&] {
                  pl::applyJson(step->params(), json{{"margin", "10"}}, "p.json");
              }),
              "p.json: margin: expected a number, got string \"10\"");
    EXPECT_EQ(invalidReason([&] {
                  pl::applyJson(step->params(), json{{"max-steps", 2.5}}, "p.json");
              }),
              "p.json: max-steps: expected an integer, got number 2.5");
    EXPECT_EQ(invalidReason([&] {
                  pl::applyJson(step->params(), json{{"free-ufu", 1}}, "p.json");
              }),
              "p.json: free-ufu: expected true or false, got number 1");
    EXPECT_EQ(invalidReason([&] {
                  pl::applyJson(step->params(), json{{"max-steps", 1e12}}, "p.json");
              }),
              "p.json: max-steps: 1000000000000.0 is out of range");
    EXPECT_EQ(invalidReason([] { pl::makeStep("instert"); }),
              "step: femo has no step 'instert' (steps: phantom, body, mesh, pose, insert, fat, "
              "posture, rasterize, export)");
}

TEST(PipelineReport, ChartPercentileOfTheNormalChart) {
    EXPECT_NEAR(pl::chartPercentile(50.0, 40.0, 50.0, 60.0), 50.0, 1e-9);
    EXPECT_NEAR(pl::chartPercentile(60.0, 40.0, 50.0, 60.0), 95.0, 1e-6);
    EXPECT_NEAR(pl::chartPercentile(40.0, 40.0, 50.0, 60.0), 5.0, 1e-6);
    EXPECT_NEAR(pl::chartPercentile(1000.0, 40.0, 50.0, 60.0), 99.9, 1e-12);  // clamped
}

TEST(PipelineReport, Base64IsRfc4648) {
    // RFC 4648, section 10.
    const std::pair<const char*, const char*> vectors[] = {{"", ""},
                                                           {"f", "Zg=="},
                                                           {"fo", "Zm8="},
                                                           {"foo", "Zm9v"},
                                                           {"foob", "Zm9vYg=="},
                                                           {"fooba", "Zm9vYmE="},
                                                           {"foobar", "Zm9vYmFy"}};
    for (const auto& [in, out] : vectors) EXPECT_EQ(pl::base64(in), out) << in;
    EXPECT_EQ(pl::base64(std::string("\xff\x00\x80", 3)), "/wCA");
}

TEST(PipelineFile, BadFilesFailWithTheKeyNamed) {
    ScratchDir dir("pipeline_bad");
    const std::string p = dir.file("p.json");
    auto fails = [&](const std::string& text, const std::string& reason) {
        writeText(p, text);
        EXPECT_EQ(invalidReason([&] { pl::readPipeline(p); }), p + ": " + reason) << text;
    };
    const std::string phantom = R"("inputs": {"phantom": {"ga": 30}})";
    fails(R"({"inputs": {"phantom": {"ga": 30}}, "steps": [], "colour": 1})",
          "unknown key 'colour' (keys: femo_pipeline, name, description, inputs, body, steps)");
    fails("{" + phantom + R"(, "steps": [{"step": "mesh", "voxl": 1}]})",
          "steps[0] (mesh): unknown key 'voxl' (keys: input, method, voxel, labels, k, support, "
          "hermite, no-outliers, no-smoothing, no-merge-faces, no-auto-poisson, no-clamp)");
    fails("{" + phantom + R"(, "steps": [{"step": "mesh", "voxel": "fine"}]})",
          "steps[0] (mesh): voxel: expected a number, got string \"fine\"");
    fails("{" + phantom + R"(, "steps": [{"step": "rasterize", "voxel": 2}]})",
          "steps[0] (rasterize): needs a mesh or insert step before it");
    fails(
        "{" + phantom + R"(, "steps": [{"step": "mesh"}, {"step": "export", "format": "nifti"}]})",
        "steps[1] (export): needs a rasterize step before it");
    fails("{" + phantom + R"(, "steps": [{"step": "mesh", "out": "x"}]})",
          "steps[0] (mesh): out: set by femo run (DIR/steps/NN-mesh)");
    fails("{" + phantom + R"(, "steps": [{"step": "smooth"}]})",
          "steps[0] (smooth): femo has no step 'smooth' (steps: phantom, body, mesh, pose, "
          "insert, fat, posture, rasterize, export)");
    fails(R"({"inputs": {"phantom": {"ga": "thirty"}}, "steps": []})",
          "inputs.phantom: ga: expected a number, got string \"thirty\"");
    fails(R"({"inputs": {"labels": "seg.nii.gz", "landmarks": "seg.json"}, "steps": []})",
          "inputs: labels: input file " + dir.file("seg.nii.gz") + " does not exist");
    fails("{" + phantom +
              R"(, "body": {"from": "missing.ply", "landmarks": "lm.json"}, "steps": []})",
          "body: from: input file " + dir.file("missing.ply") + " does not exist");
    fails(R"({"inputs": {}, "steps": []})",
          "inputs: give a phantom or a label map (labels), one of them");
    // The index is the file's: the implicit phantom and body steps do not shift it.
    fails("{" + phantom + R"(, "steps": [{"step": "mesh"}, {"step": "body"}]})",
          "steps[1]: body is given under body, not as a step");
    fails("{" + phantom + R"(, "steps": [{"step": "mesh"}, 3]})",
          "steps[1]: each step is an object with \"step\": NAME");
    // The command: one line, exit 1, nothing written.
    writeText(p, "{" + phantom + R"(, "steps": [{"step": "mesh", "voxl": 1}]})");
    const auto r = runFemo("run " + p + " --out " + dir.file("out"));
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.err, ::testing::StartsWith("femo: error: " + p +
                                             ": steps[0] (mesh): unknown key 'voxl'"));
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(dir.file("out")));
}

// A run whose first step fails leaves no output folder; one that existed before stays.
TEST(PipelineRun, AFailedFirstStepLeavesNothing) {
    ScratchDir dir("pipeline_first_fails");
    const std::string p = dir.file("p.json");
    writeText(p, R"({"inputs": {"phantom": {"ga": 50}}, "steps": []})");
    const std::string out = dir.file("new/out");
    auto r = runFemo("run " + p + " --out " + out);
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(r.err, "femo: error: " + p +
                         ": steps/01-phantom: ga: gestational age 50 weeks is outside the MRI "
                         "range 24-40 weeks\n");
    EXPECT_FALSE(fs::exists(dir.file("new"))) << "the run made new/ and must remove it";
    fs::create_directories(out);
    writeText(out + "/keep.txt", "mine");
    r = runFemo("run " + p + " --out " + out);
    EXPECT_EQ(r.status, 1);
    EXPECT_TRUE(fs::exists(out + "/keep.txt"));
    EXPECT_FALSE(fs::exists(out + "/steps"));
    fs::remove(out + "/keep.txt");
    r = runFemo("run " + p + " --out " + out);
    EXPECT_EQ(r.status, 1);
    EXPECT_TRUE(fs::is_directory(out)) << "an empty folder that was there before stays";
}

namespace {

/// A coarse whole-body pipeline: 30 WG phantom, a coarse body, 2 mm surfaces, a 20 mm lattice,
/// a 4 mm label map and a NIfTI export.
std::string coarsePipeline(double exportFrequency) {
    return json{{"femo_pipeline", 1},
                {"name", "coarse test model"},
                {"inputs", {{"phantom", {{"ga", 24}, {"seed", 3}}}}},
                {"body", {{"voxel", 4.0}}},
                {"steps",
                 {{{"step", "mesh"}, {"labels", "10-28"}, {"voxel", 2.0}},
                  {{"step", "insert"}, {"cell", 20.0}},
                  {{"step", "rasterize"}, {"voxel", 4.0}},
                  {{"step", "export"}, {"format", "openems"}, {"frequency", exportFrequency}}}}}
        .dump(2);
}

std::map<std::string, bool> cachedSteps(const json& report) {
    std::map<std::string, bool> c;
    for (const auto& s : report["steps"]) c[s["dir"].get<std::string>()] = s["cached"].get<bool>();
    return c;
}

}  // namespace

TEST(PipelineRun, CoarseModelEndToEndRerunAndResume) {
    ScratchDir dir("pipeline_run");
    const std::string p = dir.file("coarse.json"), out = dir.file("model");
    writeText(p, coarsePipeline(9e8));
    auto r = runFemo("-q run " + p + " --out " + out);
    ASSERT_EQ(r.status, 0) << r.err;
    const json report = femo::io::readJson(out + "/report.json");
    for (const char* f : {"model.vdb", "labels.nii.gz", "openems.h5", "report.json", "report.html",
                          "pictures/front.png", "pictures/left_cut.png", "pictures/coronal.png",
                          "pictures/sagittal.png"})
        EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
    // report.html stands alone: no scripts, nothing fetched, the pictures inlined.
    std::ifstream page(out + "/report.html");
    const std::string html((std::istreambuf_iterator<char>(page)),
                           std::istreambuf_iterator<char>());
    EXPECT_EQ(html.find("<script"), std::string::npos);
    EXPECT_EQ(html.find("http"), std::string::npos);
    EXPECT_NE(html.find("data:image/png;base64,"), std::string::npos);
    EXPECT_NE(html.find("fetal_brain"), std::string::npos);

    // The label map holds every tissue of the model, and only those.
    const auto labels = femo::io::readLabelImage(out + "/labels.nii.gz");
    const auto counts = femo::labelVoxelCounts(*labels);
    std::set<int> modelTissues, labelTissues;
    for (const auto& g : femo::io::readVdb(out + "/model.vdb"))
        if (g->getGridClass() == openvdb::GRID_LEVEL_SET) modelTissues.insert(femo::tissueIdOf(*g));
    for (const auto& [id, n] : counts)
        if (id != 0) labelTissues.insert(id);
    EXPECT_EQ(labelTissues, modelTissues);
    EXPECT_TRUE(modelTissues.count(1) && modelTissues.count(10) && modelTissues.count(20));

    // The anatomy nests: a fetal voxel touches only the UFU, a UFU voxel never the outside.
    openvdb::Int32Grid::ConstAccessor acc = labels->getConstAccessor();
    std::int64_t fetal = 0, fetalTouchingMother = 0, ufuTouchingOutside = 0;
    const openvdb::Coord faces[6] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},
                                     {0, -1, 0}, {0, 0, 1},  {0, 0, -1}};
    for (auto it = labels->cbeginValueOn(); it; ++it) {
        const int id = *it;
        if (id < 10) continue;
        for (const auto& d : faces) {
            const int n = acc.getValue(it.getCoord() + d);
            if (id >= 20 && n < 10) ++fetalTouchingMother;
            if (n == 0) ++ufuTouchingOutside;
        }
        if (id >= 20) ++fetal;
    }
    EXPECT_GT(fetal, 1000);
    EXPECT_EQ(fetalTouchingMother, 0);
    EXPECT_EQ(ufuTouchingOutside, 0);

    // The report's volumes are the label map's (within 1 %), and its measures are there.
    const double voxelMl = 4.0 * 4.0 * 4.0 * 1e-3;
    for (const auto& t : report["tissues"]) {
        const int id = t["id"].get<int>();
        ASSERT_TRUE(counts.count(id));
        EXPECT_NEAR(t["volume_ml"].get<double>(), counts.at(id) * voxelMl,
                    0.01 * counts.at(id) * voxelMl)
            << t["tissue"];
        EXPECT_GT(t["mass_g"].get<double>(), 0.0);
    }
    EXPECT_EQ(report["tissues"].size(), labelTissues.size());
    const double skinToFetus = report["skin_distance"]["fetal_body"]["mm"].get<double>();
    EXPECT_GT(skinToFetus, 10.0);  // the wall margin keeps the UFU 10 mm deep
    EXPECT_LT(skinToFetus, 120.0);
    EXPECT_GT(report["skin_distance"]["fetal_brain"]["mm"].get<double>(), skinToFetus - 1e-9);
    EXPECT_GT(report["least_wall_margin_mm"].get<double>(), 9.0);
    const double pc = report["biometry"]["fetus1"]["hc_mm"]["percentile"].get<double>();
    EXPECT_GT(pc, 0.0);
    EXPECT_LT(pc, 100.0);
    EXPECT_EQ(report["steps"].size(), 6u);
    for (const auto& [d, cached] : cachedSteps(report)) EXPECT_FALSE(cached) << d;

    // A second run re-runs nothing and leaves the model as it was (runFemo runs --quiet: the
    // "up to date" notes are not printed, the report says it).
    const auto modelTime = fs::last_write_time(out + "/model.vdb");
    r = runFemo("run " + p + " --out " + out);
    ASSERT_EQ(r.status, 0) << r.err;
    const json again = femo::io::readJson(out + "/report.json");
    for (const auto& [d, cached] : cachedSteps(again)) EXPECT_TRUE(cached) << d;
    EXPECT_EQ(fs::last_write_time(out + "/model.vdb"), modelTime);
    EXPECT_LT(again["seconds_this_run"].get<double>(), 2.0);

    // Another export frequency re-runs the export only.
    writeText(p, coarsePipeline(2.45e9));
    r = runFemo("-q run " + p + " --out " + out);
    ASSERT_EQ(r.status, 0) << r.err;
    const auto third = cachedSteps(femo::io::readJson(out + "/report.json"));
    for (const auto& [d, cached] : third) EXPECT_EQ(cached, d != "steps/06-export") << d;

    // A run killed during a step resumes from it: the steps done before it are not re-run.
    const std::string out2 = dir.file("killed");
    const std::string script = dir.file("kill.sh");
    writeText(script, "#!/bin/sh\n" + std::string(FEMO_EXE) + " -q run " + p + " --out " + out2 +
                          " & pid=$!\nwhile [ ! -f " + out2 +
                          "/steps/03-mesh/step.json ]; do sleep 0.1; done\nkill -9 $pid\nwait "
                          "$pid\nexit 0\n");
    ASSERT_EQ(std::system(("sh " + script).c_str()), 0);
    EXPECT_FALSE(fs::exists(out2 + "/report.json"));
    r = runFemo("run " + p + " --out " + out2);
    ASSERT_EQ(r.status, 0) << r.err;
    const auto resumed = cachedSteps(femo::io::readJson(out2 + "/report.json"));
    EXPECT_TRUE(resumed.at("steps/01-phantom"));
    EXPECT_TRUE(resumed.at("steps/02-body"));
    EXPECT_TRUE(resumed.at("steps/03-mesh"));
    EXPECT_FALSE(resumed.at("steps/05-rasterize"));
    // The same pipeline gives the same bytes, run whole or killed and resumed.
    auto bytes = [](const std::string& path) {
        std::ifstream in(path, std::ios::binary);
        return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    };
    for (const char* f : {"model.vdb", "labels.nii.gz", "openems.h5", "steps/04-insert/body.ply"})
        EXPECT_TRUE(bytes(out + "/" + f) == bytes(out2 + "/" + f)) << f;

    // --only re-runs one step, whose predecessors must be done.
    r = runFemo("-q run " + p + " --out " + out2 + " --only rasterize --force");
    ASSERT_EQ(r.status, 0) << r.err;
    r = runFemo("-q run " + p + " --out " + dir.file("fresh") + " --only rasterize");
    EXPECT_EQ(r.status, 1);
    EXPECT_THAT(r.err, ::testing::HasSubstr("steps/01-phantom is not done or is out of date"));
    EXPECT_FALSE(fs::exists(dir.file("fresh")));  // a refused run writes nothing
}
