/// @file vtu.h
/// @brief A VTK XML unstructured-grid writer (.vtu, ASCII: readable by ParaView and by eye),
/// shared by the FEM meshes (hexahedral lattices, tetrahedral layers).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace femo::sim {

/// One data array of a .vtu file.
struct VtuArray {
    std::string name;
    int components = 1;
    std::vector<double> float64;      ///< Float64 values (components per entry), or
    std::vector<std::uint8_t> uint8;  ///< UInt8 values, or
    std::vector<std::int32_t> int32;  ///< Int32 values (exactly one of the three is filled)
};

/// An unstructured grid of cells of one type.
struct VtuGrid {
    std::vector<double> points;              ///< x y z per point
    std::vector<std::int64_t> connectivity;  ///< cellSize indices per cell
    int cellSize = 0;                        ///< nodes per cell
    int cellType = 0;                        ///< VTK cell type (10 tetra, 12 hexahedron)
    std::vector<VtuArray> pointData, cellData;
};

/// @brief Write @a grid to @a path atomically (temporary file + rename). The first point
/// array with 3 components is declared the Vectors, the first other one the Scalars.
/// @throw femo::IoError
void writeVtuFile(const std::string& path, const VtuGrid& grid);

}  // namespace femo::sim
