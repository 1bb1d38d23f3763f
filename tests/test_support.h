/// @file test_support.h
/// @brief Helpers shared by the tests: scratch folders, running the femo command, the shared
/// data folder.
#pragma once

#include <gtest/gtest.h>

#include <exception>
#include <ostream>
#include <string>

#include "libfemo/core/error.h"

namespace femo {
/// GoogleTest's printer for a Subject: its kind and name, e.g. `parameter "gaWeeks"`.
inline void PrintTo(const Subject& subject, std::ostream* os) {
    static const char* const kinds[] = {"none", "file", "parameter", "object"};
    *os << kinds[static_cast<int>(subject.kind)] << " \"" << subject.name << '"';
}
}  // namespace femo

namespace femo::test {

/// A fresh, empty scratch folder under the build tree (removed on destruction).
class ScratchDir {
  public:
    explicit ScratchDir(const std::string& tag);
    ~ScratchDir();
    const std::string& path() const { return path_; }
    std::string file(const std::string& name) const { return path_ + "/" + name; }

  private:
    std::string path_;
};

/// Result of running the femo executable.
struct RunResult {
    int status = -1;  ///< exit status
    std::string out;  ///< stdout
    std::string err;  ///< stderr
};

/// @brief Run `femo <args>` (args are passed to /bin/sh, quote them yourself).
RunResult runFemo(const std::string& args);

/// @brief ../shared/data/<rel> if it exists, else empty (tests then GTEST_SKIP()).
std::string sharedData(const std::string& rel);

/// @brief Path to an independent Python 3 with nibabel/h5py (Debian's /usr/bin/python3), or
/// empty if it lacks them.
std::string systemPython();

/// @brief Relative permittivity and conductivity (S/m) of Gabriel's parametric model of
/// @a tissue at @a frequencyHz, computed here, independently of femo's dielectric code, from
/// the parameters typed into test_support.cpp (Gabriel, Lau & Gabriel, Phys. Med. Biol. 41,
/// 1996, 2271-2293, table 1, as IFAC-CNR tabulates them):
/// eps* = eps_inf + sum_n d_eps_n / (1 + (j w tau_n)^(1 - alpha_n)) + sigma_i / (j w eps_0).
/// Tissues: "Muscle", "Fat (Not Infiltrated)", "Brain (Grey Matter)", "Cerebro Spinal Fluid".
struct Gabriel {
    double epsR = 0.0, sigma = 0.0;
};
Gabriel gabriel1996(const std::string& tissue, double frequencyHz);

/// @brief The density of @a tissue, kg/m^3, typed in from the IT'IS tissue property database
/// v5.0 (Hasgall et al.): "Muscle" 1090.4, "Fat" 911, "Brain (Grey Matter)" 1044.5,
/// "Cerebrospinal Fluid" 1007.
double itisDensityKgM3(const std::string& tissue);

/// @brief The InvalidInput @a f throws (its subject() and reason() are what the tests check); a
/// test failure if it throws nothing or something else.
template <typename F>
InvalidInput invalidInput(F&& f) {
    try {
        f();
    } catch (const InvalidInput& e) {
        return e;
    } catch (const std::exception& e) {
        ADD_FAILURE() << "not an InvalidInput: " << e.what();
        return InvalidInput(Subject::none(), "");
    }
    ADD_FAILURE() << "nothing thrown";
    return InvalidInput(Subject::none(), "");
}

}  // namespace femo::test
