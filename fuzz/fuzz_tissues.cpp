// Fuzz target: tissue tables (JSON, the --tissues file).
#include "fuzz/fuzz_support.h"
#include "libfemo/core/tissue.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return femo::fuzz::readAsFile(data, size, ".json",
                                  [](const std::string& p) { femo::TissueTable::load(p); });
}
