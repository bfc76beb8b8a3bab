// mixture_merl_table: the whole MERL table of a mixture (what --write-merl writes).

#include <merlfit/render.h>

#include <gtest/gtest.h>

#include <cmath>

using namespace merlfit;

TEST(MixtureMerl, OneMaterialIsItsOwnTable)
{
    std::string err;
    auto basis = Basis::open("builtin:synth:count=4", {}, err);
    ASSERT_TRUE(basis) << err;
    MerlTable table;
    std::size_t clamped = 7;
    ASSERT_TRUE(mixture_merl_table(*basis, material_weights(*basis, 2), table, clamped, err, 3))
        << err;
    EXPECT_EQ(clamped, 0u);
    ASSERT_EQ(table.rgb.size(), 3 * kMerlBins);
    const uint32_t bins[3] = {0, 777777, uint32_t(kMerlBins - 1)};
    float want[9];
    ASSERT_TRUE(basis->gather(2, bins, 3, want, err)) << err;
    for (int c = 0; c < 3; ++c)
        for (int k = 0; k < 3; ++k) {
            const float v = want[c * 3 + k];
            const double got = table.rgb[std::size_t(c) * kMerlBins + bins[k]];
            if (v < 0)
                EXPECT_EQ(got, -1.0) << "missing stays missing";
            else
                EXPECT_NEAR(got, v, 1e-6 * std::max(1.0f, v)) << "c=" << c << " bin=" << bins[k];
        }
}

TEST(MixtureMerl, NegativeSumsClampedAndCountsChecked)
{
    std::string err;
    auto basis = Basis::open("builtin:synth:count=4", {}, err);
    ASSERT_TRUE(basis) << err;
    MixtureWeights w = material_weights(*basis, 0);
    for (auto& ch : w)
        for (auto& x : ch)
            x = -x;
    MerlTable table;
    std::size_t clamped = 0;
    ASSERT_TRUE(mixture_merl_table(*basis, w, table, clamped, err)) << err;
    EXPECT_GT(clamped, 0u);
    for (double v : table.rgb)
        ASSERT_TRUE(v == -1.0 || v >= 0.0) << v;
    w[1].pop_back();
    EXPECT_FALSE(mixture_merl_table(*basis, w, table, clamped, err));
    EXPECT_NE(err.find("weights"), std::string::npos) << err;
}
