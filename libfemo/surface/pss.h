/// @file pss.h
/// @brief Moving-least-squares point set surfaces: the simple PSS and the Hermite PSS
/// (section IV, step 2).
///
/// Kernel: Wendland's compactly supported C2 function w(t) = (1 - t/h)^4 (4 t/h + 1) for t < h
/// (Wendland, "Piecewise polynomial, positive definite and compactly supported radial functions
/// of minimal degree", Adv. Comput. Math. 4, 1995), times each sample's weight a_i.
///
/// With w_i = a_i w(|q - p_i|) and W = sum w_i:
///  - weighted normal         n(q) = normalize(sum w_i n_i)
///  - simple PSS centre       a(q) = sum w_i p_i / W           (Adamson & Alexa, "Approximating and
///                                     intersecting surfaces from points", SGP 2003)
///  - Hermite PSS centre      h(q) = sum w_i (q - n_i n_i.(q - p_i)) / W, the weighted centre of
///                                     the projections of q on the samples' tangent planes
///                                     (Alexa & Adamson, "Interpolatory point set surfaces -
///                                     convexity and Hermite data", ACM TOG 28(2), 2009)
///  - centre                  c(q) = (1 - lambda) a(q) + lambda h(q),  lambda = hermite in [0, 1]
///  - implicit surface        f(q) = n(q) . (q - c(q))   (> 0 outside, approximately the signed
///                                     distance near the surface)
/// The projection q <- q - f(q) n(q) is iterated at most maxSteps times or until |f| < epsilon.
/// Domain test: q is in the surface's domain only if at least minNeighbours samples lie within
/// the support, so the implicit surface grows no sheets away from the data.
/// Normal-compatible neighbourhoods (as in robust MLS variants, e.g. Oztireli, Guennebaud & Gross,
/// "Feature preserving point set surfaces based on non-linear kernel regression", CGF 28(2),
/// 2009, and Guennebaud & Gross's APSS): a sample contributes only if n_i . n_0 > normalCos,
/// n_0 the normal of the sample nearest to q, so the opposite sides of a thin layer (placenta,
/// uterine wall, a 7 mm shell) are not averaged into one surface.
///
/// On curved surfaces the simple centre lies inside by about E[d^2] H (points below the tangent
/// plane), the Hermite centre outside by about the same amount (tangent planes above the surface),
/// so lambda = 1/2 cancels the first-order curvature bias; the benchmark measures all three.
#pragma once

#include <openvdb/openvdb.h>

#include <cstdint>
#include <vector>

#include "libfemo/core/wendland.h"
#include "libfemo/surface/normals.h"
#include "libfemo/surface/sampling.h"

namespace femo::surface {

/// Parameters of the MLS surface. The defaults are `femo mesh`'s (ReconstructOptions::pss).
struct PssParameters {
    double support = 10.0;  ///< Wendland support h, mm (> 0)
    /// lambda: 0 = simple PSS, 1 = Hermite PSS, in between interpolates; 0.5 cancels their
    /// opposite curvature biases (see above) and gives the lowest RMS distance on the analytic
    /// shapes of bench_surface (see docs/performance.md).
    double hermite = 0.5;
    int maxSteps = 5;       ///< projection iterations (>= 1)
    float epsilon = 1e-3f;  ///< projection stops when |f| is below this, mm
    int minNeighbours = 6;  ///< domain test: samples needed within the support
    /// Normal-compatible neighbourhoods: only samples whose normal makes a cosine above this with
    /// the normal of the sample nearest to q contribute (-1 = all samples). Keeps the two sides
    /// of a layer thinner than the support apart (their normals are opposite).
    double normalCos = 0.5;
};

/// Wendland's C2 kernel (1 - t/h)^4 (4 t/h + 1) on [0, h) (core/wendland.h), of the SQUARED
/// distance.
inline double wendland(double squaredDistance, double h) {
    return wendlandC2(std::sqrt(squaredDistance) / h);
}

/// @brief The candidate samples of a block of queries, copied into float arrays (structure of
/// arrays, padded to a multiple of 4 with zero-weight far-away entries) so that the kernel sums
/// run four samples per SSE instruction.
struct SampleBlock {
    std::vector<float> px, py, pz, nx, ny, nz, a;
    std::size_t count = 0;  ///< real entries (before padding)
    void clear();
    void push(const openvdb::Vec3d& p, const openvdb::Vec3d& n, float weight);
    void pad();
};

/// @brief The MLS implicit surface of a set of oriented, weighted samples.
/// The samples must outlive the surface.
class PointSetSurface {
  public:
    /// Local frame of the surface seen from a query point.
    struct Local {
        openvdb::Vec3d centre{0.0};  ///< c(q)
        openvdb::Vec3d normal{0.0};  ///< n(q), unit
        double value = 0.0;          ///< f(q)
        int neighbours = 0;          ///< samples within the support
        bool inDomain = false;       ///< domain test passed
    };

    /// @throw femo::InvalidInput naming the parameter ("support", "hermite", "maxSteps") if the
    /// support is not positive, lambda is outside [0, 1] or maxSteps is below 1
    PointSetSurface(const PointSamples& samples, const PssParameters& parameters);

    /// @brief f, c and n at @a q (kD-tree query of the support).
    Local evaluate(const openvdb::Vec3d& q) const;
    /// @brief Same, over the samples of @a block (a superset of the samples within the support
    /// of q, gathered once for a group of queries with gather()).
    Local evaluate(const openvdb::Vec3d& q, const SampleBlock& block) const;
    /// @brief Copy the samples within @a radius of @a centre into @a block (padded).
    void gather(const openvdb::Vec3d& centre, double radius, SampleBlock& block) const;
    /// @brief Indices of the samples within @a radius of @a centre.
    void gather(const openvdb::Vec3d& centre, double radius, std::vector<std::uint32_t>& out) const;
    /// @brief Keep the entries of @a from within @a radius of @a centre in @a to (padded).
    static void filter(const SampleBlock& from, const openvdb::Vec3d& centre, double radius,
                       SampleBlock& to);
    /// @brief Project @a q on the surface (in place).
    /// @param steps if non-null, receives the number of steps taken
    /// @return false if q left the domain (q is then unchanged)
    bool project(openvdb::Vec3d& q, int* steps = nullptr) const;

    const PssParameters& parameters() const { return parameters_; }
    const PointSamples& samples() const { return samples_; }
    const PointIndex& index() const { return index_; }

  private:
    const PointSamples& samples_;
    PssParameters parameters_;
    PointIndex index_;
};

}  // namespace femo::surface
