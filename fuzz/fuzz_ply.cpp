// Fuzz target: PLY meshes (ASCII and binary, either byte order).
#include "fuzz/fuzz_support.h"
#include "libfemo/io/mesh_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return femo::fuzz::readAsFile(data, size, ".ply",
                                  [](const std::string& p) { femo::io::readMesh(p); });
}
