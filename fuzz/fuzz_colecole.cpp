// Fuzz target: Cole-Cole parameter tables (TSV, the dielectric data of the exports).
#include "fuzz/fuzz_support.h"
#include "libfemo/core/dielectric.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return femo::fuzz::readAsFile(data, size, ".tsv",
                                  [](const std::string& p) { femo::ColeColeTable::load(p); });
}
