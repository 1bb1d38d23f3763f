// Fuzz target: NRRD label maps (attached raw or gzip data; .seg.nrrd when the header names
// segments) through femo's image loading.
#include <cstring>

#include "fuzz/fuzz_support.h"
#include "libfemo/io/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const bool seg = std::string(reinterpret_cast<const char*>(data), size).find("Segment0_") !=
                     std::string::npos;
    return femo::fuzz::readAsFile(data, size, seg ? ".seg.nrrd" : ".nrrd",
                                  [](const std::string& p) { femo::io::readLabelImage(p); });
}
