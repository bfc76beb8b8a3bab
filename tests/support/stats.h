#pragma once
/// \file stats.h
/// Figures the tests and benchmarks compare by, and the noise they add: one
/// definition each, so a test and a benchmark measure the same thing.

#include "random.h" // lib/src: the library's own SplitMix64

#include <cstdint>
#include <vector>

namespace merlfit_test {

/// Deterministic random numbers; normal() gives the standard normal sequence
/// the tests' fixed seeds were chosen with.
using Rng = merlfit::detail::SplitMix64;

/// Relative RMS difference sqrt(Σ(a−b)² / Σb²) over the common length.
double rel_rmse(const std::vector<float>& a, const std::vector<float>& b);

/// Median (mean of the middle two for an even count); NaN when empty.
double median(std::vector<double> v);

/// The value at fraction q ∈ [0, 1] of the sorted values (nearest rank); 0 when empty.
double percentile(std::vector<double> v, double q);

/// Adds Gaussian noise of standard deviation level × RMS of `v` (normal()
/// values of Rng(seed), in order).
void add_noise(std::vector<float>& v, double level, uint64_t seed);

} // namespace merlfit_test
