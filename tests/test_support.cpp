#include "test_support.h"

#include <openvdb/openvdb.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace femo::test {
namespace fs = std::filesystem;

namespace {
// OpenVDB's grid types registered before any test runs (every test program links this file).
[[maybe_unused]] const bool kOpenVdbInitialized = [] {
    openvdb::initialize();
    return true;
}();
}  // namespace

ScratchDir::ScratchDir(const std::string& tag) {
    static std::atomic<int> counter{0};
    path_ = (fs::temp_directory_path() / ("femo-test-" + tag + "-" + std::to_string(getpid()) +
                                          "-" + std::to_string(counter++)))
                .string();
    fs::remove_all(path_);
    fs::create_directories(path_);
}

ScratchDir::~ScratchDir() {
    if (!std::getenv("FEMO_KEEP_TEST_FILES")) {
        std::error_code ec;
        fs::remove_all(path_, ec);
    }
}

static std::string slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

RunResult runFemo(const std::string& args) {
    ScratchDir capture("run");
    const std::string out = capture.file("out"), err = capture.file("err");
    // Appended piece by piece: GCC 12's -Warray-bounds misreads the inlined copies of a chain of
    // operator+ on a literal (GCC bug 105651).
    std::string cmd = FEMO_EXE;
    for (const std::string& part :
         {std::string(" --quiet "), args, std::string(" >"), out, std::string(" 2>"), err})
        cmd.append(part);
    RunResult r;
    const int raw = std::system(cmd.c_str());
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
}

std::string sharedData(const std::string& rel) {
    const fs::path p = fs::path(FEMO_SHARED_DIR) / "data" / rel;
    return fs::exists(p) ? p.string() : std::string();
}

std::string systemPython() {
    static const std::string python = [] {
        const std::string candidate = "/usr/bin/python3";
        const std::string probe = candidate + " -c 'import nibabel, h5py, numpy' >/dev/null 2>&1";
        return std::system(probe.c_str()) == 0 ? candidate : std::string();
    }();
    return python;
}

}  // namespace femo::test
