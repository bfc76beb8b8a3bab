// Neural-BRDF basis (nbrdf:DIR, SPEC §7): generated weight files evaluated at
// MERL bins match the data README's formula (re-derived here from the bin
// angles), missing bins below the horizon, exclusion, digests, errors, list
// files mixing sources, and the measured set when it is on the machine.

#include <merlfit/basis.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

using namespace merlfit;
namespace fs = std::filesystem;

namespace {

constexpr int kFloats = 675;

/// Weights of a random but tame perceptron (outputs of order 0.1 … 1).
std::vector<float> random_weights(unsigned seed)
{
    std::mt19937 g(seed);
    std::normal_distribution<float> n(0.0f, 0.35f);
    std::vector<float> w(kFloats);
    for (float& v : w)
        v = n(g);
    return w;
}

void write_f32(const std::string& path, const std::vector<float>& w)
{
    std::ofstream out(path, std::ios::binary);
    out.write(reinterpret_cast<const char*>(w.data()), std::streamsize(w.size() * sizeof(float)));
}

/// The README's evaluation, written out independently: x = [h, d],
/// relu(x·W1 + b1), relu(·W2 + b2), ·W3 + b3, max(exp(o) − 1, 0).
void reference(const std::vector<float>& w, uint32_t bin, double rgb[3], bool& missing)
{
    int i = int(bin / (180 * 90)), j = int((bin / 180) % 90), k = int(bin % 180);
    double th = std::pow((i + 0.5) / 90.0, 2) * M_PI / 2, td = (j + 0.5) / 90.0 * M_PI / 2,
           pd = (k + 0.5) / 180.0 * M_PI;
    double h[3] = {std::sin(th), 0, std::cos(th)};
    double d[3] = {std::sin(td) * std::cos(pd), std::sin(td) * std::sin(pd), std::cos(td)};
    // wi = R_y(θh) d, wo = R_y(θh) (−dx, −dy, dz): their z components.
    double wiz = -std::sin(th) * d[0] + std::cos(th) * d[2];
    double woz = std::sin(th) * d[0] + std::cos(th) * d[2];
    missing = wiz <= 0 || woz <= 0;
    double x[6] = {h[0], h[1], h[2], d[0], d[1], d[2]}, a1[21], a2[21];
    const float *W1 = w.data(), *b1 = W1 + 126, *W2 = b1 + 21, *b2 = W2 + 441, *W3 = b2 + 21,
                *b3 = W3 + 63;
    for (int n = 0; n < 21; ++n) {
        a1[n] = b1[n];
        for (int q = 0; q < 6; ++q)
            a1[n] += x[q] * W1[q * 21 + n];
        a1[n] = std::max(0.0, a1[n]);
    }
    for (int n = 0; n < 21; ++n) {
        a2[n] = b2[n];
        for (int q = 0; q < 21; ++q)
            a2[n] += a1[q] * W2[q * 21 + n];
        a2[n] = std::max(0.0, a2[n]);
    }
    for (int c = 0; c < 3; ++c) {
        double o = b3[c];
        for (int q = 0; q < 21; ++q)
            o += a2[q] * W3[q * 3 + c];
        rgb[c] = std::max(0.0, std::exp(o) - 1);
    }
}

std::vector<uint32_t> sample_bins(int n)
{
    std::mt19937 g(7);
    std::vector<uint32_t> bins;
    for (int i = 0; i < n; ++i)
        bins.push_back(uint32_t(g() % kMerlBins));
    bins.push_back(merl_bin_index(0, 0, 0));
    bins.push_back(merl_bin_index(89, 89, 179));
    return bins;
}

class NbrdfTest : public ::testing::Test {
protected:
    void SetUp() override
    {
        dir = fs::path(::testing::TempDir()) / ("merlfit_nbrdf_" + std::to_string(getpid()));
        fs::remove_all(dir);
        fs::create_directories(dir / "db");
        // Written out of order: the basis sorts by file name.
        write_f32((dir / "db" / "b-paint.f32").string(), random_weights(2));
        write_f32((dir / "db" / "a-felt.f32").string(), random_weights(1));
        std::ofstream(dir / "db" / "README.md") << "not a weight file\n";
    }
    void TearDown() override { fs::remove_all(dir); }
    std::string spec() const { return "nbrdf:" + (dir / "db").string(); }
    fs::path dir;
};

} // namespace

TEST_F(NbrdfTest, GatherMatchesTheReadmeFormula)
{
    std::string err;
    auto b = Basis::open(spec(), {}, err);
    ASSERT_TRUE(b) << err;
    ASSERT_EQ(b->names(), (std::vector<std::string>{"a-felt", "b-paint"}));
    EXPECT_EQ(b->brdfs(), 6u);
    std::vector<uint32_t> bins = sample_bins(3000);
    const std::size_t n = bins.size();
    int above = 0;
    for (std::size_t m = 0; m < 2; ++m) {
        std::vector<float> w = random_weights(unsigned(m + 1)), out(3 * n);
        ASSERT_TRUE(b->gather(m, bins.data(), n, out.data(), err)) << err;
        for (std::size_t q = 0; q < n; ++q) {
            double ref[3];
            bool missing;
            reference(w, bins[q], ref, missing);
            for (int c = 0; c < 3; ++c) {
                float v = out[std::size_t(c) * n + q];
                if (missing) {
                    EXPECT_EQ(v, -1.0f) << "bin " << bins[q];
                    continue;
                }
                EXPECT_NEAR(v, ref[c], 1e-5 + 1e-5 * ref[c]) << "bin " << bins[q] << " c " << c;
            }
            above += missing ? 0 : 1;
        }
    }
    EXPECT_GT(above, 1000); // most random bins are above both horizons
}

TEST_F(NbrdfTest, ConstantPerceptronIsLambertian)
{
    // Zero weights and b3 = log(1 + a/π): ρ = a/π at every measured bin.
    std::vector<float> w(kFloats, 0.0f);
    const double albedo[3] = {0.8, 0.5, 0.2};
    for (int c = 0; c < 3; ++c)
        w[kFloats - 3 + c] = float(std::log1p(albedo[c] / M_PI));
    write_f32((dir / "db" / "c-white.f32").string(), w);
    std::string err;
    auto b = Basis::open(spec(), {"a-felt", "b-paint"}, err);
    ASSERT_TRUE(b) << err;
    ASSERT_EQ(b->names(), std::vector<std::string>{"c-white"});
    uint32_t bin = merl_bin_index(30, 20, 90);
    float out[3];
    ASSERT_TRUE(b->gather(0, &bin, 1, out, err)) << err;
    for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(out[c], albedo[c] / M_PI, 1e-6);
}

TEST_F(NbrdfTest, ExcludeAndDigest)
{
    std::string err;
    auto full = Basis::open(spec(), {}, err);
    auto again = Basis::open(spec(), {}, err);
    auto less = Basis::open(spec(), {"a-felt"}, err);
    ASSERT_TRUE(full && again && less) << err;
    EXPECT_EQ(less->names(), std::vector<std::string>{"b-paint"});
    EXPECT_EQ(full->digest(), again->digest());
    EXPECT_NE(full->digest(), less->digest());
    // One changed weight changes the digest.
    std::vector<float> w = random_weights(1);
    w[300] += 1e-3f;
    write_f32((dir / "db" / "a-felt.f32").string(), w);
    auto changed = Basis::open(spec(), {}, err);
    ASSERT_TRUE(changed) << err;
    EXPECT_NE(changed->digest(), full->digest());
    EXPECT_FALSE(Basis::open(spec(), {"no-such"}, err));
    EXPECT_NE(err.find("no-such"), std::string::npos) << err;
}

TEST_F(NbrdfTest, BadFilesAndDirectoriesFailClearly)
{
    std::string err;
    fs::create_directories(dir / "empty");
    EXPECT_FALSE(Basis::open("nbrdf:" + (dir / "empty").string(), {}, err));
    EXPECT_NE(err.find("no *.f32"), std::string::npos) << err;
    EXPECT_FALSE(Basis::open("nbrdf:" + (dir / "missing").string(), {}, err));
    EXPECT_NE(err.find("cannot read directory"), std::string::npos) << err;
    EXPECT_FALSE(Basis::open("nbrdf:", {}, err));
    std::vector<float> w = random_weights(3);
    w.pop_back();
    write_f32((dir / "db" / "short.f32").string(), w);
    EXPECT_FALSE(Basis::open(spec(), {}, err));
    EXPECT_NE(err.find("2696 bytes, expected 2700"), std::string::npos) << err;
    w = random_weights(3);
    w[10] = NAN;
    write_f32((dir / "db" / "short.f32").string(), w);
    EXPECT_FALSE(Basis::open(spec(), {}, err));
    EXPECT_NE(err.find("NaN/Inf at weight 10"), std::string::npos) << err;
}

TEST_F(NbrdfTest, ListFileMixesSources)
{
    std::string err;
    MerlTable t;
    t.name = "merl-grey";
    t.rgb.assign(3 * kMerlBins, 0.1);
    ASSERT_TRUE(write_merl((dir / "merl-grey.binary").string(), t, err)) << err;
    std::ofstream(dir / "mixed.txt") << "# mixed basis\nmerl-grey.binary\ndb/b-paint.f32\n"
                                        "builtin:synth:synth-copper-mirror\nnbrdf:db\n";
    auto b = Basis::open((dir / "mixed.txt").string(), {"a-felt"}, err);
    ASSERT_FALSE(b) << "b-paint twice must be an error";
    EXPECT_NE(err.find("b-paint"), std::string::npos) << err;
    std::ofstream(dir / "mixed.txt") << "# mixed basis\nmerl-grey.binary\ndb/b-paint.f32\n"
                                        "builtin:synth:synth-copper-mirror\n";
    b = Basis::open((dir / "mixed.txt").string(), {}, err);
    ASSERT_TRUE(b) << err;
    ASSERT_EQ(
        b->names(), (std::vector<std::string>{"merl-grey", "b-paint", "synth-copper-mirror"}));
    auto synth = Basis::open("builtin:synth", {}, err);
    auto nb = Basis::open(spec(), {}, err);
    ASSERT_TRUE(synth && nb) << err;
    std::vector<uint32_t> bins = sample_bins(200);
    const std::size_t n = bins.size();
    std::vector<float> got(3 * n), want(3 * n);
    ASSERT_TRUE(b->gather(1, bins.data(), n, got.data(), err)) << err;
    ASSERT_TRUE(nb->gather(1, bins.data(), n, want.data(), err)) << err;
    EXPECT_EQ(got, want);
    std::size_t copper = 0;
    while (synth->names()[copper] != "synth-copper-mirror")
        ++copper;
    ASSERT_TRUE(b->gather(2, bins.data(), n, got.data(), err)) << err;
    ASSERT_TRUE(synth->gather(copper, bins.data(), n, want.data(), err)) << err;
    EXPECT_EQ(got, want);
    ASSERT_TRUE(b->gather(0, bins.data(), n, got.data(), err)) << err;
    for (float v : got)
        EXPECT_TRUE(std::abs(v - 0.1f) < 1e-6f || v == -1.0f) << v; // physical values, or missing
    std::ofstream(dir / "bad.txt") << "builtin:synth:no-such-material\n";
    EXPECT_FALSE(Basis::open((dir / "bad.txt").string(), {}, err));
    EXPECT_NE(err.find("no-such-material"), std::string::npos) << err;
}

TEST(NbrdfMeasured, SpectralonIsNearlyWhiteLambertian)
{
    const char* env = std::getenv("MERLFIT_DATA");
    fs::path data = env ? fs::path(env) : fs::path(MERLFIT_SOURCE_DIR) / ".." / "shared" / "data";
    if (!fs::exists(data / "nbrdf-rgl51" / "spectralon.f32"))
        GTEST_SKIP() << "no measured data at " << data << " (set MERLFIT_DATA)";
    std::string err;
    auto b = Basis::open("nbrdf:" + (data / "nbrdf-rgl51").string(), {}, err);
    ASSERT_TRUE(b) << err;
    EXPECT_EQ(b->materials(), 51u);
    std::size_t m = 0;
    while (b->names()[m] != "spectralon")
        ++m;
    // Off-specular bins of moderate angles: ρ·π ≈ 0.9 … 1 (spectralon is not
    // exactly Lambertian).
    std::vector<uint32_t> bins;
    for (int i = 40; i < 70; i += 5)
        for (int j = 10; j < 40; j += 5)
            bins.push_back(merl_bin_index(i, j, 90));
    std::vector<float> out(3 * bins.size());
    ASSERT_TRUE(b->gather(m, bins.data(), bins.size(), out.data(), err)) << err;
    for (float v : out)
        EXPECT_NEAR(v * M_PI, 0.95, 0.1);
}
