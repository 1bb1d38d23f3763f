#include "libfemo/fat/body_regions.h"

#include <algorithm>
#include <cmath>

#include "libfemo/core/error.h"

namespace femo::fat {

BodyFrame bodyFrame(const io::Landmarks& lm, double soleZ, double topZ, const std::string& name) {
    for (const char* n : {"femoral_head_left", "femoral_head_right", "l3_l4_disc"})
        if (!lm.has(n))
            throw InvalidInput(Subject::file(name),
                               std::string("no landmark ") + n +
                                   " (the maternal landmarks: femoral heads, L3/L4 disc)");
    if (!(topZ > soleZ)) throw InvalidInput(Subject::file(name), "the body has no height");
    BodyFrame f;
    f.femoralLeft = lm.points.at("femoral_head_left");
    f.femoralRight = lm.points.at("femoral_head_right");
    f.l3l4 = lm.points.at("l3_l4_disc");
    f.soleZ = soleZ;
    f.stature = topZ - soleZ;
    return f;
}

const std::string& bodyRegion(const openvdb::Vec3d& p, const BodyFrame& f) {
    // Winter (2009), fig. 4.1: shoulder 0.818 H, chest 0.720 H, knee 0.285 H.
    const double zShoulder = f.soleZ + 0.818 * f.stature, zChest = f.soleZ + 0.720 * f.stature,
                 zKnee = f.soleZ + 0.285 * f.stature;
    const openvdb::Vec3d mid = 0.5 * (f.femoralLeft + f.femoralRight);
    const double w = 1.8 * 0.5 * (f.femoralLeft - f.femoralRight).length();
    const double dx = std::abs(p[0] - mid[0]);
    const bool anterior = p[1] < f.l3l4[1];
    const auto& R = kRegions;  // abdomen, back, hips, thighs, arms, chest, other
    if (p[2] > zShoulder || p[2] < zKnee) return R[6];
    if (dx > w && p[2] > f.l3l4[2]) return R[4];
    if (p[2] < mid[2] - 80.0) return R[3];
    if (p[2] < f.l3l4[2]) return anterior && dx < 0.6 * w ? R[0] : R[2];
    if (p[2] < zChest) return anterior ? R[0] : R[1];
    return anterior ? R[5] : R[1];
}

Distribution distribution(std::vector<double> v) {
    if (v.empty()) return {};
    std::sort(v.begin(), v.end());
    const auto at = [&](double q) {
        const double x = q * double(v.size() - 1);
        const std::size_t i = std::size_t(std::floor(x));
        const std::size_t j = std::min(i + 1, v.size() - 1);
        return v[i] + (x - double(i)) * (v[j] - v[i]);
    };
    return {v.size(), v.front(), at(0.5), at(0.95), v.back()};
}

nlohmann::json toJson(const Distribution& d) {
    if (d.count == 0) return {{"count", 0}};
    return {
        {"count", d.count}, {"min", d.min}, {"median", d.median}, {"p95", d.p95}, {"max", d.max}};
}

}  // namespace femo::fat
