/// @file limits.h
/// @brief How much a file may claim before femo allocates for it. A header is data: an image
/// that says it has 100000^3 voxels, a PLY that says it has 4 billion faces or a .vdb whose grid
/// spans absurd bounds is refused with one line instead of exhausting memory (or, worse, being
/// half read). The defaults fit this project's 24 GB machines with room to spare; the
/// environment can raise or lower them for a run.
#pragma once

#include <cstdint>
#include <string>

namespace femo {

/// Limits on what one input may claim.
struct ResourceLimits {
    /// Voxels of one image, or of the bounding box of one grid's active voxels (the dense
    /// exports allocate that box). Default 2^32 (a 0.5 mm whole-body box is about 2^31).
    /// Environment: FEMO_MAX_VOXELS.
    std::uint64_t maxVoxels = std::uint64_t{1} << 32;
    /// Vertices, or faces, of one mesh. Default 2^28 (the default body has 2^19 faces).
    /// Environment: FEMO_MAX_MESH_ELEMENTS.
    std::uint64_t maxMeshElements = std::uint64_t{1} << 28;
};

/// @brief The limits in force: the defaults, overridden by FEMO_MAX_VOXELS and
/// FEMO_MAX_MESH_ELEMENTS (positive integers) when set, or by setResourceLimits().
/// @throw femo::InvalidInput (a Subject::parameter: the variable's name) for a variable that is not
/// a positive integer
ResourceLimits resourceLimits();

/// @brief Replace the limits in force (tests, the fuzz targets).
void setResourceLimits(const ResourceLimits& limits);

/// @brief Throw unless @a count voxels are within the limit.
/// @param file named in the error
/// @param what what claims them, e.g. "the header" or "grid 'labels'"
/// @throw femo::InvalidInput "<what> claims N voxels, more than the limit of M (FEMO_MAX_VOXELS)"
void checkVoxelCount(const std::string& file, std::uint64_t count, const std::string& what);

/// @brief The same for the vertices or faces of a mesh (FEMO_MAX_MESH_ELEMENTS).
void checkMeshElementCount(const std::string& file, std::uint64_t count, const std::string& what);

/// @brief @a a * @a b, saturating at UINT64_MAX instead of wrapping.
std::uint64_t saturatingProduct(std::uint64_t a, std::uint64_t b);

/// @brief The product of @a nx * @a ny * @a nz, saturating at UINT64_MAX instead of wrapping
/// (a header's dimensions multiplied without overflow). Negative dimensions count as 0.
std::uint64_t voxelProduct(std::int64_t nx, std::int64_t ny, std::int64_t nz);

}  // namespace femo
