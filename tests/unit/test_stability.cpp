// Stiff and extreme cases: each asserts finite weights, a bounded error and,
// where no fit is possible, a clear message.

#include "estimation_util.h"

#include <algorithm>

using namespace merlfit_test;

namespace {

/// A basis over another one with some materials repeated, scaled or black:
/// source[i] = index into the inner basis (-1 = black), scale[i] multiplies it.
class EditedBasis final : public Basis {
public:
    EditedBasis(std::shared_ptr<Basis> inner, std::vector<int> source, std::vector<double> scale)
        : m_inner(std::move(inner))
        , m_src(std::move(source))
        , m_scale(std::move(scale))
    {
        for (std::size_t i = 0; i < m_src.size(); ++i)
            m_names.push_back((m_src[i] < 0 ? std::string("black") : m_inner->names()[m_src[i]])
                + "#" + std::to_string(i));
        m_digest = m_inner->digest() + "-edited-" + std::to_string(m_src.size());
        for (std::size_t i = 0; i < m_src.size(); ++i)
            m_digest += "-" + std::to_string(m_src[i]) + "x" + std::to_string(m_scale[i]);
        m_source = "edited:" + m_inner->source();
    }
    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        if (m_src[m] < 0) {
            std::fill(out, out + 3 * nbins, 0.0f);
            return true;
        }
        if (!m_inner->gather(std::size_t(m_src[m]), bins, nbins, out, error))
            return false;
        for (std::size_t i = 0; i < 3 * nbins; ++i)
            if (out[i] >= 0)
                out[i] = float(out[i] * m_scale[m]);
        return true;
    }

private:
    std::shared_ptr<Basis> m_inner;
    std::vector<int> m_src;
    std::vector<double> m_scale;
};

constexpr int kCount = 16;

struct Case {
    std::shared_ptr<Basis> basis;
    ClassModel model;
    ReflectanceMap geo;
    BasisImages images;
};

Case make_case(std::shared_ptr<Basis> basis, const Probe& probe, const ReflectanceMap& geo)
{
    Case c;
    c.basis = std::move(basis);
    c.model = model_of(*c.basis);
    c.geo = geo;
    c.images = images_of(*c.basis, probe, geo, 1);
    return c;
}

const Case& sky_case()
{
    static Case c = make_case(synth(kCount), builtin("sky"), sphere_geometry(24));
    return c;
}

Estimate fit_ok(const Case& c, const ReflectanceMap& map, const EstimateOptions& o)
{
    Estimate e;
    Error err;
    EXPECT_TRUE(estimate_brdf(c.images, map, c.model, o, e, err)) << err;
    EXPECT_TRUE(all_finite(e.weights));
    EXPECT_TRUE(std::isfinite(e.rmse));
    for (int ch = 0; ch < 3; ++ch)
        EXPECT_TRUE(std::isfinite(e.channel[ch].condition) || e.channel[ch].path == "svd");
    return e;
}

/// Map of material `name` rendered through the case's own basis images.
ReflectanceMap in_basis(const Case& c, const std::string& name)
{
    return map_of(*c.basis, c.images, c.geo, std::size_t(material_index(*c.basis, name)));
}

} // namespace

TEST(Stability, LambdaSweepContinuousTowardPrior)
{
    const Case& c = sky_case();
    ReflectanceMap map = in_basis(c, "synth-plastic-red-rough");
    for (bool nn : {true, false}) {
        EstimateOptions o;
        o.nonnegative = nn;
        double prev = -1;
        MixtureWeights prev_w;
        for (double lam : {0.0, 1e-12, 1e-9, 1e-6, 1e-3, 1.0, 1e3, 1e6, 1e9, 1e12}) {
            o.lambda = lam;
            Estimate e = fit_ok(c, map, o);
            // Same class throughout: the misfit of its candidate grows with λ.
            const Candidate& cand = e.candidates[0];
            double res = 0;
            for (int ch = 0; ch < 3; ++ch)
                res += cand.channel[ch].residual;
            EXPECT_GE(res, prev * (1 - 1e-4) - 1e-12) << "lambda " << lam;
            prev = res;
            prev_w = cand.weights;
        }
        // λ = 1e12: every member weight of the candidate equals the prior mean
        // β, members being all channels of the class's materials (default).
        const MaterialClass& cl = c.model.classes[0];
        std::vector<int> members;
        for (int k : cl.members)
            for (int q = 0; q < 3; ++q)
                if (std::find(members.begin(), members.end(), k / 3 * 3 + q) == members.end())
                    members.push_back(k / 3 * 3 + q);
        for (int ch = 0; ch < 3; ++ch) {
            double w0 = prev_w[ch][std::size_t(cl.members[0])];
            EXPECT_GT(w0, 0.0);
            for (int k : members)
                EXPECT_NEAR(prev_w[ch][std::size_t(k)], w0, 1e-6 * w0) << "BRDF " << k;
        }
    }
}

TEST(Stability, SunTexelAndHugeDynamicRange)
{
    // A probe that is one bright texel (a sun) on black, and one with 1e8
    // between sun and sky.
    Probe sun;
    sun.name = "sun-texel";
    sun.width = 64;
    sun.height = 32;
    sun.rgb.assign(std::size_t(64) * 32 * 3, 0.0f);
    std::size_t t = (std::size_t(8) * 64 + 40) * 3;
    for (int ch = 0; ch < 3; ++ch)
        sun.rgb[t + ch] = 1e4f;
    Probe range = sun;
    for (std::size_t i = 0; i < range.rgb.size(); ++i)
        range.rgb[i] = std::max(range.rgb[i], 1e-4f);
    for (const Probe* p : {&sun, &range}) {
        Case c = make_case(synth(kCount), *p, sphere_geometry(24));
        for (const char* name : {"synth-diffuse-white", "synth-plastic-red-rough"}) {
            ReflectanceMap map = in_basis(c, name);
            for (EstimateMethod m : {EstimateMethod::Classes, EstimateMethod::Lsq,
                     EstimateMethod::Tikhonov, EstimateMethod::Nnls}) {
                EstimateOptions o;
                o.method = m;
                Estimate e = fit_ok(c, map, o);
                EXPECT_LT(e.rmse, 0.1) << p->name << " " << name << " " << estimate_method_name(m);
            }
        }
    }
}

TEST(Stability, DuplicateNearDuplicateAndBlackMaterials)
{
    auto inner = synth(kCount);
    int copper = material_index(*inner, "synth-copper-mirror");
    int plastic = material_index(*inner, "synth-plastic-red-rough");
    std::vector<int> src;
    std::vector<double> scale;
    for (int i = 0; i < kCount; ++i) {
        src.push_back(i);
        scale.push_back(1.0);
    }
    src.push_back(plastic); // exact duplicate
    scale.push_back(1.0);
    src.push_back(copper); // near duplicate
    scale.push_back(1.0 + 1e-6);
    src.push_back(-1); // black
    scale.push_back(1.0);
    Case c = make_case(
        std::make_shared<EditedBasis>(inner, src, scale), builtin("sky"), sphere_geometry(24));
    for (int which : {plastic, copper}) {
        ReflectanceMap map = map_of(*c.basis, c.images, c.geo, std::size_t(which));
        for (EstimateMethod m : {EstimateMethod::Classes, EstimateMethod::Lsq,
                 EstimateMethod::Tikhonov, EstimateMethod::Nnls}) {
            EstimateOptions o;
            o.method = m;
            o.lambda = 1e-8;
            Estimate e = fit_ok(c, map, o);
            EXPECT_LT(e.rmse, 0.05) << which << " " << estimate_method_name(m);
            // The black material gets no weight.
            for (int ch = 0; ch < 3; ++ch)
                for (int k = 3 * (kCount + 2); k < 3 * (kCount + 3); ++k)
                    EXPECT_EQ(e.weights[ch][std::size_t(k)], 0.0f);
        }
        // Unregularised, the exact duplicate makes the system singular.
        EstimateOptions o;
        o.method = EstimateMethod::Tikhonov;
        o.lambda = 0;
        Estimate e = fit_ok(c, map, o);
        EXPECT_EQ(e.channel[1].path, "svd");
        EXPECT_FALSE(e.warnings.empty());
        EXPECT_NE(e.warnings[0].find("fell back to SVD"), std::string::npos) << e.warnings[0];
    }
}

TEST(Stability, TinyMapsAndSmallMasks)
{
    // 8×8 map: fewer pixels than basis BRDFs.
    Case tiny = make_case(synth(kCount), builtin("sky"), sphere_geometry(8));
    ReflectanceMap map = in_basis(tiny, "synth-plastic-red-rough");
    EXPECT_LT(map.size(), 60u); // ~ as many pixels as basis BRDFs
    for (EstimateMethod m : {EstimateMethod::Classes, EstimateMethod::Lsq, EstimateMethod::Tikhonov,
             EstimateMethod::Nnls}) {
        EstimateOptions o;
        o.method = m;
        Estimate e = fit_ok(tiny, map, o);
        EXPECT_LT(e.rmse, 0.1) << estimate_method_name(m);
    }
    // A mask keeping 5% of the sphere (a cap around one normal).
    ReflectanceMap full = sphere_geometry(48), cap;
    cap.width = full.width;
    Vec3 axis = normalize(Vec3{0.3, 0.5, 0.8});
    std::vector<std::pair<double, std::size_t>> byd;
    for (std::size_t p = 0; p < full.size(); ++p)
        byd.push_back({-dot(full.normals[p], axis), p});
    std::sort(byd.begin(), byd.end());
    std::vector<std::size_t> pick;
    for (std::size_t i = 0; i < full.size() / 20; ++i)
        pick.push_back(byd[i].second);
    std::sort(pick.begin(), pick.end());
    for (std::size_t p : pick) {
        cap.pixels.push_back(full.pixels[p]);
        cap.normals.push_back(full.normals[p]);
    }
    Case masked = make_case(synth(kCount), builtin("sky"), cap);
    ReflectanceMap mmap = in_basis(masked, "synth-gold-glossy");
    Estimate e = fit_ok(masked, mmap, EstimateOptions());
    EXPECT_LT(e.rmse, 0.1);
}

TEST(Stability, GaussianNoise)
{
    const Case& c = sky_case();
    for (double level : {0.01, 0.1}) {
        ReflectanceMap map = in_basis(c, "synth-plastic-red-rough");
        std::vector<float> clean = map.rgb;
        add_noise(map.rgb, level, 99);
        for (bool aut : {false, true}) {
            EstimateOptions o;
            o.noise_sigma = level;
            o.lambda_auto = aut;
            Estimate e = fit_ok(c, map, o);
            // The fit cannot beat the noise by much, nor be far worse.
            EXPECT_GT(e.rmse, 0.5 * level);
            EXPECT_LT(e.rmse, 1.5 * level + 0.03);
            // Against the clean map, the estimate denoises (or at least does not amplify).
            EXPECT_LT(rel_rmse(rerender(c.images, e.weights), clean), level + 0.03);
        }
    }
}

TEST(Stability, ChromeLikePeaks)
{
    // A mirror metal scaled so its specular peak reaches ~1e4 1/sr.
    auto inner = synth(kCount);
    int chrome = material_index(*inner, "synth-copper-mirror");
    uint32_t bin = merl_bin_index(0, 10, 0);
    float v[3];
    std::string err;
    ASSERT_TRUE(inner->gather(std::size_t(chrome), &bin, 1, v, err)) << err;
    double peak = std::max({v[0], v[1], v[2]});
    ASSERT_GT(peak, 0.0);
    std::vector<int> src;
    std::vector<double> scale;
    for (int i = 0; i < kCount; ++i) {
        src.push_back(i);
        scale.push_back(i == chrome ? 1e4 / peak : 1.0);
    }
    Case c = make_case(
        std::make_shared<EditedBasis>(inner, src, scale), builtin("sky"), sphere_geometry(24));
    for (const char* name : {"synth-copper-mirror", "synth-diffuse-white"}) {
        ReflectanceMap map
            = map_of(*c.basis, c.images, c.geo, std::size_t(material_index(*inner, name)));
        for (EstimateMethod m : {EstimateMethod::Classes, EstimateMethod::Lsq,
                 EstimateMethod::Tikhonov, EstimateMethod::Nnls}) {
            EstimateOptions o;
            o.method = m;
            Estimate e = fit_ok(c, map, o);
            EXPECT_LT(e.rmse, 0.05) << name << " " << estimate_method_name(m);
        }
    }
}

TEST(Stability, BlackMapOrProbeFailsClearly)
{
    const Case& c = sky_case();
    ReflectanceMap black = c.geo;
    black.rgb.assign(3 * c.geo.size(), 0.0f);
    Estimate e;
    Error err;
    for (EstimateMethod m : {EstimateMethod::Classes, EstimateMethod::Lsq, EstimateMethod::Tikhonov,
             EstimateMethod::Nnls}) {
        EstimateOptions o;
        o.method = m;
        EXPECT_FALSE(estimate_brdf(c.images, black, c.model, o, e, err));
        EXPECT_EQ(err.message.find("estimate_brdf: no signal: the reflectance map is black"), 0u)
            << err;
        EXPECT_EQ(err.kind, ErrorKind::NoSignal) << err;
    }
    BasisImages dark = c.images;
    std::fill(dark.values.begin(), dark.values.end(), 0.0f);
    dark.digest.clear();
    ReflectanceMap map = in_basis(c, "synth-diffuse-white");
    EXPECT_FALSE(estimate_brdf(dark, map, c.model, EstimateOptions(), e, err));
    EXPECT_NE(err.message.find("no signal: every basis image is black"), std::string::npos) << err;
}

TEST(Stability, WeightsUniqueUnderProbeAndMapScale)
{
    // A held-out material (not in the basis: the fit is not exact) with 1%
    // noise, and the synthetic basis with its near-duplicate members (the
    // Lambertian channels are copies up to a factor). Probe and map scaled by
    // 1e∓6 are rendered again, so float rounding differs: the weights must
    // not move by more than 1e-3 relative (scale-invariant tie-break among
    // parallel members).
    std::string err;
    const std::string held = "synth-plastic-red-rough";
    auto full = synth(kCount);
    auto loo = Basis::open("builtin:synth:count=" + std::to_string(kCount), {held}, err);
    ASSERT_TRUE(loo) << err;
    const Probe sky = builtin("sky");
    const ReflectanceMap geo = sphere_geometry(24);
    Case c = make_case(loo, sky, geo);
    BasisImages all = images_of(*full, sky, geo, 1);
    ReflectanceMap map = map_of(*full, all, geo, std::size_t(material_index(*full, held)));
    add_noise(map.rgb, 0.01, 7);
    EstimateOptions o;
    Estimate ref = fit_ok(c, map, o);
    for (double s : {1e-6, 1e6}) {
        Probe p = sky;
        for (float& v : p.rgb)
            v = float(v * s);
        Case cs = c;
        cs.images = images_of(*loo, p, geo, 1);
        ReflectanceMap ms = map;
        for (float& v : ms.rgb)
            v = float(v * s);
        Estimate e = fit_ok(cs, ms, o);
        EXPECT_EQ(e.class_index, ref.class_index);
        double num = 0, den = 0;
        for (int ch = 0; ch < 3; ++ch)
            for (std::size_t k = 0; k < e.weights[ch].size(); ++k) {
                double d = double(e.weights[ch][k]) - ref.weights[ch][k];
                num += d * d;
                den += double(ref.weights[ch][k]) * ref.weights[ch][k];
            }
        EXPECT_LT(std::sqrt(num / den), 1e-3) << "s=" << s;
    }
}
