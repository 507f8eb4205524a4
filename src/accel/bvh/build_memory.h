// Memory for the BVH builders' large arrays: uninitialised, and backed by
// 2 MB pages where the system allows it (Linux transparent huge pages in
// "madvise" mode, as Embree's allocator asks for them). A build writes tens
// of megabytes it has just allocated; with 4 KB pages each first touch is a
// page fault, which on a virtual machine costs as much as the work itself.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <span>
#include <type_traits>
#include <utility>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace raysift::bvh::detail {

inline constexpr size_t kHugePage = size_t(2) << 20;

/// Asks for 2 MB pages over the whole 2 MB pages inside [p, p + bytes); a
/// hint only (a no-op elsewhere), so it is safe on memory of any origin.
inline void advise_huge_pages(const void* p, size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    const uintptr_t lo = (reinterpret_cast<uintptr_t>(p) + kHugePage - 1) & ~(kHugePage - 1);
    const uintptr_t hi = (reinterpret_cast<uintptr_t>(p) + bytes) & ~(kHugePage - 1);
    if (hi > lo) madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);
#else
    (void)p, (void)bytes;
#endif
}

/// Reserves room for n elements in a std::vector and advises its storage
/// before anything touches it (only the reservation is advised, not filled).
template <class Vector>
void reserve_output(Vector& v, size_t n) {
    v.reserve(n);
    advise_huge_pages(v.data(), v.capacity() * sizeof(typename Vector::value_type));
}

/// A fixed-size array whose elements are never initialised: the builder
/// writes each one before reading it. T must be an implicit-lifetime type
/// (an aggregate of floats and integers), so the storage holds its objects
/// as soon as it is allocated.
template <class T>
class BuildArray {
    static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>);

public:
    BuildArray() = default;
    explicit BuildArray(size_t n) : size_(n) {
        if (n == 0) return;
        const size_t bytes = n * sizeof(T);
        const size_t align = bytes >= kHugePage ? kHugePage : alignof(std::max_align_t);
        data_ = static_cast<T*>(std::aligned_alloc(align, (bytes + align - 1) / align * align));
        if (!data_) throw std::bad_alloc();
        advise_huge_pages(data_, bytes);
    }
    BuildArray(BuildArray&& o) noexcept : data_(std::exchange(o.data_, nullptr)), size_(std::exchange(o.size_, 0)) {}
    BuildArray& operator=(BuildArray&& o) noexcept {
        std::swap(data_, o.data_), std::swap(size_, o.size_);
        return *this;
    }
    ~BuildArray() { std::free(data_); }

    T& operator[](size_t i) { return data_[i]; }
    const T& operator[](size_t i) const { return data_[i]; }
    T* data() { return data_; }
    const T* data() const { return data_; }
    size_t size() const { return size_; }
    /// Keeps the first n elements (n <= size()); the storage stays.
    void shrink(size_t n) { size_ = n < size_ ? n : size_; }
    std::span<T> span() { return {data_, size_}; }
    std::span<const T> span() const { return {data_, size_}; }

private:
    T* data_ = nullptr;
    size_t size_ = 0;
};

}  // namespace raysift::bvh::detail
