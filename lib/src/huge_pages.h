#pragma once
// Private: vectors of large arrays in 2 MB pages where the kernel allows.
// A one-shot run touches every page of its large arrays once, and on a
// virtual machine each 4 KB page fault costs microseconds; the walk also
// reads its nodes all over their arrays, so 4 KB pages miss the TLB. The
// library does this for its own largest arrays (merltool also advises every
// large block of its operator new), so that Python and host applications
// get it too: a first fit from Python took 102k page faults and 1.92 s, and
// 36k and 1.35–1.46 s with them.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <sys/mman.h>
#include <vector>

namespace merlfit {
namespace detail {

constexpr std::size_t kHugePage = std::size_t(2) << 20;

/// Asks the kernel to back the 2 MB-aligned stretches of [p, p + bytes)
/// with huge pages (madvise: a hint, plain pages without it). Only pages not
/// touched yet change.
inline void advise_huge_pages(void* p, std::size_t bytes)
{
#ifdef MADV_HUGEPAGE
    const std::uintptr_t first
        = (reinterpret_cast<std::uintptr_t>(p) + 4095) & ~std::uintptr_t(4095);
    const std::uintptr_t end
        = (reinterpret_cast<std::uintptr_t>(p) + bytes) & ~std::uintptr_t(4095);
    if (bytes >= kHugePage && end > first)
        madvise(reinterpret_cast<void*>(first), end - first, MADV_HUGEPAGE);
#else
    (void)p;
    (void)bytes;
#endif
}

/// Gives the empty vector `v` room for n elements in memory advised to huge
/// pages, before anything touches it: for arrays of the public types
/// (std::vector) that a one-shot run fills once.
template <class V> void reserve_huge(V& v, std::size_t n)
{
    if (!v.empty() || v.capacity() >= n)
        return;
    V().swap(v);
    v.reserve(n);
    advise_huge_pages(v.data(), n * sizeof(typename V::value_type));
}

/// Blocks of 2 MB and more are mapped on their own, 2 MB-aligned, advised to
/// huge pages (a hint, plain pages without it) and unmapped when freed:
/// malloc would keep freed blocks of this size in its heap, where a process
/// running one fit after another (Python, a host) held 65 MB more at its peak.
template <class T> struct HugePageAllocator {
    using value_type = T;
    HugePageAllocator() = default;
    template <class U> HugePageAllocator(const HugePageAllocator<U>&) { }
    T* allocate(std::size_t n);
    void deallocate(T* p, std::size_t n);
    template <class U> bool operator==(const HugePageAllocator<U>&) const { return true; }
    template <class U> bool operator!=(const HugePageAllocator<U>&) const { return false; }
};

/// Bytes mapped for a block of `bytes` (whole 2 MB pages).
inline std::size_t huge_block_bytes(std::size_t bytes)
{
    return (bytes + kHugePage - 1) / kHugePage * kHugePage;
}

template <class T> T* HugePageAllocator<T>::allocate(std::size_t n)
{
    if (n > std::size_t(-1) / 2 / sizeof(T))
        throw std::bad_alloc();
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kHugePage) { // small arrays: not worth a whole huge page
        void* p = std::malloc(std::max<std::size_t>(bytes, 1));
        if (!p)
            throw std::bad_alloc();
        return static_cast<T*>(p);
    }
    // A 2 MB-aligned stretch of a mapping one huge page longer; the rest is
    // unmapped again.
    const std::size_t len = huge_block_bytes(bytes);
    void* raw = mmap(
        nullptr, len + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (raw == MAP_FAILED)
        throw std::bad_alloc();
    const std::uintptr_t start = reinterpret_cast<std::uintptr_t>(raw);
    const std::uintptr_t aligned = (start + kHugePage - 1) & ~std::uintptr_t(kHugePage - 1);
    if (aligned > start)
        munmap(raw, aligned - start);
    if (start + kHugePage > aligned)
        munmap(reinterpret_cast<void*>(aligned + len), start + kHugePage - aligned);
    void* p = reinterpret_cast<void*>(aligned);
    // Not the tail past `bytes`: its last huge page would be resident whole.
    advise_huge_pages(p, bytes);
    return static_cast<T*>(p);
}

template <class T> void HugePageAllocator<T>::deallocate(T* p, std::size_t n)
{
    if (n * sizeof(T) < kHugePage)
        std::free(p);
    else
        munmap(p, huge_block_bytes(n * sizeof(T)));
}

template <class T> using HugeVector = std::vector<T, HugePageAllocator<T>>;

} // namespace detail
} // namespace merlfit
