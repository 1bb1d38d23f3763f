/// @file poisson.h
/// @brief Screened Poisson surface reconstruction, sparse on a VDB band (section IV, step 4,
/// for samplings with holes).
///
/// Kazhdan & Hoppe, "Screened Poisson surface reconstruction", ACM TOG 32(3), 2013, discretised
/// on a sparse VDB topology instead of an octree. The indicator chi (1 inside, 0 outside)
/// minimises
///     E(chi) = sum over grid faces  D^3 ((chi_j - chi_i) / D - V_f)^2
///            + sum over samples     (alpha a_s / D) (chi(p_s) - 1/2)^2,
/// where D is the voxel size, V the vector field -sum a_s n_s delta(x - p_s) splatted on the
/// faces of a staggered (MAC) grid with trilinear weights (the gradient of the indicator),
/// chi(p) the trilinear interpolation of the voxel values and a_s the area of sample s. The
/// domain is the set of voxels within @c bandVoxels of a sample; its boundary is a natural
/// (Neumann) boundary, which holds for a smooth indicator, constant away from the samples. The
/// normal equations (7-point Laplacian plus the 27-point screening term, symmetric positive
/// definite as soon as every component holds a sample) are solved by Eigen's conjugate
/// gradients from the tangent-plane indicator of the nearest sample. OpenVDB's
/// tools::poisson::solve is not used as the linear solver because its 7-point stencil matrix
/// cannot hold the screening term's 27-point coupling; its createIndexTree numbers the VDB
/// voxels. Holes of the sampling narrower than the band are closed by the smooth indicator.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include "libfemo/surface/sampling.h"

namespace femo::surface {

/// Options of the screened Poisson reconstruction.
struct PoissonOptions {
    double voxelMm = 1.0;         ///< voxel size D of the indicator grid, mm
    int bandVoxels = 6;           ///< domain: voxels within this many voxels of a sample
    double screening = 4.0;       ///< alpha (Kazhdan & Hoppe's default)
    double tolerance = 1e-6;      ///< relative residual of the conjugate gradients
    int maxIterations = 3000;     ///< conjugate-gradient iterations
    double outputVoxelMm = 0.5;   ///< voxel size of the returned level set
    float halfWidthVoxels = 3.f;  ///< its narrow band, voxels
};

/// What the solve did.
struct PoissonStats {
    std::size_t unknowns = 0;
    int iterations = 0;
    double residual = 0.0;
};

/// @brief Level set (negative inside, isotropic transform of options.outputVoxelMm) of the
/// chi = 1/2 surface of the screened Poisson indicator of @a samples (oriented normals, areas).
/// @throw femo::InvalidInput if there are no samples, or naming "voxelMm" if it is not
/// positive; femo::SolverError if the conjugate gradients fail (residual above 1e-3);
/// femo::Interrupted
openvdb::FloatGrid::Ptr screenedPoisson(const PointSamples& samples,
                                        const PoissonOptions& options = {},
                                        PoissonStats* stats = nullptr,
                                        openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::surface
