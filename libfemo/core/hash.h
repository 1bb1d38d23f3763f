/// @file hash.h
/// @brief A 128-bit content hash for reproducibility checks (deterministic file ids, the
/// pipeline's step records): two independent 64-bit FNV-1a hashes (Fowler, Noll and Vo; the
/// offset basis and prime of the FNV reference, the second basis another odd constant).
/// Not a cryptographic hash: it tells changed content from unchanged, not a forgery.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

namespace femo {

class Fnv128 {
  public:
    /// @brief Add @a size bytes at @a data.
    void update(const void* data, std::size_t size) {
        const auto* p = static_cast<const unsigned char*>(data);
        for (std::size_t i = 0; i < size; ++i) {
            for (auto& v : h_) {
                v ^= p[i];
                v *= 1099511628211ull;  // the 64-bit FNV prime
            }
        }
    }
    void update(const std::string& s) { update(s.data(), s.size()); }
    /// The two halves.
    std::uint64_t high() const { return h_[0]; }
    std::uint64_t low() const { return h_[1]; }
    /// 32 hexadecimal digits.
    std::string hex() const {
        char s[33];
        std::snprintf(s, sizeof(s), "%016llx%016llx", static_cast<unsigned long long>(h_[0]),
                      static_cast<unsigned long long>(h_[1]));
        return s;
    }

  private:
    std::uint64_t h_[2] = {1469598103934665603ull, 0x6c62272e07bb0142ull};
};

}  // namespace femo
