#include "libfemo/fetus/skinning.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "libfemo/core/error.h"

namespace femo::fetus {

SkinningMethod skinningMethodFromName(const std::string& name) {
    if (name == "lbs") return SkinningMethod::Linear;
    if (name == "dqs") return SkinningMethod::DualQuaternion;
    throw InvalidInput(Subject::parameter("skinning"), "must be lbs or dqs, not '" + name + "'");
}

const char* skinningMethodName(SkinningMethod method) {
    return method == SkinningMethod::Linear ? "lbs" : "dqs";
}

namespace {

/// A unit dual quaternion r + eps d of a rigid motion: d = t r / 2 (Kavan et al. 2008, sec. 3).
struct DualQuaternion {
    Eigen::Quaterniond r, d;
};

DualQuaternion dualQuaternionOf(const Eigen::Isometry3d& g) {
    DualQuaternion q;
    q.r = Eigen::Quaterniond(g.linear()).normalized();
    const Eigen::Vector3d t = g.translation();
    q.d = Eigen::Quaterniond(0, t[0], t[1], t[2]) * q.r;
    q.d.coeffs() *= 0.5;
    return q;
}

}  // namespace

std::vector<openvdb::Vec3s> skinPoints(const std::vector<openvdb::Vec3s>& rest,
                                       const SkinWeights& weights,
                                       const std::array<Eigen::Isometry3d, kBoneCount>& G,
                                       SkinningMethod method) {
    if (weights.size() != rest.size())
        throw InvalidInput(Subject::object("skin weights"),
                           "one weight set per vertex is needed (" +
                               std::to_string(weights.size()) + " for " +
                               std::to_string(rest.size()) + " vertices)");
    std::array<DualQuaternion, kBoneCount> dq;
    for (int j = 0; j < kBoneCount; ++j) dq[j] = dualQuaternionOf(G[j]);
    std::vector<openvdb::Vec3s> out(rest.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rest.size(), 8192), [&](const auto& r) {
        for (std::size_t v = r.begin(); v != r.end(); ++v) {
            const Eigen::Vector3d x(rest[v][0], rest[v][1], rest[v][2]);
            const auto& bo = weights.bones[v];
            const auto& wo = weights.weights[v];
            Eigen::Vector3d y = Eigen::Vector3d::Zero();
            if (method == SkinningMethod::Linear) {
                // x + sum w (G x - x): equal to sum w G x as the weights sum to 1, and exact
                // for identity transforms even where the float weights sum to 1 +- 1e-7.
                for (int k = 0; k < SkinWeights::kMaxInfluences; ++k)
                    if (wo[k] > 0.f) y += double(wo[k]) * (G[bo[k]] * x - x);
                y += x;
            } else {
                // Blend in the hemisphere of the dominant bone's rotation (q and -q are the
                // same rotation; without the sign flip the blend can pass through zero).
                const Eigen::Quaterniond& pivot = dq[bo[0]].r;
                Eigen::Vector4d r = Eigen::Vector4d::Zero(), d = Eigen::Vector4d::Zero();
                for (int k = 0; k < SkinWeights::kMaxInfluences; ++k) {
                    if (!(wo[k] > 0.f)) continue;
                    const DualQuaternion& q = dq[bo[k]];
                    const double s = q.r.coeffs().dot(pivot.coeffs()) < 0 ? -1.0 : 1.0;
                    r += s * double(wo[k]) * q.r.coeffs();
                    d += s * double(wo[k]) * q.d.coeffs();
                }
                const double norm = r.norm();
                r /= norm;
                d /= norm;
                // x' = R(r) x + 2 (r_w d_v - d_w r_v + r_v x d_v) (Kavan et al. 2008, alg. 1).
                const Eigen::Quaterniond rq(r[3], r[0], r[1], r[2]);
                const Eigen::Vector3d rv = r.head<3>(), dv = d.head<3>();
                y = rq * x + 2.0 * (r[3] * dv - d[3] * rv + rv.cross(dv));
            }
            out[v] = openvdb::Vec3s(float(y[0]), float(y[1]), float(y[2]));
        }
    });
    return out;
}

TriangleMesh skinMesh(const TriangleMesh& mesh, const SkinWeights& weights,
                      const std::array<Eigen::Isometry3d, kBoneCount>& G, SkinningMethod method) {
    TriangleMesh out;
    out.points = skinPoints(mesh.points, weights, G, method);
    out.triangles = mesh.triangles;
    return out;
}

}  // namespace femo::fetus
