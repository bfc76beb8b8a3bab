// merltool's operator new: blocks of 2 MB and more are 2 MB-aligned and
// advised to huge pages. A run touches each page of its large arrays (basis
// images, pairs, tables, the class model's lattice) once, freshly mapped,
// and on a virtual machine each 4 KB page fault costs microseconds (8.6 µs
// here: 2.2 ms per MB first touched, against 0.1–0.65 ms per MB in 2 MB
// pages): a first fit took 102k faults, and 40k with this (2.13 → 1.73 s,
// peak 298 → 300 MB). glibc's glibc.malloc.hugetlb=1 tunable does the same,
// but only the environment can set it, before a process starts. The library itself leaves the
// process's allocator alone (Python, host applications): its largest arrays
// advise their own blocks (lib/src/huge_pages.h), this catches the rest.
//
// Only operator new is replaced: the default operator delete calls free(),
// which is what releases malloc()'s blocks. Not in sanitizer builds (their
// runtime replaces operator new itself).

#include "huge_pages.h" // the library's advice, shared (header only)

#include <cstddef>
#include <cstdlib>
#include <new>

namespace {

void* allocate(std::size_t n)
{
    // Large blocks start on a 2 MB boundary: malloc's start at any 4 KB page,
    // and the stretch before the first boundary stayed in 4 KB pages (up to
    // 512 faults per block; a first fit took 4.4k fewer faults). C17 and
    // glibc take any size here, not only multiples of the alignment.
    constexpr std::size_t huge = merlfit::detail::kHugePage;
    void* p = n >= huge ? std::aligned_alloc(huge, n) : std::malloc(n ? n : 1);
    if (p)
        merlfit::detail::advise_huge_pages(p, n); // blocks of 2 MB and more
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
