#include "test_support.h"

#include <openvdb/openvdb.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <stdexcept>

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

Gabriel gabriel1996(const std::string& tissue, double frequencyHz) {
    struct Pole {
        double deltaEps, tauS, alpha;
    };
    struct Row {
        double epsInf;
        std::array<Pole, 4> poles;
        double sigmaIonic;
    };
    // Gabriel 1996 table 1 (tau1 ps, tau2 ns, tau3 us, tau4 ms).
    static const std::map<std::string, Row> rows{
        {"Muscle",
         {4.0,
          {{{50, 7.234e-12, 0.1},
            {7000, 353.678e-9, 0.1},
            {1.2e6, 318.310e-6, 0.1},
            {2.5e7, 2.274e-3, 0.0}}},
          0.2}},
        {"Fat (Not Infiltrated)",
         {2.5,
          {{{3, 7.958e-12, 0.2},
            {15, 15.915e-9, 0.1},
            {3.3e4, 159.155e-6, 0.05},
            {1e7, 7.958e-3, 0.01}}},
          0.01}},
        {"Brain (Grey Matter)",
         {4.0,
          {{{45, 7.958e-12, 0.1},
            {400, 15.915e-9, 0.15},
            {2e5, 106.103e-6, 0.22},
            {4.5e7, 5.305e-3, 0.0}}},
          0.02}},
        {"Cerebro Spinal Fluid",
         {4.0,
          {{{65, 7.958e-12, 0.1}, {40, 1.592e-9, 0.0}, {0, 159.155e-6, 0.0}, {0, 15.915e-3, 0.0}}},
          2.0}},
    };
    const auto r = rows.find(tissue);
    if (r == rows.end()) throw std::runtime_error("no Gabriel row typed in for " + tissue);
    constexpr double eps0 = 8.8541878128e-12;  // CODATA 2018
    const double w = 2.0 * std::numbers::pi * frequencyHz;
    const std::complex<double> jw(0.0, w);
    std::complex<double> eps = r->second.epsInf + r->second.sigmaIonic / (jw * eps0);
    for (const Pole& p : r->second.poles)
        eps += p.deltaEps / (1.0 + std::pow(jw * p.tauS, 1.0 - p.alpha));
    return {eps.real(), -eps.imag() * w * eps0};
}

double itisDensityKgM3(const std::string& tissue) {
    static const std::map<std::string, double> densities{{"Muscle", 1090.4},
                                                         {"Fat", 911.0},
                                                         {"Brain (Grey Matter)", 1044.5},
                                                         {"Cerebrospinal Fluid", 1007.0}};
    const auto d = densities.find(tissue);
    if (d == densities.end()) throw std::runtime_error("no IT'IS density typed in for " + tissue);
    return d->second;
}

}  // namespace femo::test
