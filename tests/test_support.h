/// @file test_support.h
/// @brief Helpers shared by the tests: scratch folders, running the femo command, the shared
/// data folder.
#pragma once

#include <gtest/gtest.h>

#include <exception>
#include <string>

#include "libfemo/core/error.h"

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

/// @brief The InvalidInput @a f throws (its file() and reason() are what the tests check); a test
/// failure if it throws nothing or something else.
template <typename F>
InvalidInput invalidInput(F&& f) {
    try {
        f();
    } catch (const InvalidInput& e) {
        return e;
    } catch (const std::exception& e) {
        ADD_FAILURE() << "not an InvalidInput: " << e.what();
        return InvalidInput("", "");
    }
    ADD_FAILURE() << "nothing thrown";
    return InvalidInput("", "");
}

}  // namespace femo::test
