/// @file moved_mesh_level_set.h
/// @brief The narrow-band level set of a closed mesh after some of its vertices moved, recomputed
/// only near the faces that moved.
///
/// A narrow-band value is the signed distance to the nearest face within the band. Where no
/// face within reach moved, it is unchanged; so only the voxels within the band (plus a voxel)
/// of a moved face, at its old or its new place, are recomputed. Their distances come from
/// OpenVDB's mesh-to-volume conversion (unsigned, with the closest-face index) of the faces
/// that can be nearest to them, and their signs from the angle-weighted pseudonormal of the
/// closest feature (face, edge or vertex) of that face, which decides inside and outside exactly
/// for a closed, consistently oriented manifold (Bærentzen & Aanæs, "Signed distance computation
/// using the angle weighted pseudonormal", IEEE TVCG 11(3), 2005). The inactive values (inside
/// -background, outside +background) follow by OpenVDB's signed flood fill, as after a full
/// conversion. Cost: the moved part of the surface, not the whole, which is what a deformation of
/// one region of a whole-body envelope needs (the insertion moves about a seventh of its faces).
#pragma once

#include <openvdb/openvdb.h>

#include <cstddef>

#include "libfemo/core/mesh.h"

namespace femo {

/// What levelSetOfMovedMesh() did.
struct MovedMeshLevelSetReport {
    std::size_t movedFaces = 0;        ///< faces with a vertex that moved
    std::size_t recomputedFaces = 0;   ///< faces converted to find the new distances
    std::size_t recomputedVoxels = 0;  ///< voxels whose value was recomputed
    bool wholeMesh = false;            ///< converted whole (most faces moved)
};

/// Options of levelSetOfMovedMesh().
struct MovedMeshLevelSetOptions {
    /// Convert the whole mesh instead (levelSetFromMesh) when more than this fraction of the
    /// faces moved: the partial conversion's bookkeeping then no longer pays.
    double wholeMeshFraction = 0.5;
};

/// @brief The level set of @a after, the mesh @a before with some vertices moved, from
/// @a levelSet, the level set of @a before (levelSetFromMesh, or the same values).
/// @param levelSet GRID_LEVEL_SET on a uniform linear transform; the band half width is its
/// background over its voxel size
/// @param before, after the same faces; only vertex positions may differ. Both closed,
/// consistently oriented manifolds (the pseudonormal sign needs it).
/// @return a new grid on @a levelSet's transform, with its name and metadata
/// @throw femo::InvalidInput when the meshes' faces or vertex counts differ, or @a levelSet is
/// not a level set on a uniform transform
openvdb::FloatGrid::Ptr levelSetOfMovedMesh(const openvdb::FloatGrid& levelSet,
                                            const TriangleMesh& before, const TriangleMesh& after,
                                            const MovedMeshLevelSetOptions& options = {},
                                            MovedMeshLevelSetReport* report = nullptr);

}  // namespace femo
