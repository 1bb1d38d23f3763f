#include "libfemo/fetus/pose.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

#include "libfemo/core/error.h"
#include "libfemo/core/tissue.h"
#include "libfemo/io/json_io.h"

namespace femo::fetus {

namespace {

Eigen::Vector3d vec3(const nlohmann::json& v, const std::string& file, const std::string& key) {
    const openvdb::Vec3d p = io::vec3FromJson(v, file, key);
    return {p[0], p[1], p[2]};
}

/// A rotation given as {"euler_xyz_deg": [...]} or {"axis_angle_deg": {"axis", "angle"}};
/// @a other lists the further keys the object may hold.
Eigen::Matrix3d rotationFromJson(const nlohmann::json& v, const std::string& file,
                                 const std::string& key, const std::set<std::string>& other) {
    if (!v.is_object()) throw IoError(Subject::file(file), key + " must be an object");
    std::vector<std::string> keys{"euler_xyz_deg", "axis_angle_deg"};
    keys.insert(keys.end(), other.begin(), other.end());
    io::requireKnownKeys(v, keys, file, key);
    int given = 0;
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    for (const auto& [k, value] : v.items()) {
        if (k == "euler_xyz_deg") {
            R = rotationFromEulerXyzDeg(vec3(value, file, key + ".euler_xyz_deg"));
            ++given;
        } else if (k == "axis_angle_deg") {
            const std::string kk = key + ".axis_angle_deg";
            if (!value.is_object() || !value.contains("axis") || !value.contains("angle"))
                throw IoError(Subject::file(file), kk + " needs \"axis\" and \"angle\"");
            io::requireKnownKeys(value, {"axis", "angle"}, file, kk);
            const Eigen::Vector3d axis = vec3(value["axis"], file, kk + ".axis");
            if (!value["angle"].is_number())
                throw IoError(Subject::file(file), kk + ".angle must be a number");
            if (axis.norm() < 1e-9)
                throw IoError(Subject::file(file), kk + ".axis must not be zero");
            R = Eigen::AngleAxisd(value["angle"].get<double>() * M_PI / 180.0, axis.normalized())
                    .toRotationMatrix();
            ++given;
        }
    }
    if (given > 1)
        throw IoError(Subject::file(file),
                      key + ": give euler_xyz_deg or axis_angle_deg, not both");
    return R;
}

const std::map<std::string, Presentation> kPresentations = {
    {"keep", Presentation::Keep},
    {"cephalic", Presentation::Cephalic},
    {"breech", Presentation::Breech},
    {"transverse", Presentation::Transverse}};

}  // namespace

PoseSpec poseFromJson(const nlohmann::json& doc, const std::string& name) {
    if (!doc.is_object()) throw IoError(Subject::file(name), "a pose file is a JSON object");
    io::requireKnownKeys(doc, {"presentation", "bones", "root", "notes", "source", "convention"},
                         name, "");
    PoseSpec spec;
    spec.name = name;
    for (const auto& [key, value] : doc.items()) {
        if (key == "presentation") {
            if (!value.is_string() || !kPresentations.count(value.get<std::string>()))
                throw IoError(Subject::file(name),
                              "presentation must be keep, cephalic, breech or transverse");
            spec.presentation = kPresentations.at(value.get<std::string>());
        } else if (key == "bones") {
            if (!value.is_object()) throw IoError(Subject::file(name), "bones must be an object");
            for (const auto& [bone, rot] : value.items()) {
                int j;
                try {
                    j = boneIndex(bone);
                } catch (const InvalidInput& e) {
                    throw IoError(Subject::file(name), "bones." + bone + ": " + e.reason());
                }
                spec.pose.eulerDeg[j] =
                    eulerXyzDegFromRotation(rotationFromJson(rot, name, "bones." + bone, {}));
                // Keep the given Euler angles exactly when they were given as such (the
                // decomposition is only unique up to the branch of the middle angle).
                if (rot.contains("euler_xyz_deg")) {
                    const Eigen::Vector3d e = vec3(rot["euler_xyz_deg"], name, "bones." + bone);
                    if (std::abs(e[1]) <= 90.0) spec.pose.eulerDeg[j] = e;
                }
            }
        } else if (key == "root") {
            spec.rootRotation = rotationFromJson(value, name, "root", {"translation_mm"});
            if (value.contains("translation_mm"))
                spec.rootTranslationMm = vec3(value["translation_mm"], name, "root.translation_mm");
        }
    }
    return spec;
}

PoseSpec readPoseFile(const std::string& path) {
    return io::readJsonWith(path, [&](const nlohmann::json& j) { return poseFromJson(j, path); });
}

nlohmann::json poseToJson(const Pose& pose) {
    nlohmann::json bones = nlohmann::json::object();
    for (int j = 0; j < kBoneCount; ++j)
        if (pose.eulerDeg[j] != Eigen::Vector3d::Zero())
            bones[kBones[j].name] = {
                {"euler_xyz_deg", {pose.eulerDeg[j][0], pose.eulerDeg[j][1], pose.eulerDeg[j][2]}}};
    const Eigen::Vector3d t = pose.root.translation();
    const Eigen::AngleAxisd aa(pose.root.linear());
    return {{"convention", "euler_xyz_deg: R = Rx Ry Rz in each bone's rest frame (femo)"},
            {"bones", bones},
            {"root_world",
             {{"axis", {aa.axis()[0], aa.axis()[1], aa.axis()[2]}},
              {"angle_deg", aa.angle() * 180.0 / M_PI},
              {"translation_mm", {t[0], t[1], t[2]}},
              {"note", "rotation about the world origin, then the translation"}}}};
}

std::vector<std::string> presetNames() {
    return TissueTable::dataNames("fetal_poses", "original.json");
}

PoseSpec readPreset(const std::string& name) {
    PoseSpec spec =
        readPoseFile(TissueTable::dataPreset("fetal_poses", "original.json", name, "pose preset"));
    spec.name = name;
    return spec;
}

Eigen::Vector3d armatureCentroid(const Armature& armature,
                                 const std::array<Eigen::Isometry3d, kBoneCount>* G) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int j = 0; j < kBoneCount; ++j) {
        const Bone& b = armature.bones[j];
        c += G ? Eigen::Vector3d((*G)[j] * b.joint + (*G)[j] * b.end)
               : Eigen::Vector3d(b.joint + b.end);
    }
    return c / (2.0 * kBoneCount);
}

Eigen::Vector3d posedCranialAxis(const Armature& armature,
                                 const std::array<Eigen::Isometry3d, kBoneCount>& G) {
    // The thorax ends on C7; the pelvis pivots about the sacrum.
    const Eigen::Vector3d c7 = G[2] * armature.bones[2].end;
    const Eigen::Vector3d sacrum = G[0] * armature.bones[0].joint;
    return (c7 - sacrum).normalized();
}

Eigen::Isometry3d presentationRoot(Presentation presentation, const Eigen::Vector3d& cranial,
                                   const Eigen::Vector3d& uterusAxis,
                                   const Eigen::Vector3d& pivot) {
    const Eigen::Vector3d u = uterusAxis.normalized();
    Eigen::Vector3d want;
    switch (presentation) {
        case Presentation::Keep:
            return Eigen::Isometry3d::Identity();
        case Presentation::Cephalic:
            want = -u;
            break;
        case Presentation::Breech:
            want = u;
            break;
        case Presentation::Transverse: {
            want = cranial - cranial.dot(u) * u;
            if (want.norm() < 1e-3) want = u.unitOrthogonal();  // exactly longitudinal now
            want.normalize();
            break;
        }
    }
    // The smallest rotation taking cranial onto want; for opposite axes the turn is about an axis
    // perpendicular to both (FromTwoVectors picks one).
    const Eigen::Matrix3d R = Eigen::Quaterniond::FromTwoVectors(cranial, want).toRotationMatrix();
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = R;
    T.translation() = pivot - R * pivot;
    return T;
}

std::vector<int> ikChain(const std::string& effector) {
    if (effector == "hand_l") return {6, 7, 8};
    if (effector == "hand_r") return {10, 11, 12};
    if (effector == "foot_l") return {14, 15, 16};
    if (effector == "foot_r") return {18, 19, 20};
    if (effector == "head") return {3, 4};
    throw InvalidInput(Subject::object(effector),
                       "not an IK end effector (hand_l, hand_r, foot_l, foot_r, head)");
}

namespace {
std::vector<IkTarget> ikTargetsFromJson(const nlohmann::json& doc, const std::string& path) {
    if (!doc.is_object() || !doc.contains("targets") || !doc["targets"].is_object())
        throw IoError(Subject::file(path),
                      "IK targets need a \"targets\" object {effector: [x, y, z]}");
    io::requireKnownKeys(doc, {"targets", "notes"}, path, "");
    std::vector<IkTarget> out;
    for (const auto& [name, value] : doc["targets"].items()) {
        try {
            ikChain(name);
        } catch (const InvalidInput& e) {
            throw IoError(Subject::file(path), "targets." + name + ": " + e.reason());
        }
        out.push_back({name, vec3(value, path, "targets." + name)});
    }
    if (out.empty()) throw IoError(Subject::file(path), "no targets");
    return out;
}
}  // namespace

std::vector<IkTarget> readIkTargets(const std::string& path) {
    return io::readJsonWith(
        path, [&](const nlohmann::json& doc) { return ikTargetsFromJson(doc, path); });
}

std::vector<IkResult> solveIk(const Armature& armature, Pose& pose,
                              const std::vector<IkTarget>& targets, const IkOptions& options) {
    std::set<std::string> seen;
    std::vector<IkResult> results;
    for (const IkTarget& t : targets) {
        if (!seen.insert(t.effector).second)
            throw InvalidInput(Subject::object(t.effector), "two IK targets on one effector");
        const std::vector<int> chain = ikChain(t.effector);
        const int tip = chain.back();
        const auto effector = [&](const Pose& p) {
            return Eigen::Vector3d(forwardKinematics(armature, p)[tip] * armature.bones[tip].end);
        };
        const int m = 3 * int(chain.size());
        IkResult r;
        r.effector = t.effector;
        r.target = t.target;
        Eigen::Vector3d x = effector(pose);
        // The best pose seen: a damped step can overshoot on a limit, so the result keeps it.
        Pose best = pose;
        double bestErr = (t.target - x).norm();
        const double h = 1e-3;  // degrees, central differences
        for (int it = 0; it < options.maxIterations && bestErr > options.toleranceMm; ++it) {
            Eigen::MatrixXd J(3, m);
            for (int c = 0; c < m; ++c) {
                Pose a = pose, b = pose;
                a.eulerDeg[chain[c / 3]][c % 3] += h;
                b.eulerDeg[chain[c / 3]][c % 3] -= h;
                J.col(c) = (effector(a) - effector(b)) / (2 * h);
            }
            // Damped least squares: dq = J^T (J J^T + lambda^2 I)^-1 e (Buss 2004, eq. 11),
            // lambda in mm as the error; J in mm per degree.
            const Eigen::Vector3d e = t.target - x;
            const Eigen::Matrix3d JJt = J * J.transpose() + options.dampingMm * options.dampingMm *
                                                                (M_PI / 180.0) * (M_PI / 180.0) *
                                                                Eigen::Matrix3d::Identity();
            const Eigen::LDLT<Eigen::Matrix3d> ldlt(JJt);
            if (ldlt.info() != Eigen::Success)
                throw SolverError(Subject::object(t.effector), "IK step failed");
            Eigen::VectorXd dq = J.transpose() * ldlt.solve(e);
            const double big = dq.cwiseAbs().maxCoeff();
            if (big > options.maxStepDeg) dq *= options.maxStepDeg / big;
            for (int c = 0; c < m; ++c) pose.eulerDeg[chain[c / 3]][c % 3] += dq[c];
            // Limits on the chain only (the rest of the pose is the caller's).
            Pose limited = pose;
            clampToLimits(armature, limited);
            for (int bone : chain) pose.eulerDeg[bone] = limited.eulerDeg[bone];
            x = effector(pose);
            r.iterations = it + 1;
            const double err = (t.target - x).norm();
            if (err < bestErr) {
                bestErr = err;
                best = pose;
            }
        }
        pose = best;
        r.reached = effector(pose);
        r.residualMm = (t.target - r.reached).norm();
        results.push_back(r);
    }
    return results;
}

}  // namespace femo::fetus
