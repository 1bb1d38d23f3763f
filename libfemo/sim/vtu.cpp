#include "libfemo/sim/vtu.h"

#include <charconv>

#include "libfemo/io/atomic_file.h"

namespace femo::sim {
namespace {

void put(std::string& s, double v) {
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    s.append(buf, r.ptr);
}
void put(std::string& s, std::int64_t v) {
    char buf[24];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    s.append(buf, r.ptr);
}

/// Values @a perLine to a line (a tuple per line for vectors).
template <typename T>
void putValues(std::string& s, const std::vector<T>& v, int components, int perLine) {
    const std::size_t n = v.size();
    const std::size_t per = components > 1 ? std::size_t(components) : std::size_t(perLine);
    for (std::size_t i = 0; i < n; ++i) {
        if constexpr (std::is_floating_point_v<T>) {
            put(s, double(v[i]));
        } else {
            put(s, std::int64_t(v[i]));
        }
        s += (i % per == per - 1 || i + 1 == n) ? '\n' : ' ';
    }
}

void putArray(std::string& s, const VtuArray& a) {
    const char* type = !a.float64.empty() ? "Float64" : !a.uint8.empty() ? "UInt8" : "Int32";
    s += "<DataArray type=\"";
    s += type;
    s += "\" Name=\"" + a.name + "\"";
    if (a.components > 1) s += " NumberOfComponents=\"" + std::to_string(a.components) + "\"";
    s += " format=\"ascii\">\n";
    if (!a.float64.empty()) putValues(s, a.float64, a.components, 8);
    if (!a.uint8.empty()) putValues(s, a.uint8, a.components, 32);
    if (!a.int32.empty()) putValues(s, a.int32, a.components, 16);
    s += "</DataArray>\n";
}

/// The section header naming the first vector and the first scalar array.
std::string attributes(const std::vector<VtuArray>& arrays) {
    std::string vectors, scalars;
    for (const auto& a : arrays) {
        if (a.components == 3 && vectors.empty())
            vectors = a.name;
        else if (a.components != 3 && scalars.empty())
            scalars = a.name;
    }
    std::string s;
    if (!vectors.empty()) s += " Vectors=\"" + vectors + "\"";
    if (!scalars.empty()) s += " Scalars=\"" + scalars + "\"";
    return s;
}

}  // namespace

void writeVtuFile(const std::string& path, const VtuGrid& g) {
    const std::size_t np = g.points.size() / 3;
    const std::size_t nc = g.cellSize > 0 ? g.connectivity.size() / std::size_t(g.cellSize) : 0;
    std::string s;
    s.reserve(64 * g.points.size() + 16 * g.connectivity.size() + 1024);
    s += "<?xml version=\"1.0\"?>\n"
         "<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt64\">\n<UnstructuredGrid>\n<Piece NumberOfPoints=\"";
    put(s, std::int64_t(np));
    s += "\" NumberOfCells=\"";
    put(s, std::int64_t(nc));
    s += "\">\n<PointData" + attributes(g.pointData) + ">\n";
    for (const auto& a : g.pointData) putArray(s, a);
    s += "</PointData>\n<CellData" + attributes(g.cellData) + ">\n";
    for (const auto& a : g.cellData) putArray(s, a);
    s += "</CellData>\n<Points>\n"
         "<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
    putValues(s, g.points, 3, 3);
    s += "</DataArray>\n</Points>\n<Cells>\n"
         "<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n";
    putValues(s, g.connectivity, g.cellSize, g.cellSize);
    s += "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
    std::vector<std::int64_t> offsets(nc);
    for (std::size_t e = 0; e < nc; ++e)
        offsets[e] = std::int64_t(g.cellSize) * std::int64_t(e + 1);
    putValues(s, offsets, 1, 16);
    s += "</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n";
    putValues(s, std::vector<std::uint8_t>(nc, std::uint8_t(g.cellType)), 1, 32);
    s += "</DataArray>\n</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
    io::writeFileAtomic(path, s);
}

}  // namespace femo::sim
