// Fuzz target: landmark files: femo JSON (.json) and 3D Slicer markups (.mrk.json when the input
// names markups).
#include "fuzz/fuzz_support.h"
#include "libfemo/io/landmarks.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const bool slicer =
        std::string(reinterpret_cast<const char*>(data), size).find("markups") != std::string::npos;
    return femo::fuzz::readAsFile(data, size, slicer ? ".mrk.json" : ".json",
                                  [](const std::string& p) { femo::io::readLandmarks(p); });
}
