/// @file registration.h
/// @brief Rigid registration of the uterofetal unit (UFU) into a body on the three maternal
/// pelvic landmarks (femoral_head_left, femoral_head_right, l3_l4_disc), section V.A of Bibin et
/// al. ("Whole-body pregnant woman modeling by digital geometry processing with detailed
/// uterofetal unit based on medical images", IEEE TBME 57(10), 2010); the first-trimester default
/// placement; and the helpers that move landmarks and level sets by the result.
///
/// Two estimators of the rigid map T (UFU image coordinates -> body coordinates, LPS mm):
/// - RegistrationMethod::Method, the paper's construction: translate the UFU's femoral-head
///   midpoint onto the body's, turn the UFU's femoral-head axis (right -> left) onto the body's
///   by the minimal rotation, then turn about that axis until the UFU's L3/L4 point lies in the
///   body's half-plane bounded by the femoral-head axis and containing its L3/L4 point. The
///   femoral-head midpoint and axis direction are matched exactly; all the misfit of two
///   non-congruent pelves goes into the two femoral heads (symmetrically) and the L3/L4 point.
/// - RegistrationMethod::LeastSquares: the rotation and translation minimising the sum of the
///   squared landmark distances (Kabsch 1976; Horn 1987; Arun, Huang & Blostein 1987), by SVD.
/// On congruent landmark triangles both give the same map; on non-congruent ones the least-squares
/// RMS residual is never larger.
#pragma once

#include <openvdb/openvdb.h>

#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "libfemo/io/landmarks.h"
#include "libfemo/shape/implicit.h"

namespace femo::body {

/// Which estimator registerLandmarks() uses (see the file comment).
enum class RegistrationMethod {
    Method,       ///< Bibin et al. sec. V.A: femoral-head midpoint, axis, then L3/L4 plane
    LeastSquares  ///< Kabsch/Horn least squares on the three pairs
};

/// Options of registerLandmarks().
struct RegistrationOptions {
    RegistrationMethod method = RegistrationMethod::Method;
    /// Largest landmark residual |T(ufu_i) - body_i| accepted, mm. Above it the images' pelvis
    /// and the body's are too different for a rigid fit (InvalidInput). 15 mm is about a tenth of
    /// the inter-femoral-head distance (~170 mm).
    double maxResidualMm = 15.0;
    /// Smallest area of the landmark triangle accepted, mm^2 (each set). The rotation about the
    /// femoral-head axis rests on the L3/L4 point's distance from that axis, 2 * area / |L - R|:
    /// 100 mm^2 is ~1.2 mm for a 170 mm pelvis (a normal pelvis gives ~12000 mm^2).
    double minTriangleAreaMm2 = 100.0;
    /// Names the errors give the two landmark sets (the command passes the file paths).
    std::string ufuName = "ufuLandmarks";
    std::string bodyName = "bodyLandmarks";
};

/// A registration's result.
struct Registration {
    shape::Rigid transform;                    ///< UFU (image) coordinates -> body coordinates
    std::map<std::string, double> residualMm;  ///< |T(ufu_i) - body_i| per maternal landmark
    double rmsMm = 0.0;                        ///< root mean square of the three residuals
    double maxResidualMm = 0.0;                ///< the largest residual
    std::string method;                        ///< "method" or "least_squares"
    /// {"method", "rotation" (3 rows), "translation_mm", "residual_mm" {name: mm}, "rms_mm",
    /// "max_residual_mm"} for the insert step's report.
    nlohmann::json toJson() const;
};

/// @brief Rigid map taking the UFU's maternal landmarks onto the body's.
/// @param ufu the maternal landmarks in the UFU images' coordinates (LPS mm)
/// @param body the body's maternal landmarks (LPS mm)
/// @throw femo::InvalidInput (subject: the file options.ufuName or options.bodyName) if a maternal
/// landmark is missing, two landmarks of a set are closer than 1 mm, a set's triangle is smaller
/// than options.minTriangleAreaMm2 (collinear), or a residual exceeds options.maxResidualMm (the
/// reason names the landmark, its residual and the tolerance); femo::InvalidInput (a
/// Subject::parameter: the option's name) if an option is out of range
/// @throw femo::SolverError if the configuration is degenerate for the estimator (reachable only
/// with minTriangleAreaMm2 = 0)
Registration registerLandmarks(const io::Landmarks& ufu, const io::Landmarks& body,
                               const RegistrationOptions& options = {});

/// @brief The minimal rotation taking the unit direction @a from onto the unit direction @a to
/// (Rodrigues: about from x to by their angle). Antiparallel directions give a half turn about
/// an axis perpendicular to @a from.
shape::Mat3d minimalRotation(const shape::Vec3d& from, const shape::Vec3d& to);

/// @brief The pelvic frame of three maternal landmarks: column 0 = the femoral-head axis
/// (right -> left), column 2 = the direction from the femoral-head midpoint to l3_l4_disc made
/// perpendicular to it (superior), column 1 = column 2 x column 0 (posterior). A proper rotation.
/// @throw femo::InvalidInput (subject: the file @a what) if a landmark is missing or the three are
/// collinear
shape::Mat3d pelvicFrame(const io::Landmarks& landmarks, const std::string& what = "landmarks");

/// @brief Every point of @a landmarks mapped by @a rigid.
io::Landmarks transformLandmarks(const io::Landmarks& landmarks, const shape::Rigid& rigid);

/// @brief Moves a grid's placement by @a rigid: the grid's index-to-world map becomes rigid o
/// (the old map), by post-multiplying the transform with the rigid map's 4x4 affine matrix. The
/// voxels are not touched, so a level set stays a level set (a rigid map keeps distances and the
/// voxel size); the transform becomes affine (rotated voxels).
void applyRigid(openvdb::GridBase& grid, const shape::Rigid& rigid);

/// Options of defaultPelvicPlacement(). The defaults put the femo phantom's first-trimester
/// uterus (phantom.cpp: centre 45 mm above and 20 mm anterior to the femoral-head midpoint,
/// cervix in the true pelvis, for heads 170 mm apart and L3/L4 140 mm above and 35 mm behind)
/// back where the phantom made it, to within 0.4 mm, when the phantom's landmarks are the body's.
struct PelvicPlacementOptions {
    /// How far the centroid sits from the femoral-head midpoint M towards the L3/L4 disc D, as a
    /// fraction of D - M (~38 mm of ~144 mm: just above the femoral heads, in the true pelvis).
    double superiorFraction = 0.27;
    /// How far it then moves anteriorly (-column 1 of the pelvic frame), as a fraction of the
    /// inter-femoral-head distance w (~31 mm of ~170 mm: in front of the sacrum and the rectum,
    /// on the bladder, behind the symphysis).
    double anteriorFraction = 0.18;
};

/// @brief The default placement of a first-trimester UFU, which the images come without maternal
/// landmarks for and the method inserts without deforming the abdomen (before about 13 weeks the
/// uterus lies in the true pelvis behind the symphysis, and only at about 12 weeks grows out of
/// the pelvis above the symphysis: Cunningham et al., Williams Obstetrics, "Maternal physiology").
///
/// The UFU centroid goes to P = M + superiorFraction (D - M) - anteriorFraction w y, with M the
/// femoral-head midpoint, D the L3/L4 disc, w = |L - R| and y the pelvic frame's posterior axis
/// (pelvicFrame()). The rotation is the body's pelvic frame: the UFU images' axes (LPS: left,
/// posterior, superior) go onto the frame's columns. The images carry no pelvis to orient by, so
/// their axes are taken as their pelvic frame; for an upright body this tips the UFU's superior
/// axis back by the angle L3/L4 sits behind the vertical through the femoral heads (14 degrees
/// for the phantom's landmarks), which the posture step's rotation about the femoral-head axis
/// is there to adjust. Placing T(body) moves the result by T (the placement is equivariant).
/// @param ufuCentroid the UFU's centroid in its image coordinates, mm
/// @throw femo::InvalidInput (subject: the file options.bodyName, "bodyLandmarks" by default) if a
/// body landmark is missing or the three are collinear
shape::Rigid defaultPelvicPlacement(const io::Landmarks& body, const openvdb::Vec3d& ufuCentroid,
                                    const PelvicPlacementOptions& options = {});

}  // namespace femo::body
