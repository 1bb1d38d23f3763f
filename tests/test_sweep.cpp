// femo sweep: specs expanded (products, zips, ranges, folder names) and their shared steps
// found by their content keys; bad specs refused in one line with nothing written; the
// Snakefile run by Snakemake on this machine (each shared step computed once, a rerun that runs
// nothing, a changed spec that runs only its new model, summary.csv and summary.html); and a
// one-node Slurm cluster (tests/slurm_cluster.sh: munge, MariaDB + slurmdbd, slurmctld,
// slurmd) running the same sweep through profiles/slurm: sacct lists the jobs, the outputs are
// the local run's bytes, and after one job is cancelled mid-run a rerun runs only that model.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>

#include "libfemo/core/error.h"
#include "libfemo/io/json_io.h"
#include "libfemo/pipeline/sweep.h"
#include "test_support.h"

namespace fs = std::filesystem;
using femo::test::runFemo;
using femo::test::ScratchDir;
using nlohmann::json;
namespace pl = femo::pipeline;

namespace {

/// A coarse whole-body pipeline (as test_pipeline.cpp's): 24 WG phantom, a 4 mm body, 2 mm
/// surfaces, a 20 mm lattice, a 4 mm label map.
json coarseBase() {
    return {{"femo_pipeline", 1},
            {"name", "coarse"},
            {"inputs", {{"phantom", {{"ga", 24}, {"seed", 3}}}}},
            {"body", {{"voxel", 4.0}}},
            {"steps",
             {{{"step", "mesh"}, {"labels", "10-28"}, {"voxel", 2.0}},
              {{"step", "insert"}, {"cell", 20.0}},
              {{"step", "rasterize"}, {"voxel", 4.0}}}}};
}

void writeSweepText(const std::string& path, const std::string& text) {
    std::ofstream(path) << text;
}

std::string sweepSlurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

/// Run @a cmd with /bin/sh, stdout and stderr into @a log; the exit status.
int sweepShell(const std::string& cmd, const std::string& log) {
    const std::string full = "(" + cmd + ") >" + log + " 2>&1";
    const int raw = std::system(full.c_str());
    return WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
}

/// Why the sweep tests that run Snakemake cannot run here, or empty.
std::string snakemakeMissing() {
    if (std::system("command -v snakemake >/dev/null 2>&1") != 0)
        return "snakemake is not installed (apt-get install snakemake)";
    if (std::system("/usr/bin/python3 -c 'import matplotlib' >/dev/null 2>&1") != 0)
        return "/usr/bin/python3 lacks matplotlib (apt-get install python3-matplotlib)";
    return {};
}

/// The steps the femo runs of a sweep ran (their log lines "N steps (k run, ..."), and the
/// entries of its store.
std::pair<int, int> stepsRunAndStored(const std::string& dir) {
    int ran = 0, stored = 0;
    const std::regex line("femo run: .*, [0-9]+ steps \\(([0-9]+) run, ");
    for (const auto& e : fs::recursive_directory_iterator(dir + "/logs")) {
        if (!e.is_regular_file() || e.path().extension() != ".log") continue;
        std::ifstream in(e.path());
        std::smatch m;
        for (std::string l; std::getline(in, l);)
            if (std::regex_search(l, m, line)) ran += std::stoi(m[1]);
    }
    for (const auto& e : fs::directory_iterator(dir + "/store"))
        if (e.path().filename().string()[0] != '.') ++stored;
    return {ran, stored};
}

/// A two-model sweep of the coarse pipeline (the insertion's margin): phantom, body and mesh
/// shared, each model's own insertion, rasterization and assembly.
std::string twoModelSpec(const std::string& dir, const std::string& margins) {
    writeSweepText(dir + "/base.json", coarseBase().dump(2));
    const std::string spec = dir + "/spec.json";
    writeSweepText(spec, R"({"femo_sweep": 1, "name": "two", "base": "base.json",
        "axes": [{"name": "margin", "key": "insert.margin", "values": )" +
                             margins + "}]}");
    return spec;
}

}  // namespace

TEST(SweepSpec, ExpandsProductsZipsAndRangesAndFindsTheSharedSteps) {
    ScratchDir dir("sweep_spec");
    const std::string spec = dir.file("spec.json");
    json s = {{"femo_sweep", 1},
              {"base", coarseBase()},
              {"axes",
               {{{"name", "ga"},
                 {"key", "phantom.ga"},
                 {"range", {{"from", 24}, {"to", 28}, {"step", 4}}}},
                {{"name", "margin"}, {"key", "insert.margin"}, {"values", {10, 12.5}}},
                {{"name", "voxel"},
                 {"key", "rasterize.voxel"},
                 {"range", {{"from", 4}, {"to", 5}, {"step", 0.5}}}},
                {{"name", "seed"}, {"key", "phantom.seed"}, {"values", {3, 4, 5}}}}},
              {"sweep", {"ga", "margin", {{"zip", {"voxel", "seed"}}}}}};
    writeSweepText(spec, s.dump());
    const pl::Sweep sw = pl::readSweep(spec, femo::TissueTable::builtin());
    ASSERT_EQ(sw.models.size(), 2u * 2u * 3u);
    // The first entry varies slowest; a zip walks its axes together; names from the values.
    EXPECT_EQ(sw.models[0].name, "ga-24_margin-10_voxel-4_seed-3");
    EXPECT_EQ(sw.models[1].name, "ga-24_margin-10_voxel-4.5_seed-4");
    EXPECT_EQ(sw.models[5].name, "ga-24_margin-12.5_voxel-5_seed-5");
    EXPECT_EQ(sw.models[11].name, "ga-28_margin-12.5_voxel-5_seed-5");
    EXPECT_EQ(sw.models[5].params["margin"], 12.5);
    EXPECT_EQ(sw.models[11].pipeline["inputs"]["phantom"]["ga"], 28);
    EXPECT_EQ(sw.models[11].pipeline["steps"][1]["margin"], 12.5);
    EXPECT_EQ(sw.models[1].pipeline["steps"][2]["voxel"], 4.5);
    EXPECT_EQ(sw.axes[2]["values"], json({4.0, 4.5, 5.0}));
    // Shared: the body by all 12 models; a phantom and its surfaces by the 2 models of a GA and
    // seed (the two margins). Nothing else: each model has its own insertion.
    std::map<std::string, std::vector<std::string>> groups;
    for (const auto& g : sw.groups) {
        std::vector<std::string> folders;
        for (std::size_t i : g.steps)
            folders.push_back(sw.models[g.representative].steps[i].folder);
        groups[g.name] = folders;
        EXPECT_GE(g.models.size(), 2u);
    }
    ASSERT_EQ(groups.size(), 1u + 2u * 3u);
    EXPECT_EQ(groups["all"], std::vector<std::string>({"02-body"}));
    EXPECT_EQ(groups["ga-28_voxel-4.5_seed-4"],
              std::vector<std::string>({"01-phantom", "03-mesh"}));
    for (const auto& m : sw.models) EXPECT_EQ(m.groups.size(), 2u) << m.name;
    // A model's keys are those femo run computes for its pipeline, wherever it runs.
    const pl::Pipeline p = pl::parsePipeline(sw.models[3].pipeline, dir.file("elsewhere/p.json"));
    const auto plan = pl::planPipeline(p, femo::TissueTable::builtin());
    ASSERT_EQ(plan.size(), sw.models[3].steps.size());
    for (std::size_t i = 0; i < plan.size(); ++i) EXPECT_EQ(plan[i].key, sw.models[3].steps[i].key);
    // The resources: memory with a margin over the estimate, at least 5 minutes.
    for (const auto& g : sw.groups) {
        EXPECT_GT(double(g.resources.memMb), g.resources.estimateMb);
        EXPECT_GE(g.resources.runtimeMin, 5);
    }
}

TEST(SweepCli, BadSpecsFailInOneLineAndWriteNothing) {
    ScratchDir dir("sweep_bad");
    writeSweepText(dir.file("base.json"), coarseBase().dump(2));
    const std::string spec = dir.file("spec.json"), out = dir.file("out");
    auto fails = [&](const std::string& axes, const std::string& reason,
                     const std::string& extra = "") {
        writeSweepText(spec,
                       R"({"femo_sweep": 1, "base": "base.json", "axes": )" + axes + extra + "}");
        const auto r = runFemo("sweep " + spec + " --out " + out);
        EXPECT_EQ(r.status, 1) << axes;
        EXPECT_THAT(r.err, ::testing::StartsWith("femo: error: " + spec + ": " + reason)) << axes;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        EXPECT_FALSE(fs::exists(out)) << axes;
    };
    // An unknown axis, an unknown step or key.
    fails(R"([{"name": "ga", "key": "phantom.ga", "values": [24]}])",
          "sweep[0]: unknown axis 'gaa' (axes: ga)", R"(, "sweep": ["gaa"])");
    fails(R"([{"name": "m", "key": "insert.marign", "values": [10]}])",
          "axes[0] (m): key 'insert.marign': the insert step has no key 'marign' (keys: body, ");
    fails(R"([{"name": "p", "key": "pose.preset", "values": ["breech"]}])",
          "axes[0] (p): key 'pose.preset': the base pipeline has no pose step (steps: phantom, "
          "body, mesh, insert, rasterize)");
    fails(R"([{"name": "m", "key": "insert.margin", "values": [10], "colour": 1}])",
          "axes[0] (m): unknown key 'colour'");
    fails(R"([{"name": "ga", "key": "phantom.ga", "values": [24]}])",
          "set: key 'fat.preset': the base pipeline has no fat step",
          R"(, "set": {"fat.preset": "slim"})");
    // An empty product: no values, an empty range.
    fails(R"([{"name": "ga", "key": "phantom.ga", "values": []}])",
          "axes[0] (ga): no values: the product is empty");
    fails(R"([{"name": "ga", "key": "phantom.ga", "range": {"from": 30, "to": 24}}])",
          "axes[0] (ga): no values: the product is empty");
    // Clashing output names; zipped axes of different lengths.
    fails(R"([{"name": "ga", "key": "phantom.ga", "values": [30, 30.0]}])",
          "models 1 and 2 ({\"ga\":30.0}) would both be written to models/ga-30");
    fails(R"([{"name": "p", "key": "phantom.presentation", "values": ["a b", "a-b"]}])",
          "models 1 and 2");
    fails(R"([{"name": "ga", "key": "phantom.ga", "values": [24, 28]},
              {"name": "seed", "key": "phantom.seed", "values": [1]}])",
          "sweep[0]: zip: ga has 2 values, seed 1", R"(, "sweep": [{"zip": ["ga", "seed"]}])");
    // A value the step refuses, named with its model (the pipeline's own message).
    fails(R"([{"name": "ga", "key": "phantom.ga", "values": ["thirty"]}])",
          "model ga-thirty: " + dir.file("base.json") +
              ": inputs.phantom: ga: expected a number, got string \"thirty\"");
}

TEST(SweepRun, SnakemakeComputesEachSharedStepOnceAndRerunsOnlyWhatChanged) {
    const std::string missing = snakemakeMissing();
    if (!missing.empty()) GTEST_SKIP() << missing;
    ScratchDir dir("sweep_local");
    const std::string spec = twoModelSpec(dir.path(), "[10, 12]");
    const std::string out = dir.file("sweep");
    auto r = runFemo("sweep " + spec + " --out " + out);
    ASSERT_EQ(r.status, 0) << r.err;
    for (const char* f : {"Snakefile", "sweep.json", "summary.py", "models/margin-10/pipeline.json",
                          "models/margin-12/pipeline.json", "shared/all/pipeline.json"})
        EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
    const std::string snakemake =
        "timeout 600 snakemake --cores 2 -s " + out + "/Snakefile -d " + out;
    ASSERT_EQ(sweepShell(snakemake, dir.file("first.log")), 0) << sweepSlurp(dir.file("first.log"));
    // Each step computed once: the steps the runs ran are the store's entries (phantom, body,
    // mesh shared; two insertions, two rasterizations).
    const auto [ran, stored] = stepsRunAndStored(out);
    EXPECT_EQ(ran, 7);
    EXPECT_EQ(stored, 7);
    // The summary: a row per model with its parameters and measures, and the figures.
    const std::string csv = sweepSlurp(out + "/summary.csv");
    EXPECT_THAT(csv, ::testing::StartsWith("model,margin,ga_weeks,skin_to_fetus_mm,"));
    EXPECT_THAT(csv, ::testing::HasSubstr("\nmargin-10,10,24"));
    EXPECT_THAT(csv, ::testing::HasSubstr("\nmargin-12,12,24"));
    EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 3);
    const std::string html = sweepSlurp(out + "/summary.html");
    EXPECT_GE(std::count(html.begin(), html.end(), '\n'), 10);
    EXPECT_NE(html.find("data:image/png;base64,"), std::string::npos);
    EXPECT_EQ(html.find("<script"), std::string::npos);
    const json report = femo::io::readJson(out + "/models/margin-12/report.json");
    EXPECT_GT(report["least_wall_margin_mm"].get<double>(), 11.0);

    // Nothing changed: nothing runs.
    const auto reportTime = fs::last_write_time(out + "/models/margin-10/report.json");
    ASSERT_EQ(sweepShell(snakemake, dir.file("second.log")), 0);
    EXPECT_THAT(sweepSlurp(dir.file("second.log")), ::testing::HasSubstr("Nothing to be done"));
    // femo sweep again with the same spec writes nothing.
    r = runFemo("sweep " + spec + " --out " + out);
    ASSERT_EQ(r.status, 0) << r.err;
    ASSERT_EQ(sweepShell(snakemake, dir.file("third.log")), 0);
    EXPECT_THAT(sweepSlurp(dir.file("third.log")), ::testing::HasSubstr("Nothing to be done"));

    // A changed spec: only the new model runs (its insertion and rasterization), the shared
    // steps and the other model are left as they are.
    twoModelSpec(dir.path(), "[10, 14]");
    r = runFemo("sweep " + spec + " --out " + out);
    ASSERT_EQ(r.status, 0) << r.err;
    ASSERT_EQ(sweepShell(snakemake, dir.file("fourth.log")), 0)
        << sweepSlurp(dir.file("fourth.log"));
    const std::string fourth = sweepSlurp(dir.file("fourth.log"));
    EXPECT_THAT(fourth, ::testing::HasSubstr("rule model_margin_14:"));
    EXPECT_THAT(fourth, ::testing::Not(::testing::HasSubstr("rule model_margin_10:")));
    EXPECT_THAT(fourth, ::testing::Not(::testing::HasSubstr("rule shared_all:")));
    EXPECT_EQ(fs::last_write_time(out + "/models/margin-10/report.json"), reportTime);
    const json m14 = femo::io::readJson(out + "/models/margin-14/report.json");
    int run14 = 0;
    for (const auto& st : m14["steps"]) run14 += st["cached"].get<bool>() ? 0 : 1;
    EXPECT_EQ(run14, 2);  // insert, rasterize
    EXPECT_THAT(sweepSlurp(out + "/summary.csv"), ::testing::HasSubstr("\nmargin-14,14,24"));
}

namespace {

/// A one-node Slurm cluster in a scratch folder (tests/slurm_cluster.sh), stopped on
/// destruction.
class SlurmCluster {
  public:
    SlurmCluster(const std::string& dir, int port) : dir_(dir) {
        const std::string script = std::string(FEMO_SOURCE_DIR) + "/tests/slurm_cluster.sh";
        const int status =
            sweepShell("timeout 180 " + script + " start " + dir + " " + std::to_string(port),
                       dir + ".start.log");
        const std::string log = sweepSlurp(dir + ".start.log");
        started_ = status == 0;
        accounting_ = log.find("# accounting: slurmdbd") != std::string::npos;
        why_ = log;
        if (started_) setenv("SLURM_CONF", (dir + "/slurm.conf").c_str(), 1);
    }
    ~SlurmCluster() {
        const std::string script = std::string(FEMO_SOURCE_DIR) + "/tests/slurm_cluster.sh";
        sweepShell("timeout 60 " + script + " stop " + dir_, dir_ + ".stop.log");
        unsetenv("SLURM_CONF");
    }
    bool started() const { return started_; }
    bool accounting() const { return accounting_; }
    const std::string& why() const { return why_; }

  private:
    std::string dir_, why_;
    bool started_ = false, accounting_ = false;
};

/// Every file of the models' folders but the reports and step records (times) and the
/// rasterization's sidecar (it names its input by its absolute path), by path relative to
/// @a root.
std::set<std::string> modelFiles(const std::string& root) {
    std::set<std::string> files;
    for (const auto& e : fs::recursive_directory_iterator(root + "/models")) {
        const std::string name = e.path().filename().string();
        if (!e.is_regular_file() || name == "report.json" || name == "report.html" ||
            name == "step.json" || name == "labels.json")
            continue;
        files.insert(fs::relative(e.path(), root).string());
    }
    return files;
}

}  // namespace

TEST(SweepSlurm, JobsRunThroughSlurmWithTheLocalBytesAndResumeAfterACancel) {
    std::string missing = snakemakeMissing();
    if (missing.empty() &&
        std::system("command -v sbatch slurmctld slurmd munged >/dev/null 2>&1") != 0)
        missing = "Slurm or munge is not installed (apt-get install slurm-wlm munge)";
    if (missing.empty() && geteuid() != 0) missing = "the daemons need root";
    if (!missing.empty()) GTEST_SKIP() << missing;
    ScratchDir dir("sweep_slurm");
    SlurmCluster cluster(dir.file("cluster"), 17400 + int(getpid() % 400) * 4);
    if (!cluster.started()) GTEST_SKIP() << "the Slurm daemons did not start: " << cluster.why();

    const std::string spec = twoModelSpec(dir.path(), "[10, 12]");
    const std::string local = dir.file("local"), slurm = dir.file("slurm");
    ASSERT_EQ(runFemo("sweep " + spec + " --out " + local).status, 0);
    ASSERT_EQ(runFemo("sweep " + spec + " --out " + slurm).status, 0);
    ASSERT_EQ(sweepShell("timeout 600 snakemake --cores 2 -s " + local + "/Snakefile -d " + local,
                         dir.file("local.log")),
              0)
        << sweepSlurp(dir.file("local.log"));

    // Through the profile, no retries (the cancel must stand); Snakemake checks its jobs every
    // second with CI=true. The first model job to run is cancelled while femo inserts its UFU.
    const std::string profile = std::string(FEMO_SOURCE_DIR) + "/profiles/slurm";
    const std::string snakemake = "CI=true timeout 600 snakemake --profile " + profile + " -s " +
                                  slurm + "/Snakefile -d " + slurm;
    const std::string script = dir.file("cancel.sh");
    writeSweepText(script, snakemake + " --restart-times 0 > " + dir.file("slurm1.log") +
                               " 2>&1 &\nsm=$!\nvictim=\nfor i in $(seq 3000); do\n"
                               "  for m in margin-10 margin-12; do\n"
                               "    if [ -d " +
                               slurm + "/models/$m/steps/04-insert ] && [ ! -f " + slurm +
                               "/models/$m/steps/04-insert/step.json ]; then\n"
                               "      victim=$m; break 2; fi\n  done\n"
                               "  kill -0 $sm 2>/dev/null || break\n  sleep 0.1\ndone\n"
                               "[ -n \"$victim\" ] || { wait $sm; echo none; exit 3; }\n"
                               "job=$(squeue -h -t RUNNING -n femo-model_$(echo $victim | tr - _) "
                               "-o %i)\necho $victim $job\nscancel $job\nwait $sm\n"
                               "echo status $?\n");
    ASSERT_EQ(sweepShell("timeout 700 sh " + script, dir.file("cancel.log")), 0);
    const std::string cancel = sweepSlurp(dir.file("cancel.log"));
    std::smatch m;
    ASSERT_TRUE(
        std::regex_search(cancel, m, std::regex("(margin-1[02]) ([0-9]+)\nstatus ([0-9]+)")))
        << cancel << sweepSlurp(dir.file("slurm1.log"));
    const std::string victim = m[1], victimJob = m[2];
    const std::string other = victim == "margin-10" ? "margin-12" : "margin-10";
    EXPECT_NE(m[3], "0") << "Snakemake saw the cancelled job fail";
    EXPECT_FALSE(fs::exists(slurm + "/models/" + victim + "/report.json"));
    EXPECT_TRUE(fs::exists(slurm + "/models/" + other + "/report.json"))
        << sweepSlurp(dir.file("slurm1.log"));

    // The jobs ran through Slurm: sacct (slurmdbd) lists them, the cancelled one as such. Without
    // accounting, the jobcomp file of slurmctld does.
    std::string jobs;
    if (cluster.accounting()) {
        ASSERT_EQ(
            sweepShell("timeout 30 sacct -X -n -P -o JobID,JobName,State", dir.file("sacct.txt")),
            0);
        jobs = sweepSlurp(dir.file("sacct.txt"));
    } else {
        jobs = sweepSlurp(dir.file("cluster/jobcomp.txt"));
        std::printf("note: no slurmdbd here: the jobs are checked in slurmctld's jobcomp file\n");
    }
    const std::string victimRule = "femo-model_" + std::regex_replace(victim, std::regex("-"), "_");
    const std::string otherRule = "femo-model_" + std::regex_replace(other, std::regex("-"), "_");
    EXPECT_THAT(jobs, ::testing::HasSubstr("femo-shared_all"));
    EXPECT_THAT(jobs, ::testing::ContainsRegex(otherRule + "[| ][^\n]*COMPLETED")) << jobs;
    EXPECT_THAT(jobs,
                ::testing::ContainsRegex(victimJob + "[^\n]*" + victimRule + "[| ][^\n]*CANCELLED"))
        << jobs;
    const auto countJobs = [&](const std::string& text) {
        return std::count(text.begin(), text.end(), '\n');
    };
    const auto before = countJobs(jobs);

    // The rerun runs only the missing model: one more job, the cancelled model's.
    ASSERT_EQ(sweepShell(snakemake, dir.file("slurm2.log")), 0)
        << sweepSlurp(dir.file("slurm2.log"));
    const std::string rerun = sweepSlurp(dir.file("slurm2.log"));
    EXPECT_THAT(rerun, ::testing::HasSubstr(
                           "rule model_" + std::regex_replace(victim, std::regex("-"), "_") + ":"));
    EXPECT_THAT(rerun, ::testing::Not(::testing::HasSubstr("rule shared_all:")));
    EXPECT_THAT(rerun, ::testing::Not(::testing::HasSubstr(
                           "rule model_" + std::regex_replace(other, std::regex("-"), "_") + ":")));
    if (cluster.accounting()) {
        sweepShell("timeout 30 sacct -X -n -P -o JobID,JobName,State", dir.file("sacct2.txt"));
        const std::string after = sweepSlurp(dir.file("sacct2.txt"));
        EXPECT_EQ(countJobs(after), before + 1) << after;
        EXPECT_THAT(after, ::testing::ContainsRegex(victimRule + "[| ][^\n]*COMPLETED"));
    }
    // Each job's Slurm log is there.
    int slurmLogs = 0;
    for (const auto& e : fs::directory_iterator(slurm + "/logs/slurm"))
        slurmLogs += e.is_regular_file();
    EXPECT_EQ(slurmLogs, int(before) + 1);

    // The same bytes as the local run.
    const auto files = modelFiles(local);
    EXPECT_EQ(modelFiles(slurm), files);
    EXPECT_GT(files.size(), 20u);
    for (const auto& f : files)
        EXPECT_TRUE(sweepSlurp(local + "/" + f) == sweepSlurp(slurm + "/" + f)) << f;
}
