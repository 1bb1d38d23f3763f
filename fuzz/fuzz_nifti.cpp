// Fuzz target: NIfTI-1 label maps (.nii, and .nii.gz when the input starts with gzip's magic)
// through femo's image loading.
#include "fuzz/fuzz_support.h"
#include "libfemo/io/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const bool gz = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
    return femo::fuzz::readAsFile(data, size, gz ? ".nii.gz" : ".nii",
                                  [](const std::string& p) { femo::io::readLabelImage(p); });
}
