#include "vdb_io.h"

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <mutex>
#include <sstream>
#include <vector>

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
        throw IoError(Subject::file(target), "unexpected VDB header layout");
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
    if (!file) throw IoError(Subject::file(target), "cannot finish the VDB header");
}

}  // namespace

void writeVdb(const std::string& path, const openvdb::GridPtrVec& grids,
              const openvdb::MetaMap& fileMetadata) {
    initialize();
    if (grids.empty()) throw InvalidInput(Subject::file(path), "nothing to write: no grids");
    for (const auto& g : grids) {
        if (!g) throw InvalidInput(Subject::file(path), "null grid");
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
        throw IoError(Subject::file(path), std::string("cannot write VDB: ") + e.what());
    }
    makeUuidDeterministic(file.path(), path);
    file.commit();
}

namespace {
/// The lengths OpenVDB trusts before it reads, checked against the file: OpenVDB 10 sizes every
/// string, metadata value and count from the stream and allocates (and zero-fills) that much, up
/// to 4 GB, before a short read fails (io/Archive.cc readHeader, MetaMap::readMeta,
/// GridDescriptor::read). The walk follows that layout for the file versions OpenVDB 10 writes
/// (222-224: header, file metadata, then per grid its descriptor, the grid's compression flags
/// and metadata, its transform and its tree); other versions are refused. The tree is walked
/// too, node by node, because OpenVDB reads a compressed chunk's stated length into the node's
/// buffer before it checks it (see data()).
class VdbLayout {
  public:
    explicit VdbLayout(const std::string& path)
        : path_(path), buffer_(1u << 16), size_(std::filesystem::file_size(path)) {
        in_.rdbuf()->pubsetbuf(buffer_.data(), std::streamsize(buffer_.size()));
        in_.open(path, std::ios::binary);
    }

    void check() {
        char magic[8] = {};
        in_.read(magic, 8);
        pos_ = std::uint64_t(in_.gcount());
        if (!in_ || !(magic[0] == ' ' && magic[1] == 'B' && magic[2] == 'D' && magic[3] == 'V'))
            throw IoError(Subject::file(path_), "not a VDB file");
        const std::uint32_t version = u32("file version");
        // 222 (OpenVDB 3.0, node mask compression) to 224, what OpenVDB 10 writes: older files
        // lay their headers out differently, newer ones are read by OpenVDB 10 with a warning
        // and whatever layout it assumes.
        if (version < 222 || version > 224)
            throw IoError(Subject::file(path_), "VDB file format version " +
                                                    std::to_string(version) +
                                                    " (femo reads 222-224: OpenVDB 3.0 to 10)");
        u32("library major version");
        u32("library minor version");
        char hasOffsets = 0;
        read(&hasOffsets, 1, "header");
        skip(36, "file UUID");
        metaMap("the file's metadata");
        const std::uint32_t grids = u32("grid count");
        if (grids > left() / 36) tooLong("grid count", grids);
        if (!hasOffsets) {
            // A streamed file (io::Stream): each descriptor is followed by its grid's data,
            // which OpenVDB reads in sequence (File::open), its offsets unused.
            for (std::uint32_t g = 0; g < grids; ++g) {
                const Descriptor d = descriptor(g, false);
                gridData(d, g);
            }
            return;
        }
        std::vector<Descriptor> descriptors;
        for (std::uint32_t g = 0; g < grids; ++g) {
            descriptors.push_back(descriptor(g, true));
            seekTo(descriptors.back().endPos);  // the next descriptor follows this grid's data
        }
        for (std::uint32_t g = 0; g < grids; ++g) {
            seekTo(descriptors[g].gridPos);
            gridData(descriptors[g], g);
            if (pos_ > descriptors[g].endPos)
                throw IoError(Subject::file(path_), "unreadable VDB: grid " + std::to_string(g) +
                                                        "'s tree runs past its end offset");
        }
    }

  private:
    struct Descriptor {
        std::string type;
        bool instance = false;
        std::uint64_t gridPos = 0, endPos = 0;
    };
    /// io::GridDescriptor::read: names, type, instance parent and the three offsets (checked
    /// against the file's size when OpenVDB seeks by them).
    Descriptor descriptor(std::uint32_t g, bool seeks) {
        Descriptor d;
        string("grid name");
        d.type = string("grid type");
        d.instance = !string("grid instance parent").empty();
        d.gridPos = u64("grid offset");
        u64("block offset");
        d.endPos = u64("grid end offset");
        if (seeks && (d.gridPos > size_ || d.endPos > size_ || d.gridPos > d.endPos))
            throw IoError(Subject::file(path_), "unreadable VDB (truncated?): grid " +
                                                    std::to_string(g) +
                                                    " ends beyond the end of the file");
        return d;
    }
    /// io::Archive::readGrid from the grid's start: compression flags, metadata, transform,
    /// tree (none for an instance, which shares its parent's).
    void gridData(const Descriptor& d, std::uint32_t g) {
        const std::string what = "grid " + std::to_string(g);
        compression_ = u32("grid compression");
        half_ = false;
        metaMap(what + "'s metadata");
        transform(what + "'s transform", 0);
        if (!d.instance) tree(what, treeType(d.type, what));
    }
    std::uint64_t left() { return pos_ > size_ ? 0 : size_ - pos_; }
    [[noreturn]] void tooLong(const std::string& what, std::uint64_t n) {
        throw IoError(Subject::file(path_), "unreadable VDB: " + what + " claims " +
                                                std::to_string(n) +
                                                ", more than the file's remaining " +
                                                std::to_string(left()) + " bytes hold");
    }
    void read(void* to, std::size_t n, const std::string& what) {
        in_.read(static_cast<char*>(to), std::streamsize(n));
        pos_ += std::uint64_t(in_.gcount());
        if (!in_)
            throw IoError(Subject::file(path_),
                          "unreadable VDB (truncated?): the file ends in the " + what);
    }
    std::uint32_t u32(const std::string& what) {
        std::uint32_t v = 0;
        read(&v, 4, what);
        return v;
    }
    std::uint64_t u64(const std::string& what) {
        std::uint64_t v = 0;
        read(&v, 8, what);
        return v;
    }
    void skip(std::uint64_t n, const std::string& what) {
        if (n > left()) tooLong(what, n);
        // Short skips read through the stream's buffer: a seek costs a system call (and the
        // tree walk skips every node's values).
        if (n <= (1u << 16)) {
            in_.ignore(std::streamsize(n));
            if (std::uint64_t(in_.gcount()) != n)
                throw IoError(Subject::file(path_),
                              "unreadable VDB (truncated?): the file ends in the " + what);
            pos_ += n;
        } else {
            seekTo(pos_ + n);
        }
    }
    void seekTo(std::uint64_t at) {
        in_.seekg(std::streamoff(at));
        pos_ = at;
    }
    std::string string(const std::string& what) {
        const std::uint32_t n = u32(what + " length");
        if (n > left()) tooLong(what, n);
        std::string text(std::min<std::uint32_t>(n, 64), '\0');  // enough to name a type
        read(text.data(), text.size(), what);
        skip(n - text.size(), what);
        return text;
    }
    /// The bytes of OpenVDB's fixed-size metadata types (Metadata.h; TypedMetadata::readValue
    /// reads sizeof(T) whatever length the entry states), 0 for the others.
    static std::uint32_t fixedSize(const std::string& type) {
        static const std::pair<const char*, std::uint32_t> sizes[] = {
            {"bool", 1},   {"int32", 4},  {"int64", 8},  {"float", 4},
            {"double", 8}, {"vec2i", 8},  {"vec2s", 8},  {"vec2d", 16},
            {"vec3i", 12}, {"vec3s", 12}, {"vec3d", 24}, {"vec4i", 16},
            {"vec4s", 16}, {"vec4d", 32}, {"mat4s", 64}, {"mat4d", 128}};
        for (const auto& [name, bytes] : sizes)
            if (type == name) return bytes;
        return 0;
    }
    /// io::DelayedLoadMetadata::readValue: a mask and a size array of `count` entries each, raw
    /// or blosc-compressed (the blosc header's uncompressed size is what OpenVDB reserves).
    void delayedLoad(std::uint32_t numBytes, const std::string& what) {
        if (numBytes == 0) return;
        const std::uint64_t start = pos_;
        const std::uint32_t count = u32(what + " count");
        if (count > size_) tooLong(what + " count", count);  // a leaf takes more than a byte
        const auto array = [&](std::uint32_t bytes, std::uint64_t rawBytes) {
            if (bytes == 0) return skip(rawBytes, what);
            if (bytes > left()) tooLong(what + " compressed block", bytes);
            // OpenVDB reads the 16-byte blosc header of the block whatever its length.
            if (bytes < 16)
                throw IoError(Subject::file(path_),
                              "unreadable VDB: " + what + " holds a compressed block of " +
                                  std::to_string(bytes) + " bytes, shorter than its header");
            char header[16] = {};
            read(header, 16, what + " blosc header");
            std::uint32_t uncompressed = 0;
            std::memcpy(&uncompressed, header + 4, 4);
            if (uncompressed > 8 * std::uint64_t(size_) + 64)
                tooLong(what + " blosc block (uncompressed)", uncompressed);
            skip(bytes - 16, what);
        };
        array(u32(what + " mask length"), count);
        if (const std::uint32_t bytes = u32(what + " sizes length"); bytes != 0xffffffffu)
            array(bytes, 8 * std::uint64_t(count));
        // OpenVDB skips what the entry states beyond what it read (forward compatibility).
        const std::uint64_t used = pos_ - start;
        if (used < numBytes) skip(numBytes - used, what + " padding");
    }
    /// The value sizes of a tree type: in full, as half floats (is_saved_as_half_float: reals
    /// only, io/Compression.h RealToHalf) and the leaf layout (LeafNode, LeafNodeBool.h,
    /// LeafNodeMask.h). Only the 5-4-3 trees of OpenVDB's registered value types.
    struct TreeType {
        std::uint32_t valueBytes = 0, halfBytes = 0;
        enum class Leaf { Values, Bool, Mask } leaf = Leaf::Values;
    };
    TreeType treeType(std::string type, const std::string& what) {
        static const std::string halfSuffix = "_HalfFloat";  // io/GridDescriptor.cc
        if (type.size() > halfSuffix.size() &&
            type.compare(type.size() - halfSuffix.size(), halfSuffix.size(), halfSuffix) == 0)
            type.resize(type.size() - halfSuffix.size());
        using L = TreeType::Leaf;
        static const std::pair<const char*, TreeType> types[] = {
            {"Tree_float_5_4_3", {4, 2, L::Values}},   {"Tree_double_5_4_3", {8, 2, L::Values}},
            {"Tree_int32_5_4_3", {4, 4, L::Values}},   {"Tree_int64_5_4_3", {8, 8, L::Values}},
            {"Tree_vec3i_5_4_3", {12, 12, L::Values}}, {"Tree_vec3s_5_4_3", {12, 6, L::Values}},
            {"Tree_vec3d_5_4_3", {24, 6, L::Values}},  {"Tree_bool_5_4_3", {1, 1, L::Bool}},
            {"Tree_mask_5_4_3", {1, 1, L::Mask}}};
        for (const auto& [name, t] : types)
            if (type == name) return t;
        throw IoError(Subject::file(path_),
                      what + " is of type '" + type +
                          "': femo reads grids of float, double, int32, int64, vec3 and "
                          "bool values and masks");
    }
    /// math/Maps.h, each map's read(): its fixed fields (Vec3d, Mat4d), and the frustum's
    /// bounding box, taper, depth and second map.
    void transform(const std::string& what, int depth) {
        const std::string type = string(what + " type");
        static const std::pair<const char*, std::uint32_t> sizes[] = {
            {"AffineMap", 128},
            {"UnitaryMap", 128},
            {"ScaleMap", 120},
            {"UniformScaleMap", 120},
            {"TranslationMap", 24},
            {"ScaleTranslateMap", 144},
            {"UniformScaleTranslateMap", 144}};
        for (const auto& [name, bytes] : sizes)
            if (type == name) return skip(bytes, what);
        if (type == "NonlinearFrustumMap" && depth == 0) {
            skip(48 + 16, what);  // BBoxd, taper, depth
            return transform(what, depth + 1);
        }
        throw IoError(Subject::file(path_),
                      "unreadable VDB: " + what + " is an unknown map '" + type + "'");
    }
    /// A node mask of @a Words 64-bit words, as util/NodeMask.h load() reads it.
    template <std::size_t Words>
    std::array<std::uint64_t, Words> mask(const std::string& what) {
        std::array<std::uint64_t, Words> words{};
        read(words.data(), Words * 8, what);
        return words;
    }
    template <std::size_t Words>
    static std::uint32_t countOn(const std::array<std::uint64_t, Words>& words) {
        std::uint32_t n = 0;
        for (const auto w : words) n += std::uint32_t(__builtin_popcountll(w));
        return n;
    }
    /// io::readCompressedValues for a node of @a count values, @a active of them active
    /// (io/Compression.h): the metadata byte, the inactive values and selection mask it
    /// announces, then the values, all or the active ones only (mask compression).
    void compressedValues(std::uint32_t count, std::uint32_t active, const TreeType& t,
                          const std::string& what) {
        std::int8_t metadata = 6;  // NO_MASK_AND_ALL_VALS
        read(&metadata, 1, what);  // the hot path: no message built unless it fails
        if (metadata == 2 || metadata == 4 || metadata == 5) skip(t.valueBytes, what);
        if (metadata == 5) skip(t.valueBytes, what);
        if (metadata == 3 || metadata == 4 || metadata == 5) skip(count / 8, what);
        const std::uint32_t n = (compression_ & 2u) && metadata != 6 ? active : count;
        const bool half = half_ && t.halfBytes != t.valueBytes;
        if (half && n == 0) return;  // HalfReader reads nothing for no values
        data(std::uint64_t(n) * (half ? t.halfBytes : t.valueBytes), what);
    }
    /// io::readData: raw, or a zlib or blosc chunk whose stated length OpenVDB reads into the
    /// node's buffer before it compares it with the buffer's size (bloscFromStream and
    /// unzipFromStream, io/Compression.cc): a corrupt length there overflows the heap, so it is
    /// checked here first, and a blosc chunk's header must state the buffer's size and no more
    /// compressed bytes than the chunk holds (blosc reads as many as its header says).
    void data(std::uint64_t bytes, const std::string& what) {
        if (!(compression_ & 5u)) return skip(bytes, what);  // neither zip (1) nor blosc (4)
        std::int64_t stated = 0;
        read(&stated, 8, what);
        const auto wrong = [&](const std::string& why) {
            throw IoError(Subject::file(path_), "unreadable VDB: " + what + ": " + why);
        };
        if (stated <= 0) {
            if (stated < -std::int64_t(size_) || std::uint64_t(-stated) != bytes)
                wrong("an uncompressed chunk of " +
                      std::to_string(stated == INT64_MIN ? 0 : -stated) + " bytes where " +
                      std::to_string(bytes) + " belong");
            return skip(bytes, what);
        }
        if (std::uint64_t(stated) > left())
            tooLong(what + " compressed chunk", std::uint64_t(stated));
        if (!(compression_ & 4u))
            return skip(std::uint64_t(stated), what);  // zlib checks its input
        if (stated < 16) wrong("a blosc chunk shorter than its 16-byte header");
        unsigned char header[16] = {};
        read(header, 16, what);
        std::uint32_t uncompressed = 0, compressed = 0;
        std::memcpy(&uncompressed, header + 4, 4);
        std::memcpy(&compressed, header + 12, 4);
        if (uncompressed != bytes || compressed > std::uint64_t(stated) || compressed < 16)
            wrong("a blosc chunk whose header does not match its " + std::to_string(bytes) +
                  "-byte node");
        skip(std::uint64_t(stated) - 16, what);
    }
    /// The tree (tree/Tree.h, RootNode.h, InternalNode.h, LeafNode*.h readTopology and
    /// readBuffers): the buffer count, the root's background, tiles and children, each internal
    /// node's masks, values and children, each leaf's mask; then each leaf's buffer, in the
    /// order OpenVDB reads them (the root's children by origin, a later one replacing an
    /// earlier one at the same origin, as its table does).
    void tree(const std::string& what, const TreeType& t) {
        skip(4, what + " buffer count");
        skip(t.valueBytes, what + " background");
        const std::uint32_t tiles = u32(what + " tile count");
        const std::uint32_t children = u32(what + " child count");
        if (tiles > left() / (13 + t.valueBytes)) tooLong(what + " tile count", tiles);
        if (children > left() / (12 + 2 * 4096 + 1)) tooLong(what + " child count", children);
        for (std::uint32_t i = 0; i < tiles; ++i) {
            skip(12 + t.valueBytes, what + " tile");
            char active = 0;
            read(&active, 1, what + " tile");
            if (active != 0 && active != 1)  // read into a bool (RootNode::readTopology)
                throw IoError(Subject::file(path_), "unreadable VDB: " + what +
                                                        " has a tile whose active " +
                                                        "flag is neither 0 nor 1");
        }
        // The parts' names, made once (the loops below run per node and per leaf).
        const std::string nodeMask = what + " node mask", node = what + " node",
                          leafMask = what + " leaf mask", leaf = what + " leaf";
        // Per root child, per 16^3 node, the active counts of its leaves.
        std::map<std::array<std::int32_t, 3>, std::vector<std::vector<std::uint32_t>>> roots;
        for (std::uint32_t i = 0; i < children; ++i) {
            std::array<std::int32_t, 3> origin{};
            read(origin.data(), 12, what + " child origin");
            std::vector<std::vector<std::uint32_t>> upper;
            const auto childMask5 = mask<512>(nodeMask);
            compressedValues(32768, countOn(mask<512>(nodeMask)), t, node);
            for (std::uint32_t b = 0; b < 32768; ++b) {
                if (!(childMask5[b / 64] >> (b % 64) & 1u)) continue;
                std::vector<std::uint32_t> leaves;
                const auto childMask4 = mask<64>(nodeMask);
                compressedValues(4096, countOn(mask<64>(nodeMask)), t, node);
                for (std::uint32_t c = 0; c < 4096; ++c)
                    if (childMask4[c / 64] >> (c % 64) & 1u)
                        leaves.push_back(countOn(mask<8>(leafMask)));
                upper.push_back(std::move(leaves));
            }
            roots[origin] = std::move(upper);
        }
        for (const auto& [origin, upper] : roots)
            for (const auto& leaves : upper)
                for (const std::uint32_t active : leaves) switch (t.leaf) {
                        case TreeType::Leaf::Values:
                            skip(64, leafMask);
                            compressedValues(512, active, t, leaf);
                            break;
                        case TreeType::Leaf::Bool:
                            skip(64 + 12 + 64, leaf);
                            break;
                        case TreeType::Leaf::Mask:
                            skip(64 + 12, leaf);
                            break;
                    }
    }
    void metaMap(const std::string& what) {
        const std::uint32_t count = u32(what + " count");
        if (count > left() / 12) tooLong(what + " count", count);  // 3 lengths an entry at least
        for (std::uint32_t i = 0; i < count; ++i) {
            const std::string name = string(what + " name");
            const std::string type = string(what + " type");
            const std::uint32_t numBytes = u32(what + " value length");
            const std::string entry = what + " '" + name + "'";
            if (name == "is_saved_as_half_float") {  // GridBase::saveFloatAsHalf()
                if (type != "bool" || numBytes != 1)
                    throw IoError(Subject::file(path_),
                                  "unreadable VDB: " + entry + " is not a bool");
                char flag = 0;
                read(&flag, 1, entry);
                if (flag != 0 && flag != 1)  // read into a bool
                    throw IoError(Subject::file(path_),
                                  "unreadable VDB: " + entry + " is neither 0 nor 1");
                half_ = flag == 1;
            } else if (type == "__delayedload") {
                delayedLoad(numBytes, entry);
            } else if (const std::uint32_t fixed = fixedSize(type); fixed != 0) {
                if (numBytes != fixed)
                    throw IoError(Subject::file(path_),
                                  "unreadable VDB: " + entry + " of type " + type + " states " +
                                      std::to_string(numBytes) + " bytes, its type holds " +
                                      std::to_string(fixed));
                skip(fixed, entry);
            } else {
                skip(numBytes, entry);  // string or unknown type: the stated length is read
            }
        }
    }

    std::string path_;
    std::vector<char> buffer_;  ///< the stream's (the walk reads the file in small pieces)
    std::ifstream in_;
    std::uint64_t size_;
    std::uint64_t pos_ = 0;          ///< the stream's position (tellg costs a system call)
    std::uint32_t compression_ = 0;  ///< the current grid's (io/Compression.h COMPRESS_*)
    bool half_ = false;              ///< the current grid's values are saved as half floats
};

/// OpenVDB without log4cplus prints its warnings on std::cerr ("WARNING: multi-buffer trees are
/// no longer supported" for a corrupt tree); femo's answer is its one line, so std::cerr is
/// silenced while OpenVDB reads.
class QuietCerr {
  public:
    QuietCerr() : saved_(std::cerr.rdbuf(sink_.rdbuf())) {}
    ~QuietCerr() { std::cerr.rdbuf(saved_); }
    QuietCerr(const QuietCerr&) = delete;
    QuietCerr& operator=(const QuietCerr&) = delete;

  private:
    std::ostringstream sink_;
    std::streambuf* saved_;
};

void requireVdbLayout(const std::string& path) {
    requireFile(path);
    VdbLayout(path).check();
}
/// A grid whose voxels or bounds no later step could use: a transform without a finite,
/// positive voxel size or with a nearly singular matrix, or active voxels spanning more than the
/// voxel limit (the dense exports allocate that box).
void requireSaneGrid(const std::string& path, const openvdb::GridBase& grid) {
    const openvdb::Vec3d size = grid.voxelSize();
    for (int a = 0; a < 3; ++a) {
        if (!std::isfinite(size[a]) || size[a] <= 0.0)
            throw IoError(Subject::file(path),
                          "grid '" + grid.getName() + "' has no finite, positive voxel size");
    }
    // Every later step asks for the affine form of the map, which OpenVDB refuses for a
    // determinant within 3e-9 of zero (math/Maps.h, AffineMap::updateAcceleration).
    try {
        (void)grid.transform().baseMap()->getAffineMap();
    } catch (const openvdb::ArithmeticError&) {
        throw IoError(Subject::file(path),
                      "grid '" + grid.getName() + "' has a nearly singular transform");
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
    requireVdbLayout(path);
    const QuietCerr quiet;
    try {
        openvdb::io::File file(path);
        file.open(/*delayLoad=*/false);
        std::string chosen = name;
        if (chosen.empty()) {
            chosen = file.hasGrid("labels") ? "labels" : "";
            if (chosen.empty()) {
                auto it = file.beginName();
                if (it == file.endName())
                    throw IoError(Subject::file(path), "no grids in the file");
                chosen = *it;
            }
        } else if (!file.hasGrid(chosen)) {
            throw InvalidInput(Subject::file(path), "no grid named '" + chosen + "'");
        }
        auto grid = file.readGrid(chosen);
        file.close();
        requireSaneGrid(path, *grid);
        return grid;
    } catch (const femo::Error&) {
        throw;
    } catch (const std::exception& e) {  // OpenVDB's own, and a length it trusted (bad_alloc)
        throw IoError(Subject::file(path), std::string("unreadable VDB (truncated?): ") + e.what());
    }
}

openvdb::GridPtrVec readVdb(const std::string& path, openvdb::MetaMap* fileMetadata) {
    initialize();
    requireVdbLayout(path);
    const QuietCerr quiet;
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
        throw IoError(Subject::file(path), std::string("unreadable VDB (truncated?): ") + e.what());
    }
}

}  // namespace femo::io
