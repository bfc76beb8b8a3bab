// MERL tables: the reference lookup against an independent re-derivation of
// MERL's reader (spherical coordinates and Rodrigues rotations), reciprocity,
// bin centres, the exact file layout and every rejection path.

#include <merlfit/basis.h>
#include <merlfit/merl.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <fstream>
#include <random>
#include <string>
#include <unistd.h>
#include <vector>

using namespace merlfit;

namespace {

// ---- The reference, re-derived from the MERL reader's description ----------

struct V {
    double x, y, z;
};

V rotate(const V& v, const V& axis, double angle)
{
    // Rodrigues: v cos + (axis × v) sin + axis (axis·v)(1 - cos)
    double c = std::cos(angle), s = std::sin(angle);
    double d = axis.x * v.x + axis.y * v.y + axis.z * v.z;
    V cr = {axis.y * v.z - axis.z * v.y, axis.z * v.x - axis.x * v.z, axis.x * v.y - axis.y * v.x};
    return {v.x * c + cr.x * s + axis.x * d * (1 - c), v.y * c + cr.y * s + axis.y * d * (1 - c),
        v.z * c + cr.z * s + axis.z * d * (1 - c)};
}

void ref_half_diff(double ti, double pi_, double to, double po, double& th, double& td, double& pd)
{
    V in = {std::sin(ti) * std::cos(pi_), std::sin(ti) * std::sin(pi_), std::cos(ti)};
    V out = {std::sin(to) * std::cos(po), std::sin(to) * std::sin(po), std::cos(to)};
    V h = {in.x + out.x, in.y + out.y, in.z + out.z};
    double l = std::sqrt(h.x * h.x + h.y * h.y + h.z * h.z);
    h = {h.x / l, h.y / l, h.z / l};
    th = std::acos(h.z);
    double ph = std::atan2(h.y, h.x);
    V tmp = rotate(in, {0, 0, 1}, -ph);
    V diff = rotate(tmp, {0, 1, 0}, -th);
    td = std::acos(std::max(-1.0, std::min(1.0, diff.z)));
    pd = std::atan2(diff.y, diff.x);
}

int ref_bin(double ti, double pi_, double to, double po)
{
    double th, td, pd;
    ref_half_diff(ti, pi_, to, po, th, td, pd);
    int ih = 0;
    if (th > 0) {
        ih = int(std::floor(std::sqrt(th / (M_PI / 2) * 90 * 90)));
        ih = std::max(0, std::min(89, ih));
    }
    int id = std::max(0, std::min(89, int(std::floor(td / (M_PI / 2) * 90))));
    if (pd < 0)
        pd += M_PI;
    int ip = std::max(0, std::min(179, int(std::floor(pd / M_PI * 180))));
    return (ih * 90 + id) * 180 + ip;
}

Vec3 spherical(double theta, double phi)
{
    return {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)};
}

std::string temp_dir()
{
    std::string t = ::testing::TempDir() + "merlfit_merl_XXXXXX";
    std::vector<char> buf(t.begin(), t.end());
    buf.push_back('\0');
    EXPECT_NE(mkdtemp(buf.data()), nullptr);
    return buf.data();
}

void write_raw(const std::string& path, const std::vector<int32_t>& dims,
    const std::vector<double>& values, std::size_t truncate_to = std::size_t(-1))
{
    std::vector<char> bytes(dims.size() * 4 + values.size() * 8);
    std::memcpy(bytes.data(), dims.data(), dims.size() * 4);
    std::memcpy(bytes.data() + dims.size() * 4, values.data(), values.size() * 8);
    if (truncate_to < bytes.size())
        bytes.resize(truncate_to);
    std::ofstream f(path, std::ios::binary);
    f.write(bytes.data(), std::streamsize(bytes.size()));
}

std::vector<char> slurp(const std::string& path)
{
    std::ifstream f(path, std::ios::binary);
    return std::vector<char>((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

} // namespace

TEST(MerlLookup, MatchesReferenceAtRandomPairs)
{
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(0, 1);
    int mismatches = 0;
    const int n = 20000;
    for (int i = 0; i < n; ++i) {
        // Uniform over the upper hemisphere for both directions.
        double ti = std::acos(u(rng)), to = std::acos(u(rng));
        double pi_ = 2 * M_PI * u(rng) - M_PI, po = 2 * M_PI * u(rng) - M_PI;
        int want = ref_bin(ti, pi_, to, po);
        int got = int(merl_bin(spherical(ti, pi_), spherical(to, po)));
        mismatches += want != got;
    }
    EXPECT_EQ(mismatches, 0) << "of " << n;
}

TEST(MerlLookup, AnglesMatchReference)
{
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> u(0, 1);
    for (int i = 0; i < 2000; ++i) {
        double ti = std::acos(u(rng)), to = std::acos(u(rng));
        double pi_ = 2 * M_PI * u(rng) - M_PI, po = 2 * M_PI * u(rng) - M_PI;
        double th, td, pd, rth, rtd, rpd;
        half_diff_angles(spherical(ti, pi_), spherical(to, po), th, td, pd);
        ref_half_diff(ti, pi_, to, po, rth, rtd, rpd);
        ASSERT_NEAR(th, rth, 1e-9);
        ASSERT_NEAR(td, rtd, 1e-9);
        double dp = std::remainder(pd - rpd, 2 * M_PI);
        ASSERT_NEAR(dp, 0, 1e-7) << pd << " vs " << rpd;
    }
    // Unnormalised input gives the same angles.
    double a[3], b[3];
    half_diff_angles({0.3, 0.1, 0.8}, {-0.2, 0.4, 0.5}, a[0], a[1], a[2]);
    half_diff_angles({3, 1, 8}, {-0.4, 0.8, 1.0}, b[0], b[1], b[2]);
    for (int k = 0; k < 3; ++k)
        EXPECT_NEAR(a[k], b[k], 1e-12);
}

TEST(MerlLookup, Edges)
{
    // θh = 0: wo is the mirror of wi, so the half vector is the normal.
    for (double t : {0.0, 0.2, 0.7, 1.2, 1.5}) {
        Vec3 wi = spherical(t, 0.4), wo = spherical(t, 0.4 + M_PI);
        uint32_t b = merl_bin(wi, wo);
        EXPECT_EQ(b / (90 * 180), 0u) << t;
        EXPECT_EQ(int((b / 180) % 90), merl_theta_d_index(t)) << t;
    }
    // Normal incidence and exitance: bin 0.
    EXPECT_EQ(merl_bin({0, 0, 1}, {0, 0, 1}), 0u);
    // φd < 0 folds by +π.
    EXPECT_EQ(merl_phi_d_index(-0.1), merl_phi_d_index(M_PI - 0.1));
    EXPECT_EQ(merl_phi_d_index(-M_PI / 2), 90);
    EXPECT_EQ(merl_phi_d_index(0.0), 0);
    EXPECT_EQ(merl_phi_d_index(M_PI), 0); // φd = π is φd = 0 with wi and wo swapped
    EXPECT_EQ(merl_phi_d_index(M_PI - 1e-9), 179);
    // Index formulas and clamping.
    EXPECT_EQ(merl_theta_h_index(-1.0), 0);
    EXPECT_EQ(merl_theta_h_index(0.0), 0);
    EXPECT_EQ(merl_theta_h_index(M_PI / 2), 89);
    EXPECT_EQ(merl_theta_h_index(2.0), 89);
    EXPECT_EQ(merl_theta_h_index(std::nan("")), 0);
    EXPECT_EQ(merl_theta_h_index(M_PI / 8), 45); // sqrt(1/4) · 90
    EXPECT_EQ(merl_theta_d_index(M_PI / 4), 45);
    EXPECT_EQ(merl_theta_d_index(M_PI), 89);
    EXPECT_EQ(merl_phi_d_index(M_PI / 2), 90);
    // Grazing pairs stay in the table and match the reference.
    for (double p : {0.3, 1.0, 2.0, 3.0}) {
        double t = M_PI / 2 - 1e-6;
        EXPECT_EQ(int(merl_bin(spherical(t, 0), spherical(t, p))), ref_bin(t, 0, t, p)) << p;
    }
}

TEST(MerlLookup, Reciprocal)
{
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> u(0, 1);
    for (int i = 0; i < 20000; ++i) {
        Vec3 wi = spherical(std::acos(u(rng)), 2 * M_PI * u(rng));
        Vec3 wo = spherical(std::acos(u(rng)), 2 * M_PI * u(rng));
        ASSERT_EQ(merl_bin(wi, wo), merl_bin(wo, wi)) << i;
    }
    // In the plane of incidence (φd = 0 or π), where a literal fold would not be.
    for (double a = 0.05; a < 1.5; a += 0.1)
        for (double b = 0.05; b < 1.5; b += 0.1) {
            Vec3 wi = spherical(a, 0), wo = spherical(b, M_PI);
            ASSERT_EQ(merl_bin(wi, wo), merl_bin(wo, wi)) << a << " " << b;
            wo = spherical(b, 0);
            ASSERT_EQ(merl_bin(wi, wo), merl_bin(wo, wi)) << a << " " << b;
        }
}

TEST(MerlLookup, BinCentresInvertIndices)
{
    for (uint32_t b = 0; b < kMerlBins; ++b) {
        double th, td, pd;
        merl_bin_center(b, th, td, pd);
        uint32_t back
            = merl_bin_index(merl_theta_h_index(th), merl_theta_d_index(td), merl_phi_d_index(pd));
        ASSERT_EQ(back, b);
    }
    double th, td, pd;
    merl_bin_center(merl_bin_index(0, 0, 0), th, td, pd);
    EXPECT_NEAR(th, std::pow(0.5 / 90, 2) * M_PI / 2, 1e-15);
    EXPECT_NEAR(td, 0.5 / 90 * M_PI / 2, 1e-15);
    EXPECT_NEAR(pd, 0.5 / 180 * M_PI, 1e-15);
}

TEST(MerlLookup, EvalUsesTheBinAndTheHorizon)
{
    MerlTable t;
    t.rgb.resize(3 * kMerlBins);
    for (std::size_t i = 0; i < t.rgb.size(); ++i)
        t.rgb[i] = double(i % 977) + 0.25;
    t.rgb[merl_bin_index(0, 0, 0)] = -1; // a missing R entry
    Vec3 wi = spherical(0.5, 0.2), wo = spherical(0.9, 2.5);
    uint32_t b = merl_bin(wi, wo);
    for (int c = 0; c < 3; ++c)
        EXPECT_EQ(eval_merl(t, c, wi, wo), t.rgb[c * kMerlBins + b]);
    EXPECT_EQ(eval_merl(t, 0, {0, 0, 1}, {0, 0, 1}), 0.0); // missing gives 0
    EXPECT_TRUE(t.is_missing(0, 0));
    EXPECT_EQ(eval_merl(t, 1, wi, {0.3, 0.2, -0.1}), 0.0); // below the horizon
    EXPECT_EQ(eval_merl(t, 1, {0.3, 0.2, -0.1}, wo), 0.0);
}

// ---- Files -----------------------------------------------------------------

class MerlFile : public ::testing::Test {
protected:
    void SetUp() override { m_dir = temp_dir(); }
    void TearDown() override { std::system(("rm -rf '" + m_dir + "'").c_str()); }
    std::string path(const std::string& name) const { return m_dir + "/" + name; }
    std::string m_dir;
};

TEST_F(MerlFile, RoundTripBitForBit)
{
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> u(0, 1);
    MerlTable t;
    t.rgb.resize(3 * kMerlBins);
    std::size_t missing = 0;
    for (double& v : t.rgb) {
        if (u(rng) < 0.05) {
            v = -1;
            ++missing;
        } else {
            v = std::pow(10.0, 6 * u(rng) - 4); // 1e-4 .. 1e2 per sr
        }
    }
    std::string err;
    ASSERT_TRUE(write_merl(path("a.binary"), t, err)) << err;
    MerlTable r;
    ASSERT_TRUE(read_merl(path("a.binary"), r, err)) << err;
    EXPECT_EQ(r.name, "a");
    EXPECT_EQ(r.missing, missing);
    ASSERT_EQ(r.rgb.size(), t.rgb.size());
    std::size_t exact = 0;
    for (std::size_t i = 0; i < t.rgb.size(); ++i) {
        if (t.rgb[i] < 0) {
            ASSERT_EQ(r.rgb[i], -1.0);
            continue;
        }
        // Physical → stored → physical is exact unless the scale has no exact
        // preimage; then it moves by at most one ulp.
        ASSERT_LE(std::fabs(r.rgb[i] - t.rgb[i]), std::fabs(t.rgb[i]) * 2.3e-16) << i;
        exact += r.rgb[i] == t.rgb[i];
    }
    EXPECT_GT(double(exact) / double(t.rgb.size() - missing), 0.6);
    // What read_merl gives back is written bit for bit.
    ASSERT_TRUE(write_merl(path("b.binary"), r, err)) << err;
    EXPECT_EQ(slurp(path("a.binary")), slurp(path("b.binary")));
    MerlTable r2;
    ASSERT_TRUE(read_merl(path("b.binary"), r2, err)) << err;
    EXPECT_EQ(std::memcmp(r.rgb.data(), r2.rgb.data(), r.rgb.size() * 8), 0);

    // Layout: header, then channel-planar stored = physical / scale.
    std::vector<char> bytes = slurp(path("a.binary"));
    ASSERT_EQ(bytes.size(), 12 + 3 * kMerlBins * 8);
    int32_t dims[3];
    std::memcpy(dims, bytes.data(), 12);
    EXPECT_EQ(dims[0], 90);
    EXPECT_EQ(dims[1], 90);
    EXPECT_EQ(dims[2], 180);
    for (std::size_t i : {std::size_t(0), std::size_t(12345), kMerlBins + 7, 2 * kMerlBins + 99}) {
        double s;
        std::memcpy(&s, bytes.data() + 12 + 8 * i, 8);
        int c = int(i / kMerlBins);
        if (t.rgb[i] < 0)
            EXPECT_EQ(s, -1.0);
        else
            EXPECT_NEAR(s * kMerlScale[c], t.rgb[i], t.rgb[i] * 1e-15);
    }
}

TEST_F(MerlFile, ForeignStoredValuesSurviveToOneUlp)
{
    // A file written by another program: arbitrary stored doubles.
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> u(0, 1);
    std::vector<double> stored(3 * kMerlBins);
    for (double& v : stored)
        v = u(rng) < 0.02 ? -1.0 : 3000 * u(rng);
    write_raw(path("f.binary"), {90, 90, 180}, stored);
    MerlTable t;
    std::string err;
    ASSERT_TRUE(read_merl(path("f.binary"), t, err)) << err;
    ASSERT_TRUE(write_merl(path("g.binary"), t, err)) << err;
    std::vector<char> g = slurp(path("g.binary"));
    ASSERT_EQ(g.size(), 12 + stored.size() * 8);
    for (std::size_t i = 0; i < stored.size(); ++i) {
        double s;
        std::memcpy(&s, g.data() + 12 + 8 * i, 8);
        ASSERT_LE(std::fabs(s - stored[i]), std::fabs(stored[i]) * 2.3e-16) << i;
    }
}

TEST_F(MerlFile, CountsMissing)
{
    std::vector<double> stored(3 * kMerlBins, 100.0);
    stored[5] = -1;
    stored[kMerlBins + 5] = -2;
    stored[2 * kMerlBins + 77] = -0.5;
    write_raw(path("m.binary"), {90, 90, 180}, stored);
    MerlTable t;
    std::string err;
    ASSERT_TRUE(read_merl(path("m.binary"), t, err)) << err;
    EXPECT_EQ(t.missing, 3u);
    EXPECT_TRUE(t.is_missing(1, 5));
    EXPECT_EQ(t.value(2, 77), 0.0);
    EXPECT_DOUBLE_EQ(t.value(1, 6), 100.0 * 1.15 / 1500.0);
    EXPECT_DOUBLE_EQ(t.value(2, 6), 100.0 * 1.66 / 1500.0);
}

TEST_F(MerlFile, RejectsMissingPath)
{
    MerlTable t;
    std::string err;
    EXPECT_FALSE(read_merl(path("nope.binary"), t, err));
    EXPECT_NE(err.find("read_merl \"" + path("nope.binary") + "\""), std::string::npos) << err;
    EXPECT_NE(err.find("no such file"), std::string::npos) << err;
    EXPECT_FALSE(read_merl(m_dir, t, err)); // a directory
    EXPECT_NE(err.find("is a directory"), std::string::npos) << err;
    EXPECT_NE(err.find(m_dir), std::string::npos) << err;
}

TEST_F(MerlFile, RejectsShortHeader)
{
    std::ofstream(path("s.binary"), std::ios::binary).write("abcde", 5);
    MerlTable t;
    std::string err;
    EXPECT_FALSE(read_merl(path("s.binary"), t, err));
    EXPECT_NE(err.find("5 bytes"), std::string::npos) << err;
    EXPECT_NE(err.find("12-byte header"), std::string::npos) << err;
}

TEST_F(MerlFile, RejectsHeaderMismatch)
{
    write_raw(path("h.binary"), {90, 90, 90}, std::vector<double>(3 * 729000, 1.0));
    MerlTable t;
    std::string err;
    EXPECT_FALSE(read_merl(path("h.binary"), t, err));
    EXPECT_NE(err.find("h.binary"), std::string::npos) << err;
    EXPECT_NE(err.find("90x90x90 give 729000 bins"), std::string::npos) << err;
    EXPECT_NE(err.find("1458000"), std::string::npos) << err;
    EXPECT_NE(err.find(std::to_string(12 + 3 * 729000 * 8)), std::string::npos) << err;
}

TEST_F(MerlFile, RejectsTruncatedAndOversized)
{
    std::vector<double> stored(3 * kMerlBins, 1.0);
    write_raw(path("t.binary"), {90, 90, 180}, stored, 12 + 1000);
    MerlTable t;
    std::string err;
    EXPECT_FALSE(read_merl(path("t.binary"), t, err));
    EXPECT_NE(err.find("truncated"), std::string::npos) << err;
    EXPECT_NE(err.find("1012 bytes"), std::string::npos) << err;
    EXPECT_NE(err.find("34992012"), std::string::npos) << err;
    stored.push_back(2.0);
    write_raw(path("o.binary"), {90, 90, 180}, stored);
    EXPECT_FALSE(read_merl(path("o.binary"), t, err));
    EXPECT_NE(err.find("size mismatch"), std::string::npos) << err;
    EXPECT_NE(err.find("34992020"), std::string::npos) << err;
}

TEST_F(MerlFile, RejectsNaNAndInf)
{
    std::vector<double> stored(3 * kMerlBins, 1.0);
    stored[kMerlBins + 181] = std::nan("");
    stored[2 * kMerlBins + 3] = std::nan("");
    write_raw(path("n.binary"), {90, 90, 180}, stored);
    MerlTable t;
    std::string err;
    EXPECT_FALSE(read_merl(path("n.binary"), t, err));
    EXPECT_NE(err.find("2 NaN/Inf"), std::string::npos) << err;
    EXPECT_NE(err.find("channel 1 bin 181"), std::string::npos) << err;
    EXPECT_NE(err.find("theta_d 1, phi_d 1"), std::string::npos) << err;

    std::vector<double> inf(3 * kMerlBins, 1.0);
    inf[42] = HUGE_VAL;
    write_raw(path("i.binary"), {90, 90, 180}, inf);
    EXPECT_FALSE(read_merl(path("i.binary"), t, err));
    EXPECT_NE(err.find("1 NaN/Inf"), std::string::npos) << err;
    EXPECT_NE(err.find("channel 0 bin 42"), std::string::npos) << err;
}

TEST_F(MerlFile, HugeDimsGiveTrueCounts)
{
    // Products that overflow 32 and 64 bits (no signed overflow: UBSan).
    auto header_only = [&](const std::string& name, std::vector<int32_t> dims) {
        std::ofstream out(path(name), std::ios::binary);
        out.write(reinterpret_cast<const char*>(dims.data()), 12);
    };
    MerlTable t;
    std::string err;
    header_only("a.binary", {1 << 30, 3, 1});
    EXPECT_FALSE(read_merl(path("a.binary"), t, err));
    EXPECT_NE(err.find("1073741824x3x1 give 3221225472 bins"), std::string::npos) << err;
    header_only("b.binary", {0x7fffffff, 0x7fffffff, 0x7fffffff});
    EXPECT_FALSE(read_merl(path("b.binary"), t, err));
    EXPECT_NE(err.find("more than 2^64 bins"), std::string::npos) << err;
    header_only("c.binary", {-90, 90, 180});
    EXPECT_FALSE(read_merl(path("c.binary"), t, err));
    EXPECT_NE(err.find("not positive"), std::string::npos) << err;
}

TEST_F(MerlFile, RejectsValuesOverflowingFloat)
{
    std::vector<double> stored(3 * kMerlBins, 1.0);
    stored[2 * kMerlBins + 5] = 1e300;
    write_raw(path("h.binary"), {90, 90, 180}, stored);
    MerlTable t;
    std::string err;
    EXPECT_FALSE(read_merl(path("h.binary"), t, err));
    EXPECT_NE(err.find("h.binary"), std::string::npos) << err;
    EXPECT_NE(err.find("overflowing float"), std::string::npos) << err;
    EXPECT_NE(err.find("1e+300 at channel 2 bin 5"), std::string::npos) << err;
    // A file basis refuses it too, naming the file, bin and value.
    std::string gerr;
    auto basis = Basis::open(path("h.binary"), {}, gerr);
    ASSERT_TRUE(basis) << gerr;
    std::vector<uint32_t> bins = {1, 5, 9};
    std::vector<float> out(9);
    EXPECT_FALSE(basis->gather(0, bins.data(), bins.size(), out.data(), gerr));
    EXPECT_NE(gerr.find("1e+300 at channel 2 bin 5"), std::string::npos) << gerr;
}

TEST_F(MerlFile, BasisGatherReadsRequestedBinsInAnyOrder)
{
    std::vector<double> stored(3 * kMerlBins);
    for (std::size_t i = 0; i < stored.size(); ++i)
        stored[i] = (i % 7 == 0) ? -1.0 : double(i % 100000);
    write_raw(path("g.binary"), {90, 90, 180}, stored);
    std::string err;
    auto basis = Basis::open(path("g.binary"), {}, err);
    ASSERT_TRUE(basis) << err;
    std::vector<uint32_t> bins = {1457999, 3, 700000, 0, 8193, 8192, 20000, 3};
    std::vector<float> out(3 * bins.size());
    ASSERT_TRUE(basis->gather(0, bins.data(), bins.size(), out.data(), err)) << err;
    for (int c = 0; c < 3; ++c)
        for (std::size_t k = 0; k < bins.size(); ++k) {
            double s = stored[c * kMerlBins + bins[k]];
            float want = s < 0 ? -1.0f : float(s * kMerlScale[c]);
            EXPECT_EQ(out[c * bins.size() + k], want) << c << " " << bins[k];
        }
    // Truncated after open: an error naming the file, never a fault.
    ASSERT_EQ(truncate(path("g.binary").c_str(), 1000), 0);
    EXPECT_FALSE(basis->gather(0, bins.data(), bins.size(), out.data(), err));
    EXPECT_NE(err.find("g.binary"), std::string::npos) << err;
}

// The gather converts four bins at a time, loaded at once when they are
// consecutive: every shape of run, every lane, missing values and the scalar
// tail give the values of one bin at a time, and a bad value in any lane is
// found and named.
TEST_F(MerlFile, BasisGatherConvertsRunsOfEveryShape)
{
    std::vector<double> stored(3 * kMerlBins);
    for (std::size_t i = 0; i < stored.size(); ++i)
        stored[i] = i % 11 == 0 ? -1.0 : (i % 13 == 0 ? -0.25 : double(i % 9973) * 0.37);
    write_raw(path("runs.binary"), {90, 90, 180}, stored);
    std::string err;
    auto basis = Basis::open(path("runs.binary"), {}, err);
    ASSERT_TRUE(basis) << err;
    auto check = [&](const std::vector<uint32_t>& bins, const char* what) {
        std::vector<float> out(3 * bins.size());
        ASSERT_TRUE(basis->gather(0, bins.data(), bins.size(), out.data(), err)) << err;
        for (int c = 0; c < 3; ++c)
            for (std::size_t k = 0; k < bins.size(); ++k) {
                const double v = stored[c * kMerlBins + bins[k]];
                ASSERT_EQ(out[c * bins.size() + k], v < 0 ? -1.0f : float(v * kMerlScale[c]))
                    << what << ": channel " << c << " bin " << bins[k];
            }
    };
    for (uint32_t length : {1u, 3u, 4u, 5u, 7u, 1000u, 1003u}) {
        std::vector<uint32_t> run(length);
        for (uint32_t k = 0; k < length; ++k)
            run[k] = 500000 + k;
        check(run, "consecutive");
    }
    for (uint32_t stride : {2u, 3u, 12u, 700u}) {
        std::vector<uint32_t> strided;
        for (uint32_t b = 17; strided.size() < 999; b += stride)
            strided.push_back(b);
        check(strided, "strided");
    }
    std::vector<uint32_t> mixed; // consecutive quads broken at every lane
    for (uint32_t b = 90000; mixed.size() < 2001; b += 1 + (mixed.size() % 5 == 4))
        mixed.push_back(b);
    check(mixed, "mixed");
    std::vector<uint32_t> all(kMerlBins); // dense runs cross every read window
    for (uint32_t b = 0; b < kMerlBins; ++b)
        all[b] = b;
    check(all, "whole table");
    std::vector<uint32_t> gaps; // dense stretches parted by gaps of 512 and 513 bins
    for (uint32_t b = 1000; gaps.size() < 5000; ++b) {
        gaps.push_back(b);
        if (gaps.size() % 100 == 0)
            b += gaps.size() % 200 == 0 ? 512 : 511;
    }
    check(gaps, "gaps");
    std::vector<uint32_t> repeats; // repeated bins, one hiding a gap in a quad: b, b, b+2, b+3
    for (uint32_t b = 70000; repeats.size() < 1000; b += 4)
        for (uint32_t d : {0u, 0u, 2u, 3u})
            repeats.push_back(b + d);
    check(repeats, "repeats");

    // A value overflowing float in each lane of a consecutive quad, and in the tail.
    for (uint32_t lane = 0; lane < 6; ++lane) {
        std::vector<double> bad = stored;
        bad[kMerlBins + 300000 + lane] = 1e300;
        write_raw(path("bad.binary"), {90, 90, 180}, bad);
        auto b = Basis::open(path("bad.binary"), {}, err);
        ASSERT_TRUE(b) << err;
        std::vector<uint32_t> bins = {300000, 300001, 300002, 300003, 300004, 300005};
        std::vector<float> out(3 * bins.size());
        EXPECT_FALSE(b->gather(0, bins.data(), bins.size(), out.data(), err)) << lane;
        EXPECT_NE(err.find("at channel 1 bin " + std::to_string(300000 + lane)), std::string::npos)
            << err;
    }
}

/// Descriptors this process has open.
std::size_t open_descriptors()
{
    std::size_t n = 0;
    for (int fd = 0; fd < 4096; ++fd)
        n += fcntl(fd, F_GETFD) != -1;
    return n;
}

// A file basis keeps the files of its first 256 materials open after their
// first gather (a render gathers each thousands of times), opens the others
// at each gather, and closes everything when it goes.
TEST_F(MerlFile, BasisKeepsAtMost256FilesOpen)
{
    const int32_t dims[3] = {90, 90, 180};
    const std::size_t count = 260;
    for (std::size_t m = 0; m < count; ++m) {
        // Sparse files of the full size: every value reads as 0.
        const std::string p = path("s" + std::to_string(1000 + m) + ".binary");
        std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(dims), sizeof dims);
        ASSERT_EQ(truncate(p.c_str(), off_t(12 + 3 * kMerlBins * sizeof(double))), 0);
    }
    const std::size_t before = open_descriptors();
    {
        std::string err;
        auto basis = Basis::open(m_dir, {}, err);
        ASSERT_TRUE(basis) << err;
        ASSERT_EQ(basis->materials(), count);
        const uint32_t bins[] = {5, 700000, 1457999};
        for (int pass = 0; pass < 2; ++pass)
            for (std::size_t m = 0; m < count; ++m) {
                std::vector<float> out(9, 1.0f);
                ASSERT_TRUE(basis->gather(m, bins, 3, out.data(), err)) << m << ": " << err;
                for (float v : out)
                    EXPECT_EQ(v, 0.0f) << m;
            }
        EXPECT_EQ(open_descriptors(), before + 256);
    }
    EXPECT_EQ(open_descriptors(), before);
}

TEST_F(MerlFile, WriteIsWholeOrNothing)
{
    MerlTable t;
    t.rgb.assign(3 * kMerlBins, 0.5);
    std::string err;
    ASSERT_TRUE(write_merl(path("w.binary"), t, err)) << err;
    std::vector<char> before = slurp(path("w.binary"));
    // A bad table fails without touching the existing file.
    MerlTable bad;
    bad.rgb.assign(10, 1.0);
    EXPECT_FALSE(write_merl(path("w.binary"), bad, err));
    EXPECT_NE(err.find("10 values"), std::string::npos) << err;
    bad.rgb.assign(3 * kMerlBins, 1.0);
    bad.rgb[7] = std::nan("");
    EXPECT_FALSE(write_merl(path("w.binary"), bad, err));
    EXPECT_NE(err.find("NaN"), std::string::npos) << err;
    EXPECT_EQ(slurp(path("w.binary")), before);
    // An unwritable directory names the file.
    EXPECT_FALSE(write_merl(path("no/such/dir/x.binary"), t, err));
    EXPECT_NE(err.find("x.binary"), std::string::npos) << err;
    // No temporary files are left behind.
    std::string ls = m_dir + "/w.binary.tmp";
    EXPECT_NE(std::system(("ls '" + m_dir + "' | grep -q tmp").c_str()), 0);
}

// ---- The OIIO format, registered in-process --------------------------------

TEST_F(MerlFile, ImageInputAndOutputInProcess)
{
    // No plugin search path: the in-process registration must suffice.
    unsetenv("OIIO_LIBRARY_PATH");
    register_merl_imageio();
    register_merl_imageio(); // idempotent

    MerlTable t;
    t.rgb.resize(3 * kMerlBins);
    for (std::size_t i = 0; i < t.rgb.size(); ++i)
        t.rgb[i] = (i % kMerlBins) % 7 == 3 ? -1.0 : 0.001 * double(i % 5003);
    std::string err;
    ASSERT_TRUE(write_merl(path("p.binary"), t, err)) << err;

    auto in = OIIO::ImageInput::open(path("p.binary"));
    ASSERT_TRUE(in) << OIIO::geterror();
    EXPECT_STREQ(in->format_name(), "merl");
    const OIIO::ImageSpec& spec = in->spec();
    EXPECT_EQ(spec.width, 180);
    EXPECT_EQ(spec.height, 8100);
    EXPECT_EQ(spec.nchannels, 4);
    EXPECT_EQ(spec.alpha_channel, 3);
    EXPECT_EQ(spec.format, OIIO::TypeDesc::FLOAT);
    EXPECT_EQ(spec.get_string_attribute("merl:material"), "p");
    EXPECT_EQ(spec.get_int_attribute("merl:missing"), 3 * 208286);
    std::vector<float> px(std::size_t(180) * 8100 * 4);
    ASSERT_TRUE(in->read_image(0, 0, 0, 4, OIIO::TypeDesc::FLOAT, px.data())) << in->geterror();
    in->close();
    for (std::size_t bin = 0; bin < kMerlBins; bin += 101) {
        const float* p = &px[4 * bin]; // pixel (bin % 180, bin / 180)
        bool missing = bin % 7 == 3;
        EXPECT_EQ(p[3], missing ? 0.0f : 1.0f) << bin;
        for (int c = 0; c < 3; ++c)
            EXPECT_EQ(p[c], missing ? 0.0f : float(t.rgb[c * kMerlBins + bin])) << bin;
    }
    std::unique_ptr<OIIO::ImageInput> probe = OIIO::ImageInput::create("merl");
    ASSERT_TRUE(probe);
    EXPECT_TRUE(probe->valid_file(path("p.binary")));
    write_raw(path("short.binary"), {90, 90, 180}, std::vector<double>(100, 1.0));
    EXPECT_FALSE(probe->valid_file(path("short.binary")));
    EXPECT_FALSE(OIIO::ImageInput::open(path("short.binary")));
    EXPECT_NE(OIIO::geterror().find("truncated"), std::string::npos);

    // Writing the image back gives back the file.
    OIIO::ImageBuf buf(path("p.binary"));
    ASSERT_TRUE(buf.read(0, 0, true, OIIO::TypeDesc::FLOAT)) << buf.geterror();
    ASSERT_TRUE(buf.write(path("q.binary"))) << buf.geterror();
    MerlTable back;
    ASSERT_TRUE(read_merl(path("q.binary"), back, err)) << err;
    EXPECT_EQ(back.missing, 3u * 208286u);
    for (std::size_t i = 0; i < back.rgb.size(); i += 37)
        ASSERT_EQ(float(back.rgb[i]), float(t.rgb[i] < 0 ? -1.0 : t.rgb[i])) << i;

    // A wrong size is refused; an unfinished image writes nothing.
    auto out = OIIO::ImageOutput::create(path("r.binary"));
    ASSERT_TRUE(out);
    EXPECT_FALSE(out->open(path("r.binary"), OIIO::ImageSpec(64, 64, 3, OIIO::TypeDesc::FLOAT)));
    EXPECT_NE(out->geterror().find("64x64"), std::string::npos);
    ASSERT_TRUE(out->open(path("r.binary"), OIIO::ImageSpec(180, 8100, 3, OIIO::TypeDesc::HALF)));
    std::vector<float> row(180 * 3, 0.5f);
    ASSERT_TRUE(out->write_scanline(0, 0, OIIO::TypeDesc::FLOAT, row.data()));
    EXPECT_FALSE(out->close());
    EXPECT_NE(out->geterror().find("1 of 8100"), std::string::npos);
    EXPECT_NE(access(path("r.binary").c_str(), F_OK), 0);
}
