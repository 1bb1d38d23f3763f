#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include "libfemo/fetus/gltf.h"

#include <tiny_gltf.h>

#include <cstring>
#include <functional>
#include <sstream>

#include "libfemo/core/error.h"
#include "libfemo/io/atomic_file.h"

namespace femo::fetus {

namespace {

/// femo (LPS mm) -> glTF (Y up, Z forward, m): a proper rotation and a scale.
Eigen::Matrix3d toGltfAxes() {
    Eigen::Matrix3d A;
    A << 1, 0, 0, 0, 0, 1, 0, -1, 0;
    return A;
}
constexpr double kMetresPerMm = 1e-3;

/// A rigid motion of femo's frame expressed in glTF's.
Eigen::Isometry3d toGltf(const Eigen::Isometry3d& g) {
    const Eigen::Matrix3d A = toGltfAxes();
    Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
    out.linear() = A * g.linear() * A.transpose();
    out.translation() = kMetresPerMm * (A * g.translation());
    return out;
}
Eigen::Isometry3d fromGltf(const Eigen::Isometry3d& g) {
    const Eigen::Matrix3d A = toGltfAxes();
    Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
    out.linear() = A.transpose() * g.linear() * A;
    out.translation() = (A.transpose() * g.translation()) / kMetresPerMm;
    return out;
}
/// The bind frame of joint j in glTF: [A B | A p / 1000].
Eigen::Isometry3d bindFrame(const Armature& a, int j) {
    const Eigen::Matrix3d A = toGltfAxes();
    Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
    m.linear() = A * a.bones[j].frame;
    m.translation() = kMetresPerMm * (A * a.bones[j].joint);
    return m;
}

void setTrs(tinygltf::Node& node, const Eigen::Isometry3d& m) {
    const Eigen::Quaterniond q(m.linear());
    node.translation = {m.translation()[0], m.translation()[1], m.translation()[2]};
    node.rotation = {q.x(), q.y(), q.z(), q.w()};
}

Eigen::Isometry3d localOf(const tinygltf::Node& node) {
    Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
    if (node.matrix.size() == 16) {
        Eigen::Matrix4d M;
        for (int c = 0; c < 4; ++c)
            for (int r = 0; r < 4; ++r) M(r, c) = node.matrix[std::size_t(c * 4 + r)];
        m.matrix() = M;
        return m;
    }
    if (node.rotation.size() == 4)
        m.linear() = Eigen::Quaterniond(node.rotation[3], node.rotation[0], node.rotation[1],
                                        node.rotation[2])
                         .normalized()
                         .toRotationMatrix();
    if (node.translation.size() == 3)
        m.translation() =
            Eigen::Vector3d(node.translation[0], node.translation[1], node.translation[2]);
    return m;
}

template <typename T>
int addAccessor(tinygltf::Model& model, const std::vector<T>& data, int componentType, int type,
                std::size_t count, int target) {
    tinygltf::Buffer& buf = model.buffers[0];
    while (buf.data.size() % 4) buf.data.push_back(0);  // accessors align to 4 bytes
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = buf.data.size();
    view.byteLength = data.size() * sizeof(T);
    if (target) view.target = target;
    const auto* bytes = reinterpret_cast<const unsigned char*>(data.data());
    buf.data.insert(buf.data.end(), bytes, bytes + view.byteLength);
    model.bufferViews.push_back(view);
    tinygltf::Accessor acc;
    acc.bufferView = int(model.bufferViews.size() - 1);
    acc.componentType = componentType;
    acc.type = type;
    acc.count = count;
    model.accessors.push_back(acc);
    return int(model.accessors.size() - 1);
}

}  // namespace

void writeRiggedGltf(const std::string& path, const TriangleMesh& mesh, const SkinWeights& weights,
                     const Armature& armature, const Pose& pose) {
    if (weights.size() != mesh.points.size())
        throw InvalidInput(Subject::file(path), "the skin weights do not match the mesh");
    tinygltf::Model model;
    model.asset.version = "2.0";
    model.asset.generator = "femo pose";
    model.buffers.resize(1);
    const Eigen::Matrix3d A = toGltfAxes();

    // Mesh in the bind pose (glTF frame).
    std::vector<float> pos;
    pos.reserve(mesh.points.size() * 3);
    std::vector<double> lo(3, 1e300), hi(3, -1e300);
    for (const auto& p : mesh.points) {
        const Eigen::Vector3d q = kMetresPerMm * (A * Eigen::Vector3d(p[0], p[1], p[2]));
        for (int k = 0; k < 3; ++k) {
            pos.push_back(float(q[k]));
            lo[k] = std::min(lo[k], double(float(q[k])));
            hi[k] = std::max(hi[k], double(float(q[k])));
        }
    }
    std::vector<std::uint32_t> idx;
    idx.reserve(mesh.triangles.size() * 3);
    for (const auto& t : mesh.triangles)
        for (int k = 0; k < 3; ++k) idx.push_back(t[k]);
    std::vector<std::uint8_t> joints;
    std::vector<float> w;
    for (std::size_t v = 0; v < weights.size(); ++v)
        for (int k = 0; k < SkinWeights::kMaxInfluences; ++k) {
            joints.push_back(weights.bones[v][k]);
            w.push_back(weights.weights[v][k]);
        }
    const std::size_t n = mesh.points.size();
    const int aPos = addAccessor(model, pos, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n,
                                 TINYGLTF_TARGET_ARRAY_BUFFER);
    model.accessors[aPos].minValues = lo;
    model.accessors[aPos].maxValues = hi;
    const int aIdx =
        addAccessor(model, idx, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                    idx.size(), TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    const int aJoints = addAccessor(model, joints, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE,
                                    TINYGLTF_TYPE_VEC4, n, TINYGLTF_TARGET_ARRAY_BUFFER);
    const int aWeights = addAccessor(model, w, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, n,
                                     TINYGLTF_TARGET_ARRAY_BUFFER);
    std::vector<float> ibm;
    for (int j = 0; j < kBoneCount; ++j) {
        const Eigen::Matrix4d M = bindFrame(armature, j).inverse().matrix();
        for (int c = 0; c < 4; ++c)
            for (int r = 0; r < 4; ++r) ibm.push_back(float(M(r, c)));  // column-major
    }
    const int aIbm =
        addAccessor(model, ibm, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_MAT4, kBoneCount, 0);

    tinygltf::Primitive prim;
    prim.attributes["POSITION"] = aPos;
    prim.attributes["JOINTS_0"] = aJoints;
    prim.attributes["WEIGHTS_0"] = aWeights;
    prim.indices = aIdx;
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    tinygltf::Mesh gm;
    gm.name = "fetal_body";
    gm.primitives.push_back(prim);
    model.meshes.push_back(gm);

    // Nodes: 0 the root (the fetus's rigid motion), 1 the skinned mesh, 2.. the joints.
    const auto G = forwardKinematics(armature, pose);
    const Eigen::Isometry3d rootG = toGltf(pose.root);
    model.nodes.resize(2 + kBoneCount);
    model.nodes[0].name = "fetus";
    setTrs(model.nodes[0], rootG);
    model.nodes[0].children = {1, 2};
    model.nodes[1].name = "fetal_body";
    model.nodes[1].mesh = 0;
    model.nodes[1].skin = 0;
    std::array<Eigen::Isometry3d, kBoneCount> posedGlobal;
    for (int j = 0; j < kBoneCount; ++j) {
        posedGlobal[j] = toGltf(G[j]) * bindFrame(armature, j);
        const int parent = kBones[j].parent;
        const Eigen::Isometry3d local =
            (parent < 0 ? rootG : posedGlobal[parent]).inverse() * posedGlobal[j];
        tinygltf::Node& node = model.nodes[std::size_t(2 + j)];
        node.name = kBones[j].name;
        setTrs(node, local);
        if (parent >= 0) model.nodes[std::size_t(2 + parent)].children.push_back(2 + j);
    }
    tinygltf::Skin skin;
    skin.name = "fetal_armature";
    skin.inverseBindMatrices = aIbm;
    skin.skeleton = 2;
    for (int j = 0; j < kBoneCount; ++j) skin.joints.push_back(2 + j);
    model.skins.push_back(skin);
    tinygltf::Scene scene;
    scene.name = "femo fetus";
    scene.nodes = {0};
    model.scenes.push_back(scene);
    model.defaultScene = 0;

    std::ostringstream out;
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToStream(&model, out, true, false))
        throw IoError(Subject::file(path), "glTF serialisation failed");
    io::writeFileAtomic(path, out.str());
}

Pose readGltfPose(const std::string& path, const Armature& armature) {
    io::requireFile(path);
    tinygltf::Model model;
    tinygltf::TinyGLTF loader;
    std::string err, warn;
    const bool binary = path.size() > 4 && path.substr(path.size() - 4) == ".glb";
    const bool ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                           : loader.LoadASCIIFromFile(&model, &err, &warn, path);
    if (!ok) {
        const auto nl = err.find('\n');
        throw IoError(
            Subject::file(path),
            "not a readable glTF file: " + (err.empty() ? std::string("?") : err.substr(0, nl)));
    }
    if (model.skins.empty()) throw IoError(Subject::file(path), "the glTF file has no skin");
    const tinygltf::Skin& skin = model.skins[0];
    // Node parents, then global transforms down the hierarchy.
    const std::size_t nn = model.nodes.size();
    std::vector<int> parent(nn, -1);
    for (std::size_t i = 0; i < nn; ++i)
        for (int c : model.nodes[i].children) {
            if (c < 0 || std::size_t(c) >= nn)
                throw IoError(Subject::file(path), "a node child out of range");
            parent[std::size_t(c)] = int(i);
        }
    std::vector<Eigen::Isometry3d> global(nn);
    std::vector<char> done(nn, 0);
    const std::function<const Eigen::Isometry3d&(int, int)> globalOf =
        [&](int i, int depth) -> const Eigen::Isometry3d& {
        if (depth > int(nn)) throw IoError(Subject::file(path), "the node hierarchy has a cycle");
        if (!done[i]) {
            const Eigen::Isometry3d local = localOf(model.nodes[std::size_t(i)]);
            global[i] = parent[i] < 0 ? local : globalOf(parent[i], depth + 1) * local;
            done[i] = 1;
        }
        return global[i];
    };
    // The inverse bind matrices of the file (the bind pose it was posed from).
    std::vector<Eigen::Isometry3d> ibm(skin.joints.size(), Eigen::Isometry3d::Identity());
    if (skin.inverseBindMatrices >= 0) {
        const tinygltf::Accessor& acc = model.accessors[std::size_t(skin.inverseBindMatrices)];
        if (acc.type != TINYGLTF_TYPE_MAT4 || acc.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT ||
            acc.count < skin.joints.size() || acc.bufferView < 0)
            throw IoError(Subject::file(path), "malformed inverse bind matrices");
        const tinygltf::BufferView& view = model.bufferViews[std::size_t(acc.bufferView)];
        const auto& data = model.buffers[std::size_t(view.buffer)].data;
        const std::size_t start = view.byteOffset + acc.byteOffset;
        const std::size_t stride = view.byteStride ? view.byteStride : 64;
        if (start + stride * (skin.joints.size() - 1) + 64 > data.size())
            throw IoError(Subject::file(path), "inverse bind matrices beyond their buffer");
        for (std::size_t j = 0; j < skin.joints.size(); ++j) {
            float m[16];
            std::memcpy(m, data.data() + start + j * stride, sizeof(m));
            Eigen::Matrix4d M;
            for (int c = 0; c < 4; ++c)
                for (int r = 0; r < 4; ++r) M(r, c) = m[c * 4 + r];
            ibm[j].matrix() = M;
        }
    }
    // Skinning transform per bone (glTF frame): global joint x inverse bind.
    std::array<Eigen::Isometry3d, kBoneCount> G;
    std::array<bool, kBoneCount> found{};
    int rootNode = -1;
    for (std::size_t s = 0; s < skin.joints.size(); ++s) {
        const int node = skin.joints[s];
        if (node < 0 || std::size_t(node) >= nn)
            throw IoError(Subject::file(path), "a skin joint out of range");
        int j;
        try {
            j = boneIndex(model.nodes[std::size_t(node)].name);
        } catch (const InvalidInput&) {
            continue;  // a joint femo does not know (an extra bone a user added)
        }
        G[j] = fromGltf(globalOf(node, 0) * ibm[s]);
        found[j] = true;
        if (j == 0) rootNode = parent[std::size_t(node)];
    }
    for (int j = 0; j < kBoneCount; ++j)
        if (!found[j])
            throw IoError(Subject::file(path),
                          std::string("the skin has no joint named ") + kBones[j].name);
    // Back to femo's pose: the root node's motion, then each bone relative to its parent.
    Pose pose;
    pose.root = rootNode >= 0 ? fromGltf(globalOf(rootNode, 0)) : Eigen::Isometry3d::Identity();
    for (int j = 0; j < kBoneCount; ++j) {
        const int p = kBones[j].parent;
        const Eigen::Matrix3d D = ((p < 0 ? pose.root : G[p]).inverse() * G[j]).linear();
        pose.eulerDeg[j] = eulerXyzDegFromRotation(armature.bones[j].frame.transpose() * D *
                                                   armature.bones[j].frame);
    }
    return pose;
}

}  // namespace femo::fetus
