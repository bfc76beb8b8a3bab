#pragma once
// Private: vectors of large arrays in 2 MB pages where the kernel allows.
// A one-shot run touches every page of its large arrays once, and on a
// virtual machine each 4 KB page fault costs microseconds; the walk also
// reads its nodes all over their arrays, so 4 KB pages miss the TLB.

#include <algorithm>
#include <cstddef>
#include <cstdlib>
#include <new>
#include <sys/mman.h>
#include <vector>

namespace merlfit {
namespace detail {

/// Allocates blocks of 2 MB and more 2 MB-aligned and asks the kernel to
/// back them with huge pages (madvise: a hint, plain pages without it).
template <class T> struct HugePageAllocator {
    using value_type = T;
    HugePageAllocator() = default;
    template <class U> HugePageAllocator(const HugePageAllocator<U>&) { }
    T* allocate(std::size_t n);
    void deallocate(T* p, std::size_t) { std::free(p); }
    template <class U> bool operator==(const HugePageAllocator<U>&) const { return true; }
    template <class U> bool operator!=(const HugePageAllocator<U>&) const { return false; }
};

template <class T> T* HugePageAllocator<T>::allocate(std::size_t n)
{
    constexpr std::size_t kHuge = std::size_t(2) << 20;
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kHuge) { // small arrays: not worth a whole huge page
        void* p = std::malloc(std::max<std::size_t>(bytes, 1));
        if (!p)
            throw std::bad_alloc();
        return static_cast<T*>(p);
    }
    const std::size_t rounded = (bytes + kHuge - 1) / kHuge * kHuge;
    void* p = std::aligned_alloc(kHuge, rounded);
    if (!p)
        throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
    madvise(p, rounded, MADV_HUGEPAGE); // a hint: without it, plain pages
#endif
    return static_cast<T*>(p);
}

template <class T> using HugeVector = std::vector<T, HugePageAllocator<T>>;

} // namespace detail
} // namespace merlfit
