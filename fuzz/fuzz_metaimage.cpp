// Fuzz target: MetaImage label maps (.mha, raw or zlib-compressed data) through femo's image
// loading.
#include "fuzz/fuzz_support.h"
#include "libfemo/io/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return femo::fuzz::readAsFile(data, size, ".mha",
                                  [](const std::string& p) { femo::io::readLabelImage(p); });
}
