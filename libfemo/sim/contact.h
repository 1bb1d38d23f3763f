/// @file contact.h
/// @brief Penalty contact between the rigid uterofetal unit (UFU) and the body, from two sparse
/// level sets: the volume of the UFU that pokes out of the body and its gradient with respect to
/// the body's surface.
///
/// The method (Bibin et al., IEEE TBME) inserts a rigid UFU into a body and pushes the abdomen
/// out with penalty forces computed from the intersection volume, which it evaluated on the GPU
/// with layered depth images (Faure, Barbier, Allard, Falipou, "Image-based collision detection
/// and response between arbitrary volumetric objects", SCA 2008). Here both objects are
/// narrow-band OpenVDB level sets (negative inside) and the volume is a sparse integral on the
/// UFU's grid.
///
/// Intersection volume. With phi_u the UFU's signed distance, phi_b the body's, m the wall
/// margin (the UFU is dilated by m: the uterine wall and a layer of tissue must stay inside the
/// body) and H_eps a smoothed Heaviside,
///     Y = integral over space of H_eps(m - phi_u(x)) H_eps(phi_b(x)) dx,
/// the volume of the dilated UFU that lies outside the body. H_eps is the standard level-set
/// smoothed Heaviside (Osher & Fedkiw, "Level Set Methods and Dynamic Implicit Surfaces", 2003,
/// eq. 1.22; Zhao, Chan, Merriman, Osher, J. Comput. Phys. 127, 1996):
///     H_eps(s) = 0 for s < -eps, 1 for s > eps, 1/2 + s/(2 eps) + sin(pi s/eps)/(2 pi) between,
/// which makes Y a C1 function of the surfaces. Its derivative delta_eps = H_eps' is the raised
/// cosine (1 + cos(pi s/eps))/(2 eps), whose samples at spacing eps sum to 1/eps exactly for any
/// offset: with eps = one sample voxel (the default) the midpoint rule integrates a smoothed step
/// across an axis-aligned plane exactly, so the smoothing adds no lattice bias there. Y is summed
/// at the sample points inside the region phi_u < m + eps only (the UFU's inside voxels and
/// tiles and its exterior band), phi_b sampled trilinearly (openvdb::tools::BoxSampler) in world
/// space; beyond the body's narrow band phi_b is the band value with the background's sign.
///
/// Gradient. For a body surface point x_s with outward unit normal n_s, moving the surface
/// outward by a normal velocity v_n changes the volume of the region outside the body inside
/// the dilated UFU U by (Reynolds transport / Hadamard shape derivative: d/dt of the volume of a
/// region bounded in part by a moving surface is the integral of the normal velocity over the
/// part of the surface that bounds it)
///     dY/dt = - integral over (body surface inside U) of v_n dA.
/// The smoothed Y gives the same to O(eps^2): with phi_b a distance, d phi_b / dt = -v_n near the
/// surface and by the co-area formula dY/dt = -integral H_eps(m - phi_u) delta_eps(phi_b) v_n dx
/// = -integral over level sets s of phi_b of (integral H_eps(m - phi_u) v_n dA) delta_eps(s) ds,
/// the surface integral at s = 0 up to the curvature of the band. Discretised on surface samples
/// x_i with outward normals n_i and areas A_i (a mesh's vertices and their dual areas):
///     g_i = dY/dx_i = -A_i H_eps(m - phi_u(x_i)) n_i.
/// The penalty force of the method is f_i = -lambda Y g_i: it pushes the body's surface outward
/// where the UFU pokes out, and vanishes with Y.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <cstddef>
#include <vector>

namespace femo::sim {

/// Options of the contact evaluation.
struct ContactOptions {
    /// The UFU's outer level set is dilated by this (the wall margin), mm, >= 0.
    double marginMm = 10.0;
    /// Spacing of the integration lattice, mm (0 = the UFU grid's voxel). Any positive spacing:
    /// the lattice is the UFU's index lattice scaled about the voxel corners, each point
    /// counted once by the UFU node holding it, phi_u interpolated trilinearly unless the
    /// spacing is the UFU voxel (coarser lattices are cheaper and less accurate).
    double sampleVoxelMm = 0.0;
    /// Half width eps of the smoothed Heaviside, in sample voxels (> 0). 1 is exact across
    /// axis-aligned planes (see the file comment); larger values smooth Y more and bias it by
    /// O(eps^2 curvature).
    double heavisideWidthVoxels = 1.0;
};

/// The volume of the dilated UFU outside the body.
struct IntersectionVolume {
    double volumeMm3 = 0.0;         ///< Y, mm^3
    double sampleVoxelMm = 0.0;     ///< the integration lattice's spacing used, mm
    double heavisideWidthMm = 0.0;  ///< eps used, mm
    std::size_t samples = 0;        ///< lattice points in the dilated UFU (H_eps(m - phi_u) > 0)
    bool bandWidened = false;       ///< the UFU's exterior band was widened for the margin
};

/// Y and its gradient with respect to body surface samples.
struct ContactForces {
    IntersectionVolume volume;
    /// Per sample, g_i = dY/dx_i = -A_i H_eps(m - phi_u(x_i)) n_i, mm^2.
    std::vector<openvdb::Vec3d> gradient;
    /// Area of the body surface inside the dilated UFU, sum of A_i H_eps(m - phi_u(x_i)), mm^2
    /// (= -dY/dh for a uniform outward motion h of the whole surface).
    double overlapAreaMm2 = 0.0;
};

/// @brief Y: the volume of the UFU dilated by options.marginMm that lies outside the body.
/// TBB-parallel over the UFU's leaf nodes and inside tiles; the per-node sums are added in node
/// order, so the result does not depend on the number of threads.
/// @param ufu the UFU's level set (GRID_LEVEL_SET, negative inside, an isotropic linear
/// transform: any position and orientation). If its exterior band (its background) is
/// narrower than margin + eps + one voxel, a copy with a wide enough band is rebuilt first
/// (widenedForMargin()); pass a widened grid to avoid that cost on every call.
/// @param body the body's level set (same requirements, any voxel size)
/// @param options margin, lattice and smoothing
/// @param interrupter OpenVDB-style interrupter polled per node, may be null
/// @throw femo::InvalidInput a grid that is not a level set, has a non-positive background or a
/// non-linear or non-isotropic transform; a negative margin or sample voxel, a non-positive
/// Heaviside width
/// @throw femo::Interrupted
IntersectionVolume intersectionVolume(const openvdb::FloatGrid& ufu, const openvdb::FloatGrid& body,
                                      const ContactOptions& options,
                                      openvdb::util::NullInterrupter* interrupter);
/// @brief intersectionVolume() without an interrupter.
IntersectionVolume intersectionVolume(const openvdb::FloatGrid& ufu, const openvdb::FloatGrid& body,
                                      const ContactOptions& options = {});

/// @brief Y and its gradient g_i = dY/dx_i at body surface samples (see the file comment); the
/// penalty force of the method is f_i = -lambda Y g_i.
/// @param positions body surface samples, world mm (e.g. the body mesh's vertices)
/// @param normals their outward normals (normalised here; a zero normal gives g_i = 0)
/// @param areas the surface area each sample stands for, mm^2 (e.g. a third of the incident
/// triangles' areas)
/// @throw femo::InvalidInput as intersectionVolume(), or sample arrays of different sizes
/// @throw femo::Interrupted
ContactForces contactForces(const openvdb::FloatGrid& ufu, const openvdb::FloatGrid& body,
                            const std::vector<openvdb::Vec3d>& positions,
                            const std::vector<openvdb::Vec3d>& normals,
                            const std::vector<double>& areas, const ContactOptions& options = {},
                            openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief A copy of @a ufu whose exterior narrow band reaches at least margin + eps + one voxel
/// (onion rings solved by fast sweeping, openvdb::tools::dilateSdf; within 0.1 mm of the
/// exact distance 10-15 voxels out on a sphere, slightly long), or a plain copy if the band is
/// already that wide. A UFU built from shapes can instead be given that band at once
/// (shape::levelSetOfShape with a half width of (margin + eps) / voxel + 2), which is exact and
/// cheaper. Rigid motions of the UFU only change the grid's transform, so one widened grid serves a
/// whole simulation.
/// @throw femo::InvalidInput as intersectionVolume()
openvdb::FloatGrid::Ptr widenedForMargin(const openvdb::FloatGrid& ufu,
                                         const ContactOptions& options = {});

/// @brief The smoothed Heaviside H_eps(s) of the file comment (Osher & Fedkiw eq. 1.22).
double smoothedHeaviside(double s, double eps);

}  // namespace femo::sim
