#include "libfemo/core/limits.h"

#include <cstdlib>
#include <limits>
#include <mutex>

#include "libfemo/core/error.h"

namespace femo {
namespace {

std::uint64_t fromEnvironment(const char* name, std::uint64_t fallback) {
    const char* text = std::getenv(name);
    if (!text || !*text) return fallback;
    char* end = nullptr;
    const unsigned long long value = std::strtoull(text, &end, 10);
    if (*end != '\0' || value == 0 || text[0] == '-')
        throw InvalidInput(Subject::parameter(name),
                           "'" + std::string(text) + "' is not a positive integer");
    return value;
}

std::mutex& limitsMutex() {
    static std::mutex m;
    return m;
}
ResourceLimits& current() {
    static ResourceLimits limits = [] {
        ResourceLimits l;
        l.maxVoxels = fromEnvironment("FEMO_MAX_VOXELS", l.maxVoxels);
        l.maxMeshElements = fromEnvironment("FEMO_MAX_MESH_ELEMENTS", l.maxMeshElements);
        return l;
    }();
    return limits;
}

}  // namespace

ResourceLimits resourceLimits() {
    std::lock_guard<std::mutex> lock(limitsMutex());
    return current();
}

void setResourceLimits(const ResourceLimits& limits) {
    std::lock_guard<std::mutex> lock(limitsMutex());
    current() = limits;
}

namespace {
void checkClaim(const std::string& file, std::uint64_t count, std::uint64_t limit,
                const std::string& what, const char* unit, const char* variable) {
    if (count > limit)
        throw InvalidInput(Subject::file(file), what + " claims " + std::to_string(count) + unit +
                                                    ", more than the limit of " +
                                                    std::to_string(limit) + " (" + variable + ")");
}
}  // namespace

void checkVoxelCount(const std::string& file, std::uint64_t count, const std::string& what) {
    checkClaim(file, count, resourceLimits().maxVoxels, what, " voxels", "FEMO_MAX_VOXELS");
}

void checkMeshElementCount(const std::string& file, std::uint64_t count, const std::string& what) {
    checkClaim(file, count, resourceLimits().maxMeshElements, what, "", "FEMO_MAX_MESH_ELEMENTS");
}

std::uint64_t saturatingProduct(std::uint64_t a, std::uint64_t b) {
    if (a == 0 || b == 0) return 0;
    const auto max = std::numeric_limits<std::uint64_t>::max();
    return a > max / b ? max : a * b;
}

std::uint64_t voxelProduct(std::int64_t nx, std::int64_t ny, std::int64_t nz) {
    if (nx <= 0 || ny <= 0 || nz <= 0) return 0;
    return saturatingProduct(saturatingProduct(std::uint64_t(nx), std::uint64_t(ny)),
                             std::uint64_t(nz));
}

}  // namespace femo
