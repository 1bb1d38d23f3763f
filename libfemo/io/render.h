/// @file render.h
/// @brief Pictures of a model for a person to judge it: 3-D views ray-traced from the level
/// sets (OpenVDB's LevelSetRayIntersector, femo's own shading and translucency), and a
/// millimetre scale bar for them and for slices.
///
/// Views are orthographic, in the display convention of slice.h: front = seen from anterior
/// (patient left on the picture's right), left = seen from the patient's left (anterior on the
/// picture's left), superior at the top.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <cstdint>
#include <string>
#include <vector>

#include "libfemo/core/tissue.h"

namespace femo::io {

enum class RenderView { Front, Back, Left, Right };

/// @brief "front", "back", "left", "right" or "side" (= left).
/// @throw femo::InvalidInput ("view") otherwise
RenderView parseRenderView(const std::string& name);

/// What to cut away: nothing, or the maternal tissues on the viewer's side of a plane through
/// the fetus (sagittal: x = const, coronal: y = const).
enum class RenderCut { None, Sagittal, Coronal };

/// @brief "none", "sagittal" or "coronal". @throw femo::InvalidInput ("cut") otherwise
RenderCut parseRenderCut(const std::string& name);

/// Options of renderModel().
struct RenderOptions {
    RenderView view = RenderView::Front;
    RenderCut cut = RenderCut::None;
    int heightPx = 900;          ///< picture height; the width follows the model's extent
    double maternalAlpha = 0.2;  ///< opacity of each maternal surface (body, fat, skin)
    double uterusAlpha = 0.35;   ///< opacity of the uterine wall (the fetus shows through)
    bool scaleBar = true;        ///< a 100 mm bar (50 mm when the picture is small)
};

/// An RGB picture with its scale.
struct Picture {
    int width = 0, height = 0;
    double pixelMm = 1.0;           ///< the size of a pixel at the model, mm
    std::vector<std::uint8_t> rgb;  ///< row-major, top row first, 3 bytes a pixel
};

/// @brief Ray-trace the level sets among @a grids (FloatGrid, class level set, with a tissue
/// id), each in its tissue colour: maternal surfaces and the uterine wall translucent, the
/// placenta, cord and fetuses opaque; the amniotic fluid and the fetal organs are not drawn.
/// @throw femo::InvalidInput if no grid can be drawn or an option is out of range
Picture renderModel(const openvdb::GridPtrVec& grids, const TissueTable& tissues,
                    const RenderOptions& options = {},
                    openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief A picture of @a grids by name: a 3-D view (front, back, left, right, side: as
/// renderModel()) or a slice of the label grid "labels" (coronal, sagittal, axial) through the
/// centre of the fetus (of the model when there is none), in tissue colours, with a scale bar.
/// @throw femo::InvalidInput ("view") for an unknown view or a slice of a model without labels
Picture renderView(const openvdb::GridPtrVec& grids, const TissueTable& tissues,
                   const std::string& view, const RenderOptions& options = {},
                   openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Draw a scale bar in the lower left corner: a bar of a round length (10, 20, 50, 100 or
/// 200 mm, about a fifth of the width) with its length written under it.
void drawScaleBar(Picture& picture);

}  // namespace femo::io
