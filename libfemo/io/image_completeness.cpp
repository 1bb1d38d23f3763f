#include "libfemo/io/image_completeness.h"

#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/core/text.h"

namespace femo::io {
namespace {

namespace fs = std::filesystem;

bool endsWith(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() &&
           s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/// Size of a file, bytes.
std::uint64_t fileSize(const std::string& path) {
    std::error_code ec;
    const auto n = fs::file_size(path, ec);
    if (ec) throw IoError(Subject::file(path), "cannot be read");
    return n;
}

/// The first @a maxBytes of a file (headers only: the voxels are never read here).
std::string readHead(const std::string& path, std::size_t maxBytes) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(Subject::file(path), "cannot be read");
    std::string head(maxBytes, '\0');
    in.read(head.data(), std::streamsize(maxBytes));
    head.resize(std::size_t(in.gcount()));
    return head;
}

/// Bytes the zlib or gzip stream of @a path from @a offset inflates to, streamed in chunks;
/// the first @a keep of them are copied to @a head when given. Concatenated gzip members are
/// followed. Throws when the stream is cut short or corrupt.
std::uint64_t inflatedSize(const std::string& path, std::uint64_t offset,
                           std::string* head = nullptr, std::size_t keep = 0) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(Subject::file(path), "cannot be read");
    in.seekg(std::streamoff(offset));
    z_stream zs{};
    if (inflateInit2(&zs, 15 + 32) != Z_OK)  // 15 + 32: zlib or gzip header, detected
        throw IoError(Subject::file(path), "cannot start decompression");
    std::vector<unsigned char> src(1 << 18), out(1 << 18);
    std::uint64_t total = 0;
    bool ended = false;
    while (!ended) {
        if (zs.avail_in == 0) {
            in.read(reinterpret_cast<char*>(src.data()), std::streamsize(src.size()));
            zs.next_in = src.data();
            zs.avail_in = uInt(in.gcount());
        }
        const bool inputLeft = zs.avail_in > 0;
        zs.next_out = out.data();
        zs.avail_out = uInt(out.size());
        const int rc = inflate(&zs, Z_NO_FLUSH);
        const std::size_t produced = out.size() - zs.avail_out;
        if (head && head->size() < keep)
            head->append(reinterpret_cast<const char*>(out.data()),
                         std::min(produced, keep - head->size()));
        total += produced;
        if (rc == Z_STREAM_END) {
            // Another gzip member may follow.
            if (zs.avail_in == 0 && in.peek() == std::char_traits<char>::eof())
                ended = true;
            else if (inflateReset(&zs) != Z_OK)
                ended = true;
            continue;
        }
        if (rc == Z_OK) continue;
        inflateEnd(&zs);
        if (rc == Z_BUF_ERROR && !inputLeft)  // the input ended inside the stream
            throw IoError(Subject::file(path), "truncated: the compressed data ends after " +
                                                   std::to_string(total) + " bytes");
        throw IoError(Subject::file(path),
                      std::string("corrupt compressed data (") + (zs.msg ? zs.msg : "zlib") + ")");
    }
    inflateEnd(&zs);
    return total;
}

void requireBytes(const std::string& path, std::uint64_t have, std::uint64_t need) {
    if (have < need)
        throw IoError(Subject::file(path), "truncated: " + std::to_string(have) + " of " +
                                               std::to_string(need) + " bytes of image data");
}

template <typename T>
T readAt(const std::string& b, std::size_t at, bool swap) {
    T v{};
    std::memcpy(&v, b.data() + at, sizeof(T));
    if (swap) {
        auto* p = reinterpret_cast<unsigned char*>(&v);
        std::reverse(p, p + sizeof(T));
    }
    return v;
}

/// Bytes a payload file holds from @a offset: inflated when it is .gz.
std::uint64_t payloadBytes(const std::string& path, std::uint64_t offset, bool compressed) {
    if (compressed) return inflatedSize(path, offset);
    const std::uint64_t n = fileSize(path);
    return n > offset ? n - offset : 0;
}

/// How a NIfTI header is laid out: its version (1: 348 bytes, also Analyze 7.5; 2: 540
/// bytes; 0: fewer than 348 bytes) and whether its numbers are byte-swapped.
struct NiftiLayout {
    int version = 0;
    bool swap = false;
};

/// The layouts nifticlib may read a header with. Its magic and its sizeof_hdr can disagree in a
/// file ITK still reads (a mangled sizeof_hdr, an "n+3" magic), so both readings are kept then:
/// NIfTI-1 (the 348-byte layout, Analyze's too) unless only NIfTI-2's evidence is there, NIfTI-2
/// when its magic or its sizeof_hdr says so; the first is the likelier. The byte order is
/// nifticlib's need_nhdr_swap: from dim[0], which must lie in 1..7, else from sizeof_hdr.
std::vector<NiftiLayout> niftiLayouts(const std::string& head) {
    if (head.size() < 348) return {};
    const auto magicAt = [&](std::size_t at) {
        if (head.size() < at + 4) return '\0';
        const bool nifti = head[at] == 'n' && (head[at + 1] == '+' || head[at + 1] == 'i') &&
                           head[at + 2] >= '1' && head[at + 2] <= '9';
        return nifti ? head[at + 2] : '\0';
    };
    const std::int32_t size = readAt<std::int32_t>(head, 0, false);
    const std::int32_t swapped = readAt<std::int32_t>(head, 0, true);
    const bool v2 = head.size() >= 540 && (magicAt(4) == '2' || size == 540 || swapped == 540);
    const bool v1 =
        (magicAt(344) != '\0' && magicAt(344) != '2') || size == 348 || swapped == 348 || !v2;
    const auto layout = [&](int version) {
        NiftiLayout l{version, false};
        const auto dim0 = [&](bool swap) {
            return version == 1 ? std::int64_t(readAt<std::int16_t>(head, 40, swap))
                                : readAt<std::int64_t>(head, 16, swap);
        };
        const auto plausible = [](std::int64_t d) { return d >= 1 && d <= 7; };
        if (plausible(dim0(false)) || plausible(dim0(true)))
            l.swap = !plausible(dim0(false));
        else
            l.swap = size != 348 && size != 540;
        return l;
    };
    std::vector<NiftiLayout> out;
    if (v1) out.push_back(layout(1));
    if (v2) out.push_back(layout(2));
    return out;
}

void checkNifti(const std::string& path, std::uint64_t imageBytes) {
    const std::string name = lower(path);
    const bool gz = endsWith(name, ".gz");
    // The header as stored (inflated for .gz) and the stored length of header plus voxels.
    std::string head;
    const std::uint64_t total = gz ? inflatedSize(path, 0, &head, 540) : fileSize(path);
    if (!gz) head = readHead(path, 540);
    if (head.size() < 348)
        throw IoError(Subject::file(path), "truncated: the NIfTI header is incomplete");
    const NiftiLayout layout = niftiLayouts(head).front();
    const bool swap = layout.swap;
    std::uint64_t voxOffset = 0;
    if (layout.version == 1) {
        // A float from the file: NaN, negative or beyond 2^64 must not reach the conversion.
        const float offset = readAt<float>(head, 108, swap);
        voxOffset = !(offset > 0.0f) ? 0 : offset >= 1.8e19f ? UINT64_MAX : std::uint64_t(offset);
    } else {
        if (head.size() < 540)
            throw IoError(Subject::file(path), "truncated: the NIfTI-2 header is incomplete");
        voxOffset = std::uint64_t(std::max<std::int64_t>(0, readAt<std::int64_t>(head, 168, swap)));
    }
    const std::string magic = head.substr(layout.version == 1 ? 344 : 4, 3);
    const bool pair =
        magic == "ni1" || magic == "ni2" || endsWith(name, ".hdr") || endsWith(name, ".hdr.gz");
    if (!pair) return requireBytes(path, total >= voxOffset ? total - voxOffset : 0, imageBytes);
    // A header/image pair: the voxels are in the .img beside the .hdr.
    std::string img = path;
    const auto hdr = lower(img).rfind(".hdr");
    if (hdr == std::string::npos)
        throw IoError(Subject::file(path), "the NIfTI header is of a .hdr/.img pair (magic '" +
                                               magic + "'), but the file is not a .hdr");
    img.replace(hdr, 4, ".img");
    if (!fs::exists(img))
        throw IoError(Subject::file(img), "the image file of the NIfTI pair is missing");
    requireBytes(img, payloadBytes(img, voxOffset, endsWith(lower(img), ".gz")), imageBytes);
}

/// One "key: value" (NRRD) or "Key = Value" (MetaImage) line of a text header: the key
/// lower-cased, and the offset just past the line.
struct HeaderField {
    std::string key, value;
    std::size_t end;
};

/// The fields of a text header up to its first empty line (NRRD, sep ':') or its end (MetaImage,
/// sep '=', where MetaIO skips empty lines).
std::vector<HeaderField> headerFields(const std::string& head, char sep) {
    std::vector<HeaderField> out;
    std::size_t pos = 0;
    while (pos < head.size()) {
        std::size_t nl = head.find('\n', pos);
        if (nl == std::string::npos) nl = head.size();
        const std::string line = head.substr(pos, nl - pos);
        pos = nl + 1;
        if (trim(line).empty()) {
            if (sep == '=') continue;
            out.push_back({"", "", pos});  // the blank line that ends a NRRD header
            break;
        }
        const std::size_t c = line.find(sep);
        if (c == std::string::npos || (sep == ':' && line.compare(c, 2, ":=") == 0)) continue;
        out.push_back({lower(trim(line.substr(0, c))), trim(line.substr(c + 1)), pos});
    }
    return out;
}

/// The detached data file @a name of header @a path, checked to exist.
std::string dataFileOf(const std::string& path, const std::string& name, const char* what) {
    const std::string p = (fs::path(path).parent_path() / name).string();
    if (!fs::exists(p))
        throw IoError(Subject::file(p),
                      std::string("the data file of the ") + what + " header is missing");
    // ITK sizes the data from a seek to the end, which fails on a folder (2^64 - 1 bytes).
    if (!fs::is_regular_file(p))
        throw IoError(Subject::file(p),
                      std::string("the data file of the ") + what + " header is not a file");
    return p;
}

constexpr std::size_t kHeaderBytes = 1 << 16;  // text headers are a few hundred bytes

void checkNrrd(const std::string& path, std::uint64_t imageBytes) {
    const std::vector<HeaderField> f = headerFields(readHead(path, kHeaderBytes), ':');
    if (f.empty() || !f.back().key.empty()) return;  // no end of header: ITK rejects it
    std::string encoding = "raw", dataFile;
    for (const auto& [k, v, end] : f) {
        if (k == "encoding") encoding = lower(v);
        if (k == "data file" || k == "datafile") dataFile = v;
        if ((k == "byte skip" || k == "byteskip" || k == "line skip" || k == "lineskip") &&
            v != "0")
            return;  // offsets femo does not reproduce: ITK's own checks
    }
    if (encoding != "raw" && encoding != "gzip" && encoding != "gz") return;
    std::string where = path;
    std::uint64_t offset = f.back().end;
    if (!dataFile.empty()) {
        if (dataFile.find(' ') != std::string::npos || lower(dataFile) == "list")
            return;  // multi-file lists
        where = dataFileOf(path, dataFile, "NRRD");
        offset = 0;
    }
    requireBytes(where, payloadBytes(where, offset, encoding != "raw"), imageBytes);
}

/// A MetaImage ElementDataFile that is a list ("LIST [2D]", the names follow) or a numbered
/// pattern ("slice%03d.raw 1 40 1") of slice files, not one file (whose name may hold spaces).
bool isFileListOrPattern(const std::string& dataFile) {
    const std::string l = lower(dataFile);
    return l == "list" || l.rfind("list ", 0) == 0 || dataFile.find('%') != std::string::npos;
}

void checkMeta(const std::string& path, std::uint64_t imageBytes) {
    bool compressed = false;
    std::uint64_t compressedSize = 0;
    std::string dataFile;
    std::uint64_t offset = 0;
    for (const auto& [k, v, end] : headerFields(readHead(path, kHeaderBytes), '=')) {
        if (k == "compresseddata") compressed = lower(v) == "true";
        if (k == "compresseddatasize") compressedSize = std::strtoull(v.c_str(), nullptr, 10);
        if (k == "elementdatafile") {  // the last line of the header
            dataFile = v;
            offset = end;
            break;
        }
    }
    if (dataFile.empty()) return;  // ITK rejects it itself
    std::string where = path;
    if (lower(dataFile) != "local") {
        if (isFileListOrPattern(dataFile)) return;  // requireParsableHeader refuses them
        where = dataFileOf(path, dataFile, "MetaImage");
        offset = 0;
    }
    // ITK 5.2's MetaIO inflates data whose compressed size the header does not give in a loop
    // that can run for minutes on a corrupt stream (a libFuzzer finding): femo asks for the
    // size, which every MetaIO writer gives.
    if (compressed && compressedSize == 0)
        throw IoError(Subject::file(path),
                      "the MetaImage data is compressed (CompressedData = True) but the header "
                      "gives no CompressedDataSize");
    if (compressed && compressedSize > 0) {
        const std::uint64_t stored = payloadBytes(where, offset, false);
        if (stored < compressedSize)
            throw IoError(Subject::file(where), "truncated: " + std::to_string(stored) + " of " +
                                                    std::to_string(compressedSize) +
                                                    " bytes of compressed data");
    }
    requireBytes(where, payloadBytes(where, offset, compressed), imageBytes);
}

/// MetaIO sizes DimSize, ElementSpacing, Offset and TransformMatrix by NDims as it reads them
/// (a negative NDims makes it loop for ever, one above its arrays' 10 overruns them), copies
/// string values into 255-byte buffers with strcpy, sizes compressed data from a failed seek
/// when a NUL cuts a value short or the data file's name is empty, and divides by a file
/// pattern's step unchecked. So its header must be lines of "Key = Value" text, each under 255
/// bytes, up to the line whose key is ElementDataFile (MetaIO's last field, matched exactly),
/// which names LOCAL data or one data file.
void requireMetaHeader(const std::string& path) {
    const std::string head = readHead(path, kHeaderBytes);
    std::size_t pos = 0;
    for (int line = 1; pos < head.size(); ++line) {
        std::size_t nl = head.find('\n', pos);
        if (nl == std::string::npos) nl = head.size();
        const std::string text = head.substr(pos, nl - pos);
        pos = nl + 1;
        if (trim(text).empty()) continue;
        const bool binary = std::any_of(text.begin(), text.end(), [](unsigned char c) {
            return c < 0x20 && c != '\t' && c != '\r';
        });
        const std::size_t eq = text.find('=');
        if (binary || text.size() > 254 || eq == std::string::npos)
            throw IoError(Subject::file(path),
                          "the MetaImage header's line " + std::to_string(line) +
                              " is not a 'Key = Value' line of text under 255 bytes");
        const std::string key = trim(text.substr(0, eq)), value = trim(text.substr(eq + 1));
        if (lower(key) == "ndims") {
            char* stop = nullptr;
            errno = 0;
            const long n = std::strtol(value.c_str(), &stop, 10);
            if (value.empty() || *stop != '\0' || errno != 0 || n < 1 || n > 10)
                throw IoError(Subject::file(path),
                              "the MetaImage header's NDims '" + value + "' is not 1 to 10");
        }
        if (key != "ElementDataFile") continue;
        if (value.empty())
            throw IoError(Subject::file(path), "the MetaImage header's ElementDataFile is empty");
        if (isFileListOrPattern(value))
            throw IoError(Subject::file(path),
                          "the MetaImage data is a list or pattern of files (ElementDataFile); "
                          "femo reads LOCAL data or a single data file");
        return;
    }
    throw IoError(Subject::file(path), "the MetaImage header has no ElementDataFile line");
}

constexpr double kLargestGeometry = 1e15;  ///< its square still fits a float

void requireFiniteNiftiGeometry(const std::string& path) {
    const std::string name = std::filesystem::path(path).filename().string();
    const bool gz = endsWith(name, ".nii.gz") || endsWith(name, ".hdr.gz");
    if (!gz && !endsWith(name, ".nii") && !endsWith(name, ".hdr")) return;
    std::string head;
    if (gz) {
        gzFile f = gzopen(path.c_str(), "rb");
        if (!f) return;  // ITK says why
        head.resize(540);
        const int n = gzread(f, head.data(), 540);
        gzclose(f);
        head.resize(n > 0 ? std::size_t(n) : 0);
    } else {
        head = readHead(path, 540);
    }
    if (head.size() < 348) return;  // the completeness check says "truncated"
    // Field offsets of nifti1.h and nifti2.h (pixdim[1..3], quatern_b..qoffset_z, srow_x..z).
    struct Field {
        const char* name;
        std::size_t at1, at2;
        int count;
    };
    static const Field fields[] = {{"pixdim", 80, 112, 3},   {"quatern", 256, 352, 3},
                                   {"qoffset", 268, 376, 3}, {"srow_x", 280, 400, 4},
                                   {"srow_y", 296, 432, 4},  {"srow_z", 312, 464, 4}};
    for (const NiftiLayout& layout : niftiLayouts(head)) {
        for (const Field& f : fields) {
            for (int k = 0; k < f.count; ++k) {
                // niftiLayouts gives NIfTI-2 only for a header of its 540 bytes.
                const double v = layout.version == 1
                                     ? readAt<float>(head, f.at1 + 4 * k, layout.swap)
                                     : readAt<double>(head, f.at2 + 8 * k, layout.swap);
                if (!std::isfinite(v))
                    throw IoError(Subject::file(path),
                                  std::string("the NIfTI header's ") + f.name + " is not finite");
                // ITK normalises the axes in float: squares of larger values overflow to infinity.
                if (std::abs(v) > kLargestGeometry)
                    throw IoError(Subject::file(path), std::string("the NIfTI header's ") + f.name +
                                                           " is out of range (above 1e15)");
            }
        }
    }
}

}  // namespace

void requireParsableHeader(const std::string& path) {
    const std::string name = lower(path);
    if (endsWith(name, ".mha") || endsWith(name, ".mhd"))
        requireMetaHeader(path);
    else
        requireFiniteNiftiGeometry(path);
}

void requireCompleteImage(const std::string& path, std::uint64_t imageBytes) {
    const std::string name = lower(path);
    if (endsWith(name, ".nii") || endsWith(name, ".nii.gz") || endsWith(name, ".hdr") ||
        endsWith(name, ".hdr.gz"))
        checkNifti(path, imageBytes);
    else if (endsWith(name, ".nrrd") || endsWith(name, ".nhdr"))
        checkNrrd(path, imageBytes);
    else if (endsWith(name, ".mha") || endsWith(name, ".mhd"))
        checkMeta(path, imageBytes);
}

}  // namespace femo::io
