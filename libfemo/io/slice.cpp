#include "slice.h"

#include <openvdb/tools/Interpolation.h>

#include <algorithm>
#include <cmath>

#include "atomic_file.h"
#include "image_io.h"
#include "libfemo/core/error.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/text.h"
#include "libfemo/core/transform.h"
#include "picture.h"
#include "vdb_io.h"

namespace femo::io {
namespace {

/// World bounding box of a grid's active voxels (voxel boxes, not centres).
openvdb::BBoxd displayBounds(const openvdb::GridBase& grid) {
    openvdb::CoordBBox box = grid.evalActiveVoxelBoundingBox();
    // A label map read from an image knows its full extent: show all of it, not just the
    // labelled part.
    if (auto size = grid.getMetadata<openvdb::Vec3IMetadata>(meta::kImageSize)) {
        const auto n = size->value();
        if (n[0] > 0 && n[1] > 0 && n[2] > 0)
            box =
                openvdb::CoordBBox(openvdb::Coord(0), openvdb::Coord(n[0] - 1, n[1] - 1, n[2] - 1));
    }
    return femo::worldBounds(grid.constTransform(), box);
}

/// Picture axes of each view: world axis of columns (+ direction), of rows (+ direction
/// downwards), and the plane normal.
struct ViewAxes {
    int column, row, normal;
    double columnSign, rowSign;
};

ViewAxes viewAxes(SliceAxis axis) {
    switch (axis) {
        case SliceAxis::Axial:
            return {0, 1, 2, +1.0, +1.0};  // left to the right, anterior on top
        case SliceAxis::Coronal:
            return {0, 2, 1, +1.0, -1.0};  // left to the right, superior on top
        default:
            return {1, 2, 0, +1.0, -1.0};  // anterior on the left, superior on top
    }
}

template <typename GridT, typename SampleFn>
Slice sample(const GridT& grid, SliceAxis axis, std::optional<double> atMm, SampleFn&& fn) {
    const openvdb::BBoxd box = displayBounds(grid);
    if (box.empty())
        throw InvalidInput(Subject::object(grid.getName()), "grid is empty: nothing to slice");
    const ViewAxes v = viewAxes(axis);
    const auto vs = grid.voxelSize();
    Slice s;
    s.pixelMm = std::min({vs[0], vs[1], vs[2]});
    s.atMm = atMm ? *atMm : 0.5 * (box.min()[v.normal] + box.max()[v.normal]);
    if (s.atMm < box.min()[v.normal] || s.atMm > box.max()[v.normal]) {
        const char* names[] = {"x (left)", "y (posterior)", "z (superior)"};
        throw InvalidInput(Subject::object(grid.getName()),
                           "plane " + std::string(names[v.normal]) + " = " + formatNumber(s.atMm) +
                               " mm misses the grid (" + formatNumber(box.min()[v.normal]) +
                               " to " + formatNumber(box.max()[v.normal]) + " mm)");
    }
    const double cExtent = box.max()[v.column] - box.min()[v.column];
    const double rExtent = box.max()[v.row] - box.min()[v.row];
    // Keep pictures a viewable size: at most 4096 pixels a side.
    s.pixelMm = std::max(s.pixelMm, std::max(cExtent, rExtent) / 4096.0);
    s.width = std::max(1, int(std::ceil(cExtent / s.pixelMm)));
    s.height = std::max(1, int(std::ceil(rExtent / s.pixelMm)));
    s.values.resize(std::size_t(s.width) * s.height);
    for (int y = 0; y < s.height; ++y) {
        for (int x = 0; x < s.width; ++x) {
            openvdb::Vec3d p;
            p[v.normal] = s.atMm;
            p[v.column] = v.columnSign > 0 ? box.min()[v.column] + (x + 0.5) * s.pixelMm
                                           : box.max()[v.column] - (x + 0.5) * s.pixelMm;
            p[v.row] = v.rowSign > 0 ? box.min()[v.row] + (y + 0.5) * s.pixelMm
                                     : box.max()[v.row] - (y + 0.5) * s.pixelMm;
            s.values[std::size_t(y) * s.width + x] = fn(p);
        }
    }
    return s;
}

void colorLabels(Slice& s, const TissueTable& tissues) {
    s.rgb.resize(s.values.size() * 3);
    for (std::size_t i = 0; i < s.values.size(); ++i) {
        const int id = int(s.values[i]);
        const auto c = id == 0 ? std::array<std::uint8_t, 3>{0, 0, 0} : tissues.colorOf(id);
        std::copy(c.begin(), c.end(), s.rgb.begin() + 3 * i);
    }
}

void colorLevelSet(Slice& s, double band) {
    // Inside blue-ish, outside light grey, shaded by distance; the surface (|phi| < half a
    // pixel) in red so the zero crossing is visible.
    s.rgb.resize(s.values.size() * 3);
    for (std::size_t i = 0; i < s.values.size(); ++i) {
        const double d = s.values[i];
        const double t = std::clamp(std::abs(d) / band, 0.0, 1.0);
        std::array<std::uint8_t, 3> c;
        if (std::abs(d) < 0.5 * s.pixelMm)
            c = {230, 30, 30};
        else if (d < 0)
            c = {std::uint8_t(40 + 60 * t), std::uint8_t(80 + 60 * t), std::uint8_t(200 - 40 * t)};
        else
            c = {std::uint8_t(230 - 60 * t), std::uint8_t(230 - 60 * t),
                 std::uint8_t(230 - 60 * t)};
        std::copy(c.begin(), c.end(), s.rgb.begin() + 3 * i);
    }
}

void colorIntensity(Slice& s) {
    float lo = s.values.empty() ? 0.f : s.values[0], hi = lo;
    for (float v : s.values) {
        lo = std::min(lo, v);
        hi = std::max(hi, v);
    }
    const float range = hi > lo ? hi - lo : 1.f;
    s.rgb.resize(s.values.size() * 3);
    for (std::size_t i = 0; i < s.values.size(); ++i) {
        const auto g =
            std::uint8_t(std::clamp((s.values[i] - lo) / range, 0.f, 1.f) * 255.f + 0.5f);
        s.rgb[3 * i] = s.rgb[3 * i + 1] = s.rgb[3 * i + 2] = g;
    }
}

}  // namespace

SliceAxis parseSliceAxis(const std::string& name) {
    if (name == "axial") return SliceAxis::Axial;
    if (name == "coronal") return SliceAxis::Coronal;
    if (name == "sagittal") return SliceAxis::Sagittal;
    throw InvalidInput(Subject::parameter("axis"),
                       "must be coronal, sagittal or axial, not '" + name + "'");
}

Slice sliceGrid(const openvdb::GridBase& grid, SliceAxis axis, std::optional<double> atMm,
                const TissueTable& tissues) {
    if (auto labels = dynamic_cast<const openvdb::Int32Grid*>(&grid)) {
        auto acc = labels->getConstAccessor();
        const auto& xf = labels->constTransform();
        Slice s = sample(*labels, axis, atMm, [&](const openvdb::Vec3d& p) {
            const openvdb::Vec3d ijk = xf.worldToIndex(p);
            return float(acc.getValue(openvdb::Coord::round(ijk)));
        });
        s.labels = true;
        colorLabels(s, tissues);
        return s;
    }
    if (auto floats = dynamic_cast<const openvdb::FloatGrid*>(&grid)) {
        // GridSampler keeps a pointer to the accessor: it must outlive the sampler.
        const openvdb::FloatGrid::ConstAccessor acc = floats->getConstAccessor();
        openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler>
            sampler(acc, floats->constTransform());
        Slice s = sample(*floats, axis, atMm,
                         [&](const openvdb::Vec3d& p) { return sampler.wsSample(p); });
        if (floats->getGridClass() == openvdb::GRID_LEVEL_SET) {
            colorLevelSet(s, std::max(1e-6, double(floats->background())));
        } else {
            colorIntensity(s);
        }
        return s;
    }
    throw InvalidInput(Subject::object(grid.getName()),
                       "cannot slice a grid of type " + grid.valueType());
}

Slice sliceFile(const std::string& path, SliceAxis axis, std::optional<double> atMm,
                const TissueTable& tissues, const std::string& gridName) {
    requireFile(path);
    try {
        if (extensionOf(path) == ".vdb")
            return sliceGrid(*readVdbGrid(path, gridName), axis, atMm, tissues);
        if (isImagePath(path)) {
            const ImageInfo info = probeImage(path);
            if (info.integer) return sliceGrid(*readLabelImage(path), axis, atMm, tissues);
            return sliceGrid(*readIntensityImage(path), axis, atMm, tissues);
        }
    } catch (const InvalidInput& e) {
        if (e.subject() == Subject::file(path)) throw;
        throw InvalidInput(Subject::file(path), e.reason());
    }
    throw IoError(Subject::file(path), "cannot slice this file type (use a .vdb or an image)");
}

void checkSlicePath(const std::string& path) {
    const std::string ext = extensionOf(path);
    if (ext != ".png" && ext != ".exr")
        throw InvalidInput(Subject::file(path), "must end in .png or .exr");
}

void writeSlice(const std::string& path, const Slice& slice) {
    checkSlicePath(path);
    if (extensionOf(path) == ".png")
        writePng(path, slice.width, slice.height, slice.rgb);
    else
        writeExr(path, slice.width, slice.height, slice.values);
}

}  // namespace femo::io
