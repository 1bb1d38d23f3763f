#include "mesh_io.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <unordered_map>

#include "atomic_file.h"
#include "libfemo/core/error.h"
#include "libfemo/core/limits.h"
#include "libfemo/core/metadata.h"
#include "libfemo/core/text.h"

namespace femo::io {
namespace {

/// Signed file axis: index 0..2 and sign.
struct Axis {
    int index;
    double sign;
};

Axis parseAxis(const std::string& s, const std::string& what) {
    std::string t = s;
    double sign = 1.0;
    if (!t.empty() && (t[0] == '+' || t[0] == '-')) {
        sign = t[0] == '-' ? -1.0 : 1.0;
        t = t.substr(1);
    }
    if (t == "x" || t == "X") return {0, sign};
    if (t == "y" || t == "Y") return {1, sign};
    if (t == "z" || t == "Z") return {2, sign};
    throw InvalidInput(Subject::parameter("frame"),
                       what + " axis '" + s + "' is not one of +x,-x,+y,-y,+z,-z");
}

std::string negate(const std::string& axis) {
    if (axis.empty()) return axis;
    if (axis[0] == '-') return "+" + axis.substr(1);
    if (axis[0] == '+') return "-" + axis.substr(1);
    return "-" + axis;
}

double mmPerUnit(const std::string& u) {
    if (u == "mm") return 1.0;
    if (u == "cm") return 10.0;
    if (u == "dm") return 100.0;
    if (u == "m") return 1000.0;
    if (u == "in" || u == "inch") return 25.4;
    throw InvalidInput(Subject::parameter("frame"),
                       "unknown units '" + u + "' (mm, cm, dm, m, in)");
}

void validate(const std::string& path, const TriangleMesh& mesh) {
    if (mesh.triangles.empty()) throw InvalidInput(Subject::file(path), "mesh has no faces");
    for (std::size_t i = 0; i < mesh.points.size(); ++i) {
        const auto& p = mesh.points[i];
        if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
            throw InvalidInput(Subject::file(path),
                               "vertex " + std::to_string(i) + " has a NaN or infinite coordinate");
        }
    }
    const std::size_t n = mesh.points.size();
    for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
        for (int k = 0; k < 3; ++k) {
            if (mesh.triangles[f][k] >= n) {
                throw InvalidInput(Subject::file(path),
                                   "face " + std::to_string(f) + " refers to vertex " +
                                       std::to_string(mesh.triangles[f][k]) +
                                       " but there are only " + std::to_string(n) + " vertices");
            }
        }
    }
}

/// Fan-triangulate a polygon (OBJ and PLY faces may have any number of corners).
void addPolygon(TriangleMesh& mesh, const std::vector<long long>& poly, const std::string& path,
                std::size_t faceNo) {
    if (poly.size() < 3)
        throw IoError(Subject::file(path),
                      "face " + std::to_string(faceNo) + " has fewer than 3 corners");
    for (long long v : poly) {
        if (v < 0 || v > 0xffffffffLL) {
            throw InvalidInput(Subject::file(path), "face " + std::to_string(faceNo) +
                                                        " refers to vertex " + std::to_string(v) +
                                                        " which does not exist");
        }
    }
    for (std::size_t k = 1; k + 1 < poly.size(); ++k) {
        mesh.triangles.emplace_back(static_cast<std::uint32_t>(poly[0]),
                                    static_cast<std::uint32_t>(poly[k]),
                                    static_cast<std::uint32_t>(poly[k + 1]));
    }
}

// ---------------------------------------------------------------- PLY
enum class PlyType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

PlyType plyType(const std::string& t, const std::string& path) {
    if (t == "char" || t == "int8") return PlyType::Int8;
    if (t == "uchar" || t == "uint8") return PlyType::UInt8;
    if (t == "short" || t == "int16") return PlyType::Int16;
    if (t == "ushort" || t == "uint16") return PlyType::UInt16;
    if (t == "int" || t == "int32") return PlyType::Int32;
    if (t == "uint" || t == "uint32") return PlyType::UInt32;
    if (t == "float" || t == "float32") return PlyType::Float32;
    if (t == "double" || t == "float64") return PlyType::Float64;
    throw IoError(Subject::file(path), "PLY: unknown property type '" + t + "'");
}

std::size_t plySize(PlyType t) {
    switch (t) {
        case PlyType::Int8:
        case PlyType::UInt8:
            return 1;
        case PlyType::Int16:
        case PlyType::UInt16:
            return 2;
        case PlyType::Int32:
        case PlyType::UInt32:
        case PlyType::Float32:
            return 4;
        default:
            return 8;
    }
}

struct PlyProperty {
    std::string name;
    PlyType type;
    bool list = false;
    PlyType countType = PlyType::UInt8;
};

struct PlyElement {
    std::string name;
    std::size_t count = 0;
    std::vector<PlyProperty> properties;
};

class PlyReader {
  public:
    PlyReader(const std::string& path, const std::string& data, std::size_t pos, bool ascii,
              bool bigEndian)
        : path_(path),
          data_(data),
          pos_(pos),
          ascii_(ascii),
          swap_(bigEndian != (std::endian::native == std::endian::big)) {
        if (ascii_) text_.str(data_.substr(pos_));
    }
    double read(PlyType t) {
        if (ascii_) {
            double v;
            if (!(text_ >> v))
                throw IoError(Subject::file(path_), "PLY: truncated or malformed ASCII data");
            return v;
        }
        const std::size_t n = plySize(t);
        if (pos_ + n > data_.size()) throw IoError(Subject::file(path_), "PLY: file is truncated");
        unsigned char b[8];
        std::memcpy(b, data_.data() + pos_, n);
        pos_ += n;
        if (swap_) std::reverse(b, b + n);
        switch (t) {
            case PlyType::Int8: {
                std::int8_t v;
                std::memcpy(&v, b, 1);
                return v;
            }
            case PlyType::UInt8:
                return b[0];
            case PlyType::Int16: {
                std::int16_t v;
                std::memcpy(&v, b, 2);
                return v;
            }
            case PlyType::UInt16: {
                std::uint16_t v;
                std::memcpy(&v, b, 2);
                return v;
            }
            case PlyType::Int32: {
                std::int32_t v;
                std::memcpy(&v, b, 4);
                return v;
            }
            case PlyType::UInt32: {
                std::uint32_t v;
                std::memcpy(&v, b, 4);
                return v;
            }
            case PlyType::Float32: {
                float v;
                std::memcpy(&v, b, 4);
                return v;
            }
            default: {
                double v;
                std::memcpy(&v, b, 8);
                return v;
            }
        }
    }

  private:
    const std::string& path_;
    const std::string& data_;
    std::size_t pos_;
    bool ascii_, swap_;
    std::istringstream text_;
};

TriangleMesh readPly(const std::string& path, const std::string& data) {
    if (data.compare(0, 3, "ply") != 0)
        throw IoError(Subject::file(path), "not a PLY file (no 'ply' magic)");
    const auto headerEnd = data.find("end_header");
    if (headerEnd == std::string::npos) throw IoError(Subject::file(path), "PLY: no end_header");
    std::size_t pos = data.find('\n', headerEnd);
    if (pos == std::string::npos) throw IoError(Subject::file(path), "PLY: file is truncated");
    ++pos;
    std::istringstream header(data.substr(0, headerEnd));
    std::string line, format;
    std::vector<PlyElement> elements;
    while (std::getline(header, line)) {
        std::istringstream ls(line);
        std::string word;
        ls >> word;
        if (word == "format") {
            ls >> format;
        } else if (word == "element") {
            PlyElement e;
            long long count = -1;
            ls >> e.name >> count;
            if (!ls || count < 0)
                throw IoError(Subject::file(path), "PLY: malformed element line '" + line + "'");
            e.count = static_cast<std::size_t>(count);
            elements.push_back(e);
        } else if (word == "property") {
            if (elements.empty())
                throw IoError(Subject::file(path), "PLY: property before any element");
            PlyProperty p;
            std::string t;
            ls >> t;
            if (t == "list") {
                std::string ct, it;
                ls >> ct >> it >> p.name;
                p.list = true;
                p.countType = plyType(ct, path);
                p.type = plyType(it, path);
            } else {
                p.type = plyType(t, path);
                ls >> p.name;
            }
            elements.back().properties.push_back(p);
        }
    }
    const bool ascii = format == "ascii";
    if (!ascii && format != "binary_little_endian" && format != "binary_big_endian") {
        throw IoError(Subject::file(path), "PLY: unknown format '" + format + "'");
    }
    // The header's claims, against the limits and against the bytes that follow it, before
    // anything is reserved for them (an ASCII value takes at least two bytes, a separator
    // included; the last may lack its separator).
    std::uint64_t leastBytes = 0;
    for (const auto& e : elements) {
        checkMeshElementCount(path, e.count, "PLY element '" + e.name + "'");
        std::uint64_t perItem = 0;
        for (const auto& p : e.properties)
            perItem += ascii ? 2 : plySize(p.list ? p.countType : p.type);
        const std::uint64_t bytes = saturatingProduct(e.count, perItem);
        leastBytes = bytes > UINT64_MAX - leastBytes ? UINT64_MAX : leastBytes + bytes;
    }
    const std::uint64_t bodyBytes = data.size() - pos;
    if (leastBytes > bodyBytes + 1)
        throw IoError(Subject::file(path), "PLY: file is truncated (the header promises at least " +
                                               std::to_string(leastBytes) + " bytes of data, " +
                                               std::to_string(bodyBytes) + " follow it)");
    PlyReader reader(path, data, pos, ascii, format == "binary_big_endian");
    TriangleMesh mesh;
    std::size_t faceNo = 0;
    for (const auto& e : elements) {
        int ix = -1, iy = -1, iz = -1, iface = -1;
        for (std::size_t k = 0; k < e.properties.size(); ++k) {
            const auto& n = e.properties[k].name;
            if (n == "x") ix = int(k);
            if (n == "y") iy = int(k);
            if (n == "z") iz = int(k);
            if (n == "vertex_indices" || n == "vertex_index") iface = int(k);
        }
        if (e.name == "vertex" && (ix < 0 || iy < 0 || iz < 0))
            throw IoError(Subject::file(path), "PLY: vertices lack x, y, z");
        if (e.name == "vertex") mesh.points.reserve(e.count);
        std::vector<long long> poly;
        for (std::size_t i = 0; i < e.count; ++i) {
            openvdb::Vec3s p(0.f);
            for (std::size_t k = 0; k < e.properties.size(); ++k) {
                const auto& prop = e.properties[k];
                if (prop.list) {
                    const double count = reader.read(prop.countType);
                    if (!(count >= 0 && count <= 1e6))  // NaN too
                        throw IoError(Subject::file(path), "PLY: bad list length");
                    poly.clear();
                    for (int c = 0; c < int(count); ++c) {
                        // A double from the file: only then an index (addPolygon checks range).
                        const double index = reader.read(prop.type);
                        if (!(std::abs(index) < 9.0e18))
                            throw IoError(Subject::file(path),
                                          "PLY: face " + std::to_string(faceNo) +
                                              " has a non-integer or huge index");
                        poly.push_back(static_cast<long long>(index));
                    }
                    if (e.name == "face" && int(k) == iface) addPolygon(mesh, poly, path, faceNo++);
                } else {
                    const double v = reader.read(prop.type);
                    if (e.name == "vertex") {
                        if (int(k) == ix) p[0] = float(v);
                        if (int(k) == iy) p[1] = float(v);
                        if (int(k) == iz) p[2] = float(v);
                    }
                }
            }
            if (e.name == "vertex") mesh.points.push_back(p);
        }
    }
    return mesh;
}

void writePly(const std::string& path, const TriangleMesh& mesh, MeshEncoding encoding) {
    std::ostringstream out;
    out << "ply\nformat " << (encoding == MeshEncoding::Ascii ? "ascii" : "binary_little_endian")
        << " 1.0\ncomment femo " << version() << ", frame LPS, units mm\n"
        << "element vertex " << mesh.points.size()
        << "\nproperty float x\nproperty float y\nproperty float z\n"
        << "element face " << mesh.triangles.size()
        << "\nproperty list uchar int vertex_indices\nend_header\n";
    if (encoding == MeshEncoding::Ascii) {
        out.precision(9);
        for (const auto& p : mesh.points) out << p[0] << ' ' << p[1] << ' ' << p[2] << '\n';
        for (const auto& t : mesh.triangles)
            out << "3 " << t[0] << ' ' << t[1] << ' ' << t[2] << '\n';
        writeFileAtomic(path, out.str());
        return;
    }
    static_assert(std::endian::native == std::endian::little,
                  "binary writers assume little endian");
    // The body in one buffer filled by memcpy: a stream write per element is slow for meshes
    // of a million faces.
    const std::string header = out.str();
    std::string bytes(header.size() + 12 * mesh.points.size() + 13 * mesh.triangles.size(), '\0');
    char* w = bytes.data();
    std::memcpy(w, header.data(), header.size());
    w += header.size();
    static_assert(sizeof(mesh.points[0]) == 12, "Vec3s is three packed floats");
    std::memcpy(w, mesh.points.data(), 12 * mesh.points.size());
    w += 12 * mesh.points.size();
    for (const auto& t : mesh.triangles) {
        *w++ = 3;
        const std::int32_t idx[3] = {std::int32_t(t[0]), std::int32_t(t[1]), std::int32_t(t[2])};
        std::memcpy(w, idx, 12);
        w += 12;
    }
    writeFileAtomic(path, bytes);
}

// ---------------------------------------------------------------- OBJ
TriangleMesh readObj(const std::string& path, const std::string& data) {
    TriangleMesh mesh;
    std::istringstream in(data);
    std::string line;
    std::size_t lineNo = 0, faceNo = 0;
    std::vector<long long> poly;
    while (std::getline(in, line)) {
        ++lineNo;
        if (line.size() < 2) continue;
        if (line[0] == 'v' && (line[1] == ' ' || line[1] == '\t')) {
            std::istringstream ls(line.substr(2));
            std::string sx, sy, sz;
            ls >> sx >> sy >> sz;
            try {
                mesh.points.emplace_back(std::stof(sx), std::stof(sy), std::stof(sz));
            } catch (const std::exception&) {
                // A non-number ("nan" and "inf" parse; validate() refuses them).
                throw IoError(Subject::file(path),
                              "line " + std::to_string(lineNo) + ": malformed vertex");
            }
        } else if (line[0] == 'f' && (line[1] == ' ' || line[1] == '\t')) {
            std::istringstream ls(line.substr(2));
            std::string corner;
            poly.clear();
            while (ls >> corner) {
                long long v;
                try {
                    v = std::stoll(corner.substr(0, corner.find('/')));
                } catch (const std::exception&) {
                    throw IoError(Subject::file(path),
                                  "line " + std::to_string(lineNo) + ": malformed face");
                }
                // OBJ indices are 1-based; negative ones count back from the last vertex.
                poly.push_back(v < 0 ? static_cast<long long>(mesh.points.size()) + v : v - 1);
            }
            addPolygon(mesh, poly, path, faceNo++);
        }
    }
    return mesh;
}

void writeObj(const std::string& path, const TriangleMesh& mesh) {
    std::ostringstream out;
    out.precision(9);
    out << "# femo " << version() << ", frame LPS, units mm\n";
    for (const auto& p : mesh.points) out << "v " << p[0] << ' ' << p[1] << ' ' << p[2] << '\n';
    for (const auto& t : mesh.triangles)
        out << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
    writeFileAtomic(path, out.str());
}

// ---------------------------------------------------------------- STL
/// STL stores each triangle's corners separately: weld identical corners back into vertices.
struct PointHash {
    std::size_t operator()(const openvdb::Vec3s& p) const {
        std::uint32_t b[3];
        std::memcpy(b, p.asPointer(), 12);
        return (std::size_t(b[0]) * 73856093u) ^ (std::size_t(b[1]) * 19349663u) ^
               (std::size_t(b[2]) * 83492791u);
    }
};

TriangleMesh readStl(const std::string& path, const std::string& data) {
    TriangleMesh mesh;
    std::unordered_map<openvdb::Vec3s, std::uint32_t, PointHash> index;
    auto vertex = [&](const openvdb::Vec3s& p) {
        auto [it, inserted] = index.try_emplace(p, static_cast<std::uint32_t>(mesh.points.size()));
        if (inserted) mesh.points.push_back(p);
        return it->second;
    };
    std::uint32_t count = 0;
    if (data.size() >= 84) std::memcpy(&count, data.data() + 80, 4);
    const bool binary = data.size() >= 84 && data.size() == 84 + 50ull * count;
    if (binary) {
        checkMeshElementCount(path, count, "the STL header");
        mesh.triangles.reserve(count);
        for (std::uint32_t f = 0; f < count; ++f) {
            const char* rec = data.data() + 84 + 50ull * f;
            std::uint32_t tri[3];
            for (int k = 0; k < 3; ++k) {
                float c[3];
                std::memcpy(c, rec + 12 + 12 * k, 12);
                tri[k] = vertex(openvdb::Vec3s(c[0], c[1], c[2]));
            }
            mesh.triangles.emplace_back(tri[0], tri[1], tri[2]);
        }
    } else if (data.compare(0, 5, "solid") == 0) {
        std::istringstream in(data);
        std::string word;
        std::vector<std::uint32_t> corners;
        while (in >> word) {
            if (word == "vertex") {
                float x, y, z;
                if (!(in >> x >> y >> z))
                    throw IoError(Subject::file(path), "STL: malformed vertex");
                corners.push_back(vertex(openvdb::Vec3s(x, y, z)));
            } else if (word == "endloop") {
                if (corners.size() != 3)
                    throw IoError(Subject::file(path), "STL: facet without 3 vertices");
                mesh.triangles.emplace_back(corners[0], corners[1], corners[2]);
                corners.clear();
            }
        }
    } else {
        throw IoError(Subject::file(path),
                      data.size() < 84
                          ? "STL: file is truncated"
                          : "STL: size does not match the triangle count (truncated?)");
    }
    return mesh;
}

void writeStl(const std::string& path, const TriangleMesh& mesh) {
    std::string out(84 + 50 * mesh.triangles.size(), '\0');
    const std::string head = "femo " + version() + " binary STL, frame LPS, units mm";
    std::memcpy(out.data(), head.data(), std::min<std::size_t>(head.size(), 80));
    const std::uint32_t n = static_cast<std::uint32_t>(mesh.triangles.size());
    std::memcpy(out.data() + 80, &n, 4);
    for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
        char* rec = out.data() + 84 + 50 * f;
        const auto& t = mesh.triangles[f];
        const openvdb::Vec3s a = mesh.points[t[0]], b = mesh.points[t[1]], c = mesh.points[t[2]];
        openvdb::Vec3s nrm = (b - a).cross(c - a);
        const float len = nrm.length();
        if (len > 0) nrm /= len;
        std::memcpy(rec, nrm.asPointer(), 12);
        std::memcpy(rec + 12, a.asPointer(), 12);
        std::memcpy(rec + 24, b.asPointer(), 12);
        std::memcpy(rec + 36, c.asPointer(), 12);
    }
    writeFileAtomic(path, out);
}

}  // namespace

// ---------------------------------------------------------------- Frame
Frame Frame::fromJson(const nlohmann::json& j) {
    Frame f;
    try {
        f.units = j.value("units", std::string("mm"));
        f.unitsToMm = mmPerUnit(f.units);
        if (j.contains("left")) f.left = j["left"].get<std::string>();
        if (j.contains("right")) f.left = negate(j["right"].get<std::string>());
        if (j.contains("anterior")) f.anterior = j["anterior"].get<std::string>();
        if (j.contains("posterior")) f.anterior = negate(j["posterior"].get<std::string>());
        for (const char* k : {"up", "superior"})
            if (j.contains(k)) f.up = j[k].get<std::string>();
        for (const char* k : {"down", "inferior"})
            if (j.contains(k)) f.up = negate(j[k].get<std::string>());
    } catch (const nlohmann::json::exception& e) {
        throw InvalidInput(Subject::parameter("frame"), e.what());
    }
    const Axis l = parseAxis(f.left, "left"), a = parseAxis(f.anterior, "anterior"),
               u = parseAxis(f.up, "up");
    if (l.index == a.index || l.index == u.index || a.index == u.index) {
        throw InvalidInput(Subject::parameter("frame"),
                           "left, anterior and up must be three different axes");
    }
    return f;
}

Frame Frame::parse(const std::string& spec) {
    const std::string s = lower(spec);
    if (s.empty() || s == "lps") return fromJson(nlohmann::json::object());
    if (s == "ras")
        return fromJson({{"units", "mm"}, {"left", "-x"}, {"anterior", "+y"}, {"up", "+z"}});
    if (s == "makehuman")
        return fromJson({{"units", "dm"}, {"left", "+x"}, {"anterior", "+z"}, {"up", "+y"}});
    if (s == "blender")
        return fromJson({{"units", "m"}, {"left", "+x"}, {"anterior", "-y"}, {"up", "+z"}});
    nlohmann::json j = nlohmann::json::object();
    std::istringstream in(s);
    std::string item;
    while (std::getline(in, item, ',')) {
        const auto eq = item.find('=');
        if (eq == std::string::npos)
            throw InvalidInput(Subject::parameter("frame"), "expected key=value in '" + item + "'");
        j[item.substr(0, eq)] = item.substr(eq + 1);
    }
    return fromJson(j);
}

nlohmann::json Frame::toJson() const {
    return {{"units", units}, {"left", left}, {"anterior", anterior}, {"up", up}};
}

openvdb::Vec3d Frame::toLps(const openvdb::Vec3d& p) const {
    const Axis l = parseAxis(left, "left"), a = parseAxis(anterior, "anterior"),
               u = parseAxis(up, "up");
    // LPS: +x left, +y posterior (= -anterior), +z superior.
    return openvdb::Vec3d(l.sign * p[l.index], -a.sign * p[a.index], u.sign * p[u.index]) *
           unitsToMm;
}

bool Frame::mirrors() const {
    const openvdb::Vec3d ex = toLps({1, 0, 0}), ey = toLps({0, 1, 0}), ez = toLps({0, 0, 1});
    return ex.dot(ey.cross(ez)) < 0.0;
}

bool isMeshPath(const std::string& path) {
    const std::string ext = extensionOf(path);
    return ext == ".ply" || ext == ".obj" || ext == ".stl";
}

TriangleMesh readMesh(const std::string& path, const Frame& frame) {
    const std::string ext = extensionOf(path);
    if (!isMeshPath(path))
        throw IoError(Subject::file(path),
                      "unknown mesh extension '" + ext + "' (use .ply, .obj, .stl)");
    const std::string data = readFile(path);
    TriangleMesh mesh = ext == ".ply"   ? readPly(path, data)
                        : ext == ".obj" ? readObj(path, data)
                                        : readStl(path, data);
    validate(path, mesh);
    for (auto& p : mesh.points) p = openvdb::Vec3s(frame.toLps(openvdb::Vec3d(p)));
    if (frame.mirrors()) flipOrientation(mesh);
    return mesh;
}

void writeMesh(const std::string& path, const TriangleMesh& mesh, MeshEncoding encoding) {
    const std::string ext = extensionOf(path);
    if (ext == ".ply")
        writePly(path, mesh, encoding);
    else if (ext == ".obj")
        writeObj(path, mesh);
    else if (ext == ".stl")
        writeStl(path, mesh);
    else
        throw IoError(Subject::file(path),
                      "unknown mesh extension '" + ext + "' (use .ply, .obj, .stl)");
}

}  // namespace femo::io
