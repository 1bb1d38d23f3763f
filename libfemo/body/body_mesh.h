/// @file body_mesh.h
/// @brief A whole-body envelope from a user's mesh (MakeHuman, DAZ, Blender exports): loaded in
/// a declared frame, checked (closed, outward, landmarks inside) and measured (height, girths,
/// volume).
#pragma once

#include <openvdb/openvdb.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/core/error.h"
#include "libfemo/core/mesh.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"

namespace femo::body {

/// A checked body envelope in LPS mm.
struct BodyMesh {
    TriangleMesh mesh;
    MeshReport report;
    io::Landmarks landmarks;
};

/// @brief Generalised winding number of a closed mesh at @a p (1 inside, 0 outside; Jacobson
/// et al. 2013, solid angles by van Oosterom & Strackee 1983).
double windingNumber(const TriangleMesh& mesh, const openvdb::Vec3d& p);

/// @brief Load @a meshPath in @a frame and @a landmarksPath (its own "frame" if it has one,
/// else @a frame), and check them.
/// @throw femo::TopologyError if the mesh is open, non-manifold, inconsistently oriented or
/// inside-out; femo::InvalidInput if a required landmark is missing or outside the body
BodyMesh loadBodyMesh(const std::string& meshPath, const io::Frame& frame,
                      const std::string& landmarksPath);

/// @brief Check @a mesh (closed, outward) and that every landmark is inside it.
/// @param subject what the errors name: the mesh file, or the object the mesh was made for
void checkBody(const TriangleMesh& mesh, const io::Landmarks& landmarks, const Subject& subject);

/// @brief Height, volume, girths (chest 0.72 H, waist 0.62 H, hip 0.50 H, thigh 0.43 H above
/// the soles), bounds and topology of a body mesh, for body.json.
nlohmann::json measureBody(const TriangleMesh& mesh, const MeshReport& report);

}  // namespace femo::body
