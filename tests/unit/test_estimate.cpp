// Estimation: in-basis materials are recovered, the fit is invariant to the
// overall scale of probe and map, baselines behave as their definitions say,
// and impossible fits fail with a clear message.

#include "estimation_util.h"

#include <algorithm>

using namespace merlfit_test;

namespace {

struct World {
    std::shared_ptr<Basis> basis;
    ClassModel model;
    ReflectanceMap geo;
    BasisImages sky, indoor; // basis images under the fitting and the relighting probe
};

const World& world()
{
    static World w = [] {
        World x;
        x.basis = synth(16);
        x.model = model_of(*x.basis);
        x.geo = sphere_geometry(32);
        x.sky = images_of(*x.basis, builtin("sky"), x.geo, 1);
        x.indoor = images_of(*x.basis, builtin("indoor"), x.geo, 1);
        return x;
    }();
    return w;
}

Estimate fit(const BasisImages& img, const ReflectanceMap& map, const EstimateOptions& o)
{
    Estimate e;
    Error err;
    EXPECT_TRUE(estimate_brdf(img, map, world().model, o, e, err)) << err;
    EXPECT_TRUE(all_finite(e.weights));
    return e;
}

double max_rel_weight_diff(const MixtureWeights& a, const MixtureWeights& b, double s = 1)
{
    double num = 0, den = 0;
    for (int c = 0; c < 3; ++c)
        for (std::size_t k = 0; k < a[c].size(); ++k) {
            double d = double(a[c][k]) - s * b[c][k];
            num += d * d;
            den += s * s * double(b[c][k]) * b[c][k];
        }
    return std::sqrt(num / std::max(den, 1e-300));
}

/// Smallest value of any candidate's mixture over `rows` bins (row b: every
/// basis BRDF's value there), relative to its size there.
double lowest_mixture(const Estimate& e, const std::vector<float>& values, std::size_t rows)
{
    const std::size_t n3 = rows ? values.size() / rows : 0;
    double low = 0;
    for (const Candidate& cand : e.candidates)
        for (int c = 0; c < 3; ++c)
            for (std::size_t b = 0; b < rows; ++b) {
                double v = 0, size = 0;
                for (std::size_t k = 0; k < n3; ++k) {
                    double t = double(cand.weights[c][k]) * values[b * n3 + k];
                    v += t;
                    size += std::abs(t);
                }
                if (size > 0)
                    low = std::min(low, v / size);
            }
    return low;
}

} // namespace

TEST(Estimate, InBasisMaterialRecovered)
{
    const World& w = world();
    EstimateOptions o;
    o.lambda = 1e-9;
    for (const char* name : {"synth-diffuse-white", "synth-plastic-red-rough",
             "synth-copper-mirror", "synth-silver-rough"}) {
        std::size_t m = std::size_t(material_index(*w.basis, name));
        ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
        Estimate e = fit(w.sky, map, o);
        EXPECT_LT(e.rmse, 2e-3) << name << " class " << e.class_name;
        // Relit under another probe, the estimate matches the true material.
        std::vector<float> truth = rerender(w.indoor, material_weights(*w.basis, m));
        EXPECT_LT(rel_rmse(rerender(w.indoor, e.weights), truth), 0.02) << name;
        // The chosen class contains the material itself.
        EXPECT_EQ(e.class_index, w.model.assignment[3 * m + 1]) << name << ": " << e.class_name;
        EXPECT_EQ(e.candidates.size(), w.model.classes.size());
        for (const Candidate& c : e.candidates)
            EXPECT_GE(c.error, e.candidates[std::size_t(e.class_index)].error);
        // Non-negative class solve by default.
        for (int c = 0; c < 3; ++c)
            for (float v : e.weights[c])
                EXPECT_GE(v, 0.0f);
    }
}

TEST(Estimate, ProbeAndMapScaledTogetherGiveSameWeights)
{
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-plastic-red-rough"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    for (EstimateMethod method : {EstimateMethod::Classes, EstimateMethod::Tikhonov,
             EstimateMethod::Nnls, EstimateMethod::Lsq}) {
        EstimateOptions o;
        o.method = method;
        Estimate ref = fit(w.sky, map, o);
        for (double s : {1e-6, 1e-3, 1e3, 1e6}) {
            // A probe × s renders basis images × s (the transport is linear).
            BasisImages img = w.sky;
            img.digest.clear(); // edited values: the render digest no longer describes them
            for (float& v : img.values)
                v = float(v * s);
            ReflectanceMap ms = map;
            for (float& v : ms.rgb)
                v = float(v * s);
            Estimate e = fit(img, ms, o);
            EXPECT_EQ(e.class_index, ref.class_index);
            // Scaled values are rounded to float again; the minimum-norm
            // solution of a system of condition ~1e12 amplifies that rounding.
            double tol = method == EstimateMethod::Lsq ? 5e-3 : 2e-4;
            EXPECT_LT(max_rel_weight_diff(e.weights, ref.weights), tol)
                << estimate_method_name(method) << " s=" << s;
            EXPECT_NEAR(e.rmse, ref.rmse, 1e-4 + 1e-3 * ref.rmse);
        }
    }
}

TEST(Estimate, MapScaledGivesScaledWeights)
{
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-gold-glossy"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    EstimateOptions o;
    Estimate ref = fit(w.sky, map, o);
    for (double s : {0.5, 2.0}) {
        ReflectanceMap ms = map;
        for (float& v : ms.rgb)
            v = float(v * s);
        Estimate e = fit(w.sky, ms, o);
        EXPECT_EQ(e.class_index, ref.class_index) << "s=" << s;
        EXPECT_LT(max_rel_weight_diff(e.weights, ref.weights, s), 1e-4) << "s=" << s;
    }
}

TEST(Estimate, Baselines)
{
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-paint-red"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    EstimateOptions o;
    o.method = EstimateMethod::Lsq;
    Estimate lsq = fit(w.sky, map, o);
    EXPECT_LT(lsq.rmse, 1e-4);
    EXPECT_EQ(lsq.channel[0].path, "cod");
    EXPECT_TRUE(lsq.candidates.empty());
    EXPECT_EQ(lsq.class_index, -1);

    o.method = EstimateMethod::Nnls;
    Estimate nnls = fit(w.sky, map, o);
    EXPECT_LT(nnls.rmse, 1e-3);
    for (int c = 0; c < 3; ++c)
        for (float v : nnls.weights[c])
            EXPECT_GE(v, 0.0f);

    // Tikhonov toward zero: the misfit grows and the weights shrink with λ.
    o.method = EstimateMethod::Tikhonov;
    double prev_rmse = -1, prev_norm = 1e300;
    for (double lam : {1e-8, 1e-4, 1e-2, 1.0, 1e4}) {
        o.lambda = lam;
        Estimate t = fit(w.sky, map, o);
        double norm = 0;
        for (int c = 0; c < 3; ++c)
            for (float v : t.weights[c])
                norm += double(v) * v;
        EXPECT_GE(t.rmse, prev_rmse - 1e-6) << lam;
        EXPECT_LE(norm, prev_norm * (1 + 1e-6)) << lam;
        EXPECT_NEAR(t.lambda, lam, 1e-12 * lam);
        prev_rmse = t.rmse;
        prev_norm = norm;
    }
    EXPECT_GT(prev_rmse, 0.5); // λ = 1e4 relative: weights near zero
}

TEST(Estimate, LambdaAuto)
{
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-plastic-white-glossy"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    add_noise(map.rgb, 0.01, 7);
    EstimateOptions o;
    o.lambda_auto = true;
    Estimate e = fit(w.sky, map, o);
    EXPECT_GT(e.lambda, 0.0);
    EXPECT_LT(e.lambda, 1e3);
    for (const Candidate& c : e.candidates)
        for (int ch = 0; ch < 3; ++ch)
            EXPECT_TRUE(std::isfinite(c.channel[ch].lambda) && c.channel[ch].lambda > 0);
    EXPECT_LT(e.rmse, 0.03);
    std::vector<float> truth = rerender(w.indoor, material_weights(*w.basis, m));
    EXPECT_LT(rel_rmse(rerender(w.indoor, e.weights), truth), 0.05);
}

TEST(Estimate, RerenderMatchesRenderMixture)
{
    // Two code paths: basis images × weights against the direct mixture renderer.
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-plastic-red-rough"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    Estimate e = fit(w.sky, map, EstimateOptions());
    std::vector<float> direct;
    std::string err;
    RenderOptions ro;
    ro.quality = 1;
    ASSERT_TRUE(render_mixture(*w.basis, e.weights, builtin("sky"), w.geo, ro, direct, err)) << err;
    EXPECT_LT(rel_rmse(rerender(w.sky, e.weights), direct), 1e-3);
    // At some of the pixels (as a batch relights a masked map): the same
    // values, in the order of `rows`; a row out of range gives nothing.
    const std::vector<float> all = rerender(w.sky, e.weights);
    const std::vector<uint32_t> rows = {7, 0, uint32_t(w.sky.pixels - 1), 7};
    const std::vector<float> some = rerender(w.sky, e.weights, rows);
    ASSERT_EQ(some.size(), 3 * rows.size());
    for (std::size_t i = 0; i < rows.size(); ++i)
        for (int c = 0; c < 3; ++c)
            EXPECT_EQ(some[3 * i + c], all[3 * rows[i] + c]) << i;
    EXPECT_TRUE(rerender(w.sky, e.weights, {0, uint32_t(w.sky.pixels)}).empty());
}

TEST(Estimate, ClearFailures)
{
    const World& w = world();
    EstimateOptions o;
    Estimate e;
    Error err;
    ReflectanceMap black = w.geo;
    black.rgb.assign(3 * w.geo.size(), 0.0f);
    EXPECT_FALSE(estimate_brdf(w.sky, black, w.model, o, e, err));
    EXPECT_NE(err.message.find("no signal"), std::string::npos) << err;
    EXPECT_NE(err.message.find("black"), std::string::npos) << err;
    EXPECT_EQ(err.kind, ErrorKind::NoSignal) << err; // exit code follows the kind

    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, 0);
    BasisImages dark = w.sky;
    std::fill(dark.values.begin(), dark.values.end(), 0.0f);
    dark.digest.clear();
    EXPECT_FALSE(estimate_brdf(dark, map, w.model, o, e, err));
    EXPECT_NE(err.message.find("no signal"), std::string::npos) << err;
    EXPECT_NE(err.message.find("probe"), std::string::npos) << err;
    EXPECT_EQ(err.kind, ErrorKind::NoSignal) << err; // exit code follows the kind

    ReflectanceMap bad = map;
    bad.rgb[5] = std::nanf("");
    EXPECT_FALSE(estimate_brdf(w.sky, bad, w.model, o, e, err));
    EXPECT_NE(err.message.find("non-finite"), std::string::npos) << err;
    EXPECT_EQ(err.kind, ErrorKind::InvalidInput) << err; // exit code follows the kind

    ReflectanceMap small = sphere_geometry(8);
    small.rgb.assign(3 * small.size(), 1.0f);
    EXPECT_FALSE(estimate_brdf(w.sky, small, w.model, o, e, err));
    EXPECT_NE(err.message.find("used pixels"), std::string::npos) << err;
    EXPECT_EQ(err.kind, ErrorKind::InvalidInput) << err; // exit code follows the kind

    ClassModel other = model_of(*synth(12));
    EXPECT_FALSE(estimate_brdf(w.sky, map, other, o, e, err));
    EXPECT_NE(err.message.find("class model"), std::string::npos) << err;
    EXPECT_EQ(err.kind, ErrorKind::InvalidInput) << err; // exit code follows the kind

    o.lambda = -1;
    EXPECT_FALSE(estimate_brdf(w.sky, map, w.model, o, e, err));
    EXPECT_NE(err.message.find("lambda"), std::string::npos) << err;
    EXPECT_EQ(err.kind, ErrorKind::Usage) << err; // exit code follows the kind
}

TEST(Estimate, MethodNames)
{
    for (EstimateMethod m : {EstimateMethod::Classes, EstimateMethod::Lsq, EstimateMethod::Tikhonov,
             EstimateMethod::Nnls}) {
        EstimateMethod back;
        ASSERT_TRUE(parse_estimate_method(estimate_method_name(m), back));
        EXPECT_EQ(back, m);
    }
    EstimateMethod x;
    EXPECT_FALSE(parse_estimate_method("ridge", x));
}

TEST(Estimate, GramCachedByValuesWithoutDigest)
{
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-paint-red"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    BasisImages img = w.sky;
    img.digest.clear();
    for (float& v : img.values) // values no other test uses, so the first fit computes the Gram
        v *= 1.5f;
    Estimate first = fit(img, map, EstimateOptions());
    EXPECT_GT(first.seconds_gram, 0.0);
    Estimate again = fit(img, map, EstimateOptions());
    EXPECT_EQ(again.seconds_gram, 0.0);
    EXPECT_EQ(again.weights, first.weights);
    // Other values under the same (empty) digest are not confused with these.
    img.values[img.pixels + 3] *= 2.0f;
    Estimate changed = fit(img, map, EstimateOptions());
    EXPECT_GT(changed.seconds_gram, 0.0);
}

TEST(Estimate, CandidatesStayInsideTheirClass)
{
    // Whole materials (default): a candidate uses only channels of materials
    // with a channel in its class; the paper's recipe: only the class's members.
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-plastic-red-rough"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    for (bool whole : {true, false}) {
        EstimateOptions o;
        o.whole_materials = whole;
        Estimate e = fit(w.sky, map, o);
        for (const Candidate& cand : e.candidates) {
            const MaterialClass& cl = w.model.classes[std::size_t(cand.class_index)];
            std::vector<char> allowed(w.basis->brdfs(), 0);
            for (int k : cl.members)
                for (int c = 0; c < 3; ++c)
                    allowed[std::size_t(whole ? k / 3 * 3 + c : k)] = 1;
            for (int c = 0; c < 3; ++c)
                for (std::size_t k = 0; k < allowed.size(); ++k)
                    if (!allowed[k])
                        EXPECT_EQ(cand.weights[c][k], 0.0f) << cl.name << " k=" << k;
        }
    }
}

TEST(Estimate, EarlyStopKeepsNoiseOut)
{
    // A Lambertian map with 1% noise: the full non-negative optimum spreads
    // weight over members that only fit the noise; the information-criterion
    // early stop keeps few members (Bayesian no more than Akaike) and relights
    // closer to the truth. Without noise it keeps the exact fit.
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-diffuse-red"));
    ReflectanceMap clean = map_of(*w.basis, w.sky, w.geo, m), noisy = clean;
    add_noise(noisy.rgb, 0.01, 11);
    std::vector<float> truth = rerender(w.indoor, material_weights(*w.basis, m));
    auto positives = [](const Estimate& e) {
        int n = 0;
        for (int c = 0; c < 3; ++c)
            for (float v : e.weights[c])
                n += v > 0 ? 1 : 0;
        return n;
    };
    auto relit = [&](const Estimate& e) { return rel_rmse(rerender(w.indoor, e.weights), truth); };
    EstimateOptions aic, bic, full;
    bic.sparse_stop = SparseStop::Bic;
    full.sparse_stop = SparseStop::None;
    Estimate ea = fit(w.sky, noisy, aic), eb = fit(w.sky, noisy, bic), ef = fit(w.sky, noisy, full);
    EXPECT_EQ(ea.channel[0].path, "nnls+aic");
    EXPECT_EQ(eb.channel[0].path, "nnls+bic");
    EXPECT_EQ(ef.channel[0].path, "nnls");
    EXPECT_LE(positives(eb), positives(ea));
    EXPECT_LT(positives(ea), positives(ef));
    EXPECT_LE(positives(eb), 9) << "noise " << eb.noise; // at most a few members per channel
    EXPECT_LT(relit(ea), relit(ef)) << positives(ea) << " vs " << positives(ef) << " members";
    EXPECT_LT(relit(eb), relit(ef)) << positives(eb) << " vs " << positives(ef) << " members";
    EXPECT_LT(relit(eb), 0.005);
    // The data misfit stays at the noise level.
    EXPECT_LT(ea.rmse, 0.0105);
    EXPECT_LT(eb.rmse, 0.0105);
    for (const EstimateOptions& o : {aic, bic}) {
        Estimate ec = fit(w.sky, clean, o);
        EXPECT_LT(ec.rmse, 1e-4);
        EXPECT_LT(relit(ec), 1e-3);
    }
}

TEST(Estimate, SignedSolveKeepsTheBrdfNonNegative)
{
    // Signed weights at a small λ on a noisy map: without the constraint the
    // mixture BRDF of some candidate dips below 0 at a lattice bin of the
    // class model; with it (the default for signed solves) none does.
    const World& w = world();
    const std::size_t n3 = w.basis->brdfs(), rows = w.model.lattice.size() / n3;
    ASSERT_GT(rows, 100u);
    std::size_t m = std::size_t(material_index(*w.basis, "synth-plastic-red-rough"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    add_noise(map.rgb, 0.05, 5);
    auto lowest = [&](const Estimate& e) { return lowest_mixture(e, w.model.lattice, rows); };
    EstimateOptions plausible;
    plausible.nonnegative = false;
    plausible.lambda = 1e-10;
    EstimateOptions free = plausible;
    free.plausible = false;
    Estimate ep = fit(w.sky, map, plausible), ef = fit(w.sky, map, free);
    EXPECT_EQ(ep.channel[0].path, "qp");
    EXPECT_GE(lowest(ep), -1e-5);
    EXPECT_LT(lowest(ef), -1e-2);
    EXPECT_LT(ep.rmse, 0.1);
}

TEST(Estimate, SameEstimateOnAnyThreadCount)
{
    // The class candidates' channel solves run on every worker: what each
    // gives, and the class chosen, do not depend on how many there are.
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-plastic-red-rough"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    add_noise(map.rgb, 0.02, 9);
    EstimateOptions one, three;
    one.nthreads = 1;
    three.nthreads = 3;
    const Estimate a = fit(w.sky, map, one), b = fit(w.sky, map, three);
    EXPECT_EQ(a.weights, b.weights);
    EXPECT_EQ(a.class_index, b.class_index);
    EXPECT_EQ(a.warnings, b.warnings);
    ASSERT_EQ(a.candidates.size(), b.candidates.size());
    ASSERT_GT(a.candidates.size(), 1u);
    for (std::size_t j = 0; j < a.candidates.size(); ++j) {
        EXPECT_EQ(a.candidates[j].weights, b.candidates[j].weights);
        EXPECT_EQ(a.candidates[j].error, b.candidates[j].error);
    }
}

TEST(Estimate, LatticeRowsKeptWithTheGramFollowTheLattice)
{
    // The rows of a class over the lattice are kept with the Gram matrices
    // for the next map: a fit against a cache that holds another lattice's
    // rows gives what a fresh cache gives, and the same lattice again the
    // same weights.
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-plastic-red-rough"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    add_noise(map.rgb, 0.05, 7);
    ClassModel fewer = w.model; // every other bin: other binding rows
    const std::size_t n3 = w.basis->brdfs();
    fewer.lattice.clear();
    for (std::size_t i = 0; i < w.model.lattice.size(); i += 2 * n3)
        fewer.lattice.insert(fewer.lattice.end(), w.model.lattice.begin() + std::ptrdiff_t(i),
            w.model.lattice.begin() + std::ptrdiff_t(i + n3));
    auto fit_with = [&](const ClassModel& model, GramCache& cache) {
        EstimateOptions o;
        o.nonnegative = false;
        o.lambda = 1e-10;
        o.gram_cache = &cache;
        Estimate e;
        Error err;
        EXPECT_TRUE(estimate_brdf(w.sky, map, model, o, e, err)) << err;
        EXPECT_EQ(e.channel[0].path, "qp");
        return e;
    };
    GramCache shared, fresh;
    const Estimate first = fit_with(w.model, shared);
    const Estimate other = fit_with(fewer, shared);
    EXPECT_EQ(other.weights, fit_with(fewer, fresh).weights);
    EXPECT_GT(max_rel_weight_diff(other.weights, first.weights), 1e-3);
    EXPECT_EQ(fit_with(w.model, shared).weights, first.weights);
}

TEST(Estimate, SignedFactorsKeptWithTheGramServeEveryMap)
{
    // The factors of the signed solves are kept with the Gram matrices for
    // the next map (they depend on G and the ridge alone): maps of other
    // materials and other λ fitted one after another against one cache give
    // the bits of fits against fresh caches, the default (non-negative with
    // signed alternatives) and signed solves alike.
    const World& w = world();
    std::vector<ReflectanceMap> maps;
    uint64_t seed = 11;
    for (const char* name :
        {"synth-plastic-red-rough", "synth-gold-glossy", "synth-plastic-red-rough"}) {
        maps.push_back(map_of(*w.basis, w.sky, w.geo, std::size_t(material_index(*w.basis, name))));
        add_noise(maps.back().rgb, 0.02, seed++);
    }
    auto fit_with = [&](const ReflectanceMap& map, bool nonneg, double lambda, GramCache& cache) {
        EstimateOptions o;
        o.nonnegative = nonneg;
        o.lambda = lambda;
        o.gram_cache = &cache;
        Estimate e;
        Error err;
        EXPECT_TRUE(estimate_brdf(w.sky, map, w.model, o, e, err)) << err;
        return e;
    };
    GramCache shared;
    for (bool nonneg : {true, false})
        for (double lambda : {double(NAN), 1e-6, double(NAN)})
            for (const ReflectanceMap& map : maps) {
                const Estimate kept = fit_with(map, nonneg, lambda, shared);
                GramCache fresh;
                const Estimate alone = fit_with(map, nonneg, lambda, fresh);
                EXPECT_EQ(kept.weights, alone.weights) << nonneg << " " << lambda;
                ASSERT_EQ(kept.candidates.size(), alone.candidates.size());
                for (std::size_t j = 0; j < kept.candidates.size(); ++j)
                    EXPECT_EQ(kept.candidates[j].error, alone.candidates[j].error);
                EXPECT_EQ(kept.class_name, alone.class_name);
            }
}

TEST(Estimate, SignedSolveKeepsTheSpecularPeakNonNegativeAtEveryBin)
{
    // The plausibility lattice holds every bin of the class lattice (every
    // 3rd θd, every 12th φd) at the specular peak (θh index below 8), where a
    // signed mix of sharp lobes dips first: no candidate goes below 0 there.
    const World& w = world();
    // θh < 0.7° there: every such bin is above both horizons (θd ≤ 87.5°).
    std::vector<uint32_t> bins;
    for (int i = 0; i < 8; ++i)
        for (int j = 0; j < kMerlThetaD; j += 3)
            for (int k = 0; k < kMerlPhiD; k += 12)
                bins.push_back(merl_bin_index(i, j, k));
    const std::size_t nb = bins.size(), n = w.basis->materials(), n3 = w.basis->brdfs();
    std::vector<float> table(n3 * nb);
    std::string err;
    for (std::size_t m = 0; m < n; ++m)
        ASSERT_TRUE(w.basis->gather(m, bins.data(), nb, table.data() + 3 * m * nb, err)) << err;
    std::size_t m = std::size_t(material_index(*w.basis, "synth-plastic-red-rough"));
    ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
    add_noise(map.rgb, 0.05, 5);
    EstimateOptions plausible;
    plausible.nonnegative = false;
    plausible.lambda = 1e-10;
    Estimate e = fit(w.sky, map, plausible);
    // The table by bin, as the lattice: row b holds every BRDF's value there.
    std::vector<float> rows(nb * n3);
    for (std::size_t k = 0; k < n3; ++k)
        for (std::size_t b = 0; b < nb; ++b)
            rows[b * n3 + k] = table[k * nb + b];
    EXPECT_GE(lowest_mixture(e, rows, nb), -1e-5);
}

TEST(Estimate, SignedAlternativeSkippedOnlyWhereItCannotWin)
{
    // A clean map of an in-basis material is fitted exactly by the sparse
    // non-negative solve: the signed one is skipped (its 2·dof alone exceeds
    // Akaike's criterion) and the weights are those of the non-negative
    // solve alone, to the bit.
    const World& w = world();
    std::size_t m = std::size_t(material_index(*w.basis, "synth-plastic-red-rough"));
    ReflectanceMap clean = map_of(*w.basis, w.sky, w.geo, m);
    EstimateOptions nonneg_only;
    nonneg_only.signed_alternative = false;
    Estimate ed = fit(w.sky, clean, EstimateOptions()), en = fit(w.sky, clean, nonneg_only);
    EXPECT_EQ(max_rel_weight_diff(ed.weights, en.weights), 0.0);
    for (int c = 0; c < 3; ++c)
        EXPECT_NE(ed.channel[c].path, "qp");
}

TEST(Estimate, MapNoiseIsTheMedianOfSecondDifferences)
{
    // estimate_map_noise against its definition, with std::nth_element for
    // the median: noisy maps, a map of few distinct values (many equal
    // differences, most of them 0) and a map with every other pixel unused.
    const World& w = world();
    auto reference = [](const ReflectanceMap& map) {
        const int W = map.width;
        std::vector<long> at(std::size_t(W) * W, -1);
        for (std::size_t p = 0; p < map.size(); ++p)
            at[map.pixels[p]] = long(p);
        std::vector<float> d;
        auto triple = [&](std::size_t a, std::size_t b, std::size_t c) {
            if (at[a] < 0 || at[b] < 0 || at[c] < 0)
                return;
            for (std::size_t ch = 0; ch < 3; ++ch)
                d.push_back(float(std::abs(double(map.rgb[3 * at[a] + ch])
                    - 2.0 * map.rgb[3 * at[b] + ch] + map.rgb[3 * at[c] + ch])));
        };
        for (int j = 0; j < W; ++j)
            for (int i = 1; i + 1 < W; ++i) {
                triple(
                    std::size_t(j) * W + i - 1, std::size_t(j) * W + i, std::size_t(j) * W + i + 1);
                triple(
                    std::size_t(i - 1) * W + j, std::size_t(i) * W + j, std::size_t(i + 1) * W + j);
            }
        double ss = 0;
        for (float v : map.rgb)
            ss += double(v) * v;
        std::nth_element(d.begin(), d.begin() + std::ptrdiff_t(d.size() / 2), d.end());
        return 1.4826 * d[d.size() / 2] / std::sqrt(6.0) / std::sqrt(ss / double(map.rgb.size()));
    };
    for (std::size_t m = 0; m < w.basis->materials(); m += 3) {
        ReflectanceMap map = map_of(*w.basis, w.sky, w.geo, m);
        add_noise(map.rgb, 0.01 * double(m % 4), 300 + m);
        EXPECT_EQ(estimate_map_noise(map), reference(map)) << m;
    }
    ReflectanceMap coarse = map_of(*w.basis, w.sky, w.geo, 0);
    for (float& v : coarse.rgb)
        v = std::round(v * 4) / 4;
    EXPECT_EQ(estimate_map_noise(coarse), reference(coarse));
    ReflectanceMap sparse = map_of(*w.basis, w.sky, w.geo, 1);
    add_noise(sparse.rgb, 0.02, 9);
    ReflectanceMap half = sparse;
    half.pixels.clear();
    half.normals.clear();
    half.rgb.clear();
    for (std::size_t p = 0; p < sparse.size(); p += 2) {
        half.pixels.push_back(sparse.pixels[p]);
        half.normals.push_back(sparse.normals[p]);
        half.rgb.insert(half.rgb.end(), sparse.rgb.begin() + std::ptrdiff_t(3 * p),
            sparse.rgb.begin() + std::ptrdiff_t(3 * p + 3));
    }
    EXPECT_EQ(estimate_map_noise(half), reference(half));
}

TEST(Estimate, NoiseFromTheResidualWhereTheMapOverstatesIt)
{
    // 32² maps with 1% noise: the map's own differences also see its texture
    // and curvature, so they overstate the noise; where the chosen fit leaves
    // clearly less, the fit is solved again with its residual's noise, which
    // comes closer to the truth. A given noise is used as given.
    const World& w = world();
    std::vector<double> from_map, used;
    int refits = 0;
    for (std::size_t m = 0; m < w.basis->materials(); ++m) {
        ReflectanceMap noisy = map_of(*w.basis, w.sky, w.geo, m);
        add_noise(noisy.rgb, 0.01, 100 + m);
        const double mad = estimate_map_noise(noisy);
        const Estimate e = fit(w.sky, noisy, EstimateOptions());
        EXPECT_LE(e.noise, std::max(mad, kMinNoise) * (1 + 1e-12)) << m;
        if (e.noise < mad) {
            ++refits;
            EXPECT_LT(e.noise, kNoiseRefit * mad) << m;
        }
        from_map.push_back(std::abs(mad - 0.01));
        used.push_back(std::abs(e.noise - 0.01));
        EstimateOptions given;
        given.noise_sigma = 0.02;
        EXPECT_EQ(fit(w.sky, noisy, given).noise, 0.02) << m;
    }
    EXPECT_GT(refits, 0);
    EXPECT_LT(median(used), median(from_map));
    EXPECT_LT(median(used), 0.002) << "median |noise − 1%|";
}
