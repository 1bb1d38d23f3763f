/// @file model.h
/// @brief Model assembly for rasterization: a set of tissues, each with a level set (and
/// optionally the closed mesh it came from), and the tissue table's priorities.
///
/// Inputs: a .vdb of level sets (every FloatGrid of class GRID_LEVEL_SET with femo:tissue_id
/// metadata, or named after a tissue of the table: surfaces.vdb of `femo mesh`, truth.vdb of
/// `femo phantom`, model.vdb), or a folder of closed meshes named <tissue>.ply/.obj/.stl.
#pragma once

#include <openvdb/openvdb.h>

#include <memory>
#include <string>
#include <vector>

#include "libfemo/core/mesh.h"
#include "libfemo/core/tissue.h"

namespace femo::raster {

/// One tissue of a model.
struct ModelTissue {
    int id = 0;                                ///< label value (tissue table id)
    std::string name;                          ///< tissue name (table name, or the grid's name)
    int priority = 0;                          ///< higher wins where tissues overlap
    openvdb::FloatGrid::ConstPtr levelSet;     ///< negative inside, uniform voxels
    std::shared_ptr<const TriangleMesh> mesh;  ///< optional source surface
    std::string source;                        ///< where it came from (file, or file:grid)
};

/// A set of tissues to rasterize. Several entries may share an id (they are one tissue).
class Model {
  public:
    /// @brief Add a tissue.
    /// @throw femo::InvalidInput if the level set is null, not a level set (class or
    /// background), has non-uniform voxels or a non-affine transform.
    void add(ModelTissue tissue);
    const std::vector<ModelTissue>& tissues() const { return tissues_; }
    bool empty() const { return tissues_.empty(); }
    /// World (LPS mm) bounding box of the level sets' active voxels (contains every interior).
    openvdb::BBoxd worldBounds() const;

  private:
    std::vector<ModelTissue> tissues_;
};

/// Options of model loading.
struct ModelLoadOptions {
    /// Voxel size (mm) of the level sets built from meshes; 0 = 1 mm.
    double meshVoxelMm = 0.0;
    /// Narrow-band half width (voxels) of the level sets built from meshes.
    float halfWidthVoxels = 3.0f;
};

/// @brief Tissues of a set of grids: every FloatGrid of class GRID_LEVEL_SET. The id comes from
/// femo:tissue_id, else from a table tissue of the grid's name; the priority from the table
/// (femo:priority for ids the table lacks). Other grids are ignored; level sets without a
/// tissue, or empty ones, are skipped with a warning.
Model modelFromGrids(const openvdb::GridPtrVec& grids, const TissueTable& table,
                     const std::string& source, std::vector<std::string>* warnings = nullptr);

/// @brief Tissues of a folder of closed meshes <tissue>.ply (.obj, .stl), each turned into a
/// level set (femo::levelSetFromMesh). Files whose name is not a tissue are skipped with a
/// warning.
/// @throw femo::TopologyError if a mesh is not closed
Model modelFromMeshFolder(const std::string& dir, const TissueTable& table,
                          const ModelLoadOptions& options = {},
                          std::vector<std::string>* warnings = nullptr);

/// @brief A model from a .vdb of level sets or a folder of meshes.
/// @throw femo::IoError if missing or unreadable; femo::InvalidInput if it holds no tissue
Model loadModel(const std::string& path, const TissueTable& table,
                const ModelLoadOptions& options = {}, std::vector<std::string>* warnings = nullptr);

}  // namespace femo::raster
