// Fuzz target: STL meshes (ASCII and binary).
#include "fuzz/fuzz_support.h"
#include "libfemo/io/mesh_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return femo::fuzz::readAsFile(data, size, ".stl",
                                  [](const std::string& p) { femo::io::readMesh(p); });
}
