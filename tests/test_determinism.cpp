// Determinism: the same inputs and options give the same bytes with one worker thread
// and with two (`femo --threads`), for every step of the method: phantom, mesh, rasterize and
// export as commands, and body, pose, insert, fat, posture and the assembled model through one
// pipeline. Reports are compared without their timings and memory figures, everything else
// byte for byte.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "libfemo/io/atomic_file.h"
#include "test_support.h"

namespace femo {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

/// @a value without the members that measure the run rather than the result: timings and
/// memory, at any depth.
json withoutMeasurements(const json& value) {
    if (value.is_array()) {
        json out = json::array();
        for (const auto& v : value) out.push_back(withoutMeasurements(v));
        return out;
    }
    if (!value.is_object()) return value;
    json out = json::object();
    for (const auto& [key, v] : value.items()) {
        // "bytes": a step record's file sizes; the files themselves are compared.
        if (key.find("seconds") != std::string::npos || key.find("memory") != std::string::npos ||
            key == "timing" || key == "threads" || key == "bytes")
            continue;
        out[key] = withoutMeasurements(v);
    }
    return out;
}

/// @a a and @a b equal; the first difference's path, or "".
std::string firstDifference(const json& a, const json& b, const std::string& at = "") {
    if (a.type() != b.type() || a.size() != b.size()) return at + ": " + a.dump(-1).substr(0, 80);
    if (a.is_object()) {
        for (const auto& [k, v] : a.items()) {
            if (!b.contains(k)) return at + "/" + k + ": missing";
            const std::string d = firstDifference(v, b[k], at + "/" + k);
            if (!d.empty()) return d;
        }
        return "";
    }
    if (a.is_array()) {
        for (std::size_t i = 0; i < a.size(); ++i) {
            const std::string d = firstDifference(a[i], b[i], at + "[" + std::to_string(i) + "]");
            if (!d.empty()) return d;
        }
        return "";
    }
    return a == b ? "" : at + ": " + a.dump() + " vs " + b.dump();
}

/// Every regular file under @a root, by its path relative to @a root.
std::map<std::string, fs::path> filesUnder(const fs::path& root) {
    std::map<std::string, fs::path> files;
    for (const auto& e : fs::recursive_directory_iterator(root))
        if (e.is_regular_file()) files[fs::relative(e.path(), root).string()] = e.path();
    return files;
}

/// Expect the trees @a a and @a b to hold the same files with the same bytes (JSON: the same
/// values apart from measurements; @a skip: files compared by presence only).
void expectSameTrees(const fs::path& a, const fs::path& b, const std::vector<std::string>& skip) {
    const auto fa = filesUnder(a), fb = filesUnder(b);
    ASSERT_FALSE(fa.empty());
    std::vector<std::string> na, nb;
    for (const auto& [n, p] : fa) na.push_back(n);
    for (const auto& [n, p] : fb) nb.push_back(n);
    ASSERT_EQ(na, nb);
    int compared = 0;
    for (const auto& [name, pa] : fa) {
        if (std::find(skip.begin(), skip.end(), fs::path(name).filename().string()) != skip.end())
            continue;
        const std::string ba = io::readFile(pa.string()), bb = io::readFile(fb.at(name).string());
        if (pa.extension() == ".json") {
            EXPECT_EQ(firstDifference(withoutMeasurements(json::parse(ba)),
                                      withoutMeasurements(json::parse(bb))),
                      "")
                << name;
        } else {
            EXPECT_TRUE(ba == bb) << name << " differs between one and two threads";
        }
        ++compared;
    }
    EXPECT_GT(compared, 0);
}

/// Runs in @a dir for its lifetime (relative paths, so reports that name their inputs name the
/// same ones in both runs); CTest runs each test in a process of its own.
class InFolder {
  public:
    explicit InFolder(const fs::path& dir) : saved_(fs::current_path()) {
        fs::create_directories(dir);
        fs::current_path(dir);
    }
    ~InFolder() { fs::current_path(saved_); }

  private:
    fs::path saved_;
};

test::RunResult femoWith(int threads, const std::string& args) {
    return test::runFemo("--threads " + std::to_string(threads) + " " + args);
}

}  // namespace

TEST(Determinism, PhantomMeshRasterizeAndExportGiveTheSameBytesWithOneAndTwoThreads) {
    test::ScratchDir dir("determinism_commands");
    for (const int threads : {1, 2}) {
        // The same folder for both runs (the openEMS XML names its HDF5 file by absolute path).
        {
            const InFolder here(dir.file("work"));
            auto r = femoWith(threads,
                              "phantom --ga 9 --modality us --seed 4 --truth-voxel 1 "
                              "--truth-max-voxel 1 --out phantom");
            ASSERT_EQ(r.status, 0) << r.err;
            r = femoWith(threads, "mesh phantom/labels.nii.gz --voxel 1 --out mesh");
            ASSERT_EQ(r.status, 0) << r.err;
            fs::create_directories("raster");
            fs::create_directories("export");
            r = femoWith(threads, "rasterize mesh/surfaces.vdb --voxel 1 --out raster/labels.vdb");
            ASSERT_EQ(r.status, 0) << r.err;
            r = femoWith(threads,
                         "export raster/labels.vdb --format openems --frequency 9e8 --report "
                         "export/report.json --out export/model.h5");
            ASSERT_EQ(r.status, 0) << r.err;
        }
        fs::rename(dir.file("work"), dir.file("t" + std::to_string(threads)));
    }
    for (const char* step : {"phantom", "mesh", "raster", "export"})
        expectSameTrees(dir.file("t1/") + step, dir.file("t2/") + step, {});
}

TEST(Determinism, EveryPipelineStepGivesTheSameBytesWithOneAndTwoThreads) {
    // A coarse model through every step after the phantom: body, mesh, pose, insert, fat,
    // posture, rasterize, export, and the assembled model with its pictures.
    test::ScratchDir dir("determinism_pipeline");
    const std::string pipeline = dir.file("coarse.json");
    std::ofstream(pipeline) << json{
        {"femo_pipeline", 1},
        {"name", "determinism"},
        // The youngest MRI phantom: every step runs, on the least data.
        {"inputs", {{"phantom", {{"ga", 24}, {"seed", 3}}}}},
        {"body", {{"voxel", 4.0}}},
        {"steps",
         {{{"step", "mesh"}, {"labels", "10-28"}, {"voxel", 2.0}},
          {{"step", "pose"}, {"preset", "flexed"}, {"allow-outside", true}},
          {{"step", "insert"}, {"cell", 20.0}},
          {{"step", "fat"}, {"preset", "average"}, {"lattice", 10.0}},
          {{"step", "posture"}, {"angle", 10.0}, {"cell", 20.0}},
          {{"step", "rasterize"}, {"voxel", 4.0}},
          {{"step", "export"},
           {"format", "openems"},
           {"frequency", 9e8}}}}}.dump(2);
    // The same output folder for both runs (the runner resolves paths to absolute ones).
    const std::string out = dir.file("model");
    for (const int threads : {2, 1}) {
        const auto r = femoWith(threads, "run " + pipeline + " --out " + out);
        ASSERT_EQ(r.status, 0) << threads << " threads: " << r.err;
        if (threads == 2) fs::rename(out, dir.file("model-2-threads"));
    }
    // report.html prints the timings: its pictures are compared as PNG files.
    expectSameTrees(dir.file("model-2-threads"), out, {"report.html"});
}

}  // namespace femo
