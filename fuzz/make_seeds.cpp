// fuzz_make_seeds OUT: small valid inputs of every format femo reads, written by femo's own
// writers into OUT/<target>/ (fuzz/make_corpus.sh runs it, adds nibabel's NIfTI and the shipped
// data files). Small on purpose: libFuzzer mutates a few-kB file far more usefully than a
// whole-body one.
#include <openvdb/openvdb.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include "libfemo/core/error.h"
#include "libfemo/core/transform.h"
#include "libfemo/io/image_io.h"
#include "libfemo/io/landmarks.h"
#include "libfemo/io/mesh_io.h"
#include "libfemo/io/vdb_io.h"

namespace {
namespace io = femo::io;

/// A 6 x 5 x 4 label map: a block of 1 with a core of 2 and one voxel of 300 (int16 on disk).
openvdb::Int32Grid::Ptr smallLabels(bool wide) {
    auto grid = openvdb::Int32Grid::create(0);
    auto acc = grid->getAccessor();
    for (int i = 1; i < 5; ++i)
        for (int j = 1; j < 4; ++j)
            for (int k = 0; k < 4; ++k) acc.setValue({i, j, k}, (i == 2 && j == 2) ? 2 : 1);
    if (wide) acc.setValue({0, 0, 0}, 300);
    return grid;
}

femo::TriangleMesh tetrahedron() {
    femo::TriangleMesh mesh;
    mesh.points = {{0, 0, 0}, {10, 0, 0}, {0, 10, 0}, {0, 0, 10}};
    mesh.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
    return mesh;
}

void images(const std::filesystem::path& out) {
    femo::ImageGeometry g;
    g.size = openvdb::Coord(6, 5, 4);
    g.spacing = openvdb::Vec3d(1.0, 1.0, 4.0);
    g.origin = openvdb::Vec3d(-3.0, 2.5, 100.0);
    for (const bool wide : {false, true}) {
        const std::string tag = wide ? "int16" : "uint8";
        const auto labels = smallLabels(wide);
        labels->setTransform(femo::makeTransform(g));
        io::writeLabelImage((out / "nifti" / ("labels-" + tag + ".nii")).string(), *labels, g);
        io::writeLabelImage((out / "nifti" / ("labels-" + tag + ".nii.gz")).string(), *labels, g);
        io::writeLabelImage((out / "nrrd" / ("labels-" + tag + ".nrrd")).string(), *labels, g);
        io::writeLabelImage((out / "metaimage" / ("labels-" + tag + ".mha")).string(), *labels, g);
    }
}

void meshes(const std::filesystem::path& out) {
    const auto mesh = tetrahedron();
    io::writeMesh((out / "ply" / "tetrahedron-binary.ply").string(), mesh);
    io::writeMesh((out / "ply" / "tetrahedron-ascii.ply").string(), mesh, io::MeshEncoding::Ascii);
    io::writeMesh((out / "obj" / "tetrahedron.obj").string(), mesh);
    io::writeMesh((out / "stl" / "tetrahedron.stl").string(), mesh);
}

void landmarks(const std::filesystem::path& out) {
    io::Landmarks marks;
    marks.points["femoral_head_left"] = {80.0, 10.0, 900.0};
    marks.points["femoral_head_right"] = {-80.0, 10.0, 900.0};
    marks.points["l3_l4_disc"] = {0.0, 60.0, 1010.0};
    io::writeLandmarks((out / "landmarks" / "maternal.json").string(), marks);
}

void vdbs(const std::filesystem::path& out) {
    // A coarse sphere level set and a small label grid, as femo's model files hold them.
    auto sphere =
        openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(4.0f, {0, 0, 0}, 2.0f, 1.5f);
    sphere->setName("uterine_wall");
    auto labels = smallLabels(false);
    labels->setName("labels");
    openvdb::MetaMap meta;
    meta.insertMeta("femo:command", openvdb::StringMetadata("fuzz_make_seeds"));
    io::writeVdb((out / "vdb" / "model.vdb").string(), {sphere, labels}, meta);
    io::writeVdb((out / "vdb" / "labels.vdb").string(), {labels});
}
}  // namespace

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: fuzz_make_seeds OUT\n");
        return 2;
    }
    const std::filesystem::path out = argv[1];
    try {
        io::initialize();
        for (const char* target :
             {"nifti", "nrrd", "metaimage", "ply", "obj", "stl", "landmarks", "vdb"})
            std::filesystem::create_directories(out / target);
        images(out);
        meshes(out);
        landmarks(out);
        vdbs(out);
    } catch (const femo::Error& e) {
        std::fprintf(stderr, "fuzz_make_seeds: %s\n", e.what());
        return 1;
    }
    return 0;
}
