/// @file image_io.h
/// @brief Medical images (NIfTI .nii/.nii.gz, NRRD .nrrd/.seg.nrrd, MetaImage .mha/.mhd)
/// <-> sparse OpenVDB grids, through ITK, with origin, spacing and direction kept exactly.
///
/// ITK is confined to image_io.cpp (its headers are slow to compile).
#pragma once

#include <openvdb/openvdb.h>

#include <string>

#include "libfemo/core/transform.h"

namespace femo::io {

/// What a file holds, without reading its voxels into a grid.
struct ImageInfo {
    ImageGeometry geometry;
    std::string componentType;  ///< "uint8", "int16", "float", ...
    int components = 1;
    bool integer = false;  ///< integer pixels (a label map candidate)
};

/// @brief Header of an image file.
/// @throw femo::IoError if missing, unreadable or not 3-D
ImageInfo probeImage(const std::string& path);

/// @brief Read an integer image as a label map: Int32Grid "labels", background 0, the image's
/// transform, metadata femo:image_size.
/// @param allowEmpty if false, an image with no non-zero voxel is an error
/// @throw femo::IoError (unreadable, truncated, not integer, multi-component);
///        femo::InvalidInput (no labels)
openvdb::Int32Grid::Ptr readLabelImage(const std::string& path, bool allowEmpty = false);

/// @brief Read any scalar image as a FloatGrid named "image" (background 0, zero voxels
/// inactive) with the image's transform and femo:image_size.
openvdb::FloatGrid::Ptr readIntensityImage(const std::string& path);

/// @brief Write a label map over @a geometry (dense, streamed out). The pixel type is the
/// smallest of uint8/int16/int32 that holds the labels. Atomic.
void writeLabelImage(const std::string& path, const openvdb::Int32Grid& labels,
                     const ImageGeometry& geometry);

/// @brief True for extensions ITK reads here (.nii, .nii.gz, .nrrd, .nhdr, .mha, .mhd).
bool isImagePath(const std::string& path);

}  // namespace femo::io
