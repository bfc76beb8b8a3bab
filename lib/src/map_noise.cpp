/// \file map_noise.cpp
/// Noise level of a reflectance map from its own pixels (estimate.h).
///
/// Along rows and columns of the used pixels, the second difference
/// d = y[i−1] − 2y[i] + y[i+1] of three neighbours removes the smooth shading
/// of the sphere up to its curvature (O(1/W²)) and has variance 6σ² for
/// independent noise of variance σ². The median absolute d over every
/// channel, ×1.4826/√6 (the normal consistency of the MAD), is robust to the
/// minority of triples that straddle a sharp highlight or the rim. Relative
/// to the RMS of the map values, so scaling the map leaves it unchanged.

#include <merlfit/estimate.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace merlfit {

namespace {

/// The k-th smallest (from 0) of `d` (non-negative floats): the value
/// std::nth_element would place at k. The bits of non-negative floats order as
/// the floats, so two counting passes over the high and the low 16 bits find
/// it (in a batch of 128² maps on one core the noise estimate took 1.3% of
/// the samples instead of nth_element's 4.2%).
float kth_smallest(const std::vector<float>& d, std::size_t k)
{
    auto bits = [](float v) {
        uint32_t u;
        std::memcpy(&u, &v, sizeof u);
        return u;
    };
    std::vector<uint32_t> count(std::size_t(1) << 16);
    // The 16-bit digit at which the k-th value lies, given the values whose
    // other digit is `high` (all of them when `high` is negative).
    auto digit = [&](int shift, int64_t high) {
        std::fill(count.begin(), count.end(), 0u);
        for (float v : d) {
            const uint32_t u = bits(v);
            if (high < 0 || int64_t(u >> 16) == high)
                ++count[(u >> shift) & 0xffffu];
        }
        uint32_t at = 0;
        while (k >= count[at]) {
            k -= count[at];
            ++at;
        }
        return at;
    };
    const uint32_t high = digit(16, -1);
    const uint32_t low = digit(0, int64_t(high));
    const uint32_t u = high << 16 | low;
    float v;
    std::memcpy(&v, &u, sizeof v);
    return v;
}

} // namespace

double estimate_map_noise(const ReflectanceMap& map)
{
    const int W = map.width;
    const std::size_t P = map.size();
    if (W < 3 || P == 0 || map.rgb.size() != 3 * P)
        return 0.0;
    // Used-pixel index of every image position (-1 where unused).
    std::vector<int> at(std::size_t(W) * std::size_t(W), -1);
    for (std::size_t p = 0; p < P; ++p)
        if (map.pixels[p] < at.size())
            at[map.pixels[p]] = int(p);
    double ss = 0;
    for (float v : map.rgb)
        ss += double(v) * v;
    const double rms = std::sqrt(ss / double(map.rgb.size()));
    if (!(rms > 0) || !std::isfinite(rms))
        return 0.0;
    std::vector<float> d;
    d.reserve(6 * P);
    auto triple = [&](int a, int b, int c) {
        if (a < 0 || b < 0 || c < 0)
            return;
        for (int ch = 0; ch < 3; ++ch) {
            double v = double(map.rgb[3 * std::size_t(a) + ch])
                - 2.0 * map.rgb[3 * std::size_t(b) + ch] + map.rgb[3 * std::size_t(c) + ch];
            d.push_back(float(std::abs(v)));
        }
    };
    for (int j = 0; j < W; ++j)
        for (int i = 1; i + 1 < W; ++i) {
            const std::size_t r = std::size_t(j) * W;
            triple(at[r + i - 1], at[r + i], at[r + i + 1]);
        }
    for (int j = 1; j + 1 < W; ++j)
        for (int i = 0; i < W; ++i)
            triple(at[std::size_t(j - 1) * W + i], at[std::size_t(j) * W + i],
                at[std::size_t(j + 1) * W + i]);
    if (d.empty())
        return 0.0;
    const double mad = kth_smallest(d, d.size() / 2);
    return 1.4826 * mad / std::sqrt(6.0) / rms;
}

} // namespace merlfit
