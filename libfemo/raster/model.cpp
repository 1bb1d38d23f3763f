// Model assembly for rasterization (see model.h).
#include "libfemo/raster/model.h"

#include <algorithm>
#include <filesystem>

#include "libfemo/core/error.h"
#include "libfemo/core/level_set_check.h"
#include "libfemo/core/metadata.h"
#include "libfemo/io/atomic_file.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"

namespace femo::raster {

namespace fs = std::filesystem;

void Model::add(ModelTissue tissue) {
    const Subject who =
        tissue.source.empty() ? Subject::object(tissue.name) : Subject::file(tissue.source);
    if (!tissue.levelSet) throw InvalidInput(who, "no level set");
    requireLevelSet(*tissue.levelSet, who, {.linear = true});
    tissues_.push_back(std::move(tissue));
}

openvdb::BBoxd Model::worldBounds() const {
    openvdb::BBoxd box;  // starts empty (min > max)
    for (const auto& t : tissues_) {
        const auto ib = t.levelSet->evalActiveVoxelBoundingBox();
        if (ib.empty()) continue;
        const auto& xf = t.levelSet->transform();
        for (int c = 0; c < 8; ++c) {
            const openvdb::Vec3d corner((c & 1) ? ib.max().x() + 0.5 : ib.min().x() - 0.5,
                                        (c & 2) ? ib.max().y() + 0.5 : ib.min().y() - 0.5,
                                        (c & 4) ? ib.max().z() + 0.5 : ib.min().z() - 0.5);
            box.expand(xf.indexToWorld(corner));
        }
    }
    return box;
}

Model modelFromGrids(const openvdb::GridPtrVec& grids, const TissueTable& table,
                     const std::string& source, std::vector<std::string>* warnings) {
    Model model;
    for (const auto& base : grids) {
        // The grids that claim to be level sets: add() refuses a broken one rather than the
        // model dropping a tissue without a word.
        if (!base || base->getGridClass() != openvdb::GRID_LEVEL_SET) continue;
        auto grid = openvdb::gridConstPtrCast<openvdb::FloatGrid>(base);
        if (!grid) continue;
        int id = tissueIdOf(*grid, -1);
        if (id < 0) {
            if (const Tissue* t = table.byName(grid->getName())) id = t->id;
        }
        if (id <= 0) {
            if (warnings) {
                warnings->push_back("level set '" + grid->getName() +
                                    "' has no femo:tissue_id and is not named after a tissue:"
                                    " skipped");
            }
            continue;
        }
        if (grid->activeVoxelCount() == 0) {
            if (warnings)
                warnings->push_back("level set '" + grid->getName() + "' is empty: skipped");
            continue;
        }
        ModelTissue t;
        t.id = id;
        if (const Tissue* tt = table.byId(id)) {
            t.name = tt->name;
            t.priority = tt->priority;
        } else {
            t.name = grid->getName().empty() ? table.nameOf(id) : grid->getName();
            auto m = grid->getMetadata<openvdb::Int32Metadata>(meta::kPriority);
            t.priority = m ? m->value() : 0;
            if (warnings) {
                warnings->push_back("tissue id " + std::to_string(id) +
                                    " is not in the tissue table: priority " +
                                    std::to_string(t.priority) + " from the grid");
            }
        }
        t.levelSet = grid;
        t.source = source + ":" + grid->getName();
        model.add(std::move(t));
    }
    return model;
}

Model modelFromMeshFolder(const std::string& dir, const TissueTable& table,
                          const ModelLoadOptions& options, std::vector<std::string>* warnings) {
    const double voxel = options.meshVoxelMm > 0.0 ? options.meshVoxelMm : 1.0;
    std::vector<fs::path> files;
    std::error_code ec;
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
        if (entry.is_regular_file() && io::isMeshPath(entry.path().string())) {
            files.push_back(entry.path());
        }
    }
    if (ec) throw IoError(Subject::file(dir), "cannot list folder: " + ec.message());
    std::sort(files.begin(), files.end());
    Model model;
    for (const auto& file : files) {
        const std::string path = file.string();
        const std::string ext = io::extensionOf(path);
        std::string stem = file.filename().string();
        stem = stem.substr(0, stem.size() - ext.size());
        const Tissue* tissue = table.byName(stem);
        if (!tissue) {
            if (warnings) {
                warnings->push_back(path + ": '" + stem + "' is not a tissue name: skipped");
            }
            continue;
        }
        auto mesh = std::make_shared<TriangleMesh>(io::readMesh(path));
        const MeshReport report = analyzeMesh(*mesh);
        if (!report.closed) {
            throw TopologyError(Subject::file(path),
                                "mesh is not closed (" + std::to_string(report.boundaryEdges) +
                                    " boundary edges, " + std::to_string(report.nonManifoldEdges) +
                                    " non-manifold, " + std::to_string(report.inconsistentEdges) +
                                    " inconsistently oriented)");
        }
        auto ls = levelSetFromMesh(*mesh, voxel, options.halfWidthVoxels);
        ls->setName(tissue->name);
        ls->setGridClass(openvdb::GRID_LEVEL_SET);
        stampTissueMetadata(*ls, tissue->id, tissue->priority);
        ModelTissue t;
        t.id = tissue->id;
        t.name = tissue->name;
        t.priority = tissue->priority;
        t.levelSet = ls;
        t.mesh = mesh;
        t.source = path;
        model.add(std::move(t));
    }
    return model;
}

Model loadModel(const std::string& path, const TissueTable& table, const ModelLoadOptions& options,
                std::vector<std::string>* warnings) {
    std::error_code ec;
    Model model;
    if (fs::is_directory(path, ec)) {
        model = modelFromMeshFolder(path, table, options, warnings);
        if (model.empty()) {
            throw InvalidInput(Subject::file(path),
                               "empty model: no <tissue>.ply/.obj/.stl mesh in the folder");
        }
    } else {
        io::requireFile(path);
        const auto grids = io::readVdb(path);
        model = modelFromGrids(grids, table, path, warnings);
        if (model.empty()) {
            throw InvalidInput(Subject::file(path),
                               "empty model: no level set with a tissue in the file");
        }
    }
    return model;
}

}  // namespace femo::raster
