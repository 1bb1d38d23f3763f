/// @file sampling.h
/// @brief Boundary point samples of a label mask in world coordinates (section IV, step 1).
///
/// A label map voxel is a box of the image's affine map (anisotropic, possibly oblique). Every
/// face shared by an inside voxel and an outside voxel yields one sample at the face centre,
/// with the face's outward world normal, its area and a confidence weight. On a 1 x 1 x 4 mm
/// map the centre of a lateral (1 x 4 mm) face lies at the slice centre, where the label map is
/// accurate to the in-plane pixel; the centre of a face between slices is only known to within
/// the slice thickness. The weight area / spacing^2 is the area times the inverse variance of a
/// crossing uniformly distributed between the two voxel centres (variance spacing^2 / 12, the
/// constant dropped), so accurate samples count more in the moving-least-squares fits.
#pragma once

#include <openvdb/openvdb.h>

#include <cstdint>
#include <set>
#include <vector>

namespace femo::surface {

/// Oriented point samples with per-sample weights (world coordinates, mm).
struct PointSamples {
    std::vector<openvdb::Vec3d> points;
    std::vector<openvdb::Vec3d> normals;    ///< unit, outward (face normals until re-estimated)
    std::vector<openvdb::Vec3d> reference;  ///< outward reference (the source face's normal)
    std::vector<float> weights;             ///< relative weight of each sample in the fits
    std::vector<float> areas;               ///< surface area each sample stands for, mm^2
    std::size_t size() const { return points.size(); }
    bool empty() const { return points.empty(); }
    /// Keep the samples whose flag is true (order preserved).
    void keep(const std::vector<char>& flags);
};

/// Options of the boundary sampling.
struct SamplingOptions {
    /// Weight samples by area / spacing^2 (true, default) or by area only (false).
    bool confidenceWeights = true;
};

/// @brief Samples at the centres of the boundary faces of @a mask (active = inside), in the
/// world coordinates of the mask's transform. Faces towards voxels outside the image are
/// ordinary boundary faces, so a mask touching the image border yields a closed sampling.
/// TBB-parallel over leaf nodes; the result does not depend on the thread count.
PointSamples sampleBoundary(const openvdb::BoolGrid& mask, const SamplingOptions& options = {});

/// @brief Merges the boundary-face samples of @a faces (from sampleBoundary on a mask with
/// transform @a transform) whose face is smaller than the largest face into blocks of about
/// the largest face's area: on a 1 x 1 x 4 mm map, the 1 x 1 mm faces between slices in 2 x 2
/// blocks. Why: those faces are 4 times denser than the 1 x 4 mm lateral ones and, by the
/// confidence weights, carry 1/64 of their weight each, yet they make two thirds of the samples
/// of a rounded tissue; every later step costs per sample. A merged sample sits at the mean of
/// its faces' centres with the sum of their weights and areas, so the weighted MLS sums change
/// only at second order in the block size over the support. Blocks are aligned to index
/// multiples of their size (a power of two up to 8, so never across a leaf); the output is
/// sorted by block (faces summed in input order). An isotropic map is returned unchanged.
PointSamples mergeSmallFaces(const PointSamples& faces, const openvdb::math::Transform& transform);

/// @brief Mask of the voxels whose label is in @a labels (same transform as @a labelMap).
openvdb::BoolGrid::Ptr labelSetMask(const openvdb::Int32Grid& labelMap,
                                    const std::set<int>& labels);

/// @brief True if an active voxel of @a mask lies on the border of the image: the index box
/// [0, femo:image_size - 1] of @a labelMap if it has that metadata, else the bounding box of its
/// active voxels.
bool touchesImageBorder(const openvdb::BoolGrid& mask, const openvdb::Int32Grid& labelMap);

/// @brief {smallest, largest} world length of the three index axes of @a transform, mm.
openvdb::Vec2d spacingRange(const openvdb::math::Transform& transform);

}  // namespace femo::surface
