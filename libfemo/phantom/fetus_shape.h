/// @file fetus_shape.h
/// @brief The articulated implicit fetus: head, neck, thorax, abdomen, pelvis, upper arms,
/// forearms, hands, thighs, legs and feet as smooth-blended ellipsoids and round cones, placed
/// by the 22 armature landmarks of the method (docs/design.md), with the fetal organs inside.
#pragma once

#include <map>
#include <string>

#include "libfemo/shape/implicit.h"

namespace femo::phantom {

using shape::Mat3d;
using shape::Rigid;
using shape::ShapePtr;
using shape::Vec3d;

/// Size and attitude of one fetus (all lengths mm). Local frame: +x fetal left, +y dorsal,
/// +z cranial.
struct FetusParams {
    double bpd = 76.0;             ///< outer biparietal diameter
    double hc = 284.0;             ///< head circumference (fixes the occipito-frontal diameter)
    double ac = 260.0;             ///< abdominal circumference
    double fl = 58.0;              ///< femur (diaphysis) length
    double spineLength = 160.0;    ///< sacrum -> C1 arc length
    double flexionDeg = 60.0;      ///< total bend of the spine (C shape)
    double limbLengthScale = 1.0;  ///< < 1 for first-trimester limb buds
    double softScale = 1.0;        ///< thickness factor of thorax, pelvis, neck and limbs
    double blendMm = 3.0;          ///< smooth-union radius
    bool organs = true;            ///< brain, CSF, spine, eyes, lungs, heart, stomach, bladder
};

/// The fetus in world coordinates.
struct FetusGeometry {
    ShapePtr body;                            ///< whole fetal body (smooth union)
    ShapePtr head;                            ///< head + face only (for HC/BPD)
    ShapePtr trunk;                           ///< neck, thorax, abdomen, pelvis only (for AC)
    std::map<std::string, ShapePtr> organs;   ///< "brain", "csf", "spine", "eyes", "lungs", ...
    std::map<std::string, Vec3d> landmarks;   ///< the 22 armature landmarks
    Vec3d headCentre, headX, headY, headZ;    ///< head frame (BPD plane = headX, headY)
    Vec3d abdomenCentre, abdomenX, abdomenY;  ///< AC plane
    Vec3d umbilicus;                          ///< cord insertion (inside the anterior abdomen)
    Vec3d ventral;                            ///< outward normal of the belly at the umbilicus
    Vec3d crown, rump;                        ///< CRL end points (on the surface)
};

/// @brief Build the fetus described by @a params, mapped to the world by @a toWorld.
FetusGeometry buildFetus(const FetusParams& params, const Rigid& toWorld = {});

}  // namespace femo::phantom
