#pragma once
/// \file simd4.h
/// Private: four doubles in one AVX register (GCC/Clang vector extension)
/// and the load of four floats into them, for the solver's and the Gram's
/// inner loops.

#include <cstring>

#ifdef __AVX__
#include <immintrin.h>
#endif

namespace merlfit {
namespace detail {

typedef double Double4 __attribute__((vector_size(32)));
typedef float Float4 __attribute__((vector_size(16)));

/// Four floats as four doubles: one vcvtps2pd from memory (GCC 12 splits
/// __builtin_convertvector of four floats into halves and inserts).
inline Double4 load4(const float* p)
{
#ifdef __AVX__
    return Double4(_mm256_cvtps_pd(_mm_loadu_ps(p)));
#else
    Float4 f;
    std::memcpy(&f, p, sizeof f);
    return __builtin_convertvector(f, Double4);
#endif
}

} // namespace detail
} // namespace merlfit
