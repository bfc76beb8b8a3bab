// Gram matrices (gram.h, gram_cache.h): G = YᵀY and b = Yᵀy of float columns
// against long double sums, the same bits on any number of threads, and the
// cache a caller owns (built once, reused, bounded, cleared), and the Gram of
// columns made panel by panel against the same columns stored whole.

#include "estimation_util.h"
#include "gram.h"
#include "stats.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

using namespace merlfit;
using namespace merlfit_test;

namespace {

struct Columns {
    std::size_t m = 0;
    int k = 0;
    std::vector<float> Y;
    std::vector<double> y;
};

Columns random_columns(std::size_t m, int k, uint64_t seed)
{
    Columns c;
    c.m = m;
    c.k = k;
    c.Y.resize(m * std::size_t(k));
    c.y.resize(m);
    Rng rng(seed);
    for (float& v : c.Y)
        v = float(rng.symmetric());
    for (double& v : c.y)
        v = rng.symmetric();
    return c;
}

} // namespace

TEST(Gram, AgainstLongDoubleSums)
{
    const Columns c = random_columns(5000, 4, 50);
    std::vector<double> G, b;
    solver::gram_from_columns(c.Y.data(), c.m, c.k, G);
    solver::rhs_from_columns(c.Y.data(), c.m, c.k, c.y.data(), b);
    for (int i = 0; i < c.k; ++i) {
        for (int j = 0; j < c.k; ++j) {
            long double s = 0;
            for (std::size_t p = 0; p < c.m; ++p)
                s += (long double)c.Y[i * c.m + p] * c.Y[j * c.m + p];
            EXPECT_NEAR(G[std::size_t(i) * c.k + j], double(s), 1e-12 * c.m);
        }
        long double s = 0;
        for (std::size_t p = 0; p < c.m; ++p)
            s += (long double)c.Y[i * c.m + p] * c.y[p];
        EXPECT_NEAR(b[i], double(s), 1e-12 * c.m);
    }
}

TEST(Gram, SameBitsOnAnyThreadCount)
{
    // Several row panels, and a column count that is no multiple of the lanes.
    const Columns c = random_columns(9001, 37, 7);
    std::vector<double> G1, b1;
    solver::gram_from_columns(c.Y.data(), c.m, c.k, G1, 1);
    solver::rhs_from_columns(c.Y.data(), c.m, c.k, c.y.data(), b1, 1);
    for (int t : {2, 3, 8}) {
        std::vector<double> G, b;
        solver::gram_from_columns(c.Y.data(), c.m, c.k, G, t);
        solver::rhs_from_columns(c.Y.data(), c.m, c.k, c.y.data(), b, t);
        EXPECT_EQ(G, G1) << t << " threads";
        EXPECT_EQ(b, b1) << t << " threads";
    }
    for (int i = 0; i < c.k; ++i)
        for (int j = 0; j < c.k; ++j)
            EXPECT_EQ(G1[std::size_t(i) * c.k + j], G1[std::size_t(j) * c.k + i]);
}


TEST(Gram, RowsMadePerPanelGiveTheStoredColumnsBits)
{
    // The class model's weighted columns: a scaled selection of every other
    // row of a larger array, made panel by panel, against the same columns
    // stored whole (several panels, on 1 and 3 threads).
    const Columns src = random_columns(9001, 23, 11);
    const std::size_t m = (src.m + 1) / 2;
    std::vector<double> scale(m);
    Rng rng(12);
    for (double& s : scale)
        s = 0.5 + rng.uniform();
    std::vector<float> X(m * std::size_t(src.k));
    for (int j = 0; j < src.k; ++j)
        for (std::size_t a = 0; a < m; ++a)
            X[std::size_t(j) * m + a] = float(src.Y[std::size_t(j) * src.m + 2 * a] * scale[a]);
    std::vector<double> stored;
    solver::gram_from_columns(X.data(), m, src.k, stored, 1);
    for (int t : {1, 3}) {
        std::atomic<std::size_t> calls{0};
        std::vector<double> made;
        solver::gram_from_rows(
            m, src.k,
            [&](int j, std::size_t r0, std::size_t n, double* out) {
                ++calls;
                const float* col = src.Y.data() + std::size_t(j) * src.m;
                for (std::size_t a = r0; a < r0 + n; ++a)
                    out[a - r0] = double(float(col[2 * a] * scale[a]));
            },
            made, t);
        EXPECT_EQ(made, stored) << t << " threads";
        EXPECT_GT(calls.load(), std::size_t(src.k)) << "one call per column and panel";
    }
}
TEST(Gram, EmptyColumns)
{
    std::vector<double> G{1.0}, b{1.0};
    solver::gram_from_columns(nullptr, 0, 3, G);
    solver::rhs_from_columns(nullptr, 0, 3, nullptr, b);
    EXPECT_EQ(G, std::vector<double>(9, 0.0));
    EXPECT_EQ(b, std::vector<double>(3, 0.0));
}

TEST(GramCache, OwnedByTheCaller)
{
    auto basis = synth(6);
    const ClassModel model = model_of(*basis);
    const ReflectanceMap geo = sphere_geometry(16);
    BasisImages img = images_of(*basis, builtin("sky", 64), geo, 1);
    const ReflectanceMap map = map_of(*basis, img, geo, 2);

    GramCache cache(2);
    EXPECT_EQ(cache.size(), 0u);
    EstimateOptions o;
    o.gram_cache = &cache;
    auto fit = [&](const BasisImages& images) {
        Estimate e;
        Error err;
        EXPECT_TRUE(estimate_brdf(images, map, model, o, e, err)) << err;
        return e;
    };
    const std::size_t before = default_gram_cache().size();
    const Estimate first = fit(img);
    EXPECT_GT(first.seconds_gram, 0.0);
    EXPECT_EQ(cache.size(), 1u);
    EXPECT_EQ(default_gram_cache().size(), before) << "a caller's cache leaves the default alone";
    const Estimate again = fit(img);
    EXPECT_EQ(again.seconds_gram, 0.0) << "the second map reuses the Gram matrices";
    for (int c = 0; c < 3; ++c)
        EXPECT_EQ(again.weights[c], first.weights[c]);

    // Other images are other entries; the least recently used goes first.
    BasisImages b = img, d = img;
    b.digest = img.digest + "-b";
    d.digest = img.digest + "-d";
    fit(b);
    EXPECT_EQ(cache.size(), 2u);
    fit(img); // most recent: img, then b
    fit(d); // drops b
    EXPECT_EQ(cache.size(), 2u);
    EXPECT_EQ(fit(img).seconds_gram, 0.0);
    EXPECT_GT(fit(b).seconds_gram, 0.0);

    cache.set_capacity(1);
    EXPECT_EQ(cache.size(), 1u);
    EXPECT_EQ(cache.capacity(), 1u);
    cache.clear();
    EXPECT_EQ(cache.size(), 0u);
    EXPECT_GT(fit(img).seconds_gram, 0.0);
    cache.set_capacity(0);
    EXPECT_EQ(cache.size(), 0u);
    EXPECT_GT(fit(img).seconds_gram, 0.0) << "capacity 0 keeps nothing";

    // Without a cache of its own a fit uses the process-wide one.
    o.gram_cache = nullptr;
    BasisImages e = img;
    e.digest = img.digest + "-default";
    fit(e);
    EXPECT_EQ(fit(e).seconds_gram, 0.0);
}

TEST(GramCache, ConcurrentFitsKeepOneSet)
{
    auto basis = synth(4);
    const ClassModel model = model_of(*basis);
    const ReflectanceMap geo = sphere_geometry(12);
    const BasisImages img = images_of(*basis, builtin("sky", 64), geo, 1);
    const ReflectanceMap map = map_of(*basis, img, geo, 1);
    GramCache cache;
    EstimateOptions o;
    o.gram_cache = &cache;
    std::vector<Estimate> out(4);
    std::vector<std::thread> fits;
    for (Estimate& e : out)
        fits.emplace_back([&] {
            Error err;
            EXPECT_TRUE(estimate_brdf(img, map, model, o, e, err)) << err;
        });
    for (auto& t : fits)
        t.join();
    EXPECT_EQ(cache.size(), 1u);
    for (const Estimate& e : out)
        for (int c = 0; c < 3; ++c)
            EXPECT_EQ(e.weights[c], out[0].weights[c]);
}
