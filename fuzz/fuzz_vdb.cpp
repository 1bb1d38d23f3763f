// Fuzz target: .vdb files: every grid, the file metadata and what femo inspect reports of them.
#include "fuzz/fuzz_support.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/inspect.h"
#include "libfemo/io/vdb_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    return femo::fuzz::readAsFile(data, size, ".vdb", [](const std::string& p) {
        openvdb::MetaMap meta;
        femo::io::readVdb(p, &meta);
        femo::io::inspectFile(p, femo::TissueTable::builtin());
    });
}
