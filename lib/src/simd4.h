#pragma once
/// \file simd4.h
/// Private: four doubles in one AVX register (GCC/Clang vector extension)
/// and the load of four floats into them, for the solver's and the Gram's
/// inner loops; four-lane square root, index loads and float stores for the
/// synthetic basis's bulk evaluation.

#include <cmath>
#include <cstdint>
#include <cstring>

#ifdef __AVX__
#include <immintrin.h>
#endif

namespace merlfit {
namespace detail {

typedef double Double4 __attribute__((vector_size(32)));
typedef float Float4 __attribute__((vector_size(16)));
typedef int Int4 __attribute__((vector_size(16)));
typedef uint32_t Uint4 __attribute__((vector_size(16)));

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

/// Four unsigned 32-bit integers from p (no alignment needed).
inline Uint4 load4(const uint32_t* p)
{
    Uint4 v;
    std::memcpy(&v, p, sizeof v);
    return v;
}

/// True when every lane of the comparison result c is true.
inline bool all4(Int4 c)
{
#ifdef __AVX__
    return _mm_movemask_ps(_mm_castsi128_ps(__m128i(c))) == 0xf;
#else
    return c[0] && c[1] && c[2] && c[3];
#endif
}

/// The four doubles of v rounded to float (to nearest, as float(double)) and
/// stored at p (no alignment needed).
inline void store4(float* p, Double4 v)
{
#ifdef __AVX__
    _mm_storeu_ps(p, _mm256_cvtpd_ps(__m256d(v)));
#else
    Float4 f = __builtin_convertvector(v, Float4);
    std::memcpy(p, &f, sizeof f);
#endif
}

/// Correctly rounded square root of each lane (vsqrtpd), as std::sqrt.
inline Double4 sqrt4(Double4 x)
{
#ifdef __AVX__
    return Double4(_mm256_sqrt_pd(__m256d(x)));
#else
    return Double4{std::sqrt(x[0]), std::sqrt(x[1]), std::sqrt(x[2]), std::sqrt(x[3])};
#endif
}

} // namespace detail
} // namespace merlfit
