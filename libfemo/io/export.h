/// @file export.h
/// @brief Export of a label map to the files dosimetry solvers and viewers read: medical
/// images (NIfTI, MetaImage, NRRD), raw + JSON header, gprMax HDF5 + materials, openEMS/CSXCAD
/// discrete material HDF5 + XML snippet, MEEP epsilon HDF5, and VTK image data (.vti).
///
/// exportLabels() checks the options and the output paths and calls the format's writer; each
/// writer may also be called alone. The label map stays sparse; a dense slab exists only while
/// it streams out. The materials come from femo::materialsFor() (core/dielectric.h). The solver
/// layouts follow the solvers' sources (docs/design.md, Solver formats):
///  - gprMax #geometry_objects_read: root dataset /data, int16, C-order shape (Nx, Ny, Nz)
///    (indexed [x][y][z]); -1 = build nothing; root attribute dx_dy_dz (3 doubles, metres);
///    value i = the i-th #material line of the materials file.
///  - openEMS / CSXCAD 0.6 DiscMaterial: root attribute Version = 2 (double); /DiscData uint8,
///    C-order shape (Nz, Ny, Nx) (x fastest); DiscData attributes DB_Size (int, entries
///    including index 0), epsR, kappa, mueR, sigma, density (float[DB_Size]), Name;
///    /mesh/x, /mesh/y, /mesh/z: float cell edges in metres. Index 0 = background (air).
///  - MEEP epsilon_input_file: double dataset "eps", C-order shape (Nx, Ny, Nz).
///
/// Errors about an option name the ExportOptions field (a Subject::parameter: "format",
/// "frequencyHz", "debye", "debyeBand" or "rawType"); errors about a file name the file.
#pragma once

#include <openvdb/openvdb.h>
#include <openvdb/util/NullInterrupter.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "libfemo/core/dielectric.h"
#include "libfemo/core/tissue.h"
#include "libfemo/core/transform.h"

namespace femo::io {

enum class ExportFormat { Nifti, Mha, Nrrd, Raw, Gprmax, Openems, Meep, Vti };

/// @brief Parse "nifti", "mha", "nrrd", "raw", "gprmax", "openems", "meep", "vti".
/// @throw femo::InvalidInput ("format") for another name
ExportFormat parseExportFormat(const std::string& name);
/// Name of a format (inverse of parseExportFormat).
std::string formatName(ExportFormat format);
/// True if the format needs a frequency (it carries dielectric properties).
bool formatNeedsFrequency(ExportFormat format);

/// Element type of raw exports.
enum class RawType { Auto, UInt8, UInt16 };

/// Options of exportLabels().
struct ExportOptions {
    ExportFormat format = ExportFormat::Nifti;
    double frequencyHz = 0.0;         ///< 0 = none (required by gprmax, openems, meep)
    bool debye = false;               ///< gprMax: add 3-pole Debye dispersion fitted over debyeBand
    DebyeFitOptions debyeBand;        ///< band of the Debye fit
    RawType rawType = RawType::Auto;  ///< raw: uint8 if every label fits, else uint16
    bool compress = true;             ///< HDF5 outputs: deflate level 1, one chunk per slice
    bool force = false;               ///< overwrite existing outputs
    const TissueTable* tissues = nullptr;  ///< null = TissueTable::builtin()
};

/// What an export wrote.
struct ExportResult {
    std::vector<std::string> files;  ///< every file written
    nlohmann::json report;           ///< format details, materials, snippets
};

/// @brief The files an export of @a format to @a path writes: @a path first, then the file
/// beside it that the format adds (raw: <stem>.json header; gprmax: <stem>_materials.txt;
/// openems: <stem>.xml).
/// @throw femo::InvalidInput (@a path) if the extension does not fit the format (nifti: .nii,
///        .nii.gz; mha: .mha, .mhd; nrrd: .nrrd, .nhdr, .seg.nrrd; gprmax, openems, meep: .h5,
///        .hdf5; vti: .vti; raw: anything but .json)
std::vector<std::string> exportPaths(const std::string& path, ExportFormat format);

/// @brief Distinct non-zero labels of @a labels inside the box [0, size).
std::vector<int> presentLabels(const openvdb::Int32Grid& labels, const ImageGeometry& geometry);

/// @brief Export @a labels (an Int32Grid with femo:image_size, as `femo rasterize` writes)
/// to @a path in @a options.format: exportPaths(@a path, format), each refused if it exists
/// and options.force is not set.
/// @param interrupter progress and interruption (the slabs streaming out), may be null
/// @throw femo::InvalidInput "frequencyHz" (missing for a solver format, outside 10 Hz -
///        100 GHz), "debye" (Debye dispersion for another format than gprmax), "debyeBand"
///        (outside 10 Hz - 100 GHz, or empty), "rawType" (labels above 255 as uint8); @a path
///        (extension, existing output, empty label map, oblique grid for a solver format,
///        labels that do not fit the format)
/// @throw femo::IoError if a file cannot be written
/// @throw femo::Interrupted if @a interrupter asks
ExportResult exportLabels(const openvdb::Int32Grid& labels, const std::string& path,
                          const ExportOptions& options,
                          openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief gprMax geometry (HDF5 /data int16 [x][y][z], dx_dy_dz) and its materials file
/// (with options.debye, a 3-pole Debye fit over options.debyeBand per Gabriel tissue).
/// Labels map to 0..K-1 in ascending id order, outside (0) to -1. Writes @a h5Path and
/// @a materialsPath without checking whether they exist.
/// @throw femo::InvalidInput ("frequencyHz" out of range; @a h5Path: oblique grid, negative
///        labels, more than 32767 labels)
ExportResult writeGprMax(const openvdb::Int32Grid& labels, const ImageGeometry& geometry,
                         const std::string& h5Path, const std::string& materialsPath,
                         const ExportOptions& options,
                         openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief openEMS / CSXCAD discrete material HDF5 and the XML snippet that loads it.
/// Index 0 is the outside (the table's id 0, air); labels map to 1..K in ascending id order.
/// @throw femo::InvalidInput ("frequencyHz" out of range; @a h5Path: oblique grid, more than
///        254 labels)
ExportResult writeOpenEms(const openvdb::Int32Grid& labels, const ImageGeometry& geometry,
                          const std::string& h5Path, const std::string& xmlPath,
                          const ExportOptions& options,
                          openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief MEEP epsilon grid ("eps", double, [x][y][z]; "sigma" beside it for reference).
/// @throw femo::InvalidInput ("frequencyHz" out of range; @a h5Path: oblique grid)
ExportResult writeMeep(const openvdb::Int32Grid& labels, const ImageGeometry& geometry,
                       const std::string& h5Path, const ExportOptions& options,
                       openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief Raw little-endian labels (x fastest) and a JSON header beside it (geometry, and
/// each label's tissue; its dielectric properties too with options.frequencyHz).
/// @throw femo::InvalidInput ("rawType": labels above 255 as uint8; "frequencyHz" out of
///        range; @a rawPath: negative labels, labels above 65535)
ExportResult writeRaw(const openvdb::Int32Grid& labels, const ImageGeometry& geometry,
                      const std::string& rawPath, const std::string& headerPath,
                      const ExportOptions& options,
                      openvdb::util::NullInterrupter* interrupter = nullptr);

/// @brief VTK XML image data (cell data "labels", appended raw binary), for ParaView. The
/// type is the smallest of UInt8, Int16, Int32 that holds the labels; @a options is unused.
ExportResult writeVti(const openvdb::Int32Grid& labels, const ImageGeometry& geometry,
                      const std::string& path, const ExportOptions& options,
                      openvdb::util::NullInterrupter* interrupter = nullptr);

}  // namespace femo::io
