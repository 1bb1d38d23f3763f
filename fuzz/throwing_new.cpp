// Linked into the libFuzzer programs of fuzz/trusts_sizes.txt: the global operator new and
// delete over malloc and free. Under ASan (LLVM 14) a throwing operator new that cannot allocate
// reports out-of-memory and aborts; it never throws. ASan's malloc, with
// allocator_may_return_null=1, returns null instead, and this operator new turns that into the
// std::bad_alloc that femo reports as an unreadable file. ASan still checks every access to the
// heap; only its new/delete-versus-malloc/free mismatch check is lost in these programs.
#include <algorithm>
#include <cstdlib>
#include <new>

namespace {
void* allocate(std::size_t size) noexcept {
    return std::malloc(std::max<std::size_t>(size, 1));
}

void* allocateAligned(std::size_t size, std::align_val_t alignment) noexcept {
    void* p = nullptr;
    const std::size_t a = std::max(sizeof(void*), static_cast<std::size_t>(alignment));
    return posix_memalign(&p, a, std::max<std::size_t>(size, 1)) == 0 ? p : nullptr;
}

void* orThrow(void* p) {
    if (!p) throw std::bad_alloc();
    return p;
}
}  // namespace

void* operator new(std::size_t size) {
    return orThrow(allocate(size));
}
void* operator new[](std::size_t size) {
    return orThrow(allocate(size));
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
    return allocate(size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
    return allocate(size);
}
void* operator new(std::size_t size, std::align_val_t a) {
    return orThrow(allocateAligned(size, a));
}
void* operator new[](std::size_t size, std::align_val_t a) {
    return orThrow(allocateAligned(size, a));
}
void* operator new(std::size_t size, std::align_val_t a, const std::nothrow_t&) noexcept {
    return allocateAligned(size, a);
}
void* operator new[](std::size_t size, std::align_val_t a, const std::nothrow_t&) noexcept {
    return allocateAligned(size, a);
}

void operator delete(void* p) noexcept {
    std::free(p);
}
void operator delete[](void* p) noexcept {
    std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
    std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
    std::free(p);
}
void operator delete(void* p, const std::nothrow_t&) noexcept {
    std::free(p);
}
void operator delete[](void* p, const std::nothrow_t&) noexcept {
    std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
    std::free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
    std::free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
    std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
    std::free(p);
}
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept {
    std::free(p);
}
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept {
    std::free(p);
}
