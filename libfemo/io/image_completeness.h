/// @file image_completeness.h
/// @brief Whether an image file holds every byte its header promises: ITK reads a NIfTI, NRRD
/// or MetaImage file cut short (a partial download or copy) as an image padded with zeros, or
/// prints a warning and goes on; femo refuses it instead (a silent wrong answer is worse).
#pragma once

#include <cstdint>
#include <string>

namespace femo::io {

/// @brief Check that @a path (NIfTI-1/2 .nii/.nii.gz/.hdr+.img, NRRD .nrrd/.nhdr with raw or
/// gzip data, MetaImage .mha/.mhd, raw or zlib-compressed) holds the @a imageBytes of voxel
/// data its header declares: the raw payload is long enough, a compressed one inflates to the
/// full size without running out. Encodings femo does not check (NRRD ascii/hex/bzip2, MetaImage
/// file lists) pass.
/// @throw femo::IoError "truncated: ... of ... bytes of image data" or "corrupt compressed data"
void requireCompleteImage(const std::string& path, std::uint64_t imageBytes);

/// @brief Refuse, before ITK reads it, a header that would make ITK abort or hang: a NIfTI file
/// (.nii, .nii.gz, .hdr) whose voxel sizes, quaternion, offsets or affine rows are not finite
/// or above 1e15 (ITK's orientation code aborts the process in vnl's SVD), a MetaImage
/// (.mha, .mhd) whose NDims is not an integer from 1 to 10 (MetaIO loops for ever on a negative
/// one) or whose text header holds a control byte (MetaIO then misreads the data's size).
/// Other files pass.
/// @throw femo::IoError "the NIfTI header's <field> is not finite" / "is out of range",
/// "the MetaImage header's NDims '<value>' is not 1 to 10", "the MetaImage header holds a
/// binary byte"
void requireParsableHeader(const std::string& path);

}  // namespace femo::io
