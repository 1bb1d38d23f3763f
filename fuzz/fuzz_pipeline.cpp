// Fuzz target: pipeline files (femo run).
#include "fuzz/fuzz_support.h"
#include "libfemo/pipeline/pipeline.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return femo::fuzz::readAsFile(data, size, ".json",
                                  [](const std::string& p) { femo::pipeline::readPipeline(p); });
}
