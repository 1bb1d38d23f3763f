#include "inspect.h"

#include <openvdb/tools/Count.h>

#include <cmath>
#include <iomanip>
#include <sstream>

#include "atomic_file.h"
#include "image_io.h"
#include "libfemo/core/error.h"
#include "libfemo/core/labels.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/transform.h"
#include "vdb_io.h"

namespace femo::io {
namespace {

using nlohmann::json;

json coord(const openvdb::Coord& c) {
    return json::array({c.x(), c.y(), c.z()});
}

/// "direction" lists the image axes i, j, k in LPS: the columns of ITK's direction matrix
/// (docs/design.md, File conventions).
json geometryJson(const ImageGeometry& g) {
    json d = json::array();
    for (int c = 0; c < 3; ++c)
        d.push_back(json::array({g.direction(0, c), g.direction(1, c), g.direction(2, c)}));
    return {{"dimensions", coord(g.size)},
            {"spacing", vec3Json(g.spacing)},
            {"origin", vec3Json(g.origin)},
            {"direction", d}};
}

json labelTable(const std::map<int, std::int64_t>& counts, double voxelMm3,
                const TissueTable& tissues) {
    json labels = json::array();
    for (const auto& [id, n] : counts) {
        labels.push_back({{"label", id},
                          {"tissue", tissues.nameOf(id)},
                          {"voxels", n},
                          {"volume_ml", double(n) * voxelMm3 / 1000.0}});
    }
    return labels;
}

json metadataJson(const openvdb::MetaMap& meta) {
    json m = json::object();
    for (auto it = meta.beginMeta(); it != meta.endMeta(); ++it) {
        const auto& v = it->second;
        if (auto s = dynamic_cast<const openvdb::StringMetadata*>(v.get()))
            m[it->first] = s->value();
        else if (auto i = dynamic_cast<const openvdb::Int32Metadata*>(v.get()))
            m[it->first] = i->value();
        else if (auto i64 = dynamic_cast<const openvdb::Int64Metadata*>(v.get()))
            m[it->first] = i64->value();
        else if (auto f = dynamic_cast<const openvdb::FloatMetadata*>(v.get()))
            m[it->first] = f->value();
        else if (auto d = dynamic_cast<const openvdb::DoubleMetadata*>(v.get()))
            m[it->first] = d->value();
        else if (auto b = dynamic_cast<const openvdb::BoolMetadata*>(v.get()))
            m[it->first] = b->value();
        else if (auto v3 = dynamic_cast<const openvdb::Vec3IMetadata*>(v.get()))
            m[it->first] = json::array({v3->value()[0], v3->value()[1], v3->value()[2]});
        else if (auto v3d = dynamic_cast<const openvdb::Vec3DMetadata*>(v.get()))
            m[it->first] = vec3Json(v3d->value());
        else
            m[it->first] = v->str();
    }
    return m;
}

json gridJson(const openvdb::GridBase& grid, const TissueTable& tissues) {
    json g;
    g["name"] = grid.getName();
    g["type"] = grid.valueType();
    g["class"] = openvdb::GridBase::gridClassToString(grid.getGridClass());
    g["voxel_size"] = vec3Json(grid.voxelSize());
    const openvdb::CoordBBox box = grid.evalActiveVoxelBoundingBox();
    try {
        g["transform"] = geometryJson(geometryFromTransform(
            grid.constTransform(), box.empty() ? openvdb::Coord(0) : box.dim()));
        g["transform"].erase("dimensions");
        g["transform"].erase("origin");
        g["transform"]["index_origin_world"] =
            vec3Json(grid.constTransform().indexToWorld(openvdb::Vec3d(0.0)));
    } catch (const Error&) {
        g["transform"] = grid.constTransform().baseMap()->str();
    }
    g["transform"]["map"] = grid.constTransform().mapType();
    if (!box.empty()) {
        g["index_bounds"] = {{"min", coord(box.min())}, {"max", coord(box.max())}};
        const openvdb::BBoxd world = worldBounds(grid.constTransform(), box);
        g["world_bounds"] = {{"min", vec3Json(world.min())}, {"max", vec3Json(world.max())}};
    }
    g["active_voxels"] = grid.activeVoxelCount();
    g["memory_bytes"] = grid.memUsage();
    g["metadata"] = metadataJson(grid);
    const double voxelMm3 = voxelVolume(grid.constTransform());
    if (auto labels = dynamic_cast<const openvdb::Int32Grid*>(&grid)) {
        g["labels"] = labelTable(labelVoxelCounts(*labels), voxelMm3, tissues);
    } else if (grid.getGridClass() == openvdb::GRID_LEVEL_SET) {
        if (auto ls = dynamic_cast<const openvdb::FloatGrid*>(&grid)) {
            g["enclosed_volume_ml"] = levelSetVolume(*ls) / 1000.0;
        }
    }
    return g;
}

json inspectVdb(const std::string& path, const TissueTable& tissues) {
    openvdb::MetaMap fileMeta;
    const auto grids = readVdb(path, &fileMeta);
    json r = {{"file", path},
              {"kind", "vdb"},
              {"metadata", metadataJson(fileMeta)},
              {"grids", json::array()}};
    for (const auto& grid : grids) r["grids"].push_back(gridJson(*grid, tissues));
    return r;
}

json inspectImage(const std::string& path, const TissueTable& tissues) {
    const ImageInfo info = probeImage(path);
    json r = {{"file", path}, {"kind", "image"}};
    r.update(geometryJson(info.geometry));
    r["component_type"] = info.componentType;
    r["components"] = info.components;
    r["voxel_volume_mm3"] = info.geometry.voxelVolume();
    if (info.integer) {
        const auto labels = readLabelImage(path, /*allowEmpty=*/true);
        r["labels"] = labelTable(labelVoxelCounts(*labels), info.geometry.voxelVolume(), tissues);
    } else {
        const auto image = readIntensityImage(path);
        const auto range = openvdb::tools::minMax(image->tree());
        r["min"] = range.min();
        r["max"] = range.max();
        r["nonzero_voxels"] = image->activeVoxelCount();
    }
    return r;
}

json inspectMesh(const std::string& path, const Frame& frame) {
    const TriangleMesh mesh = readMesh(path, frame);
    const MeshReport m = analyzeMesh(mesh);
    json r = {{"file", path}, {"kind", "mesh"}, {"frame", frame.toJson()}};
    r["vertices"] = m.vertices;
    r["faces"] = m.faces;
    r["edges"] = m.edges;
    r["bounds"] = {{"min", vec3Json(m.bounds.min())}, {"max", vec3Json(m.bounds.max())}};
    r["size_mm"] = vec3Json(m.bounds.extents());
    r["closed"] = m.closed;
    r["boundary_edges"] = m.boundaryEdges;
    r["non_manifold_edges"] = m.nonManifoldEdges;
    r["inconsistent_edges"] = m.inconsistentEdges;
    r["degenerate_faces"] = m.degenerateFaces;
    r["components"] = m.components;
    r["euler_characteristic"] = m.eulerCharacteristic;
    if (m.genus() >= 0) r["genus"] = m.genus();
    r["area_mm2"] = m.areaMm2;
    r["enclosed_volume_ml"] = m.volumeMm3 / 1000.0;
    r["outward"] = m.volumeMm3 > 0.0;
    return r;
}

}  // namespace

nlohmann::json inspectFile(const std::string& path, const TissueTable& tissues,
                           const Frame& frame) {
    requireFile(path);
    const std::string ext = extensionOf(path);
    if (ext == ".vdb") return inspectVdb(path, tissues);
    if (isImagePath(path)) return inspectImage(path, tissues);
    if (isMeshPath(path)) return inspectMesh(path, frame);
    throw IoError(Subject::file(path),
                  "unknown file type '" + ext +
                      "' (.vdb, .nii, .nii.gz, .nrrd, .mha, .mhd, .ply, .obj, .stl)");
}

std::string formatInspection(const nlohmann::json& r) {
    std::ostringstream out;
    out << std::fixed;
    auto v3 = [](const json& a, int prec = 3) {
        std::ostringstream s;
        s << std::fixed << std::setprecision(prec) << "(" << a[0].get<double>() << ", "
          << a[1].get<double>() << ", " << a[2].get<double>() << ")";
        return s.str();
    };
    auto labels = [&](const json& ls, const std::string& indent) {
        out << indent << "labels: " << ls.size() << "\n";
        for (const auto& l : ls) {
            out << indent << "  " << std::setw(4) << l["label"].get<int>() << "  " << std::left
                << std::setw(24) << l["tissue"].get<std::string>() << std::right << std::setw(12)
                << l["voxels"].get<std::int64_t>() << " voxels " << std::setprecision(3)
                << std::setw(12) << l["volume_ml"].get<double>() << " ml\n";
        }
    };
    out << r["file"].get<std::string>() << ": " << r["kind"].get<std::string>() << "\n";
    const std::string kind = r["kind"];
    if (kind == "vdb") {
        for (const auto& [k, v] : r["metadata"].items())
            out << "  " << k << ": " << v.dump() << "\n";
        for (const auto& g : r["grids"]) {
            out << "grid \"" << g["name"].get<std::string>() << "\"  type "
                << g["type"].get<std::string>() << "  class " << g["class"].get<std::string>()
                << "\n";
            out << "  voxel size (mm): " << v3(g["voxel_size"], 4) << "  map "
                << g["transform"]["map"].get<std::string>() << "\n";
            if (g["transform"].contains("direction")) {
                out << "  direction (axes i, j, k): " << v3(g["transform"]["direction"][0], 6)
                    << " " << v3(g["transform"]["direction"][1], 6) << " "
                    << v3(g["transform"]["direction"][2], 6) << "\n";
                out << "  index (0,0,0) at world " << v3(g["transform"]["index_origin_world"])
                    << "\n";
            }
            if (g.contains("index_bounds")) {
                out << "  index bounds: " << v3(g["index_bounds"]["min"], 0) << " - "
                    << v3(g["index_bounds"]["max"], 0) << "\n";
                out << "  world bounds (mm): " << v3(g["world_bounds"]["min"], 2) << " - "
                    << v3(g["world_bounds"]["max"], 2) << "\n";
            }
            out << "  active voxels: " << g["active_voxels"].get<std::uint64_t>()
                << "  memory: " << std::setprecision(2)
                << g["memory_bytes"].get<double>() / (1024.0 * 1024.0) << " MiB\n";
            for (const auto& [k, v] : g["metadata"].items())
                out << "  " << k << ": " << v.dump() << "\n";
            if (g.contains("enclosed_volume_ml"))
                out << "  enclosed volume: " << std::setprecision(3)
                    << g["enclosed_volume_ml"].get<double>() << " ml\n";
            if (g.contains("labels")) labels(g["labels"], "  ");
        }
    } else if (kind == "image") {
        out << "  dimensions: " << v3(r["dimensions"], 0) << "  component "
            << r["component_type"].get<std::string>() << " x" << r["components"].get<int>() << "\n";
        out << "  spacing (mm): " << v3(r["spacing"], 4)
            << "\n  origin (mm): " << v3(r["origin"], 4) << "\n";
        out << "  direction (axes i, j, k): " << v3(r["direction"][0], 6) << " "
            << v3(r["direction"][1], 6) << " " << v3(r["direction"][2], 6) << "\n";
        if (r.contains("labels")) labels(r["labels"], "  ");
        if (r.contains("min"))
            out << "  range: " << std::setprecision(4) << r["min"].get<double>() << " .. "
                << r["max"].get<double>() << "\n";
    } else {
        out << "  vertices: " << r["vertices"].get<std::size_t>()
            << "  faces: " << r["faces"].get<std::size_t>() << "\n";
        out << "  bounds (mm): " << v3(r["bounds"]["min"], 2) << " - " << v3(r["bounds"]["max"], 2)
            << "  size " << v3(r["size_mm"], 2) << "\n";
        out << "  closed: " << (r["closed"].get<bool>() ? "yes" : "no")
            << "  boundary edges: " << r["boundary_edges"].get<std::size_t>()
            << "  non-manifold edges: " << r["non_manifold_edges"].get<std::size_t>()
            << "  inconsistent edges: " << r["inconsistent_edges"].get<std::size_t>() << "\n";
        out << "  components: " << r["components"].get<int>();
        if (r.contains("genus")) out << "  genus: " << r["genus"].get<int>();
        out << "\n  area: " << std::setprecision(1) << r["area_mm2"].get<double>()
            << " mm2  enclosed volume: " << std::setprecision(3)
            << r["enclosed_volume_ml"].get<double>() << " ml"
            << (r["outward"].get<bool>() ? "" : "  (faces wind inward)") << "\n";
    }
    return out.str();
}

}  // namespace femo::io
