// Joint fit and uncertainty: the joint fit of one map is the single fit, a
// second view of the same material improves the relit error, the weighting
// makes the fit independent of each map's exposure, σ follows the noise, and
// the class posterior is a distribution; the basis terms of σ cover what a
// material missing from the basis gets wrong.

#include "estimation_util.h"
#include "gram_cache.h"

#include <merlfit/estimate.h>

#include <algorithm>

using namespace merlfit_test;

namespace {

const char* kHeld = "synth-plastic-red-rough";

struct World {
    std::shared_ptr<Basis> full, rest; // rest: without kHeld
    ClassModel model;
    ReflectanceMap geo;
    BasisImages sky, indoor, studio; // basis images of `rest`
    std::vector<float> truth_sky, truth_indoor, truth_studio; // kHeld's renders
};

std::vector<float> render_of(
    const Basis& b, std::size_t m, const std::string& probe, const ReflectanceMap& geo)
{
    RenderOptions ro;
    ro.quality = 1;
    std::vector<float> rgb;
    std::string err;
    EXPECT_TRUE(render_mixture(b, material_weights(b, m), builtin(probe), geo, ro, rgb, err))
        << err;
    return rgb;
}

const World& world()
{
    static World w = [] {
        World x;
        x.full = synth(16);
        x.rest = synth(16, {kHeld});
        x.model = model_of(*x.rest);
        x.geo = sphere_geometry(32);
        x.sky = images_of(*x.rest, builtin("sky"), x.geo, 1);
        x.indoor = images_of(*x.rest, builtin("indoor"), x.geo, 1);
        x.studio = images_of(*x.rest, builtin("studio"), x.geo, 1);
        std::size_t m = std::size_t(material_index(*x.full, kHeld));
        x.truth_sky = render_of(*x.full, m, "sky", x.geo);
        x.truth_indoor = render_of(*x.full, m, "indoor", x.geo);
        x.truth_studio = render_of(*x.full, m, "studio", x.geo);
        return x;
    }();
    return w;
}

ReflectanceMap noisy(const std::vector<float>& truth, double level, uint64_t seed, float scale = 1)
{
    const World& w = world();
    ReflectanceMap map = w.geo;
    double ms = 0;
    for (float v : truth)
        ms += double(v) * v;
    const double sd = level * std::sqrt(ms / double(truth.size()));
    Rng g(seed);
    map.rgb.resize(truth.size());
    for (std::size_t i = 0; i < truth.size(); ++i)
        map.rgb[i] = scale * float(truth[i] + sd * g.normal());
    return map;
}

BasisImages scaled(const BasisImages& img, float s)
{
    BasisImages out = img;
    out.digest.clear();
    for (float& v : out.values)
        v *= s;
    return out;
}

Estimate joint(const std::vector<JointView>& views, const EstimateOptions& o = EstimateOptions())
{
    Estimate e;
    Error err;
    EXPECT_TRUE(estimate_brdf_joint(views, world().model, o, e, err)) << err;
    return e;
}

/// kHeld's map under the sky (relative noise `level`), its estimate and posterior.
struct SkyFit {
    ReflectanceMap map;
    Estimate e;
    WeightPosterior post;
};

SkyFit sky_fit(double level, uint64_t seed)
{
    const World& w = world();
    SkyFit f;
    f.map = noisy(w.truth_sky, level, seed);
    f.e = joint({{&w.sky, &f.map, "sky"}});
    std::string err;
    EXPECT_TRUE(weight_posterior(w.sky, f.map, f.e, w.model, EstimateOptions(), f.post, err))
        << err;
    return f;
}

double weight_diff(const MixtureWeights& a, const MixtureWeights& b)
{
    double num = 0, den = 0;
    for (int c = 0; c < 3; ++c)
        for (std::size_t k = 0; k < a[c].size(); ++k) {
            double d = double(a[c][k]) - b[c][k];
            num += d * d;
            den += double(b[c][k]) * b[c][k];
        }
    return std::sqrt(num / std::max(den, 1e-300));
}

} // namespace

TEST(Joint, OneMapIsTheSingleFit)
{
    const World& w = world();
    ReflectanceMap map = noisy(w.truth_sky, 0.01, 1);
    Estimate single;
    Error err;
    ASSERT_TRUE(estimate_brdf(w.sky, map, w.model, EstimateOptions(), single, err)) << err;
    Estimate j = joint({{&w.sky, &map, "sky"}});
    for (int c = 0; c < 3; ++c)
        EXPECT_EQ(j.weights[c], single.weights[c]);
    EXPECT_EQ(j.class_index, single.class_index);
    EXPECT_EQ(j.class_probabilities, single.class_probabilities);
    EXPECT_DOUBLE_EQ(j.rmse, single.rmse);
}

TEST(Joint, SecondViewImprovesRelitError)
{
    const World& w = world();
    ReflectanceMap a = noisy(w.truth_sky, 0.02, 2), b = noisy(w.truth_indoor, 0.02, 3);
    // The non-negative solve, whose error here is the noise's: a second view
    // lowers it. The default keeps the signed solve (Akaike) on this
    // material, whose error is the basis's (the same with one view or two)
    // and lower still.
    EstimateOptions nonneg;
    nonneg.signed_alternative = false;
    Estimate one = joint({{&w.sky, &a, "sky"}}, nonneg);
    Estimate two = joint({{&w.sky, &a, "sky"}, {&w.indoor, &b, "indoor"}}, nonneg);
    double e1 = rel_rmse(rerender(w.studio, one.weights), w.truth_studio);
    double e2 = rel_rmse(rerender(w.studio, two.weights), w.truth_studio);
    EXPECT_LT(e2, e1) << "relit under studio: sky only " << e1 << ", sky + indoor " << e2;
    Estimate def = joint({{&w.sky, &a, "sky"}, {&w.indoor, &b, "indoor"}});
    EXPECT_LT(rel_rmse(rerender(w.studio, def.weights), w.truth_studio), e2);
    for (int c = 0; c < 3; ++c)
        EXPECT_EQ(def.channel[c].path, "qp") << "channel " << c;
    // Each view is fitted: the joint re-renderings stay close to both maps.
    std::vector<double> r
        = view_rmse({{&w.sky, &a, "sky"}, {&w.indoor, &b, "indoor"}}, two.weights);
    ASSERT_EQ(r.size(), 2u);
    EXPECT_LT(r[0], 0.1);
    EXPECT_LT(r[1], 0.1);
}

TEST(Joint, ExposureOfOneViewDoesNotChangeTheFit)
{
    // Map 2 three stops darker, lit by a probe three stops darker: same
    // material, same weights (its noise weight compensates).
    const World& w = world();
    ReflectanceMap a = noisy(w.truth_sky, 0.01, 4), b = noisy(w.truth_indoor, 0.01, 5);
    ReflectanceMap dim = noisy(w.truth_indoor, 0.01, 5, 0.125f);
    BasisImages indoor_dim = scaled(w.indoor, 0.125f);
    Estimate ref = joint({{&w.sky, &a, "a"}, {&w.indoor, &b, "b"}});
    Estimate d = joint({{&w.sky, &a, "a"}, {&indoor_dim, &dim, "b dim"}});
    EXPECT_EQ(d.class_index, ref.class_index);
    EXPECT_LT(weight_diff(d.weights, ref.weights), 1e-3);
    std::vector<double> alpha;
    Error err;
    ASSERT_TRUE(view_weights({{&w.sky, &a, "a"}, {&indoor_dim, &dim, "b dim"}}, alpha, err)) << err;
    ASSERT_EQ(alpha.size(), 2u);
    // The dim view is weighted up, by about the square of its exposure.
    EXPECT_GT(alpha[1] / alpha[0], 20.0);
    // Both maps brighter by 4: weights × 4.
    ReflectanceMap a4 = noisy(w.truth_sky, 0.01, 4, 4.0f),
                   b4 = noisy(w.truth_indoor, 0.01, 5, 4.0f);
    Estimate s = joint({{&w.sky, &a4, "a"}, {&w.indoor, &b4, "b"}});
    MixtureWeights ref4 = ref.weights;
    for (auto& c : ref4)
        for (float& v : c)
            v *= 4.0f;
    EXPECT_LT(weight_diff(s.weights, ref4), 1e-3);
}

TEST(Joint, BadViewsFailWithTheirName)
{
    const World& w = world();
    ReflectanceMap a = noisy(w.truth_sky, 0.01, 6);
    ReflectanceMap black = a;
    std::fill(black.rgb.begin(), black.rgb.end(), 0.0f);
    std::vector<double> alpha;
    Error err;
    EXPECT_FALSE(view_weights({}, alpha, err));
    Estimate e;
    EXPECT_FALSE(estimate_brdf_joint({{&w.sky, &a, "a.exr"}, {&w.indoor, &black, "black.exr"}},
        w.model, EstimateOptions(), e, err));
    EXPECT_NE(err.message.find("black.exr"), std::string::npos) << err;
    EXPECT_EQ(err.kind, ErrorKind::NoSignal) << err;
    ReflectanceMap small = sphere_geometry(16);
    small.rgb.assign(3 * small.size(), 0.5f);
    EXPECT_FALSE(
        view_weights({{&w.sky, &a, "a.exr"}, {&w.indoor, &small, "small.exr"}}, alpha, err));
    EXPECT_NE(err.message.find("small.exr"), std::string::npos) << err;
    EXPECT_EQ(err.kind, ErrorKind::InvalidInput) << err;
}

TEST(Uncertainty, ClassProbabilitiesAreADistribution)
{
    const World& w = world();
    for (double level : {0.0, 0.01, 0.05}) {
        ReflectanceMap map = noisy(w.truth_sky, level, 7);
        Estimate e = joint({{&w.sky, &map, "sky"}});
        ASSERT_EQ(e.class_probabilities.size(), e.candidates.size());
        double sum = 0;
        std::size_t best = 0;
        for (std::size_t j = 0; j < e.class_probabilities.size(); ++j) {
            EXPECT_GE(e.class_probabilities[j], 0.0);
            sum += e.class_probabilities[j];
            if (e.class_probabilities[j] > e.class_probabilities[best])
                best = j;
        }
        EXPECT_NEAR(sum, 1.0, 1e-12);
        EXPECT_EQ(e.candidates[best].class_index, e.class_index);
    }
    // Hand-made candidates: equal errors are equally likely (and close).
    std::vector<Candidate> c(3);
    c[0].error = 10;
    c[1].error = 10;
    c[2].error = 1e9;
    for (auto& x : c)
        x.class_name = "k";
    std::vector<double> p = class_probabilities(c, 100);
    EXPECT_NEAR(p[0], 0.5, 1e-12);
    EXPECT_NEAR(p[1], 0.5, 1e-12);
    EXPECT_EQ(p[2], 0.0);
    Estimate e;
    e.candidates = c;
    e.class_probabilities = p;
    EXPECT_NE(close_classes_warning(e).find("close"), std::string::npos);
    e.class_probabilities = {0.9, 0.05, 0.05};
    EXPECT_TRUE(close_classes_warning(e).empty());
}

TEST(Uncertainty, SigmaShrinksWithLessNoise)
{
    const World& w = world();
    double prev = 1e300;
    for (double level : {0.05, 0.01, 0.002}) {
        // The held-out material itself from the full basis: no model error,
        // so σ follows the noise.
        std::size_t m = std::size_t(material_index(*w.full, "synth-diffuse-white"));
        BasisImages img = images_of(*w.full, builtin("sky"), w.geo, 1);
        ReflectanceMap map = noisy(rerender(img, material_weights(*w.full, m)), level, 8);
        ClassModel model = model_of(*w.full);
        Estimate e;
        Error fit_err;
        ASSERT_TRUE(estimate_brdf(img, map, model, EstimateOptions(), e, fit_err)) << fit_err;
        std::string err;
        WeightPosterior post;
        ASSERT_TRUE(weight_posterior(img, map, e, model, EstimateOptions(), post, err)) << err;
        EXPECT_GT(post.relative_sigma, 0.0) << level;
        EXPECT_LT(post.relative_sigma, prev) << level;
        prev = post.relative_sigma;
        std::vector<float> s = pixel_sigma(img, post);
        ASSERT_EQ(s.size(), map.rgb.size());
        for (float v : s)
            EXPECT_TRUE(std::isfinite(v) && v >= 0);
    }
}

TEST(Uncertainty, TheSameOnAnyThreadCount)
{
    // The basis jackknife solves its held-out materials in parallel: the
    // factors must not depend on how many threads ran them.
    const World& w = world();
    const auto [map, e, post] = sky_fit(0.02, 9);
    std::size_t jackknifed = 0;
    for (int c = 0; c < 3; ++c)
        jackknifed += post.jackknife[c].size();
    ASSERT_GT(jackknifed, 1u);
    for (int threads : {1, 3}) {
        EstimateOptions o;
        o.nthreads = threads;
        std::string err;
        WeightPosterior other;
        ASSERT_TRUE(weight_posterior(w.sky, map, e, w.model, o, other, err)) << err;
        for (int c = 0; c < 3; ++c) {
            EXPECT_EQ(other.jackknife[c], post.jackknife[c]) << threads << " threads, channel " << c;
            EXPECT_EQ(other.factors[c], post.factors[c]) << threads << " threads, channel " << c;
        }
        EXPECT_EQ(other.relative_sigma, post.relative_sigma) << threads << " threads";
    }
}

TEST(Uncertainty, RelitSigmaMatchesTheFullBasisImages)
{
    const World& w = world();
    const auto [map, e, post] = sky_fit(0.02, 9);
    std::string err;
    ASSERT_GT(post.rank(), 0u);
    RenderOptions ro;
    ro.quality = 1;
    std::vector<float> relit;
    ASSERT_TRUE(relit_sigma(*w.rest, post, builtin("indoor"), w.geo, ro, relit, err)) << err;
    std::vector<float> ref = pixel_sigma(w.indoor, post);
    EXPECT_LT(rel_rmse(relit, ref), 1e-4);
    double sum = 0;
    for (float v : ref)
        sum += v;
    EXPECT_GT(sum, 0.0);
    // Directional: non-negative, zero on the unlit side.
    std::vector<float> dir;
    ASSERT_TRUE(directional_sigma(*w.rest, post, Vec3{0, 0, 1}, M_PI, w.geo, dir, err)) << err;
    ASSERT_EQ(dir.size(), 3 * w.geo.size());
    for (float v : dir)
        EXPECT_TRUE(std::isfinite(v) && v >= 0);
    std::vector<float> back;
    ASSERT_TRUE(directional_sigma(*w.rest, post, Vec3{0, 0, -1}, M_PI, w.geo, back, err)) << err;
    for (float v : back)
        EXPECT_EQ(v, 0.0f);
}

TEST(Uncertainty, MisfitTermCarriesTheResidualBeyondTheNoise)
{
    const World& w = world();
    // Held out (kHeld is not in w.rest): a residual the noise does not explain.
    const auto [map, e, post] = sky_fit(0.001, 12);
    std::string err;
    const double eps = post.misfit[0];
    EXPECT_GT(eps, 0.0);
    // ε is the excess residual relative to the channel's RMS: about the fit's rmse.
    EXPECT_LT(eps, 3 * e.rmse + 0.01);
    // σ² = σ_weights² + (κ ε value)²: the two code paths agree.
    std::vector<float> with = pixel_sigma(w.indoor, post), without = pixel_sigma(w.indoor, post, 0);
    std::vector<float> image = rerender(w.indoor, e.weights);
    ASSERT_EQ(with.size(), image.size());
    for (std::size_t i = 0; i < with.size(); ++i) {
        const double extra = kMisfitScale * post.misfit[i % 3] * image[i];
        const double expect = std::sqrt(double(without[i]) * without[i] + extra * extra);
        EXPECT_NEAR(with[i], expect, 1e-5 * (expect + 1e-6)) << i;
    }
    // relit_sigma renders the mean's materials too: same σ as the full images.
    RenderOptions ro;
    ro.quality = 1;
    std::vector<float> relit;
    ASSERT_TRUE(relit_sigma(*w.rest, post, builtin("indoor"), w.geo, ro, relit, err)) << err;
    EXPECT_LT(rel_rmse(relit, with), 1e-4);
    // The material in the basis, same noise: no misfit beyond the noise.
    std::size_t m = std::size_t(material_index(*w.full, kHeld));
    BasisImages img = images_of(*w.full, builtin("sky"), w.geo, 1);
    ReflectanceMap own = noisy(rerender(img, material_weights(*w.full, m)), 0.001, 12);
    ClassModel model = model_of(*w.full);
    Estimate fe;
    Error fit_err;
    ASSERT_TRUE(estimate_brdf(img, own, model, EstimateOptions(), fe, fit_err)) << fit_err;
    WeightPosterior fp;
    ASSERT_TRUE(weight_posterior(img, own, fe, model, EstimateOptions(), fp, err)) << err;
    EXPECT_LT(fp.misfit[0], 0.2 * eps);
}

TEST(Uncertainty, JointPosteriorUsesEveryView)
{
    const World& w = world();
    ReflectanceMap a = noisy(w.truth_sky, 0.02, 10), b = noisy(w.truth_indoor, 0.02, 11);
    std::vector<JointView> views = {{&w.sky, &a, "sky"}, {&w.indoor, &b, "indoor"}};
    Estimate e;
    Error fit_err;
    ASSERT_TRUE(estimate_brdf_joint(views, w.model, EstimateOptions(), e, fit_err)) << fit_err;
    std::string err;
    WeightPosterior post, one;
    ASSERT_TRUE(weight_posterior(views, e, w.model, EstimateOptions(), post, err)) << err;
    EXPECT_GT(post.relative_sigma, 0.0);
    // The same weights seen from the first map alone are less certain.
    ASSERT_TRUE(weight_posterior(w.sky, a, e, w.model, EstimateOptions(), one, err)) << err;
    // (The weights' spread: the basis terms are not about the noise.)
    std::vector<float> s1 = pixel_sigma(w.studio, one, 0, 0),
                       s2 = pixel_sigma(w.studio, post, 0, 0);
    double v1 = 0, v2 = 0;
    for (std::size_t i = 0; i < s1.size(); ++i) {
        v1 += double(s1[i]) * s1[i];
        v2 += double(s2[i]) * s2[i];
    }
    EXPECT_LT(v2, v1);
    std::vector<float> s = pixel_sigma(w.indoor, post);
    EXPECT_EQ(s.size(), b.rgb.size());
}

namespace {

/// `img` with material m's three columns appended again (an exact copy of m).
BasisImages with_copy_of(const BasisImages& img, std::size_t m)
{
    BasisImages out;
    out.pixels = img.pixels;
    out.brdfs = img.brdfs + 3;
    out.values.resize(3 * out.brdfs * out.pixels);
    for (int c = 0; c < 3; ++c)
        for (std::size_t k = 0; k < out.brdfs; ++k) {
            const std::size_t from = k < img.brdfs ? k : 3 * m + (k - img.brdfs);
            std::copy_n(img.column(c, from), img.pixels, out.column(c, k));
        }
    return out;
}

/// RMS of σ's basis-jackknife term alone, relative to the RMS of `truth`.
double jackknife_rms(
    const BasisImages& img, const WeightPosterior& post, const std::vector<float>& truth)
{
    std::vector<float> all = pixel_sigma(img, post, 0, 1), base = pixel_sigma(img, post, 0, 0);
    double num = 0, den = 0;
    for (std::size_t i = 0; i < all.size(); ++i) {
        num += double(all[i]) * all[i] - double(base[i]) * base[i];
        den += double(truth[i]) * truth[i];
    }
    return std::sqrt(std::max(num, 0.0) / den);
}

} // namespace

TEST(Uncertainty, JackknifePredictsTheErrorOfAMaterialMissingFromTheBasis)
{
    const World& w = world();
    // An estimate made of one material m (its own map, non-negative fit over
    // every basis BRDF): the jackknife holds m out and refits it from the others.
    const std::size_t m = std::size_t(material_index(*w.rest, "synth-gold-glossy"));
    const MixtureWeights truth_w = material_weights(*w.rest, m);
    ReflectanceMap map = w.geo;
    map.rgb = rerender(w.sky, truth_w);
    EstimateOptions o;
    o.method = EstimateMethod::Nnls;
    o.noise_sigma = 0.001;
    auto posterior_of = [&](const BasisImages& img, WeightPosterior& post) {
        Estimate e;
        Error fit_err;
        ASSERT_TRUE(estimate_brdf(img, map, w.model, o, e, fit_err)) << fit_err;
        std::string err;
        ASSERT_TRUE(weight_posterior(img, map, e, w.model, o, post, err)) << err;
    };
    WeightPosterior post;
    posterior_of(w.sky, post);
    ASSERT_FALSE(post.jackknife[0].empty());
    // Without m the others miss its highlight under another light.
    const std::vector<float> truth_indoor = rerender(w.indoor, truth_w);
    const double unique = jackknife_rms(w.indoor, post, truth_indoor);
    EXPECT_GT(unique, 0.01);
    // Its error is what fitting m from the rest gives: the term's scale is the map's.
    ReflectanceMap bright = map;
    for (float& v : bright.rgb)
        v *= 4;
    std::swap(map, bright);
    WeightPosterior post4;
    posterior_of(w.sky, post4);
    std::swap(map, bright);
    std::vector<float> truth4 = truth_indoor;
    for (float& v : truth4)
        v *= 4;
    EXPECT_NEAR(jackknife_rms(w.indoor, post4, truth4), unique, 1e-3 * unique);
    // A basis that also holds an exact copy of m loses nothing when m is held out.
    const BasisImages sky2 = with_copy_of(w.sky, m), indoor2 = with_copy_of(w.indoor, m);
    WeightPosterior copy;
    posterior_of(sky2, copy);
    EXPECT_LT(jackknife_rms(indoor2, copy, truth_indoor), 1e-3 * unique + 1e-5);
}

TEST(Uncertainty, JackknifeOfSignedSolves)
{
    const World& w = world();
    ReflectanceMap map = noisy(w.truth_sky, 0.01, 14);
    // Signed with the lattice rows (plausible) and without (the paper's recipe).
    for (bool plausible : {true, false}) {
        EstimateOptions o;
        o.nonnegative = false;
        o.plausible = plausible;
        Estimate e = joint({{&w.sky, &map, "sky"}}, o);
        ASSERT_EQ(e.channel[0].path.compare(0, 4, "nnls") == 0, false) << e.channel[0].path;
        WeightPosterior post;
        std::string err;
        ASSERT_TRUE(weight_posterior(w.sky, map, e, w.model, o, post, err)) << err;
        EXPECT_FALSE(post.jackknife[0].empty()) << plausible;
        const double rel = jackknife_rms(w.indoor, post, w.truth_indoor);
        EXPECT_TRUE(rel > 0 && std::isfinite(rel)) << plausible << " " << rel;
        // The members' Gram block comes from the Gram matrices the fit left
        // in its cache; without them (an empty cache) from the columns: the
        // same posterior up to the order of the sums.
        ASSERT_NE(detail::gram_held(w.sky, nullptr), nullptr);
        GramCache empty;
        ASSERT_EQ(detail::gram_held(w.sky, &empty), nullptr);
        EstimateOptions cold = o;
        cold.gram_cache = &empty;
        WeightPosterior own;
        ASSERT_TRUE(weight_posterior(w.sky, map, e, w.model, cold, own, err)) << err;
        EXPECT_NEAR(own.relative_sigma, post.relative_sigma, 1e-9 * post.relative_sigma);
        for (int c = 0; c < 3; ++c) {
            ASSERT_EQ(own.jackknife[c].size(), post.jackknife[c].size()) << c;
            for (std::size_t i = 0; i < own.jackknife[c].size(); ++i)
                for (std::size_t k = 0; k < own.jackknife[c][i].size(); ++k)
                    EXPECT_NEAR(own.jackknife[c][i][k], post.jackknife[c][i][k],
                        1e-6 * (1 + std::abs(post.jackknife[c][i][k])))
                        << c << " " << i << " " << k;
        }
    }
}

TEST(Uncertainty, BasisTermsCoverTheRelitErrorOfAHeldOutMaterial)
{
    const World& w = world();
    // kHeld is not in w.rest: fitted under the sky, relit under the indoor probe.
    const auto [map, e, post] = sky_fit(0.01, 13);
    std::string err;
    const std::vector<float> est = rerender(w.indoor, e.weights);
    auto within_2sigma = [&](const std::vector<float>& sigma) {
        double n = 0;
        for (std::size_t i = 0; i < est.size(); ++i)
            n += std::fabs(double(est[i]) - w.truth_indoor[i]) <= 2 * sigma[i] ? 1 : 0;
        return n / double(est.size());
    };
    // The noise alone explains little of the error; the basis terms most of it.
    const double weights_only = within_2sigma(pixel_sigma(w.indoor, post, 0, 0));
    const double jackknife = within_2sigma(pixel_sigma(w.indoor, post, 0, kJackknifeScale));
    const double all = within_2sigma(pixel_sigma(w.indoor, post));
    EXPECT_LT(weights_only, 0.5);
    EXPECT_GT(jackknife, weights_only + 0.2);
    EXPECT_GT(all, 0.85);
}

TEST(Uncertainty, SigmaChannelsAppended)
{
    ReflectanceMap geo = sphere_geometry(8);
    std::vector<float> rgb(3 * geo.size(), 0.5f), sigma(3 * geo.size());
    for (std::size_t i = 0; i < sigma.size(); ++i)
        sigma[i] = float(i % 3 + 1);
    OIIO::ImageBuf img = map_to_image(geo, rgb), out;
    img.specmod().attribute("merlfit:class", "diffuse");
    std::string err;
    ASSERT_TRUE(append_sigma_channels(img, geo, sigma, out, err)) << err;
    const OIIO::ImageSpec& s = out.spec();
    ASSERT_EQ(s.nchannels, 7);
    EXPECT_EQ(s.channelnames[4], "sigma.R");
    EXPECT_EQ(s.channelnames[6], "sigma.B");
    EXPECT_EQ(s.alpha_channel, 3);
    EXPECT_EQ(s.get_string_attribute("merlfit:class"), "diffuse");
    const uint32_t p = geo.pixels[0];
    float px[7];
    out.getpixel(int(p % 8), int(p / 8), px, 7);
    EXPECT_EQ(px[0], 0.5f);
    EXPECT_EQ(px[4], 1.0f);
    EXPECT_EQ(px[6], 3.0f);
    out.getpixel(0, 0, px, 7); // off the sphere
    EXPECT_EQ(px[5], 0.0f);
    EXPECT_FALSE(append_sigma_channels(img, sphere_geometry(4), sigma, out, err));
}
