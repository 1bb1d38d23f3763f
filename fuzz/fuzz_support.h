/// @file fuzz_support.h
/// @brief What every fuzz target shares: the input written to a scratch file with the reader's
/// extension (femo's readers take paths, and ITK dispatches on the name), the reader called, and
/// femo::Error accepted as the refusal of bad input. Anything else escaping (another exception,
/// a crash, a sanitizer report, an allocation over libFuzzer's limit) is a finding.
///
/// The same target compiles two ways: with libFuzzer (FEMO_BUILD_FUZZERS, clang) for fuzzing,
/// and with fuzz/replay_main.cpp into a plain program that runs it once per file, which CTest uses
/// to replay the seed corpus and every kept finding in the ordinary build.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/limits.h"

namespace femo::fuzz {

/// @brief The scratch file for one input: in $FEMO_FUZZ_DIR (default /dev/shm when present,
/// memory-backed and so fast), unique per process, ending in @a extension.
inline std::string scratchPath(const std::string& extension, const std::string& stem = "input") {
    static const std::string dir = [] {
        if (const char* d = std::getenv("FEMO_FUZZ_DIR")) return std::string(d);
        return std::string(access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp");
    }();
    return dir + "/femo-fuzz-" + std::to_string(getpid()) + "-" + stem + extension;
}

/// @brief Write @a size bytes of @a data to @a path (whole, binary).
inline void writeBytes(const std::string& path, const std::uint8_t* data, std::size_t size) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    if (!out) {
        std::fprintf(stderr, "fuzz: cannot write the scratch file %s\n", path.c_str());
        std::abort();
    }
}

/// @brief The fuzzing set-up: limits small enough that a reader which honours them never asks for
/// more than libFuzzer's default 2 GB malloc limit: an allocation over it means a reader trusted a
/// header.
inline void useFuzzLimits() {
    setenv("FEMO_THIRD_PARTY_STDERR", "1", 1);  // a crash report inside ITK stays visible
    ResourceLimits limits;
    limits.maxVoxels = std::uint64_t{1} << 26;        // 64 Mi voxels: 256 MB of int32 labels
    limits.maxMeshElements = std::uint64_t{1} << 22;  // 4 Mi vertices or faces
    setResourceLimits(limits);
}

/// @brief Write the input to a scratch file named with @a extension and call @a read on it.
/// femo::Error is the expected answer to bad input and is swallowed; anything else escapes.
template <typename Reader>
int readAsFile(const std::uint8_t* data, std::size_t size, const std::string& extension,
               Reader&& read) {
    static const bool initialised = (useFuzzLimits(), true);
    (void)initialised;
    const std::string path = scratchPath(extension);
    writeBytes(path, data, size);
    try {
        read(path);
    } catch (const femo::Error& e) {
        // A refusal: the command prints it as one line (FEMO_FUZZ_VERBOSE shows it, to check
        // that the seeds are read, not refused).
        static const bool verbose = std::getenv("FEMO_FUZZ_VERBOSE") != nullptr;
        if (verbose) std::fprintf(stderr, "refused: %s\n", e.what());
    }
    std::remove(path.c_str());
    return 0;
}

}  // namespace femo::fuzz
