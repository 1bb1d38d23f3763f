/// @file hdf5_writer.h
/// @brief Internal to libfemo/io: the few HDF5 C-library calls the solver exports make
/// (gprMax, openEMS, MEEP), with RAII identifiers and every failure turned into a
/// femo::IoError naming the output file. libfemo links HDF5 privately: only io/ sources
/// include this header.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "libfemo/io/export_support.h"

namespace femo::io::hdf5 {

/// @brief An HDF5 identifier closed by its own close function (H5Fclose, H5Dclose, ...) when
/// it goes out of scope.
class Id {
  public:
    Id(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
    ~Id() {
        if (id_ >= 0 && close_) close_(id_);
    }
    Id(Id&& other) noexcept : id_(other.id_), close_(other.close_) { other.id_ = -1; }
    Id(const Id&) = delete;
    Id& operator=(const Id&) = delete;
    Id& operator=(Id&&) = delete;
    operator hid_t() const { return id_; }

  private:
    hid_t id_ = -1;
    herr_t (*close_)(hid_t) = nullptr;
};

/// @brief @a id, unless it is negative (an HDF5 failure).
/// @param path output file the error names
/// @param what what failed, e.g. "create dataspace" ("HDF5: cannot <what>")
/// @throw femo::IoError if @a id < 0
hid_t checkId(hid_t id, const std::string& path, const char* what);

/// @brief Throw femo::IoError(@a path, "HDF5: cannot <what>") if @a status is negative.
void checkStatus(herr_t status, const std::string& path, const char* what);

/// @brief A new (truncated) HDF5 file written at @a tempPath, the temporary of @a path.
/// Turns off HDF5's own error printing: failures are reported as femo::IoError only.
/// @throw femo::IoError if the file cannot be created
Id createFile(const std::string& tempPath, const std::string& path);

/// @brief The root group "/" of @a file.
Id openRoot(hid_t file, const std::string& path);

/// @brief A new group @a name (e.g. "/mesh") in @a file.
Id createGroup(hid_t file, const std::string& name, const std::string& path);

/// @brief Flush @a file to disk. @throw femo::IoError
void flush(hid_t file, const std::string& path);

/// @brief A dataset of @a dims in @a file. With @a compress (and deflate available) it is
/// chunked one slice of the first axis per chunk and deflated at level 1.
Id createDataset(hid_t file, const std::string& name, hid_t type, const std::vector<hsize_t>& dims,
                 bool compress, const std::string& path);

/// @brief Write rows [first, first + count) along the first axis of @a dataset, whose shape is
/// @a dims; @a data holds them contiguously in C order as @a memType.
void writeRows(hid_t dataset, hid_t memType, const std::vector<hsize_t>& dims, int first, int count,
               const void* data, const std::string& path);

/// @brief The shape of an image dataset in @a Layout's C order: (Nx, Ny, Nz) for LayoutZYX
/// (z fastest), (Nz, Ny, Nx) for LayoutXYZ (x fastest).
template <openvdb::tools::MemoryLayout Layout>
std::vector<hsize_t> imageDims(const ImageGeometry& g) {
    if constexpr (Layout == openvdb::tools::LayoutZYX)
        return {hsize_t(g.size.x()), hsize_t(g.size.y()), hsize_t(g.size.z())};
    else
        return {hsize_t(g.size.z()), hsize_t(g.size.y()), hsize_t(g.size.x())};
}

/// One dataset the labels stream into: @a convert(labels, n, values) turns a slab's n labels
/// into the dataset's values (of memory type @a memType).
template <typename T>
struct LabelRows {
    hid_t dataset;
    hid_t memType;
    std::function<void(const std::int32_t* labels, std::size_t n, T* values)> convert;
};

/// @brief Stream the image's labels into @a targets, datasets of shape imageDims<Layout>(g),
/// slab by slab along their first axis; each slab is written to every target in turn.
template <openvdb::tools::MemoryLayout Layout, typename T>
void writeLabelRows(const std::vector<LabelRows<T>>& targets, const openvdb::Int32Grid& labels,
                    const ImageGeometry& g, openvdb::util::NullInterrupter* interrupter,
                    const std::string& path) {
    const std::vector<hsize_t> dims = imageDims<Layout>(g);
    const int axis = Layout == openvdb::tools::LayoutZYX ? 0 : 2;
    std::vector<T> values;
    detail::forEachSlab<Layout>(
        labels, g, axis, interrupter, [&](int first, int count, const std::int32_t* slab) {
            const std::size_t n = std::size_t(count) * dims[1] * dims[2];
            values.resize(n);
            for (const auto& target : targets) {
                target.convert(slab, n, values.data());
                writeRows(target.dataset, target.memType, dims, first, count, values.data(), path);
            }
        });
}

/// @brief A 1-D, unchunked dataset @a name holding @a values.
void writeVector(hid_t file, const std::string& name, hid_t fileType, hid_t memType,
                 const std::vector<float>& values, const std::string& path);

/// @brief Attribute @a name of @a object: a 1-D array of @a values, or with @a scalar a scalar
/// holding values[0].
template <typename T>
void writeAttribute(hid_t object, const std::string& name, hid_t fileType, hid_t memType,
                    const std::vector<T>& values, const std::string& path, bool scalar = false) {
    const hsize_t n = values.size();
    Id space(checkId(scalar ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr), path,
                     "create attribute space"),
             H5Sclose);
    Id attribute(
        checkId(H5Acreate2(object, name.c_str(), fileType, space, H5P_DEFAULT, H5P_DEFAULT), path,
                ("create attribute " + name).c_str()),
        H5Aclose);
    checkStatus(H5Awrite(attribute, memType, values.data()), path,
                ("write attribute " + name).c_str());
}

/// @brief Scalar string attribute @a name of @a object: fixed length, null padded.
void writeStringAttribute(hid_t object, const std::string& name, const std::string& value,
                          const std::string& path);

}  // namespace femo::io::hdf5
