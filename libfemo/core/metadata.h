/// @file metadata.h
/// @brief Metadata keys femo puts on grids and files (docs/design.md, Frames and data model).
#pragma once

#include <openvdb/openvdb.h>

#include <string>

namespace femo {

namespace meta {
inline constexpr const char* kTissueId = "femo:tissue_id";    ///< int32
inline constexpr const char* kPriority = "femo:priority";     ///< int32
inline constexpr const char* kUnits = "units";                ///< string, "mm"
inline constexpr const char* kVersion = "femo:version";       ///< string
inline constexpr const char* kImageSize = "femo:image_size";  ///< vec3i, label-map dimensions
inline constexpr const char* kSource = "femo:source";         ///< string, what produced the grid
inline constexpr const char* kVoxelMm = "femo:voxel_mm";      ///< double, the grid's voxel, mm
}  // namespace meta

/// femo's version string.
/// @brief Set @a key of @a meta to @a value, replacing what it held (MetaMap::insertMeta keeps
/// an existing key's type and refuses another).
inline void replaceMeta(openvdb::MetaMap& meta, const std::string& key,
                        const openvdb::Metadata& value) {
    meta.removeMeta(key);
    meta.insertMeta(key, value);
}

inline std::string version() {
    return FEMO_VERSION;
}

/// @brief Stamp units and version on a grid (every femo grid carries them).
inline void stampCommonMetadata(openvdb::GridBase& grid) {
    grid.insertMeta(meta::kUnits, openvdb::StringMetadata("mm"));
    grid.insertMeta(meta::kVersion, openvdb::StringMetadata(version()));
}

/// @brief Stamp a tissue's id and priority (and units/version) on a grid.
inline void stampTissueMetadata(openvdb::GridBase& grid, int tissueId, int priority) {
    stampCommonMetadata(grid);
    grid.insertMeta(meta::kTissueId, openvdb::Int32Metadata(tissueId));
    grid.insertMeta(meta::kPriority, openvdb::Int32Metadata(priority));
}

/// @brief Tissue id carried by a grid, or @a fallback.
inline int tissueIdOf(const openvdb::GridBase& grid, int fallback = -1) {
    if (auto m = grid.getMetadata<openvdb::Int32Metadata>(meta::kTissueId)) return m->value();
    return fallback;
}

}  // namespace femo
