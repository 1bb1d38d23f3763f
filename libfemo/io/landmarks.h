/// @file landmarks.h
/// @brief Landmarks: femo's JSON form {"frame": {...}, "landmarks": {"name": [x,y,z]}} and
/// 3D Slicer markups (.mrk.json) fiducials; converted to LPS mm on read.
#pragma once

#include <openvdb/openvdb.h>

#include <map>
#include <string>

#include "libfemo/io/mesh_io.h"

namespace femo::io {

/// Named points in LPS mm.
struct Landmarks {
    std::map<std::string, openvdb::Vec3d> points;
    /// @brief The point named @a name.
    /// @throw femo::InvalidInput if absent (the message names the landmark)
    const openvdb::Vec3d& at(const std::string& name) const;
    bool has(const std::string& name) const { return points.count(name) != 0; }
};

/// Maternal landmark names (docs/design.md, File conventions).
inline constexpr const char* kMaternalLandmarks[] = {"femoral_head_left", "femoral_head_right",
                                                     "l3_l4_disc"};
/// The 22 fetal armature landmarks of the method, in the order of docs/design.md, File
/// conventions.
inline constexpr const char* kFetalLandmarks[] = {"cortex_center",
                                                  "c1",
                                                  "c7",
                                                  "t10",
                                                  "sacrum",
                                                  "bladder",
                                                  "humeral_head_l",
                                                  "elbow_l",
                                                  "wrist_l",
                                                  "metacarpus_l",
                                                  "humeral_head_r",
                                                  "elbow_r",
                                                  "wrist_r",
                                                  "metacarpus_r",
                                                  "femoral_head_l",
                                                  "knee_l",
                                                  "ankle_l",
                                                  "metatarsus_l",
                                                  "femoral_head_r",
                                                  "knee_r",
                                                  "ankle_r",
                                                  "metatarsus_r"};

/// @brief Read femo JSON landmarks (frame converted) or Slicer .mrk.json (LPS or RAS).
/// @param frameOverride if non-null, used instead of the file's "frame"
/// @throw femo::IoError (missing, bad JSON, no landmarks, non-numeric coordinates)
Landmarks readLandmarks(const std::string& path, const Frame* frameOverride = nullptr);

/// @brief Write landmarks in femo's JSON form (frame LPS mm), atomically. @a extra keys are
/// merged into the top-level object (e.g. "notes").
void writeLandmarks(const std::string& path, const Landmarks& landmarks,
                    const nlohmann::json& extra = nlohmann::json::object());

/// The file-metadata key under which a model.vdb carries its maternal landmarks (femo insert,
/// femo fat, femo posture), as a JSON object {name: [x, y, z]} in LPS mm.
inline constexpr const char* kMaternalLandmarksKey = "femo:maternal_landmarks";

/// @brief Store @a landmarks in a .vdb's file metadata under kMaternalLandmarksKey.
void storeModelLandmarks(openvdb::MetaMap& fileMetadata, const Landmarks& landmarks);

/// @brief The landmarks a model.vdb carries, or empty points if it has none.
/// @throw femo::IoError (subject: the file @a name) if the metadata is there but not valid
Landmarks modelLandmarks(const openvdb::MetaMap& fileMetadata, const std::string& name);

}  // namespace femo::io
