// Fuzz target: fetal pose files and inverse-kinematics target files (femo pose).
#include "fuzz/fuzz_support.h"
#include "libfemo/fetus/pose.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return femo::fuzz::readAsFile(data, size, ".json", [](const std::string& p) {
        try {
            femo::fetus::readPoseFile(p);
        } catch (const femo::Error&) {
        }
        femo::fetus::readIkTargets(p);
    });
}
