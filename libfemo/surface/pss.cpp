#include "libfemo/surface/pss.h"

#include <cmath>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "libfemo/core/error.h"

namespace femo::surface {

namespace {
constexpr float kFar = 1e18f;  // padding position: far outside any support, finite when squared
constexpr int kPopCount4[16] = {0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4};
}  // namespace

void SampleBlock::clear() {
    px.clear(), py.clear(), pz.clear(), nx.clear(), ny.clear(), nz.clear(), a.clear();
    count = 0;
}

void SampleBlock::push(const openvdb::Vec3d& p, const openvdb::Vec3d& n, float weight) {
    px.push_back(float(p[0])), py.push_back(float(p[1])), pz.push_back(float(p[2]));
    nx.push_back(float(n[0])), ny.push_back(float(n[1])), nz.push_back(float(n[2]));
    a.push_back(weight);
    ++count;
}

void SampleBlock::pad() {
    while (px.size() % 4) {
        px.push_back(kFar), py.push_back(kFar), pz.push_back(kFar);
        nx.push_back(0.f), ny.push_back(0.f), nz.push_back(0.f), a.push_back(0.f);
    }
}

PointSetSurface::PointSetSurface(const PointSamples& samples, const PssParameters& parameters)
    : samples_(samples), parameters_(parameters), index_(samples.points) {
    if (!(parameters.support > 0.0))
        throw InvalidInput(Subject::parameter("support"), "must be positive");
    if (!(parameters.hermite >= 0.0 && parameters.hermite <= 1.0))
        throw InvalidInput(Subject::parameter("hermite"), "must lie in [0, 1]");
    if (parameters.maxSteps < 1)
        throw InvalidInput(Subject::parameter("maxSteps"), "must be at least 1");
}

void PointSetSurface::gather(const openvdb::Vec3d& centre, double radius,
                             std::vector<std::uint32_t>& out) const {
    thread_local std::vector<double> d2;
    index_.radius(centre, radius, out, d2);
}

void PointSetSurface::gather(const openvdb::Vec3d& centre, double radius,
                             SampleBlock& block) const {
    thread_local std::vector<std::uint32_t> idx;
    gather(centre, radius, idx);
    block.clear();
    for (auto i : idx) block.push(samples_.points[i], samples_.normals[i], samples_.weights[i]);
    block.pad();
}

void PointSetSurface::filter(const SampleBlock& from, const openvdb::Vec3d& c, double radius,
                             SampleBlock& to) {
    to.clear();
    const float r2 = float(radius * radius), cx = float(c[0]), cy = float(c[1]), cz = float(c[2]);
    for (std::size_t i = 0; i < from.count; ++i) {
        const float dx = from.px[i] - cx, dy = from.py[i] - cy, dz = from.pz[i] - cz;
        if (dx * dx + dy * dy + dz * dz >= r2) continue;
        to.px.push_back(from.px[i]), to.py.push_back(from.py[i]), to.pz.push_back(from.pz[i]);
        to.nx.push_back(from.nx[i]), to.ny.push_back(from.ny[i]), to.nz.push_back(from.nz[i]);
        to.a.push_back(from.a[i]);
        ++to.count;
    }
    to.pad();
}

PointSetSurface::Local PointSetSurface::evaluate(const openvdb::Vec3d& q,
                                                 const SampleBlock& b) const {
    const double h = parameters_.support, lambda = parameters_.hermite;
    const float qx = float(q[0]), qy = float(q[1]), qz = float(q[2]);
    const float invh = float(1.0 / h), h2 = float(h * h);
    // Sums: W, sum w p, sum w n, sum w n (n . (q - p)); the Hermite centre is q - the last / W.
    float S[10] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
    int count = 0;
    const std::size_t n = b.px.size();
    // Normal of the nearest sample (normal-compatible neighbourhood).
    float n0x = 0.f, n0y = 0.f, n0z = 0.f;
    const float cosT = float(parameters_.normalCos);
    const bool compatible = cosT > -1.f;
#if defined(__SSE2__)
    if (compatible) {
        // Nearest sample, four lanes at a time (padding entries are far away).
        __m128 best = _mm_set1_ps(h2), bx = _mm_setzero_ps(), by = _mm_setzero_ps(),
               bz = _mm_setzero_ps();
        const __m128 Qx = _mm_set1_ps(qx), Qy = _mm_set1_ps(qy), Qz = _mm_set1_ps(qz);
        for (std::size_t i = 0; i < n; i += 4) {
            const __m128 dx = _mm_sub_ps(Qx, _mm_loadu_ps(&b.px[i])),
                         dy = _mm_sub_ps(Qy, _mm_loadu_ps(&b.py[i])),
                         dz = _mm_sub_ps(Qz, _mm_loadu_ps(&b.pz[i]));
            const __m128 d2 =
                _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)), _mm_mul_ps(dz, dz));
            const __m128 closer = _mm_cmplt_ps(d2, best);
            best = _mm_min_ps(d2, best);
            bx = _mm_or_ps(_mm_and_ps(closer, _mm_loadu_ps(&b.nx[i])), _mm_andnot_ps(closer, bx));
            by = _mm_or_ps(_mm_and_ps(closer, _mm_loadu_ps(&b.ny[i])), _mm_andnot_ps(closer, by));
            bz = _mm_or_ps(_mm_and_ps(closer, _mm_loadu_ps(&b.nz[i])), _mm_andnot_ps(closer, bz));
        }
        alignas(16) float d[4], x[4], y[4], z[4];
        _mm_store_ps(d, best), _mm_store_ps(x, bx), _mm_store_ps(y, by), _mm_store_ps(z, bz);
        float m = h2;
        for (int l = 0; l < 4; ++l) {
            if (d[l] < m) m = d[l], n0x = x[l], n0y = y[l], n0z = z[l];
        }
    }
#else
    if (compatible) {
        float best = h2;
        for (std::size_t i = 0; i < b.count; ++i) {
            const float dx = qx - b.px[i], dy = qy - b.py[i], dz = qz - b.pz[i];
            const float d2 = dx * dx + dy * dy + dz * dz;
            if (d2 < best) best = d2, n0x = b.nx[i], n0y = b.ny[i], n0z = b.nz[i];
        }
    }
#endif
#if defined(__SSE2__)
    __m128 acc[10];
    for (auto& x : acc) x = _mm_setzero_ps();
    const __m128 Qx = _mm_set1_ps(qx), Qy = _mm_set1_ps(qy), Qz = _mm_set1_ps(qz);
    const __m128 IH = _mm_set1_ps(invh), H2 = _mm_set1_ps(h2), one = _mm_set1_ps(1.f),
                 four = _mm_set1_ps(4.f);
    const __m128 N0x = _mm_set1_ps(n0x), N0y = _mm_set1_ps(n0y), N0z = _mm_set1_ps(n0z),
                 COS = _mm_set1_ps(compatible ? cosT : -2.f);
    for (std::size_t i = 0; i < n; i += 4) {
        const __m128 px = _mm_loadu_ps(&b.px[i]), py = _mm_loadu_ps(&b.py[i]),
                     pz = _mm_loadu_ps(&b.pz[i]);
        const __m128 dx = _mm_sub_ps(Qx, px), dy = _mm_sub_ps(Qy, py), dz = _mm_sub_ps(Qz, pz);
        const __m128 d2 =
            _mm_add_ps(_mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy)), _mm_mul_ps(dz, dz));
        const __m128 nx = _mm_loadu_ps(&b.nx[i]), ny = _mm_loadu_ps(&b.ny[i]),
                     nz = _mm_loadu_ps(&b.nz[i]);
        const __m128 agree =
            _mm_add_ps(_mm_add_ps(_mm_mul_ps(nx, N0x), _mm_mul_ps(ny, N0y)), _mm_mul_ps(nz, N0z));
        const __m128 in = _mm_and_ps(_mm_cmplt_ps(d2, H2), _mm_cmpgt_ps(agree, COS));
        const int m = _mm_movemask_ps(in);
        if (!m) continue;
        count += kPopCount4[m];  // bits of a 4-bit mask
        const __m128 t = _mm_min_ps(_mm_mul_ps(_mm_sqrt_ps(d2), IH), one);
        const __m128 u = _mm_sub_ps(one, t), u2 = _mm_mul_ps(u, u);
        const __m128 w = _mm_and_ps(
            in, _mm_mul_ps(_mm_mul_ps(_mm_mul_ps(u2, u2), _mm_add_ps(_mm_mul_ps(four, t), one)),
                           _mm_loadu_ps(&b.a[i])));
        acc[0] = _mm_add_ps(acc[0], w);
        acc[1] = _mm_add_ps(acc[1], _mm_mul_ps(w, px));
        acc[2] = _mm_add_ps(acc[2], _mm_mul_ps(w, py));
        acc[3] = _mm_add_ps(acc[3], _mm_mul_ps(w, pz));
        acc[4] = _mm_add_ps(acc[4], _mm_mul_ps(w, nx));
        acc[5] = _mm_add_ps(acc[5], _mm_mul_ps(w, ny));
        acc[6] = _mm_add_ps(acc[6], _mm_mul_ps(w, nz));
        const __m128 nd = _mm_mul_ps(
            w, _mm_add_ps(_mm_add_ps(_mm_mul_ps(nx, dx), _mm_mul_ps(ny, dy)), _mm_mul_ps(nz, dz)));
        acc[7] = _mm_add_ps(acc[7], _mm_mul_ps(nd, nx));
        acc[8] = _mm_add_ps(acc[8], _mm_mul_ps(nd, ny));
        acc[9] = _mm_add_ps(acc[9], _mm_mul_ps(nd, nz));
    }
    for (int k = 0; k < 10; ++k) {
        alignas(16) float v[4];
        _mm_store_ps(v, acc[k]);
        S[k] = (v[0] + v[1]) + (v[2] + v[3]);
    }
#else
    for (std::size_t i = 0; i < n; ++i) {
        const float dx = qx - b.px[i], dy = qy - b.py[i], dz = qz - b.pz[i];
        const float d2 = dx * dx + dy * dy + dz * dz;
        if (d2 >= h2) continue;
        if (compatible && b.nx[i] * n0x + b.ny[i] * n0y + b.nz[i] * n0z <= cosT) continue;
        ++count;
        const float t = std::min(std::sqrt(d2) * invh, 1.f), u = 1.f - t, u2 = u * u;
        const float w = u2 * u2 * (4.f * t + 1.f) * b.a[i];
        const float nd = w * (b.nx[i] * dx + b.ny[i] * dy + b.nz[i] * dz);
        S[0] += w, S[1] += w * b.px[i], S[2] += w * b.py[i], S[3] += w * b.pz[i];
        S[4] += w * b.nx[i], S[5] += w * b.ny[i], S[6] += w * b.nz[i];
        S[7] += nd * b.nx[i], S[8] += nd * b.ny[i], S[9] += nd * b.nz[i];
    }
#endif
    Local out;
    out.neighbours = count;
    const openvdb::Vec3d sumN(S[4], S[5], S[6]);
    // W > 1e-6: weights are at most 1, so a smaller sum is a few samples at the support's edge
    // (and a denormal W would overflow the centres).
    out.inDomain = count >= parameters_.minNeighbours && S[0] > 1e-6f && sumN.lengthSqr() > 1e-12;
    if (!out.inDomain) return out;
    const double W = S[0];
    out.normal = sumN.unitSafe();
    const openvdb::Vec3d simple = openvdb::Vec3d(S[1], S[2], S[3]) / W;
    const openvdb::Vec3d hermite = q - openvdb::Vec3d(S[7], S[8], S[9]) / W;
    out.centre = (1.0 - lambda) * simple + lambda * hermite;
    out.value = out.normal.dot(q - out.centre);
    if (!std::isfinite(out.value)) out.inDomain = false;
    return out;
}

PointSetSurface::Local PointSetSurface::evaluate(const openvdb::Vec3d& q) const {
    thread_local SampleBlock block;
    gather(q, parameters_.support, block);
    return evaluate(q, block);
}

bool PointSetSurface::project(openvdb::Vec3d& q, int* steps) const {
    // Candidates gathered once with a margin; gathered again if the point moves beyond it.
    thread_local SampleBlock block;
    const double margin = 0.25 * parameters_.support;
    openvdb::Vec3d x = q, gatheredAt = q;
    gather(q, parameters_.support + margin, block);
    int s = 0;
    for (; s < parameters_.maxSteps; ++s) {
        if ((x - gatheredAt).length() > margin) {
            gatheredAt = x;
            gather(x, parameters_.support + margin, block);
        }
        const Local l = evaluate(x, block);
        if (!l.inDomain) {
            if (steps) *steps = s;
            return false;
        }
        x -= l.value * l.normal;
        if (std::abs(l.value) < parameters_.epsilon) {
            ++s;
            break;
        }
    }
    if (steps) *steps = s;
    q = x;
    return true;
}

}  // namespace femo::surface
