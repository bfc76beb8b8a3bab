#include "stats.h"

#include <algorithm>
#include <cmath>

namespace merlfit_test {

double rel_rmse(const std::vector<float>& a, const std::vector<float>& b)
{
    double num = 0, den = 0;
    for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) {
        double d = double(a[i]) - b[i];
        num += d * d;
        den += double(b[i]) * b[i];
    }
    return std::sqrt(num / std::max(den, 1e-300));
}

double median(std::vector<double> v)
{
    if (v.empty())
        return NAN;
    std::sort(v.begin(), v.end());
    std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double percentile(std::vector<double> v, double q)
{
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[std::min(v.size() - 1, std::size_t(q * (v.size() - 1) + 0.5))];
}

void add_noise(std::vector<float>& v, double level, uint64_t seed)
{
    double ms = 0;
    for (float x : v)
        ms += double(x) * x;
    const double rms = std::sqrt(ms / double(std::max<std::size_t>(1, v.size())));
    Rng rng(seed);
    for (float& x : v)
        x = float(x + level * rms * rng.normal());
}

} // namespace merlfit_test
