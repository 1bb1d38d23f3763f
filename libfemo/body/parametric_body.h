/// @file parametric_body.h
/// @brief femo's own whole-body adult female envelope: a smooth implicit (trunk lofted from
/// elliptical sections sized by girths, breasts, buttocks, neck, head, arms, legs, hands and
/// feet as smooth-blended ellipsoids and round cones), turned into a closed, 2-manifold,
/// self-intersection-free triangle surface through an OpenVDB level set.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <array>

#include "libfemo/core/mesh.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/shape/implicit.h"

namespace femo::body {

/// Anthropometric inputs (mm). Girth defaults are approximately the ANSUR II female means
/// (Gordon CC et al., 2012 Anthropometric Survey of U.S. Army Personnel, NATICK/TR-15/007,
/// 2014), rounded; the stature default is the 167 cm (ANSUR II female mean ~163 cm).
struct BodyOptions {
    double heightMm = 1670.0;          ///< stature
    double chestGirthMm = 915.0;       ///< chest (bust) circumference
    double waistGirthMm = 800.0;       ///< waist circumference
    double hipGirthMm = 1020.0;        ///< buttock (hip) circumference
    double thighGirthMm = 615.0;       ///< upper thigh circumference
    double neckGirthMm = 330.0;        ///< neck circumference
    double shoulderBreadthMm = 365.0;  ///< biacromial breadth
    double armAbductionDeg = 15.0;     ///< arms away from the trunk
    double legGapMm = 20.0;            ///< gap between the thighs below the crotch
    double voxelMm = 2.5;              ///< level-set voxel of the surface extraction
};

/// The built body.
struct ParametricBody {
    shape::ShapePtr shape;             ///< the implicit (negative inside), LPS mm, feet on z = 0
    TriangleMesh mesh;                 ///< its zero level set, closed and manifold
    openvdb::FloatGrid::Ptr levelSet;  ///< signed distance of the mesh (narrow band)
    io::Landmarks landmarks;           ///< femoral_head_left/right, l3_l4_disc
    openvdb::BBoxd trunkRegion;        ///< the part the abdomen simulation may deform
    double scaleApplied = 1.0;         ///< stature correction of the second pass
    /// chest, waist, hip, thigh girths the shape was built from after the fit (mm)
    std::array<double, 4> girthParams{};
    int fitIterations = 0;      ///< girth-fit evaluations, all passes
    double axillaHeightMm = 0;  ///< where the upper arm leaves the trunk, above the soles
};

/// @brief Build the body; the stature is met within 1% (a second pass corrects the first) and
/// the chest, waist, hip and thigh girths, tape-measured on sections of the implicit at the
/// levels measureBody() uses, within 1% (diagonal secant fit of the section parameters).
/// @throw femo::InvalidInput if a measure is out of a plausible adult range
ParametricBody buildParametricBody(const BodyOptions& options,
                                   openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::body
