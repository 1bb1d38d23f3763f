// Fuzz target: fat-layer stroke files (femo fat --strokes).
#include "fuzz/fuzz_support.h"
#include "libfemo/fat/strokes.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return femo::fuzz::readAsFile(data, size, ".json",
                                  [](const std::string& p) { femo::fat::readStrokes(p); });
}
