// The synthetic database: physical plausibility measured by quadrature
// (directional albedo ≤ 1 at many incident angles), reciprocity, the
// below-horizon mask against an independent rotation, determinism, family
// coverage of small counts, the written files agreeing with the procedural
// basis bin for bin, and the four-lane gather agreeing with the scalar
// evaluation in every lane.

#include <merlfit/basis.h>

#include "synth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

using namespace merlfit;

namespace {

constexpr int kAll = 100;

Vec3 spherical(double theta, double phi)
{
    return {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)};
}

/// Family of a material, read from its name.
std::string family(const std::string& name)
{
    for (const char* metal : {"gold", "silver", "copper", "aluminium", "chrome"})
        if (name.rfind(std::string("synth-") + metal + "-", 0) == 0)
            return "metal";
    for (const char* f : {"rough-diffuse", "diffuse", "plastic", "metallic-paint", "paint",
             "phenolic", "velvet", "cloth"}) {
        if (name.rfind(std::string("synth-") + f + "-", 0) == 0) {
            std::string s = f;
            if (s == "metallic-paint" || s == "phenolic")
                return "paint";
            if (s == "cloth")
                return "velvet";
            return s;
        }
    }
    return "?";
}

/// Directional albedo ∫ f(wi, wo) cosθo dωo of channel rgb, by quadrature in
/// half-vector space (wo = 2(wi·h)h - wi, dωo = 4 (wi·h) dωh) with θh = u² π/2,
/// dense near the normal where near-mirror lobes live.
void albedo(int index, double theta_i, int nu, int nphi, double out[3])
{
    Vec3 wi = spherical(theta_i, 0.0);
    double sum[3] = {0, 0, 0};
    const double du = 1.0 / nu, dphi = 2 * M_PI / nphi;
    for (int a = 0; a < nu; ++a) {
        double u = (a + 0.5) * du;
        double th = u * u * M_PI / 2, jac_t = M_PI * u * du * std::sin(th);
        for (int b = 0; b < nphi; ++b) {
            double ph = (b + 0.5) * dphi;
            Vec3 h = spherical(th, ph);
            double ih = dot(wi, h);
            if (ih <= 0)
                continue;
            Vec3 wo = 2 * ih * h - wi;
            if (wo.z <= 0)
                continue;
            double f[3];
            if (!synth_eval(index, kAll, wi, wo, f))
                continue;
            double w = wo.z * 4 * ih * jac_t * dphi;
            for (int c = 0; c < 3; ++c)
                sum[c] += f[c] * w;
        }
    }
    for (int c = 0; c < 3; ++c)
        out[c] = sum[c];
}

std::string temp_dir()
{
    std::string t = ::testing::TempDir() + "merlfit_synth_XXXXXX";
    std::vector<char> buf(t.begin(), t.end());
    buf.push_back('\0');
    EXPECT_NE(mkdtemp(buf.data()), nullptr);
    return buf.data();
}

} // namespace

TEST(Synth, NamesAndFamilies)
{
    std::vector<std::string> names = synth_material_names();
    ASSERT_EQ(names.size(), 100u);
    std::set<std::string> unique(names.begin(), names.end());
    EXPECT_EQ(unique.size(), names.size());
    std::map<std::string, int> per_family;
    for (const std::string& n : names) {
        EXPECT_EQ(n.rfind("synth-", 0), 0u) << n;
        EXPECT_EQ(n.find_first_of("./ "), std::string::npos) << n;
        EXPECT_NE(family(n), "?") << n;
        ++per_family[family(n)];
    }
    EXPECT_EQ(per_family.size(), 6u);
    for (auto& [f, k] : per_family)
        EXPECT_GE(k, 10) << f;
    EXPECT_TRUE(unique.count("synth-gold-rough"));
    EXPECT_TRUE(unique.count("synth-silver-mirror"));
    EXPECT_TRUE(unique.count("synth-plastic-red-glossy"));
    // Small counts are prefixes that still cover every family.
    for (int count : {6, 8, 12}) {
        std::vector<std::string> some = synth_material_names(count);
        ASSERT_EQ(int(some.size()), count);
        EXPECT_TRUE(std::equal(some.begin(), some.end(), names.begin()));
        std::set<std::string> fams;
        for (const std::string& n : some)
            fams.insert(family(n));
        EXPECT_EQ(fams.size(), 6u) << count;
    }
}

TEST(Synth, QuadratureReproducesClosedForms)
{
    std::vector<std::string> names = synth_material_names();
    auto find = [&](const std::string& n) {
        return int(std::find(names.begin(), names.end(), n) - names.begin());
    };
    double a[3];
    // Lambertian white: albedo ρ = 0.8 at every angle.
    for (double t : {0.0, 0.7, 1.3}) {
        albedo(find("synth-diffuse-white"), t, 160, 160, a);
        EXPECT_NEAR(a[0], 0.8, 2e-3) << t;
    }
    // Mirror-like gold at normal incidence: the normal-incidence Fresnel
    // reflectance ((n-1)² + k²) / ((n+1)² + k²) of the red channel.
    albedo(find("synth-gold-mirror"), 0.0, 160, 160, a);
    double n = 0.183, k = 3.424;
    double f0 = ((n - 1) * (n - 1) + k * k) / ((n + 1) * (n + 1) + k * k);
    EXPECT_NEAR(a[0], f0, 0.01 * f0);
}

TEST(Synth, AlbedoAtMostOneForEveryMaterialAndAngle)
{
    const double angles_deg[] = {0, 15, 30, 45, 55, 65, 75, 82, 87, 89.5};
    double worst = 0;
    std::string worst_name;
    double worst_angle = 0;
    std::vector<std::string> names = synth_material_names();
    for (int m = 0; m < kAll; ++m) {
        for (double deg : angles_deg) {
            double a[3];
            albedo(m, deg * M_PI / 180, 128, 128, a);
            for (int c = 0; c < 3; ++c) {
                EXPECT_GT(a[c], 0.0) << names[m] << " at " << deg;
                if (a[c] > worst) {
                    worst = a[c];
                    worst_name = names[m];
                    worst_angle = deg;
                }
            }
        }
    }
    std::printf("largest directional albedo %.4f (%s at %.1f deg)\n", worst, worst_name.c_str(),
        worst_angle);
    // The quadrature is good to ~2e-3 (QuadratureReproducesClosedForms).
    EXPECT_LE(worst, 1.0) << worst_name << " at " << worst_angle;
}

TEST(Synth, Reciprocal)
{
    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> u(0, 1);
    for (int m = 0; m < kAll; ++m) {
        for (int i = 0; i < 200; ++i) {
            double th = u(rng) * M_PI / 2, td = u(rng) * M_PI / 2, pd = u(rng) * M_PI;
            for (int c = 0; c < 3; ++c) {
                double a = synth_value(m, kAll, c, th, td, pd);
                double b = synth_value(m, kAll, c, th, td, pd + M_PI); // wi and wo swapped
                ASSERT_NEAR(a, b, 1e-9 * std::max(1.0, std::fabs(a))) << m << " " << i;
            }
            Vec3 wi = spherical(std::acos(u(rng)), 2 * M_PI * u(rng));
            Vec3 wo = spherical(std::acos(u(rng)), 2 * M_PI * u(rng));
            double f[3], g[3];
            ASSERT_TRUE(synth_eval(m, kAll, wi, wo, f));
            ASSERT_TRUE(synth_eval(m, kAll, wo, wi, g));
            for (int c = 0; c < 3; ++c) {
                ASSERT_GE(f[c], 0.0);
                ASSERT_NEAR(f[c], g[c], 1e-9 * std::max(1.0, f[c])) << m;
            }
        }
    }
}

TEST(Synth, AnglesAndDirectionsAgree)
{
    // synth_value(θh, θd, φd) equals synth_eval at the pair those angles name,
    // built here with an arbitrary half-vector azimuth.
    std::mt19937_64 rng(2);
    std::uniform_real_distribution<double> u(0, 1);
    for (int m = 0; m < kAll; m += 3) {
        for (int i = 0; i < 100; ++i) {
            double th = u(rng) * M_PI / 2, td = u(rng) * M_PI / 2, pd = u(rng) * M_PI;
            double ph = 2 * M_PI * u(rng);
            Vec3 h = spherical(th, ph);
            // Orthonormal frame (t, b, h) with t in the plane of h and the normal.
            Vec3 t = {std::cos(th) * std::cos(ph), std::cos(th) * std::sin(ph), -std::sin(th)};
            Vec3 b = cross(h, t);
            Vec3 d = spherical(td, pd);
            Vec3 wi = d.x * t + d.y * b + d.z * h;
            Vec3 wo = (-d.x) * t + (-d.y) * b + d.z * h;
            double f[3];
            bool above = synth_eval(m, kAll, wi, wo, f);
            for (int c = 0; c < 3; ++c) {
                double v = synth_value(m, kAll, c, th, td, pd);
                if (!above) {
                    ASSERT_LT(v, 0) << m;
                    continue;
                }
                if (wi.z < 1e-6 || wo.z < 1e-6)
                    continue; // the horizon test may round differently
                ASSERT_NEAR(v, f[c], 1e-7 * std::max(1.0, f[c])) << m << " " << th << " " << td;
            }
        }
    }
}

TEST(Synth, MissingMaskIsTheHorizon)
{
    std::string err;
    auto basis = Basis::open("builtin:synth:count=1", {}, err);
    ASSERT_TRUE(basis) << err;
    std::vector<uint32_t> bins(kMerlBins);
    for (uint32_t b = 0; b < kMerlBins; ++b)
        bins[b] = b;
    std::vector<float> v(3 * kMerlBins);
    ASSERT_TRUE(basis->gather(0, bins.data(), bins.size(), v.data(), err)) << err;
    std::size_t missing = 0, mismatch = 0;
    for (uint32_t b = 0; b < kMerlBins; ++b) {
        double th, td, pd;
        merl_bin_center(b, th, td, pd);
        // cos θi and cos θo from the spherical law of cosines:
        // cos θ{i,o} = cos θh cos θd ∓ sin θh sin θd cos φd.
        double ci = std::cos(th) * std::cos(td) - std::sin(th) * std::sin(td) * std::cos(pd);
        double co = std::cos(th) * std::cos(td) + std::sin(th) * std::sin(td) * std::cos(pd);
        bool below = ci <= 0 || co <= 0;
        bool marked = v[b] < 0;
        ASSERT_EQ(marked, v[kMerlBins + b] < 0);
        ASSERT_EQ(marked, v[2 * kMerlBins + b] < 0);
        if (marked) {
            ASSERT_EQ(v[b], -1.0f);
        }
        missing += marked;
        if (std::fabs(ci) > 1e-12 && std::fabs(co) > 1e-12)
            mismatch += below != marked;
    }
    EXPECT_EQ(mismatch, 0u);
    // A real MERL table misses roughly a fifth to a quarter of its bins.
    double frac = double(missing) / double(kMerlBins);
    std::printf(
        "missing (below-horizon) bins: %zu of %zu (%.1f%%)\n", missing, kMerlBins, 100 * frac);
    EXPECT_GT(frac, 0.1);
    EXPECT_LT(frac, 0.4);
}

TEST(Synth, BuiltinIsDeterministicAndMatchesSynthValue)
{
    std::string err;
    auto a = Basis::open("builtin:synth", {}, err);
    ASSERT_TRUE(a) << err;
    auto b = Basis::open("builtin:synth:count=100", {}, err);
    ASSERT_TRUE(b) << err;
    EXPECT_EQ(a->digest(), b->digest());
    EXPECT_EQ(a->names(), synth_material_names());
    EXPECT_EQ(a->brdfs(), 300u);
    auto c12 = Basis::open("builtin:synth:count=12", {}, err);
    ASSERT_TRUE(c12) << err;
    EXPECT_NE(c12->digest(), a->digest());
    EXPECT_EQ(c12->source(), "builtin:synth:count=12");

    std::vector<uint32_t> bins;
    for (uint32_t k = 0; k < kMerlBins; k += 7)
        bins.push_back(k);
    const std::size_t n = bins.size();
    std::vector<float> va(3 * n), vb(3 * n);
    for (int m = 0; m < kAll; ++m) {
        ASSERT_TRUE(a->gather(m, bins.data(), n, va.data(), err)) << err;
        ASSERT_TRUE(b->gather(m, bins.data(), n, vb.data(), err)) << err;
        ASSERT_EQ(va, vb) << m;
        for (std::size_t q = 0; q < n; q += 13) {
            double th, td, pd;
            merl_bin_center(bins[q], th, td, pd);
            for (int c = 0; c < 3; ++c) {
                double v = synth_value(m, kAll, c, th, td, pd);
                ASSERT_EQ(va[c * n + q], v < 0 ? -1.0f : float(v)) << m << " bin " << bins[q];
            }
        }
        for (float v : va)
            ASSERT_TRUE(std::isfinite(v) && (v >= 0 || v == -1.0f)) << m;
    }
    // Errors.
    EXPECT_FALSE(a->gather(100, bins.data(), 1, va.data(), err));
    uint32_t bad = uint32_t(kMerlBins);
    EXPECT_FALSE(a->gather(0, &bad, 1, va.data(), err));
    EXPECT_NE(err.find("1458000"), std::string::npos) << err;
    for (const char* spec : {"builtin:synth:count=0", "builtin:synth:count=101",
             "builtin:synth:count=x", "builtin:synth:count=", "builtin:other"}) {
        EXPECT_FALSE(Basis::open(spec, {}, err)) << spec;
        EXPECT_NE(err.find(spec), std::string::npos) << err;
    }
}

TEST(Synth, FilesAgreeWithBuiltinBinForBin)
{
    std::string dir = temp_dir();
    std::string err;
    std::vector<int> progress;
    auto cb = [](int done, int total, void* user) {
        static_cast<std::vector<int>*>(user)->push_back(done * 100 + total);
    };
    ASSERT_TRUE(write_synth_basis(dir + "/db", 3, err, cb, &progress)) << err;
    EXPECT_EQ(progress, (std::vector<int>{103, 203, 303}));
    auto files = Basis::open(dir + "/db", {}, err);
    ASSERT_TRUE(files) << err;
    auto builtin = Basis::open("builtin:synth:count=3", {}, err);
    ASSERT_TRUE(builtin) << err;
    ASSERT_EQ(files->materials(), 3u);
    std::vector<uint32_t> bins;
    for (uint32_t k = 3; k < kMerlBins; k += 37)
        bins.push_back(k);
    const std::size_t n = bins.size();
    for (std::size_t m = 0; m < 3; ++m) {
        const std::string& name = builtin->names()[m];
        auto it = std::find(files->names().begin(), files->names().end(), name);
        ASSERT_NE(it, files->names().end()) << name;
        std::vector<float> vf(3 * n), vb(3 * n);
        ASSERT_TRUE(
            files->gather(std::size_t(it - files->names().begin()), bins.data(), n, vf.data(), err))
            << err;
        ASSERT_TRUE(builtin->gather(m, bins.data(), n, vb.data(), err)) << err;
        std::size_t diff = 0;
        for (std::size_t q = 0; q < 3 * n; ++q)
            diff += vf[q] != vb[q];
        EXPECT_EQ(diff, 0u) << name;
        MerlTable t;
        ASSERT_TRUE(read_merl(dir + "/db/" + name + ".binary", t, err)) << err;
        EXPECT_GT(t.missing, 0u);
    }
    std::string bad_err;
    EXPECT_FALSE(write_synth_basis(dir + "/db2", 0, bad_err));
    EXPECT_NE(bad_err.find("count"), std::string::npos) << bad_err;
    std::system(("rm -rf '" + dir + "'").c_str());
}

TEST(Synth, GatherFromManyThreads)
{
    std::string err;
    auto b = Basis::open("builtin:synth:count=12", {}, err);
    ASSERT_TRUE(b) << err;
    std::vector<uint32_t> bins;
    for (uint32_t k = 11; k < kMerlBins; k += 53)
        bins.push_back(k);
    const std::size_t n = bins.size();
    std::vector<std::vector<float>> want(12, std::vector<float>(3 * n));
    for (std::size_t m = 0; m < 12; ++m)
        ASSERT_TRUE(b->gather(m, bins.data(), n, want[m].data(), err)) << err;
    // Every thread gathers every material in its own order.
    std::vector<int> bad(4, 0);
    std::vector<std::thread> pool;
    for (int t = 0; t < 4; ++t)
        pool.emplace_back([&, t] {
            std::vector<float> v(3 * n);
            std::string e;
            for (std::size_t r = 0; r < 12; ++r) {
                std::size_t m = (r * 5 + std::size_t(t)) % 12;
                if (!b->gather(m, bins.data(), n, v.data(), e) || v != want[m])
                    ++bad[t];
            }
        });
    for (auto& t : pool)
        t.join();
    EXPECT_EQ(bad, std::vector<int>(4, 0));
}

TEST(Synth, GatherLanesEqualScalarEvaluation)
{
    // The builtin basis evaluates four bins per AVX2 register (four neighbours
    // along φd with shared θh/θd look-ups, or any four) and the last n % 4 bins
    // of each call one by one. Both are one template in the operation order of
    // synth_value, so GCC contracts the same products into FMAs and the values
    // must be bit-identical to float(synth_value), below-horizon -1 included.
    // Every bin of materials of each kind (conductors: gold, silver and the
    // metallic paint's flakes; coated: plastic, gloss paint, phenolic, metallic
    // paint; Lambertian; Oren–Nayar at 20° and 40°; sheen and retro-reflection:
    // velvet, cloth) is gathered in sorted and in shuffled order, each order
    // rotated by 0..3 places in one call (so each bin sits once in each lane)
    // and in calls of 3 bins (so each bin goes once through the scalar tail).
    std::string err;
    auto basis = Basis::open("builtin:synth", {}, err);
    ASSERT_TRUE(basis) << err;
    const std::vector<int> materials = {0, 1, 2, 3, 4, 5, 6, 9, 10, 11, 15};
    std::set<std::string> fams;
    for (int m : materials)
        fams.insert(family(basis->names()[std::size_t(m)]));
    EXPECT_EQ(fams.size(), 6u);
    EXPECT_EQ(basis->names()[15].rfind("synth-metallic-paint-", 0), 0u);

    const std::size_t nb = kMerlBins;
    std::vector<uint32_t> sorted(nb);
    for (uint32_t b = 0; b < nb; ++b)
        sorted[b] = b;
    std::vector<uint32_t> shuffled = sorted;
    std::shuffle(shuffled.begin(), shuffled.end(), std::mt19937(3));
    std::vector<double> th(nb), td(nb), pd(nb);
    for (uint32_t b = 0; b < nb; ++b)
        merl_bin_center(b, th[b], td[b], pd[b]);

    static_assert(kMerlBins % 4 == 0 && kMerlBins % 3 == 0, "whole calls");
    const struct {
        std::size_t shift, call;
    } layouts[] = {{0, nb}, {1, nb}, {2, nb}, {3, nb}, {0, 3}};
    std::vector<float> want(3 * nb), want_in_order(3 * nb), got(3 * nb);
    std::vector<uint32_t> rotated(nb);
    std::vector<uint8_t> seen(nb); // bit p: bin seen in lane p (4 = the tail)
    for (int m : materials) {
        const std::string& name = basis->names()[std::size_t(m)];
        for (uint32_t b = 0; b < nb; ++b)
            for (int c = 0; c < 3; ++c) {
                double v = synth_value(m, kAll, c, th[b], td[b], pd[b]);
                want[c * nb + b] = v < 0 ? -1.0f : float(v);
            }
        std::size_t mismatch = 0;
        for (const std::vector<uint32_t>* order : {&sorted, &shuffled}) {
            for (int c = 0; c < 3; ++c)
                for (std::size_t p = 0; p < nb; ++p)
                    want_in_order[c * nb + p] = want[c * nb + (*order)[p]];
            std::fill(seen.begin(), seen.end(), 0);
            for (const auto& lay : layouts) {
                std::rotate_copy(order->begin(), order->begin() + long(lay.shift), order->end(),
                    rotated.begin());
                for (std::size_t q0 = 0; q0 < nb; q0 += lay.call) {
                    const std::size_t n = lay.call;
                    const uint32_t* bins = rotated.data() + q0;
                    ASSERT_TRUE(basis->gather(std::size_t(m), bins, n, got.data(), err)) << err;
                    for (std::size_t q = 0; q < n; ++q) {
                        seen[bins[q]] |= uint8_t(1u << (q < n / 4 * 4 ? q % 4 : 4));
                        const std::size_t p = (q0 + q + lay.shift) % nb; // index in *order
                        for (int c = 0; c < 3; ++c) {
                            float a = got[c * n + q], e = want_in_order[c * nb + p];
                            if (std::memcmp(&a, &e, sizeof a) != 0 && mismatch++ < 5)
                                ADD_FAILURE() << name << " bin " << bins[q] << " channel " << c
                                              << ": gathered " << a << ", synth_value " << e;
                        }
                    }
                }
            }
            std::size_t partial = 0;
            for (uint8_t s : seen)
                partial += s != 0x1f;
            EXPECT_EQ(partial, 0u) << name << ": bins not in every lane and the tail";
        }
        EXPECT_EQ(mismatch, 0u) << name;
    }
}
