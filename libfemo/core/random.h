/// @file random.h
/// @brief Deterministic, portable random numbers: the same seed gives the same numbers on every
/// platform and standard library (no std:: distributions, whose algorithms are unspecified).
///
/// Two kinds of draws:
///  - a sequence, Rng, for draws whose order is fixed by the code (biometry z-scores, the
///    positions of realism islands and holes);
///  - a counter-based hash of a voxel, hashCoord()/hashUniform(), for per-voxel decisions
///    that must not depend on the order voxels are visited in (parallel loops).
///
/// Both are built on SplitMix64: G. L. Steele Jr., D. Lea, C. H. Flood, "Fast splittable
/// pseudorandom number generators", OOPSLA 2014, whose output function is D. Stafford's
/// "Mix13" variant of the MurmurHash3 64-bit finalizer.
#pragma once

#include <openvdb/Types.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace femo {

/// @brief One SplitMix64 step (Steele, Lea & Flood 2014): advance @a state by the golden-ratio
/// increment 0x9E3779B97F4A7C15 and return the Mix13 hash of the new state.
/// @param state the generator state, advanced in place
inline std::uint64_t splitmix(std::uint64_t& state) {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

/// @brief The top 53 bits of @a bits as a double in [0, 1) (every value a multiple of 2^-53).
inline double unitInterval(std::uint64_t bits) {
    return static_cast<double>(bits >> 11) * 0x1.0p-53;
}

/// A SplitMix64 sequence with uniform, standard-normal and integer draws.
struct Rng {
    std::uint64_t state;
    /// @brief Start the sequence of @a seed. The seed is spread by the xorshift64* multiplier
    /// 0x2545F4914F6CDD1D (S. Vigna, "An experimental exploration of Marsaglia's xorshift
    /// generators, scrambled", ACM TOMS 42(4), 2016) so that nearby seeds start far apart.
    explicit Rng(std::uint64_t seed) : state(seed * 0x2545F4914F6CDD1DULL + 12345) {}
    /// A uniform draw in [0, 1).
    double uniform() { return unitInterval(splitmix(state)); }
    /// @brief A standard normal draw by the Box-Muller transform (G. E. P. Box, M. E. Muller,
    /// "A note on the generation of random normal deviates", Ann. Math. Statist. 29(2):610-611,
    /// 1958): sqrt(-2 ln u1) cos(2 pi u2), two uniform draws per call (the sine half is not
    /// used); u1 is kept above 1e-300 so that the logarithm is finite.
    double normal() {
        double u1 = uniform();
        if (u1 < 1e-300) u1 = 1e-300;
        const double u2 = uniform();
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
    }
    /// An integer in [0, n) (0 when n <= 1), from one uniform draw.
    int below(int n) { return static_cast<int>(uniform() * n) % std::max(1, n); }
};

/// @brief A 64-bit hash of the voxel @a c for the stream @a salt of @a seed: the seed, salt and
/// each coordinate (times an xxHash64 prime) are folded into a SplitMix64 state in turn. The
/// state advances by one SplitMix64 increment between the coordinates, and the last step's
/// output is the hash.
inline std::uint64_t hashCoord(std::uint64_t seed, const openvdb::Coord& c, std::uint64_t salt) {
    std::uint64_t s = seed ^ (salt * 0x9E3779B97F4A7C15ULL);
    s ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(c.x())) * 0xC2B2AE3D27D4EB4FULL;
    splitmix(s);
    s ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(c.y())) * 0x165667B19E3779F9ULL;
    splitmix(s);
    s ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(c.z())) * 0x27D4EB2F165667C5ULL;
    return splitmix(s);
}

/// @brief hashCoord() as a uniform value in [0, 1).
inline double hashUniform(std::uint64_t seed, const openvdb::Coord& c, std::uint64_t salt) {
    return unitInterval(hashCoord(seed, c, salt));
}

}  // namespace femo
