#include "vdb_io.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <mutex>

#include "atomic_file.h"
#include "libfemo/core/error.h"
#include "libfemo/core/hash.h"
#include "libfemo/core/limits.h"
#include "libfemo/core/metadata.h"

namespace femo::io {

void initialize() {
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

namespace {

/// OpenVDB stamps a random UUID into every file header (bytes 21-56: after the 8-byte magic,
/// the file and library versions and the grid-offsets flag). femo replaces it with a UUID-shaped
/// 128-bit FNV-1a hash of the rest of the file, so the same grids give the same bytes (the
/// phantom's "same seed, same bytes") while different content still gets different ids.
void makeUuidDeterministic(const std::string& path, const std::string& target) {
    constexpr std::size_t kUuidOffset = 21, kUuidLength = 36;
    std::fstream file(path, std::ios::in | std::ios::out | std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
    if (bytes.size() < kUuidOffset + kUuidLength || bytes[kUuidOffset + 8] != '-') {
        throw IoError(target, "unexpected VDB header layout");
    }
    Fnv128 hash;
    hash.update(bytes.data(), kUuidOffset);
    hash.update(bytes.data() + kUuidOffset + kUuidLength, bytes.size() - kUuidOffset - kUuidLength);
    const std::uint64_t h[2] = {hash.high(), hash.low()};
    char uuid[kUuidLength + 1];
    std::snprintf(uuid, sizeof(uuid), "%08x-%04x-%04x-%04x-%012llx", unsigned(h[0] >> 32),
                  unsigned((h[0] >> 16) & 0xffff), unsigned(h[0] & 0xffff), unsigned(h[1] >> 48),
                  static_cast<unsigned long long>(h[1] & 0xffffffffffffull));
    file.clear();
    file.seekp(kUuidOffset);
    file.write(uuid, kUuidLength);
    if (!file) throw IoError(target, "cannot finish the VDB header");
}

}  // namespace

void writeVdb(const std::string& path, const openvdb::GridPtrVec& grids,
              const openvdb::MetaMap& fileMetadata) {
    initialize();
    if (grids.empty()) throw InvalidInput(path, "nothing to write: no grids");
    for (const auto& g : grids) {
        if (!g) throw InvalidInput(path, "null grid");
        if (!g->getMetadata<openvdb::StringMetadata>(meta::kUnits)) {
            g->insertMeta(meta::kUnits, openvdb::StringMetadata("mm"));
        }
        if (!g->getMetadata<openvdb::StringMetadata>(meta::kVersion)) {
            g->insertMeta(meta::kVersion, openvdb::StringMetadata(version()));
        }
    }
    AtomicFile file(path);
    try {
        openvdb::io::File out(file.path());
        openvdb::MetaMap meta = fileMetadata;
        meta.insertMeta("creator", openvdb::StringMetadata("femo " + version()));
        out.write(grids, meta);
        out.close();
    } catch (const openvdb::Exception& e) {
        throw IoError(path, std::string("cannot write VDB: ") + e.what());
    }
    makeUuidDeterministic(file.path(), path);
    file.commit();
}

namespace {
void requireVdbMagic(const std::string& path) {
    requireFile(path);
    {
        // OpenVDB files start with the magic number 0x56444220 ("VDB ").
        std::ifstream in(path, std::ios::binary);
        char magic[4] = {0, 0, 0, 0};
        in.read(magic, 4);
        if (!in || !(magic[0] == ' ' && magic[1] == 'B' && magic[2] == 'D' && magic[3] == 'V')) {
            throw IoError(path, "not a VDB file");
        }
    }
}
/// A grid whose voxels or bounds no later step could use: a transform without a finite,
/// positive voxel size, or active voxels spanning more than the voxel limit (the dense exports
/// allocate that box).
void requireSaneGrid(const std::string& path, const openvdb::GridBase& grid) {
    const openvdb::Vec3d size = grid.voxelSize();
    for (int a = 0; a < 3; ++a) {
        if (!std::isfinite(size[a]) || size[a] <= 0.0)
            throw IoError(path, "grid '" + grid.getName() + "' has no finite, positive voxel size");
    }
    const openvdb::CoordBBox box = grid.evalActiveVoxelBoundingBox();
    if (box.empty()) return;
    const auto span = [&](int a) { return std::int64_t(box.max()[a]) - box.min()[a] + 1; };
    checkVoxelCount(path, voxelProduct(span(0), span(1), span(2)),
                    "grid '" + grid.getName() + "' (its active bounding box)");
}
}  // namespace

openvdb::GridBase::Ptr readVdbGrid(const std::string& path, const std::string& name) {
    initialize();
    requireVdbMagic(path);
    try {
        openvdb::io::File file(path);
        file.open(/*delayLoad=*/false);
        std::string chosen = name;
        if (chosen.empty()) {
            chosen = file.hasGrid("labels") ? "labels" : "";
            if (chosen.empty()) {
                auto it = file.beginName();
                if (it == file.endName()) throw IoError(path, "no grids in the file");
                chosen = *it;
            }
        } else if (!file.hasGrid(chosen)) {
            throw InvalidInput(path, "no grid named '" + chosen + "'");
        }
        auto grid = file.readGrid(chosen);
        file.close();
        requireSaneGrid(path, *grid);
        return grid;
    } catch (const femo::Error&) {
        throw;
    } catch (const std::exception& e) {  // OpenVDB's own, and a length it trusted (bad_alloc)
        throw IoError(path, std::string("unreadable VDB (truncated?): ") + e.what());
    }
}

openvdb::GridPtrVec readVdb(const std::string& path, openvdb::MetaMap* fileMetadata) {
    initialize();
    requireVdbMagic(path);
    try {
        openvdb::io::File file(path);
        file.open(/*delayLoad=*/false);
        openvdb::GridPtrVecPtr grids = file.getGrids();
        if (fileMetadata) {
            if (auto m = file.getMetadata()) *fileMetadata = *m;
        }
        file.close();
        if (!grids) return {};
        for (const auto& grid : *grids)
            if (grid) requireSaneGrid(path, *grid);
        return *grids;
    } catch (const femo::Error&) {
        throw;
    } catch (const std::exception& e) {  // OpenVDB's own, and a length it trusted (bad_alloc)
        throw IoError(path, std::string("unreadable VDB (truncated?): ") + e.what());
    }
}

}  // namespace femo::io
