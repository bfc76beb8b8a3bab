// Bases from a directory, a list file, tables in memory and the builtin
// database: order, exclusion, errors, digests, and gather against read_merl.

#include <merlfit/basis.h>

#include "synth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

using namespace merlfit;

namespace {

MerlTable pattern_table(const std::string& name, double scale)
{
    MerlTable t;
    t.name = name;
    t.rgb.resize(3 * kMerlBins);
    for (std::size_t i = 0; i < t.rgb.size(); ++i)
        t.rgb[i] = (i % 11 == 5) ? -1.0 : scale * (1.0 + double(i % 1013) / 97.0);
    return t;
}

class BasisTest : public ::testing::Test {
protected:
    static void SetUpTestSuite()
    {
        std::string t = ::testing::TempDir() + "merlfit_basis_XXXXXX";
        std::vector<char> buf(t.begin(), t.end());
        buf.push_back('\0');
        ASSERT_NE(mkdtemp(buf.data()), nullptr);
        s_dir = buf.data();
        ASSERT_EQ(std::system(("mkdir -p '" + s_dir + "/db'").c_str()), 0);
        std::string err;
        // Written out of order: the directory basis sorts by file name.
        const std::pair<const char*, double> files[]
            = {{"c-red", 0.3}, {"a-blue", 0.1}, {"b-green", 0.2}};
        for (auto [name, scale] : files)
            ASSERT_TRUE(
                write_merl(s_dir + "/db/" + name + ".binary", pattern_table(name, scale), err))
                << err;
        std::ofstream(s_dir + "/db/notes.txt") << "not a basis file\n";
    }
    static void TearDownTestSuite() { std::system(("rm -rf '" + s_dir + "'").c_str()); }
    static std::string s_dir;
};
std::string BasisTest::s_dir;

std::vector<uint32_t> some_bins()
{
    std::mt19937 rng(4);
    std::vector<uint32_t> bins;
    for (int i = 0; i < 5000; ++i)
        bins.push_back(uint32_t(rng() % kMerlBins));
    bins.push_back(0);
    bins.push_back(uint32_t(kMerlBins - 1));
    bins.push_back(5); // a missing entry of every channel (i % 11 == 5)
    return bins;
}

} // namespace

TEST_F(BasisTest, DirectoryIsSortedAndGatherMatchesReadMerl)
{
    std::string err;
    auto b = Basis::open(s_dir + "/db", {}, err);
    ASSERT_TRUE(b) << err;
    EXPECT_EQ(b->names(), (std::vector<std::string>{"a-blue", "b-green", "c-red"}));
    EXPECT_EQ(b->brdfs(), 9u);
    EXPECT_EQ(b->source(), s_dir + "/db");
    EXPECT_EQ(b->digest().size(), 32u);
    std::vector<uint32_t> bins = some_bins();
    const std::size_t n = bins.size();
    std::vector<float> out(3 * n);
    for (std::size_t m = 0; m < 3; ++m) {
        MerlTable t;
        ASSERT_TRUE(read_merl(s_dir + "/db/" + b->names()[m] + ".binary", t, err)) << err;
        ASSERT_TRUE(b->gather(m, bins.data(), n, out.data(), err)) << err;
        for (int c = 0; c < 3; ++c)
            for (std::size_t k = 0; k < n; ++k) {
                double v = t.rgb[c * kMerlBins + bins[k]];
                ASSERT_EQ(out[c * n + k], v < 0 ? -1.0f : float(v)) << m << " " << c << " " << k;
            }
        EXPECT_EQ(out[n - 1], -1.0f);
        // Bins in increasing order take the direct path: the same values.
        std::vector<uint32_t> order(n);
        for (std::size_t k = 0; k < n; ++k)
            order[k] = uint32_t(k);
        std::sort(
            order.begin(), order.end(), [&](uint32_t x, uint32_t y) { return bins[x] < bins[y]; });
        std::vector<uint32_t> sorted(n);
        for (std::size_t k = 0; k < n; ++k)
            sorted[k] = bins[order[k]];
        std::vector<float> out_sorted(3 * n);
        ASSERT_TRUE(b->gather(m, sorted.data(), n, out_sorted.data(), err)) << err;
        for (int c = 0; c < 3; ++c)
            for (std::size_t k = 0; k < n; ++k)
                ASSERT_EQ(out_sorted[c * n + k], out[c * n + order[k]])
                    << m << " " << c << " " << k;
    }
    EXPECT_FALSE(b->gather(3, bins.data(), n, out.data(), err));
    uint32_t bad = uint32_t(kMerlBins);
    EXPECT_FALSE(b->gather(0, &bad, 1, out.data(), err));
}

TEST_F(BasisTest, GatherFromManyThreads)
{
    std::string err;
    auto b = Basis::open(s_dir + "/db", {}, err);
    ASSERT_TRUE(b) << err;
    std::vector<uint32_t> bins = some_bins();
    const std::size_t n = bins.size();
    std::vector<float> want(3 * n);
    ASSERT_TRUE(b->gather(1, bins.data(), n, want.data(), err)) << err;
    std::vector<std::vector<float>> got(4, std::vector<float>(3 * n));
    std::vector<int> ok(4, 0);
    std::vector<std::thread> pool;
    for (int t = 0; t < 4; ++t)
        pool.emplace_back([&, t] {
            std::string e;
            ok[t] = b->gather(1, bins.data(), n, got[t].data(), e);
        });
    for (auto& t : pool)
        t.join();
    for (int t = 0; t < 4; ++t) {
        EXPECT_TRUE(ok[t]);
        EXPECT_EQ(got[t], want);
    }
}

TEST_F(BasisTest, ListFileWithCommentsAndRelativePaths)
{
    std::ofstream(s_dir + "/list.txt") << "# my basis\n"
                                       << "db/c-red.binary   # relative to the list file\n"
                                       << "\n"
                                       << "  " << s_dir << "/db/a-blue.binary\n";
    std::string err;
    auto b = Basis::open(s_dir + "/list.txt", {}, err);
    ASSERT_TRUE(b) << err;
    EXPECT_EQ(b->names(), (std::vector<std::string>{"c-red", "a-blue"}));
    // Gathers the listed file, not the sorted one.
    auto d = Basis::open(s_dir + "/db", {}, err);
    ASSERT_TRUE(d) << err;
    std::vector<uint32_t> bins = some_bins();
    std::vector<float> x(3 * bins.size()), y(3 * bins.size());
    ASSERT_TRUE(b->gather(0, bins.data(), bins.size(), x.data(), err)) << err;
    ASSERT_TRUE(d->gather(2, bins.data(), bins.size(), y.data(), err)) << err;
    EXPECT_EQ(x, y);

    std::ofstream(s_dir + "/bad_list.txt") << "db/a-blue.binary\ndb/nope.binary\n";
    EXPECT_FALSE(Basis::open(s_dir + "/bad_list.txt", {}, err));
    EXPECT_NE(err.find("nope.binary"), std::string::npos) << err;
    std::ofstream(s_dir + "/dup_list.txt") << "db/a-blue.binary\n"
                                           << s_dir << "/db/a-blue.binary\n";
    EXPECT_FALSE(Basis::open(s_dir + "/dup_list.txt", {}, err));
    EXPECT_NE(err.find("a-blue"), std::string::npos) << err;
    std::ofstream(s_dir + "/empty_list.txt") << "# nothing\n\n";
    EXPECT_FALSE(Basis::open(s_dir + "/empty_list.txt", {}, err));
    EXPECT_NE(err.find("empty basis"), std::string::npos) << err;
}

TEST_F(BasisTest, Exclude)
{
    std::string err;
    auto b = Basis::open(s_dir + "/db", {"b-green"}, err);
    ASSERT_TRUE(b) << err;
    EXPECT_EQ(b->names(), (std::vector<std::string>{"a-blue", "c-red"}));
    auto full = Basis::open(s_dir + "/db", {}, err);
    EXPECT_NE(b->digest(), full->digest());
    std::vector<uint32_t> bins = some_bins();
    std::vector<float> x(3 * bins.size()), y(3 * bins.size());
    ASSERT_TRUE(b->gather(1, bins.data(), bins.size(), x.data(), err)) << err;
    ASSERT_TRUE(full->gather(2, bins.data(), bins.size(), y.data(), err)) << err;
    EXPECT_EQ(x, y);

    EXPECT_FALSE(Basis::open(s_dir + "/db", {"a-blue", "purple"}, err));
    EXPECT_NE(err.find("\"purple\""), std::string::npos) << err;
    EXPECT_NE(err.find("available: a-blue, b-green, c-red"), std::string::npos) << err;
    EXPECT_FALSE(Basis::open(s_dir + "/db", {"a-blue", "b-green", "c-red"}, err));
    EXPECT_NE(err.find("empty basis"), std::string::npos) << err;

    auto s = Basis::open("builtin:synth:count=8", {"synth-gold-glossy"}, err);
    ASSERT_TRUE(s) << err;
    EXPECT_EQ(s->materials(), 7u);
    EXPECT_EQ(s->names()[0], synth_material_names(8)[1]);
    EXPECT_FALSE(Basis::open("builtin:synth", {"synth-unobtainium"}, err));
    EXPECT_NE(err.find("synth-unobtainium"), std::string::npos) << err;
    EXPECT_NE(err.find("100 materials"), std::string::npos) << err;
}

TEST_F(BasisTest, Errors)
{
    std::string err;
    EXPECT_FALSE(Basis::open(s_dir + "/nowhere", {}, err));
    EXPECT_NE(err.find("nowhere"), std::string::npos) << err;
    EXPECT_FALSE(Basis::open("", {}, err));
    std::system(("mkdir -p '" + s_dir + "/emptydir'").c_str());
    EXPECT_FALSE(Basis::open(s_dir + "/emptydir", {}, err));
    EXPECT_NE(err.find("empty basis"), std::string::npos) << err;
    // A truncated file in a directory is named at open time.
    std::system(("mkdir -p '" + s_dir + "/broken' && cp '" + s_dir + "/db/a-blue.binary' '" + s_dir
        + "/broken/' && head -c 1000 '" + s_dir + "/db/b-green.binary' > '" + s_dir
        + "/broken/b-green.binary'")
                    .c_str());
    EXPECT_FALSE(Basis::open(s_dir + "/broken", {}, err));
    EXPECT_NE(err.find("b-green.binary"), std::string::npos) << err;
    EXPECT_NE(err.find("truncated"), std::string::npos) << err;
    EXPECT_NE(err.find("1000 bytes"), std::string::npos) << err;
}

TEST_F(BasisTest, DigestFollowsContent)
{
    std::string err;
    std::system(("rm -rf '" + s_dir + "/dg' && mkdir -p '" + s_dir + "/dg' && cp '" + s_dir
        + "/db/a-blue.binary' '" + s_dir + "/db/b-green.binary' '" + s_dir + "/dg/'")
                    .c_str());
    auto b1 = Basis::open(s_dir + "/dg", {}, err);
    auto b2 = Basis::open(s_dir + "/dg", {}, err);
    ASSERT_TRUE(b1 && b2) << err;
    EXPECT_EQ(b1->digest(), b2->digest());
    // Rewrite one file with other values: the digest changes.
    ASSERT_TRUE(write_merl(s_dir + "/dg/b-green.binary", pattern_table("b-green", 0.25), err))
        << err;
    auto b3 = Basis::open(s_dir + "/dg", {}, err);
    ASSERT_TRUE(b3) << err;
    EXPECT_NE(b3->digest(), b1->digest());
    // Same content, new time stamp: changes too (the digest does not read whole files).
    std::system(("touch -d '2001-01-01' '" + s_dir + "/dg/a-blue.binary'").c_str());
    auto b4 = Basis::open(s_dir + "/dg", {}, err);
    ASSERT_TRUE(b4) << err;
    EXPECT_NE(b4->digest(), b3->digest());
    // A file basis and a builtin basis never share a digest.
    auto s = Basis::open("builtin:synth:count=2", {}, err);
    EXPECT_NE(s->digest(), b4->digest());
}

TEST(BasisTables, FromTables)
{
    std::vector<MerlTable> tables = {pattern_table("x", 1.0), pattern_table("y", 2.0)};
    auto b = Basis::from_tables(tables);
    EXPECT_EQ(b->names(), (std::vector<std::string>{"x", "y"}));
    EXPECT_EQ(b->source(), "memory");
    std::vector<uint32_t> bins = some_bins();
    const std::size_t n = bins.size();
    std::vector<float> out(3 * n);
    std::string err;
    ASSERT_TRUE(b->gather(1, bins.data(), n, out.data(), err)) << err;
    for (int c = 0; c < 3; ++c)
        for (std::size_t k = 0; k < n; ++k) {
            double v = tables[1].rgb[c * kMerlBins + bins[k]];
            ASSERT_EQ(out[c * n + k], v < 0 ? -1.0f : float(v));
        }
    // The digest covers the values.
    auto same = Basis::from_tables(tables);
    EXPECT_EQ(same->digest(), b->digest());
    tables[1].rgb[123456] *= 1.5;
    auto other = Basis::from_tables(tables);
    EXPECT_NE(other->digest(), b->digest());
    // A malformed table is reported by gather.
    MerlTable bad;
    bad.name = "bad";
    bad.rgb.resize(10);
    auto bb = Basis::from_tables({bad});
    EXPECT_FALSE(bb->gather(0, bins.data(), 1, out.data(), err));
    EXPECT_NE(err.find("bad"), std::string::npos) << err;
}
