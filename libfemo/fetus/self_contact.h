/// @file self_contact.h
/// @brief Self-contact of a skinned envelope, resolved on a level set: where skinning runs the
/// skin into itself (a limb folded onto the trunk, the chin onto the chest, the fused limbs of a
/// real segmentation), the posed fetus is the union of what the skinned skin encloses, its volume
/// is brought back to the rest volume, its organs are held inside it, and its mesh is extracted
/// from that level set, closed and free of self-intersections by construction.
///
/// Method.
/// 1. Volume offset. Skinning a fused segmentation stretches the shared skin over an opened
///    joint or crushes it on a closed one (femo's 30 WG phantom: -8 % to +10 %). Each vertex is
///    moved along its area-weighted normal by t w_v, the volume-preserving normal offset of
///    Desbrun, Meyer, Schroder & Barr ("Implicit fairing of irregular meshes using diffusion and
///    curvature flow", SIGGRAPH 1999, sec. 6) with a per-vertex weight w_v: its departure d_v from
///    the rigid motion of its dominant bone (where skinning distorted the skin), w = f + (1 - f)
///    d^2 / (d^2 + s^2) with the floor f over the whole skin. t solves V(t) = V_rest by Newton
///    steps on the mesh's enclosed volume, dV/dt = sum_v A_v w_v n_v . n_v (the first variation
///    of the volume, dV = integral of the normal velocity over the surface).
/// 2. Union. The offset mesh (self-intersecting where the skin overlaps) is converted to a
///    narrow-band level set by OpenVDB's mesh-to-volume, whose sign comes from a flood fill of
///    the exterior (Museth, "VDB", ACM TOG 32(3), 2013; OpenVDB tools/MeshToVolume.h): every
///    point enclosed by the skin is inside once, so an overlap counts once and a sheet buried in
///    the body leaves no surface.
/// 3. Exact volume. The union with the posed organs (the min of the level sets, the CSG union)
///    differs from the mesh's volume by the overlaps counted once and the organs' parts that
///    stick out: a uniform level-set offset delta = (V - V_rest) / A of the skin (Osher & Fedkiw,
///    "Level set methods and dynamic implicit surfaces", 2003, ch. 6: a constant normal speed
///    moves the zero set by delta), |delta| bounded by a voxel, makes it the rest volume; then
///    the organs are united with it, so none leaves the body and none is clipped.
/// 4. Closing. A pocket of the outside that the posed skin encloses is filled (OpenVDB's
///    extractEnclosedRegion); the level set is made a signed distance again by fast sweeping
///    from its zero crossings (Zhao, "A fast sweeping method for Eikonal equations", Math. Comp.
///    74, 2005; OpenVDB's sdfToSdf): behind a buried sheet its values were the small distances
///    to that sheet. The organs are united again (the sweep moves the crossing a little).
/// 5. Mesh. The envelope mesh is extracted from that level set (volumeToMesh); components that
///    enclose less than a voxel-sized speck (the sign of an offset skin folded inside out) are
///    removed from it and from the level set. The mesh is closed and free of self-intersections
///    as an iso-surface of one level set is; the report checks both on every face pair.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <Eigen/Geometry>
#include <array>
#include <cstddef>
#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/fetus/armature.h"
#include "libfemo/fetus/bone_heat.h"

namespace femo::fetus {

/// Options of resolveSelfContact() (defaults in brackets).
struct SelfContactOptions {
    /// Departure from the dominant bone's rigid motion at which the offset weight is half way
    /// from the floor to 1, mm, > 0 [2]: the blended skin of a fused joint moves 5-20 mm
    double distortionScaleMm = 2.0;
    /// Offset weight of the skin that moved rigidly, in [0, 1] [0.1]: the offset is spread a
    /// little over all the skin, not only where skinning distorted it
    double weightFloor = 0.1;
    /// Largest normal offset of a vertex, mm, > 0 [8]: t is bounded so that t w_v stays below
    /// it. The crushed joints of femo's 33 WG phantom under the flexed preset (-18 % of the
    /// volume skinned) take about 5 mm
    double maxOffsetMm = 8.0;
    /// Newton steps of t on the mesh volume at most [8]
    int newtonSteps = 8;
    /// A component of the resolved mesh enclosing less than this (besides the largest) is a speck
    /// of the conversion's sign where the offset skin folded inside out, and removed, mm^3 [1]
    double speckVolumeMm3 = 1.0;
};

/// What resolveSelfContact() did (PosedEnvelopeReport::selfContact).
struct SelfContactReport {
    bool resolved = false;         ///< ran (false: the identity pose, nothing to resolve)
    double volumeRestMl = 0.0;     ///< the target: the rest envelope's level-set volume, ml
    double volumeSkinnedMl = 0.0;  ///< enclosed by the skinned mesh (overlaps twice), ml
    double volumeChangeSkinnedPercent = 0.0;  ///< of the skinned mesh against the rest, %
    double volumeMl = 0.0;                    ///< of the resolved level set, ml
    double volumeChangePercent = 0.0;         ///< of the resolved level set against the rest, %
    double meshVolumeChangePercent = 0.0;     ///< of the resolved mesh against the rest, %
    /// Skin of the skinned mesh buried in the posed body (its faces more than half a voxel inside
    /// the union): the contact resolved, mm^2
    double contactAreaResolvedMm2 = 0.0;
    double offsetMm = 0.0;          ///< t: the normal offset where the weight is 1, mm
    double maxOffsetMm = 0.0;       ///< the largest |t w_v|, mm
    double uniformOffsetMm = 0.0;   ///< delta of step 3, mm (positive: inward)
    double organsAddedMl = 0.0;     ///< volume the organs added to the union (step 3), ml
    std::size_t specksRemoved = 0;  ///< components removed (SelfContactOptions::speckVolumeMm3)
    std::size_t vertices = 0;       ///< of the resolved mesh
    std::size_t faces = 0;
    bool closed = false;                    ///< the resolved mesh (analyzeMesh)
    int components = 0;                     ///< its connected components
    std::size_t selfIntersectingPairs = 0;  ///< of the whole resolved mesh (every face pair)
    double unionSeconds = 0.0;              ///< steps 1-3: the offset, the union, the organs
    double meshSeconds = 0.0;               ///< steps 4-5: the closing, the sweep, the mesh
    double checkSeconds = 0.0;              ///< the resolved mesh's topology and self-intersections
    double seconds = 0.0;                   ///< wall time
};

/// The posed envelope after resolveSelfContact().
struct SelfContactResult {
    openvdb::FloatGrid::Ptr levelSet;  ///< on the caller's transform, the half width 3 voxels
    TriangleMesh mesh;                 ///< extracted from it, outward
    SelfContactReport report;
};

/// @brief Resolve the self-contact of @a posed, the skinned @a rest (module comment).
/// @param posed the skinned envelope: rest's triangles, moved points; closed, outward
/// @param rest the envelope before skinning
/// @param weights its skin weights (SkinWeights::dominant gives each vertex's bone)
/// @param G the bone transforms @a posed was skinned with
/// @param xform the voxels of the result (the UFU's, uniform and linear)
/// @param restVolumeMm3 the volume to keep (the rest level set's), mm^3, > 0
/// @param inside level sets (the posed organs) that the result must enclose; any transform
/// @param options see SelfContactOptions
/// @throw femo::InvalidInput mismatched meshes or weights, bad options
/// @throw femo::Interrupted
SelfContactResult resolveSelfContact(const TriangleMesh& posed, const TriangleMesh& rest,
                                     const SkinWeights& weights,
                                     const std::array<Eigen::Isometry3d, kBoneCount>& G,
                                     const openvdb::math::Transform& xform, double restVolumeMm3,
                                     const std::vector<openvdb::FloatGrid::ConstPtr>& inside,
                                     const SelfContactOptions& options = {},
                                     openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::fetus
