// The acquisition geometry of a phantom: spacing, slice orientation, field of view and the
// image geometry of the label map.
#include <cmath>

#include "libfemo/io/json_io.h"
#include "libfemo/phantom/phantom_build.h"

namespace femo::phantom::detail {

using namespace femo::shape;
using openvdb::Coord;

Acquisition acquisitionGeometry(const PhantomOptions& o, const BBoxd& region) {
    // spacing: the modality's default (MRI SSFP 1 x 1 x 4 mm, 3-D US 0.6 mm) where not given
    Vec3d spacing = o.spacingMm;
    const Vec3d def = o.modality == Modality::Mri ? Vec3d(1.0, 1.0, 4.0) : Vec3d(0.6, 0.6, 0.6);
    for (int k = 0; k < 3; ++k) {
        if (spacing[k] <= 0.0) spacing[k] = def[k];
    }
    // image axes: tilted about x, then about y
    const Mat3d dir = rotationAbout(Vec3d(0, 1, 0), o.obliqueYDeg * M_PI / 180.0) *
                      rotationAbout(Vec3d(1, 0, 0), o.obliqueXDeg * M_PI / 180.0);
    // the region's box in image axes
    Vec3d lmin(1e30), lmax(-1e30);
    for (int c = 0; c < 8; ++c) {
        const Vec3d w((c & 1) ? region.max()[0] : region.min()[0],
                      (c & 2) ? region.max()[1] : region.min()[1],
                      (c & 4) ? region.max()[2] : region.min()[2]);
        const Vec3d l = dir.transpose() * w;
        lmin = openvdb::math::minComponent(lmin, l);
        lmax = openvdb::math::maxComponent(lmax, l);
    }
    Acquisition a;
    ImageGeometry& geo = a.geometry;
    geo.spacing = spacing;
    geo.direction = dir;
    Coord size;
    for (int k = 0; k < 3; ++k)
        size[k] = static_cast<int>(std::ceil((lmax[k] - lmin[k]) / spacing[k])) + 1;
    geo.size = size;
    geo.origin = dir * lmin;
    Vec3d half, centreL;
    for (int k = 0; k < 3; ++k) {
        half[k] = 0.5 * size[k] * spacing[k];
        centreL[k] = lmin[k] + 0.5 * (size[k] - 1) * spacing[k];
    }
    a.fieldOfView = orientedBox(dir * centreL, dir, half);
    return a;
}

json geometryJson(const ImageGeometry& geo) {
    const Coord& size = geo.size;
    const Mat3d& dir = geo.direction;
    return {{"size", {size[0], size[1], size[2]}},
            {"spacing_mm", io::vec3Json(geo.spacing)},
            {"origin_mm", io::vec3Json(geo.origin)},
            {"direction",
             {io::vec3Json(Vec3d(dir(0, 0), dir(1, 0), dir(2, 0))),
              io::vec3Json(Vec3d(dir(0, 1), dir(1, 1), dir(2, 1))),
              io::vec3Json(Vec3d(dir(0, 2), dir(1, 2), dir(2, 2)))}},
            {"frame", "LPS mm; direction lists the image axes (ITK direction columns)"}};
}

}  // namespace femo::phantom::detail
