/// @file isosurface_stuffing.h
/// @brief Tetrahedral meshing of an implicit domain by isosurface stuffing (Labelle & Shewchuk,
/// "Isosurface stuffing: fast tetrahedral meshes with good dihedral angles", ACM TOG 26(3),
/// SIGGRAPH 2007), on the uniform body-centred cubic (BCC) lattice over a sparse set of cells.
///
/// The domain is {x : f(x) < 0}. The lattice has a node at every corner and every centre of the
/// cubes of edge h; its tetrahedra join two face-adjacent centres with an edge of their shared
/// face (4 per face). "Long" (black) edges join two corners or two centres (length h), "short"
/// (red) edges a centre and a corner (sqrt(3)/2 h). The steps of the paper:
///  1. f at every node; a cut point on every edge whose end values have strictly opposite
///     signs, where f = 0 (linear guess refined by Illinois regula falsi on f).
///  2. Warping: a node v with a cut point c on an incident edge e such that |c - v| <
///     alpha |e| (alpha_long or alpha_short by the edge's kind) moves to the nearest such cut
///     point and its value becomes 0; the cut points of its edges disappear.
///  3. Every lattice tetrahedron with a negative node is kept whole if it has no positive
///     node, and otherwise cut by the stencils of the paper's figure 3 (one to three output
///     tetrahedra); tetrahedra with no negative node are dropped (all-zero ones are kept when
///     f < 0 at their centroid).
/// Quadrilateral faces of the stencils (two inside nodes and two cut points) are split by the
/// diagonal through the deeper inside node (smaller f, ties by index): a rule that depends only
/// on the face, so face-adjacent tetrahedra agree, and that never asks for the twisted prism
/// that cannot be split (Dompierre et al., "How to subdivide pyramids, prisms and hexahedra
/// into tetrahedra", IMR 1999). The paper instead picks the diagonal by the parity of the
/// lattice edge; its angle bounds (10.7 to 164.8 degrees for alpha_long = 0.24999 and
/// alpha_short = 0.41189, its table 1) are proved for that rule, so tetQuality() reports what
/// this one reaches.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <functional>

#include "libfemo/sim/tet_mesh.h"

namespace femo::sim {

/// Options of isosurfaceStuffing().
struct StuffingOptions {
    double latticeMm = 6.0;       ///< cube edge h of the BCC lattice, mm (> 0)
    double alphaLong = 0.24999;   ///< warp threshold of long edges (the paper's safe value)
    double alphaShort = 0.41189;  ///< warp threshold of short edges (the paper's safe value)
    int rootIterations = 4;       ///< regula-falsi refinements of each cut point
};

/// What isosurfaceStuffing() returns.
struct StuffingResult {
    TetMesh mesh;              ///< the tetrahedra of the domain, positively oriented
    std::vector<float> value;  ///< f at each output vertex (0 on the boundary)
    std::size_t cells = 0;     ///< BCC cubes considered
    std::size_t latticeNodes = 0;
    std::size_t warpedNodes = 0;
    std::size_t cutPoints = 0;   ///< cut points that became vertices
    std::size_t degenerate = 0;  ///< output tetrahedra of zero volume (dropped)
};

/// A thread's evaluator of f (negative inside): makeSampler() is called once per thread task,
/// so each evaluator may hold its own grid accessors.
using FieldSampler = std::function<double(const openvdb::Vec3d&)>;
using FieldSamplerFactory = std::function<FieldSampler()>;

/// @brief Tetrahedralise {f < 0} within the cubes that touch the active voxels of @a region
/// (its active voxels and tiles, in world space, must cover the domain), dilated by
/// one cube. TBB-parallel; deterministic (the same mesh for any thread count).
/// @throw femo::InvalidInput for options out of range or an empty region; femo::Interrupted
StuffingResult isosurfaceStuffing(const FieldSamplerFactory& makeSampler,
                                  const openvdb::BoolGrid& region,
                                  const StuffingOptions& options = {},
                                  openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::sim
