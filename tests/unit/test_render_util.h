#pragma once
// Fixtures shared by the transport tests: analytic probes and in-memory
// MERL tables (Lambertian, GGX) built from closed forms, independent of the
// renderer.

#include <merlfit/basis.h>
#include <merlfit/merl.h>
#include <merlfit/scene.h>

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

namespace merlfit_test {

using namespace merlfit;

/// A built-in probe by spec ("indoor:width=64"); a failure fails the test.
inline Probe builtin_spec(const std::string& spec, const ProbeOptions& options = {})
{
    Probe p;
    Error err;
    EXPECT_TRUE(builtin_probe(spec, options, p, err)) << err;
    return p;
}

/// A lat-long (W×W/2) or angular (W×W) probe holding radiance(d) at texel centres.
inline Probe analytic_probe(
    int width, ProbeLayout layout, const std::function<void(const Vec3&, float*)>& radiance)
{
    Probe p;
    p.name = "analytic";
    p.layout = layout;
    p.width = width;
    p.height = layout == ProbeLayout::Angular ? width : width / 2;
    p.rgb.assign(std::size_t(p.width) * p.height * 3, 0.0f);
    for (int j = 0; j < p.height; ++j)
        for (int i = 0; i < p.width; ++i) {
            Vec3 d;
            if (!p.direction(i, j, d))
                continue;
            radiance(d, &p.rgb[(std::size_t(j) * p.width + i) * 3]);
        }
    return p;
}

inline Probe constant_probe(int width, ProbeLayout layout, float value = 1.0f)
{
    return analytic_probe(
        width, layout, [value](const Vec3&, float* rgb) { rgb[0] = rgb[1] = rgb[2] = value; });
}

/// Lambertian table: albedo a_c / π in every bin.
inline MerlTable lambert_table(double r, double g, double b, const std::string& name = "lambert")
{
    MerlTable t;
    t.name = name;
    t.rgb.resize(3 * kMerlBins);
    const double a[3] = {r, g, b};
    for (int c = 0; c < 3; ++c)
        std::fill_n(t.rgb.begin() + std::size_t(c) * kMerlBins, kMerlBins, a[c] / kPi);
    return t;
}

/// Local directions of Rusinkiewicz angles (φh = 0).
inline void from_half_diff(double th, double td, double pd, Vec3& wi, Vec3& wo)
{
    Vec3 d = {std::sin(td) * std::cos(pd), std::sin(td) * std::sin(pd), std::cos(td)};
    Vec3 e = {-d.x, -d.y, d.z};
    auto rot = [th](const Vec3& v) { // about y by θh
        return Vec3{
            std::cos(th) * v.x + std::sin(th) * v.z, v.y, -std::sin(th) * v.x + std::cos(th) * v.z};
    };
    wi = rot(d);
    wo = rot(e);
}

/// Isotropic GGX microfacet BRDF with Schlick Fresnel and separable Smith
/// masking, local frame (z = normal); 0 below the horizon.
inline double ggx_brdf(const Vec3& wi, const Vec3& wo, double alpha, double f0)
{
    if (wi.z <= 0 || wo.z <= 0)
        return 0;
    Vec3 h = normalize(wi + wo);
    double c2 = h.z * h.z, t2 = (1 - c2) / c2, a2 = alpha * alpha;
    double dist = a2 / (kPi * c2 * c2 * (a2 + t2) * (a2 + t2));
    double f = f0 + (1 - f0) * std::pow(1 - dot(wi, h), 5);
    auto g1 = [a2](double c) {
        double tan2 = (1 - c * c) / (c * c);
        return 2 / (1 + std::sqrt(1 + a2 * tan2));
    };
    return dist * f * g1(wi.z) * g1(wo.z) / (4 * wi.z * wo.z);
}

/// MERL table of ggx_brdf evaluated at every bin centre (grey), missing
/// (-1) where the centre configuration is below the horizon.
inline MerlTable ggx_table(double alpha, double f0, const std::string& name = "ggx")
{
    MerlTable t;
    t.name = name;
    t.rgb.assign(3 * kMerlBins, -1.0);
    for (uint32_t bin = 0; bin < kMerlBins; ++bin) {
        double th, td, pd;
        merl_bin_center(bin, th, td, pd);
        Vec3 wi, wo;
        from_half_diff(th, td, pd, wi, wo);
        if (wi.z <= 0 || wo.z <= 0) {
            ++t.missing;
            continue;
        }
        double v = ggx_brdf(wi, wo, alpha, f0);
        for (int c = 0; c < 3; ++c)
            t.rgb[std::size_t(c) * kMerlBins + bin] = v;
    }
    t.missing *= 3;
    return t;
}

/// Relative RMS difference ||a - b|| / ||b||.
inline double rel_rms(const std::vector<float>& a, const std::vector<float>& b)
{
    double num = 0, den = 0;
    for (std::size_t k = 0; k < a.size() && k < b.size(); ++k) {
        num += (double(a[k]) - b[k]) * (double(a[k]) - b[k]);
        den += double(b[k]) * b[k];
    }
    return den > 0 ? std::sqrt(num / den) : std::sqrt(num);
}

} // namespace merlfit_test
