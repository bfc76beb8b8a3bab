// merltool's operator new: blocks of 2 MB and more are advised to huge
// pages. A run touches each page of its large arrays (basis images, pairs,
// tables, the class model's lattice) once, freshly mapped, and on a virtual
// machine each 4 KB page fault costs microseconds: a first fit took 102k
// faults, and 40k with this (2.13 → 1.73 s, peak 298 → 300 MB). glibc's
// glibc.malloc.hugetlb=1 tunable does the same, but only the environment
// can set it, before a process starts. The library itself leaves the
// process's allocator alone (Python, host applications): its largest arrays
// advise their own blocks (lib/src/huge_pages.h), this catches the rest.
//
// Only operator new is replaced: the default operator delete calls free(),
// which is what releases malloc()'s blocks. Not in sanitizer builds (their
// runtime replaces operator new itself).

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <sys/mman.h>

namespace {

constexpr std::size_t kHugePage = std::size_t(2) << 20;

void* allocate(std::size_t n)
{
    void* p = std::malloc(n ? n : 1);
#ifdef MADV_HUGEPAGE
    if (p && n >= kHugePage) {
        // The 4 KB pages wholly inside the block: the kernel backs the
        // 2 MB-aligned stretches among them with huge pages (a hint).
        const std::uintptr_t first = (reinterpret_cast<std::uintptr_t>(p) + 4095) & ~std::uintptr_t(4095);
        const std::uintptr_t end = (reinterpret_cast<std::uintptr_t>(p) + n) & ~std::uintptr_t(4095);
        if (end > first)
            madvise(reinterpret_cast<void*>(first), end - first, MADV_HUGEPAGE);
    }
#endif
    return p;
}

void* allocate_or_throw(std::size_t n)
{
    for (;;) {
        if (void* p = allocate(n))
            return p;
        std::new_handler handler = std::get_new_handler();
        if (!handler)
            throw std::bad_alloc();
        handler();
    }
}

} // namespace

void* operator new(std::size_t n) { return allocate_or_throw(n); }
void* operator new[](std::size_t n) { return allocate_or_throw(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return allocate(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return allocate(n); }
