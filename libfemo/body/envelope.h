/// @file envelope.h
/// @brief The whole-body envelope `femo body` makes and later stages start from: femo's
/// parametric body or a user's mesh, with its maternal landmarks, its level set (tissue 1,
/// "body") and the measurements of body.json.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <nlohmann/json.hpp>
#include <string>

#include "libfemo/body/parametric_body.h"
#include "libfemo/core/mesh.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"

namespace femo::body {

/// A checked body envelope, ready to be written.
struct Envelope {
    TriangleMesh mesh;                 ///< closed, outward, LPS mm
    MeshReport meshReport;             ///< its topology and volume
    io::Landmarks landmarks;           ///< femoral_head_left/right, l3_l4_disc
    openvdb::FloatGrid::Ptr levelSet;  ///< "body", tissue 1, femo metadata stamped
    nlohmann::json report;             ///< body.json: source, measures, landmarks, frame
    nlohmann::json landmarksExtra;     ///< extra keys of landmarks.json (source, trunk region)
};

/// @brief femo's parametric body (see parametric_body.h), checked and measured.
/// @throw femo::InvalidInput if a measure is out of range; femo::TopologyError if the surface
/// is not closed and outward; femo::Interrupted
Envelope parametricEnvelope(const BodyOptions& options,
                            openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief A user's body mesh in @a frame with its landmarks file, checked (closed, outward,
/// landmarks inside) and measured; its level set at @a voxelMm.
/// @throw femo::IoError if a file cannot be read; femo::TopologyError if the mesh is not closed
/// and outward; femo::InvalidInput if a landmark is missing or outside the body
Envelope meshEnvelope(const std::string& meshPath, const io::Frame& frame,
                      const std::string& landmarksPath, double voxelMm = 2.5);

}  // namespace femo::body
