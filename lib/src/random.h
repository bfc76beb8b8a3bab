#pragma once
/// \file random.h
/// Private: deterministic random numbers (SplitMix64), the same sequence on
/// every platform, so that σ images, synthetic noise and tests reproduce.

#include <merlfit/geometry.h>

#include <cmath>
#include <cstdint>

namespace merlfit {
namespace detail {

struct SplitMix64 {
    uint64_t state = 0;

    explicit SplitMix64(uint64_t seed = 0)
        : state(seed)
    {
    }
    /// The next 64 random bits.
    uint64_t bits()
    {
        uint64_t z = (state += 0x9e3779b97f4a7c15ull);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
        return z ^ (z >> 31);
    }
    /// Uniform in (0, 1), never 0 (so log() is finite).
    double uniform() { return (double(bits() >> 11) + 0.5) / double(1ull << 53); }
    /// Uniform in [−1, 1).
    double symmetric() { return double(bits() >> 11) / double(1ull << 52) - 1.0; }
    /// Standard normal (Box–Muller, one value of each pair).
    double normal()
    {
        double u = uniform(), v = uniform();
        return std::sqrt(-2 * std::log(u)) * std::cos(2 * kPi * v);
    }
};

} // namespace detail
} // namespace merlfit
