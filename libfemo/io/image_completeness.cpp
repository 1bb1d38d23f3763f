#include "libfemo/io/image_completeness.h"

#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include "libfemo/core/error.h"

namespace femo::io {
namespace {

namespace fs = std::filesystem;

std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    return s;
}
bool endsWith(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() &&
           s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}
std::string trim(std::string s) {
    while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
    std::size_t i = 0;
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    return s.substr(i);
}

std::string readAll(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw IoError(path, "cannot be read");
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

/// Bytes a zlib or gzip stream (@a data from @a offset) inflates to; throws when the stream is
/// cut short or corrupt. Concatenated gzip members are followed.
std::uint64_t inflatedSize(const std::string& path, const std::string& data, std::size_t offset) {
    z_stream zs{};
    if (inflateInit2(&zs, 15 + 32) != Z_OK)  // 15 + 32: zlib or gzip header, detected
        throw IoError(path, "cannot start decompression");
    std::vector<unsigned char> out(1 << 18);
    std::uint64_t total = 0;
    zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data() + offset));
    zs.avail_in = uInt(data.size() - offset);
    for (;;) {
        zs.next_out = out.data();
        zs.avail_out = uInt(out.size());
        const int rc = inflate(&zs, Z_NO_FLUSH);
        total += out.size() - zs.avail_out;
        if (rc == Z_STREAM_END) {
            if (zs.avail_in > 0 && inflateReset(&zs) == Z_OK) continue;  // another member
            break;
        }
        if (rc == Z_OK) continue;
        inflateEnd(&zs);
        if (rc == Z_BUF_ERROR)  // no progress possible: the input ended inside the stream
            throw IoError(path, "truncated: the compressed data ends after " +
                                    std::to_string(total) + " bytes");
        throw IoError(path,
                      std::string("corrupt compressed data (") + (zs.msg ? zs.msg : "zlib") + ")");
    }
    inflateEnd(&zs);
    return total;
}

void requireBytes(const std::string& path, std::uint64_t have, std::uint64_t need) {
    if (have < need)
        throw IoError(path, "truncated: " + std::to_string(have) + " of " + std::to_string(need) +
                                " bytes of image data");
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

void checkNifti(const std::string& path, std::uint64_t imageBytes) {
    const std::string name = lower(path);
    const bool gz = endsWith(name, ".gz");
    const std::string file = readAll(path);
    // The header (and, for single files, the data) as stored: inflated for .gz.
    std::uint64_t total = file.size();
    std::string head = file.substr(0, 540);
    if (gz) {
        total = inflatedSize(path, file, 0);
        z_stream zs{};
        inflateInit2(&zs, 15 + 32);
        std::string h(540, '\0');
        zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(file.data()));
        zs.avail_in = uInt(file.size());
        zs.next_out = reinterpret_cast<Bytef*>(h.data());
        zs.avail_out = uInt(h.size());
        inflate(&zs, Z_SYNC_FLUSH);
        h.resize(h.size() - zs.avail_out);
        inflateEnd(&zs);
        head = h;
    }
    if (head.size() < 348) throw IoError(path, "truncated: the NIfTI header is incomplete");
    std::int32_t sizeofHdr = readAt<std::int32_t>(head, 0, false);
    bool swap = false;
    if (sizeofHdr != 348 && sizeofHdr != 540) {
        swap = true;
        sizeofHdr = readAt<std::int32_t>(head, 0, true);
    }
    std::uint64_t voxOffset = 0;
    if (sizeofHdr == 348) {
        voxOffset = std::uint64_t(std::max(0.0f, readAt<float>(head, 108, swap)));
    } else if (sizeofHdr == 540) {
        if (head.size() < 540) throw IoError(path, "truncated: the NIfTI-2 header is incomplete");
        voxOffset = std::uint64_t(std::max<std::int64_t>(0, readAt<std::int64_t>(head, 168, swap)));
    } else {
        return;  // not a NIfTI header ITK accepted: leave it to ITK
    }
    const std::string magic = head.substr(sizeofHdr == 348 ? 344 : 4, 3);
    const bool pair =
        magic == "ni1" || magic == "ni2" || endsWith(name, ".hdr") || endsWith(name, ".hdr.gz");
    if (!pair) return requireBytes(path, total >= voxOffset ? total - voxOffset : 0, imageBytes);
    // A header/image pair: the voxels are in the .img beside the .hdr.
    std::string img = path;
    const std::size_t at = lower(img).rfind(".hdr");
    img.replace(at, 4, ".img");
    if (!fs::exists(img)) throw IoError(img, "the image file of the NIfTI pair is missing");
    const std::string data = readAll(img);
    const std::uint64_t have =
        endsWith(lower(img), ".gz") ? inflatedSize(img, data, 0) : data.size();
    requireBytes(img, have >= voxOffset ? have - voxOffset : 0, imageBytes);
}

/// "key: value" (NRRD) or "Key = Value" (MetaImage) fields of a text header ending at
/// @a end; keys lower-cased.
std::vector<std::pair<std::string, std::string>> fields(const std::string& header, char sep) {
    std::vector<std::pair<std::string, std::string>> out;
    std::size_t pos = 0;
    while (pos < header.size()) {
        std::size_t nl = header.find('\n', pos);
        if (nl == std::string::npos) nl = header.size();
        const std::string line = header.substr(pos, nl - pos);
        pos = nl + 1;
        const std::size_t c = line.find(sep == ':' ? ":" : "=");
        if (c == std::string::npos || (sep == ':' && line.compare(c, 2, ":=") == 0)) continue;
        out.emplace_back(lower(trim(line.substr(0, c))), trim(line.substr(c + 1)));
    }
    return out;
}

void checkNrrd(const std::string& path, std::uint64_t imageBytes) {
    const std::string file = readAll(path);
    std::size_t end = file.find("\n\n");
    std::size_t dataAt = end == std::string::npos ? file.size() : end + 2;
    if (end == std::string::npos) {
        end = file.find("\r\n\r\n");
        dataAt = end == std::string::npos ? file.size() : end + 4;
    }
    std::string encoding = "raw", dataFile;
    bool byteSkip = false, lineSkip = false;
    for (const auto& [k, v] : fields(file.substr(0, std::min(end, file.size())), ':')) {
        if (k == "encoding") encoding = lower(v);
        if (k == "data file" || k == "datafile") dataFile = v;
        if (k == "byte skip" || k == "byteskip") byteSkip = trim(v) != "0";
        if (k == "line skip" || k == "lineskip") lineSkip = trim(v) != "0";
    }
    if (byteSkip || lineSkip) return;  // offsets femo does not reproduce: ITK's own checks
    std::string data = file;
    std::string where = path;
    if (!dataFile.empty()) {
        if (dataFile.find(' ') != std::string::npos || lower(dataFile) == "list")
            return;  // multi-file lists
        const fs::path p = fs::path(path).parent_path() / dataFile;
        where = p.string();
        if (!fs::exists(p)) throw IoError(where, "the data file of the NRRD header is missing");
        data = readAll(where);
        dataAt = 0;
    }
    if (encoding == "raw")
        requireBytes(where, data.size() - std::min(dataAt, data.size()), imageBytes);
    else if (encoding == "gzip" || encoding == "gz")
        requireBytes(where, inflatedSize(where, data, std::min(dataAt, data.size())), imageBytes);
}

void checkMeta(const std::string& path, std::uint64_t imageBytes) {
    const std::string file = readAll(path);
    // The header ends with the line "ElementDataFile = ...".
    std::size_t pos = 0, dataAt = std::string::npos;
    std::string dataFile;
    bool compressed = false;
    std::uint64_t compressedSize = 0;
    while (pos < file.size() && pos < (1u << 20)) {
        std::size_t nl = file.find('\n', pos);
        if (nl == std::string::npos) nl = file.size();
        const std::string line = file.substr(pos, nl - pos);
        const std::size_t eq = line.find('=');
        pos = nl + 1;
        if (eq == std::string::npos) continue;
        const std::string k = lower(trim(line.substr(0, eq))), v = trim(line.substr(eq + 1));
        if (k == "compresseddata") compressed = lower(v) == "true";
        if (k == "compresseddatasize") compressedSize = std::strtoull(v.c_str(), nullptr, 10);
        if (k == "elementdatafile") {
            dataFile = v;
            dataAt = pos;
            break;
        }
    }
    if (dataAt == std::string::npos) return;  // ITK rejects it itself
    std::string where = path, data = file;
    if (lower(dataFile) != "local") {
        if (lower(dataFile) == "list" || dataFile.find('%') != std::string::npos ||
            dataFile.find(' ') != std::string::npos)
            return;  // file lists and patterns
        const fs::path p = fs::path(path).parent_path() / dataFile;
        where = p.string();
        if (!fs::exists(p))
            throw IoError(where, "the data file of the MetaImage header is missing");
        data = readAll(where);
        dataAt = 0;
    }
    const std::uint64_t available = data.size() - std::min<std::size_t>(dataAt, data.size());
    if (!compressed) return requireBytes(where, available, imageBytes);
    if (compressedSize > 0 && available < compressedSize)
        throw IoError(where, "truncated: " + std::to_string(available) + " of " +
                                 std::to_string(compressedSize) + " bytes of compressed data");
    requireBytes(where, inflatedSize(where, data, std::min<std::size_t>(dataAt, data.size())),
                 imageBytes);
}

}  // namespace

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
