// Physics of the basis renderer: white furnace, closed-form irradiance,
// directional light against analytic Lambert and GGX values, the same
// environment in both layouts, rotation, and colour conversion commuting
// with rendering.

#include "test_render_util.h"

#include <merlfit/color.h>
#include <merlfit/render.h>

#include <OpenImageIO/imagebufalgo.h>
#include <gtest/gtest.h>

#include <algorithm>

using namespace merlfit;
using namespace merlfit_test;

namespace {

std::shared_ptr<Basis> lambert_basis(double a)
{
    std::vector<MerlTable> t;
    t.push_back(lambert_table(a, a, a));
    return Basis::from_tables(std::move(t));
}

// Renders material 0 of `basis` (R from R, G from G, B from B).
std::vector<float> render(
    const Basis& basis, const Probe& probe, const ReflectanceMap& map, RenderOptions opt = {})
{
    std::vector<float> rgb;
    std::string err;
    EXPECT_TRUE(render_mixture(basis, material_weights(basis, 0), probe, map, opt, rgb, err))
        << err;
    return rgb;
}

} // namespace

// A constant probe L = 1 and a Lambertian albedo a give exactly a wherever
// the whole hemisphere is seen: Σ L·a/π·cos Δω = a. The only error is the
// discretisation of the horizon by texels.
TEST(Render, WhiteFurnaceBothLayouts)
{
    const double a = 0.7;
    auto basis = lambert_basis(a);
    ReflectanceMap map = sphere_geometry(16);
    for (ProbeLayout layout : {ProbeLayout::LatLong, ProbeLayout::Angular}) {
        Probe probe = constant_probe(128, layout);
        for (int quality = 0; quality <= kMaxQuality; ++quality) {
            RenderOptions opt;
            opt.quality = quality;
            auto rgb = render(*basis, probe, map, opt);
            double worst = 0;
            for (float v : rgb)
                worst = std::max(worst, std::abs(v - a) / a);
            EXPECT_LT(worst, 0.01) << "layout " << int(layout) << " quality " << quality;
        }
        RenderOptions uniform;
        uniform.env_width = 64;
        auto rgb = render(*basis, probe, map, uniform);
        double worst = 0;
        for (float v : rgb)
            worst = std::max(worst, std::abs(v - a) / a);
        EXPECT_LT(worst, 0.01) << "uniform grid, layout " << int(layout);
    }
}

// L(d) = max(0, d·up): the irradiance of normal n is
// ∫ max(0, d·u) max(0, d·n) dω = (2/3)((π − γ) cos γ + sin γ), γ = angle(n, u)
// (the overlap of two clamped cosine lobes; at γ = 0 it is ∫cos² = 2π/3).
TEST(Render, ClosedFormClampedCosineSky)
{
    const double a = 0.5;
    auto basis = lambert_basis(a);
    ReflectanceMap map = sphere_geometry(20);
    Probe probe = analytic_probe(256, ProbeLayout::LatLong,
        [](const Vec3& d, float* rgb) { rgb[0] = rgb[1] = rgb[2] = float(std::max(0.0, d.y)); });
    for (int quality : {0, kDefaultQuality, kMaxQuality}) {
        RenderOptions opt;
        opt.quality = quality;
        auto rgb = render(*basis, probe, map, opt);
        double worst = 0, scale = a / kPi * 2 * kPi / 3;
        for (std::size_t p = 0; p < map.size(); ++p) {
            double g = std::acos(std::clamp(map.normals[p].y, -1.0, 1.0));
            double exact = a / kPi * (2.0 / 3.0) * ((kPi - g) * std::cos(g) + std::sin(g));
            worst = std::max(worst, std::abs(rgb[3 * p + 1] - exact) / scale);
        }
        EXPECT_LT(worst, 0.01) << "quality " << quality;
    }
}

// Directional light of intensity π on a Lambertian sphere: y = a·max(0, n·l).
TEST(Render, DirectionalLambert)
{
    const double a = 0.8;
    auto basis = lambert_basis(a);
    ReflectanceMap map = sphere_geometry(32);
    Vec3 l = normalize(Vec3{0.3, 0.5, 0.8});
    std::vector<float> rgb;
    std::string err;
    ASSERT_TRUE(
        render_mixture_directional(*basis, material_weights(*basis, 0), l, kPi, map, rgb, err));
    for (std::size_t p = 0; p < map.size(); ++p) {
        double expect = a * std::max(0.0, dot(map.normals[p], l));
        ASSERT_NEAR(rgb[3 * p], expect, 1e-5);
        ASSERT_NEAR(rgb[3 * p + 2], expect, 1e-5);
    }
}

// Directional light on a GGX table against the analytic GGX at the actual
// angles: the only difference is MERL's binning of (θh, θd, φd).
TEST(Render, DirectionalMicrofacet)
{
    const double alpha = 0.35, f0 = 0.9;
    std::vector<MerlTable> t;
    t.push_back(ggx_table(alpha, f0));
    auto basis = Basis::from_tables(std::move(t));
    ReflectanceMap map = sphere_geometry(48);
    Vec3 l = normalize(Vec3{-0.4, 0.6, 0.7});
    const double intensity = 2.0;
    std::vector<float> rgb;
    std::string err;
    ASSERT_TRUE(render_mixture_directional(
        *basis, material_weights(*basis, 0), l, intensity, map, rgb, err));
    std::vector<double> rel;
    double peak = 0;
    for (std::size_t p = 0; p < map.size(); ++p) {
        const Vec3& n = map.normals[p];
        // Local frame independent of the renderer's: any tangent works.
        Vec3 tt = normalize(cross(std::abs(n.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0}, n));
        Vec3 bb = cross(n, tt);
        Vec3 wi = {dot(l, tt), dot(l, bb), dot(l, n)};
        Vec3 wo = {dot(kViewDirection, tt), dot(kViewDirection, bb), n.z};
        if (wi.z < 0.05 || wo.z < 0.05)
            continue; // grazing: bins of θd near 90° are coarse in cos
        double expect = intensity * ggx_brdf(wi, wo, alpha, f0) * wi.z;
        peak = std::max(peak, expect);
        rel.push_back(std::abs(rgb[3 * p] - expect) / expect);
    }
    ASSERT_GT(rel.size(), 500u);
    std::sort(rel.begin(), rel.end());
    EXPECT_LT(rel[rel.size() / 2], 0.02); // median
    EXPECT_LT(rel[rel.size() * 95 / 100], 0.06); // 95th percentile
    EXPECT_GT(peak, 1.0); // the highlight is on the sphere
}

// The same analytic environment as a lat-long and as an angular map.
TEST(Render, LatLongAndAngularAgree)
{
    std::vector<MerlTable> t;
    t.push_back(lambert_table(0.6, 0.5, 0.4));
    t.push_back(ggx_table(0.25, 0.5));
    auto basis = Basis::from_tables(std::move(t));
    ReflectanceMap map = sphere_geometry(20);
    ProbeOptions angular;
    angular.layout = ProbeLayout::Angular;
    Probe ll = builtin_spec("indoor:width=256"), ang = builtin_spec("indoor:width=256", angular);
    std::string err;
    for (std::size_t m = 0; m < basis->materials(); ++m) {
        std::vector<float> a, b;
        RenderOptions opt;
        ASSERT_TRUE(render_mixture(*basis, material_weights(*basis, m), ll, map, opt, a, err));
        ASSERT_TRUE(render_mixture(*basis, material_weights(*basis, m), ang, map, opt, b, err));
        EXPECT_LT(rel_rms(b, a), m == 0 ? 0.01 : 0.05) << "material " << m;
    }
}

// rotate=360 is the identity; rotate=90 equals shifting the lat-long pixels
// by a quarter turn (+90° takes +X toward -Z, i.e. u → u − 1/4).
TEST(Render, Rotation)
{
    std::vector<MerlTable> t;
    t.push_back(ggx_table(0.2, 0.8));
    auto basis = Basis::from_tables(std::move(t));
    ReflectanceMap map = sphere_geometry(16);
    Probe probe = builtin_spec("indoor:width=256");
    std::string err;
    auto base = render(*basis, probe, map);
    Probe full = probe;
    full.rotate_deg = 360;
    EXPECT_LT(rel_rms(render(*basis, full, map), base), 1e-3);

    Probe turned = probe;
    turned.rotate_deg = 90;
    Probe shifted = probe;
    const int w = probe.width;
    for (int j = 0; j < probe.height; ++j)
        for (int i = 0; i < w; ++i)
            for (int c = 0; c < 3; ++c)
                shifted.rgb[(std::size_t(j) * w + i) * 3 + c]
                    = probe.rgb[(std::size_t(j) * w + (i + w / 4) % w) * 3 + c];
    auto a = render(*basis, turned, map), b = render(*basis, shifted, map);
    EXPECT_LT(rel_rms(a, b), 1e-3);
    EXPECT_GT(rel_rms(a, base), 0.05); // the rotation did change the image
}

// For a grey BRDF the rendering is the same linear map on every channel, so
// converting the probe (ACEScg → working) and converting the rendered image
// give the same result.
TEST(Render, ColourConversionCommutes)
{
    ColorContext colors;
    ASSERT_TRUE(colors.ok()) << colors.error();
    ASSERT_TRUE(colors.has_space("ACEScg"));
    std::vector<MerlTable> t;
    t.push_back(ggx_table(0.3, 0.6));
    auto basis = Basis::from_tables(std::move(t));
    ReflectanceMap map = sphere_geometry(24);
    // A colourful probe whose values are read as ACEScg.
    Probe raw = analytic_probe(128, ProbeLayout::LatLong, [](const Vec3& d, float* rgb) {
        rgb[0] = float(0.2 + std::max(0.0, d.x));
        rgb[1] = float(0.1 + std::max(0.0, d.y) * 2);
        rgb[2] = float(0.3 + std::max(0.0, -d.z));
    });
    Probe converted = raw;
    OIIO::ImageBuf img(
        OIIO::ImageSpec(raw.width, raw.height, 3, OIIO::TypeDesc::FLOAT), converted.rgb.data());
    std::string err;
    ASSERT_TRUE(colors.to_working(img, "ACEScg", err)) << err;
    RenderOptions opt;
    opt.env_width = 64; // no adaptivity: refinement follows luminance, which the conversion changes
    auto a = render(*basis, converted, map, opt);
    auto b = render(*basis, raw, map, opt);
    OIIO::ImageBuf out(OIIO::ImageSpec(int(map.size()), 1, 3, OIIO::TypeDesc::FLOAT), b.data());
    ASSERT_TRUE(colors.to_working(out, "ACEScg", err)) << err;
    EXPECT_LT(rel_rms(b, a), 1e-5);
    EXPECT_GT(rel_rms(a, render(*basis, raw, map, opt)), 0.01); // the conversion is not identity
}

// A sun of a few texels 3e4 brighter than the sky: the adaptive grid keeps
// its texels, so a shiny basis BRDF agrees with the full-resolution sum.
TEST(Render, StiffSunConverges)
{
    std::vector<MerlTable> t;
    t.push_back(ggx_table(0.05, 0.9));
    t.push_back(lambert_table(0.5, 0.5, 0.5));
    auto basis = Basis::from_tables(std::move(t));
    ReflectanceMap map = sphere_geometry(12);
    Probe probe = builtin_spec("sky:width=512");
    std::string err;
    RenderOptions ref;
    ref.env_width = 512;
    for (std::size_t m = 0; m < 2; ++m) {
        std::vector<float> a, b;
        ASSERT_TRUE(render_mixture(*basis, material_weights(*basis, m), probe, map, ref, a, err));
        RenderOptions opt;
        ASSERT_TRUE(render_mixture(*basis, material_weights(*basis, m), probe, map, opt, b, err));
        EXPECT_LT(rel_rms(b, a), 0.01) << "material " << m;
    }
}
