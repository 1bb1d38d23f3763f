/// @file export_support.h
/// @brief Internal to libfemo/io: what the writers of export.h share. The label map streams
/// out in dense slabs; labels map to a format's material indices; the geometry and the
/// materials go into reports and headers as JSON.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/tools/Dense.h>
#include <openvdb/util/NullInterrupter.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <fstream>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/core/progress.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/export.h"

namespace femo::io::detail {

/// The tissue table of an export: @a options.tissues, or the built-in one.
const TissueTable& tissueTableOf(const ExportOptions& options);

/// Index of the grid voxel that is image voxel (0,0,0).
openvdb::Coord imageBase(const openvdb::Int32Grid& labels, const ImageGeometry& geometry);

/// @brief The labels of a solver export (presentLabels()), after the checks every solver
/// format makes: its grid is axis-aligned, its frequency within the Gabriel model's range.
/// @throw femo::InvalidInput (@a path) for an oblique grid (the direction is not the
///        identity); ("frequencyHz") for a frequency out of range
std::vector<int> solverLabels(const openvdb::Int32Grid& labels, const ImageGeometry& geometry,
                              const std::string& path, const std::string& format,
                              double frequencyHz);

/// @brief Stream the image in slabs along @a axis (0 = x, 2 = z).
///
/// Layout LayoutZYX = z fastest (C-order [x][y][z]), LayoutXYZ = x fastest (C-order
/// [z][y][x]). @a fn(first, count, data) gets the slab's first index and thickness along the
/// axis and its dense values, contiguous in file order. Slabs hold at most 2^25 voxels
/// (128 MB of int32). Reports progress to (and honours) @a interrupter.
template <openvdb::tools::MemoryLayout Layout, typename Fn>
void forEachSlab(const openvdb::Int32Grid& labels, const ImageGeometry& geometry, int axis,
                 openvdb::util::NullInterrupter* interrupter, Fn&& fn) {
    using openvdb::Coord;
    const Coord base = imageBase(labels, geometry);
    const Coord size = geometry.size;
    const std::int64_t plane = std::int64_t(size.x()) * size.y() * size.z() / size[axis];
    const int thick = int(std::clamp<std::int64_t>(
        (std::int64_t(1) << 25) / std::max<std::int64_t>(plane, 1), 1, size[axis]));
    for (int first = 0; first < size[axis]; first += thick) {
        checkInterrupt(interrupter, int(100.0 * first / size[axis]));
        const int count = std::min(thick, size[axis] - first);
        Coord lo = base, hi = base + size - Coord(1);
        lo[axis] = base[axis] + first;
        hi[axis] = base[axis] + first + count - 1;
        openvdb::tools::Dense<std::int32_t, Layout> dense(openvdb::CoordBBox(lo, hi), 0);
        openvdb::tools::copyToDense(labels, dense, /*serial=*/false);
        fn(first, count, dense.data());
    }
}

/// @brief Write the image's labels x fastest (then y, then z) as little-endian integers of
/// @a bytes bytes (1, 2 or 4; two's complement), negative labels as 0 if
/// @a negativeAsZero.
void writeLabelsLittleEndian(std::ostream& out, const openvdb::Int32Grid& labels,
                             const ImageGeometry& geometry, int bytes, bool negativeAsZero,
                             openvdb::util::NullInterrupter* interrupter);

/// @brief Fill @a out's temporary as a binary file: @a write(stream) writes the bytes.
/// @throw femo::IoError (naming the target) if it cannot be opened or written
template <typename Fn>
void writeBinary(const AtomicFile& out, Fn&& write) {
    std::ofstream f(out.path(), std::ios::binary | std::ios::trunc);
    if (!f) throw IoError(Subject::file(out.target()), "cannot write");
    errno = 0;  // writeFailure() names the write's own errno
    write(f);
    f.close();
    if (!f) throw IoError(Subject::file(out.target()), writeFailure());
}

/// Lookup from label id to a format's value (ids are small non-negative ints in practice).
struct LabelRemap {
    std::vector<std::int32_t> table;  ///< index = label
    std::int32_t missing = 0;         ///< value of a label beyond the table or negative
    std::int32_t operator()(std::int32_t label) const {
        return label >= 0 && label < std::int32_t(table.size()) ? table[label] : missing;
    }
    /// The remap as a conversion of n labels to values of type T (e.g. for hdf5::LabelRows);
    /// it refers to this remap.
    template <typename T>
    auto converter() const {
        return [this](const std::int32_t* labels, std::size_t n, T* values) {
            for (std::size_t i = 0; i < n; ++i) values[i] = static_cast<T>((*this)(labels[i]));
        };
    }
};

/// @brief Remap of @a ids (ascending) to firstIndex, firstIndex + 1, ...; every other label,
/// the outside (0) included, to @a outside.
LabelRemap makeRemap(const std::vector<int>& ids, std::int32_t outside, std::int32_t firstIndex);

/// The geometry block of reports and raw headers (dimensions, spacing, origin, direction): its
/// "direction_columns" lists the image axes i, j, k in LPS, as every femo "direction" does
/// (docs/design.md, File conventions).
nlohmann::json geometryJson(const ImageGeometry& geometry);

/// The materials block of reports and raw headers: id, tissue, density and stand-in; eps_r,
/// sigma and model too with a frequency (> 0).
nlohmann::json materialsJson(const std::vector<TissueProperties>& materials, double frequencyHz);

/// @a value with 7 significant digits, as the solvers' text inputs take it.
std::string formatNumber(double value);

}  // namespace femo::io::detail
