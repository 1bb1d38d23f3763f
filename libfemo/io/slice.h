/// @file slice.h
/// @brief 2-D pictures of a label grid, image or level set through an anatomical plane.
///
/// Display convention (radiological): patient left on the picture's right, anterior at the
/// top of axial views, superior at the top of coronal and sagittal views, anterior on the
/// left of sagittal views.
#pragma once

#include <openvdb/openvdb.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "libfemo/core/tissue.h"

namespace femo::io {

enum class SliceAxis { Axial, Coronal, Sagittal };

/// @brief "axial", "coronal" or "sagittal". @throw femo::InvalidInput ("axis") otherwise
SliceAxis parseSliceAxis(const std::string& name);

/// A sampled plane.
struct Slice {
    int width = 0, height = 0;
    double pixelMm = 1.0;           ///< pixel size, mm
    double atMm = 0.0;              ///< world coordinate of the plane along its normal axis
    std::vector<float> values;      ///< raw values (label ids, distances, intensities)
    std::vector<std::uint8_t> rgb;  ///< display colours
    bool labels = false;            ///< values are label ids
};

/// @brief Sample @a grid (Int32Grid labels, FloatGrid level set or intensity) through the plane
/// normal to @a axis at world coordinate @a atMm (default: centre of the grid's extent).
/// Labels take the tissue table's colours (nearest voxel); floats are trilinear.
/// @throw femo::InvalidInput if the plane misses the grid or the grid is empty
Slice sliceGrid(const openvdb::GridBase& grid, SliceAxis axis, std::optional<double> atMm,
                const TissueTable& tissues);

/// @brief Load @a path (.vdb: grid @a gridName, else "labels", else the first; or an image)
/// and slice it.
Slice sliceFile(const std::string& path, SliceAxis axis, std::optional<double> atMm,
                const TissueTable& tissues, const std::string& gridName = "");

/// @brief Refuse a slice file name other than .png or .exr.
/// @throw femo::InvalidInput (@a path) for another extension
void checkSlicePath(const std::string& path);

/// @brief Write a slice as PNG (colours) or EXR (float values), by extension.
/// @throw femo::InvalidInput as checkSlicePath(); femo::IoError if it cannot be written
void writeSlice(const std::string& path, const Slice& slice);

}  // namespace femo::io
