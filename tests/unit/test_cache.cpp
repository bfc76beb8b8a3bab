// Digests (streaming XXH3-128 against the one-shot function) and the on-disk
// cache: round trip, absent, corrupt and truncated entries, atomic writes.

#include <merlfit/cache.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <unistd.h>
#include <vector>
// Header-only xxHash: an independent copy of the functions the library uses.
#define XXH_INLINE_ALL
#include <xxhash.h>

using namespace merlfit;

namespace {

std::string temp_dir()
{
    std::string t = ::testing::TempDir() + "merlfit_cache_XXXXXX";
    std::vector<char> buf(t.begin(), t.end());
    buf.push_back('\0');
    EXPECT_NE(mkdtemp(buf.data()), nullptr);
    return buf.data();
}

std::string hex128(XXH128_hash_t h)
{
    char buf[33];
    std::snprintf(buf, sizeof buf, "%016llx%016llx", (unsigned long long)h.high64,
        (unsigned long long)h.low64);
    return buf;
}

} // namespace

TEST(Digest, StreamingMatchesOneShot)
{
    std::vector<unsigned char> data(100000);
    for (std::size_t i = 0; i < data.size(); ++i)
        data[i] = (unsigned char)(i * 131 + 7);
    Digest d;
    d.update(data.data(), 1);
    d.update(data.data() + 1, 4095);
    d.update(data.data() + 4096, data.size() - 4096);
    EXPECT_EQ(d.hex(), hex128(XXH3_128bits(data.data(), data.size())));
    Digest empty;
    EXPECT_EQ(empty.hex(), hex128(XXH3_128bits(nullptr, 0)));
    EXPECT_EQ(empty.hex().size(), 32u);
}

TEST(Digest, TypedUpdates)
{
    auto h = [](auto f) {
        Digest d;
        f(d);
        return d.hex();
    };
    // Strings are length-prefixed: ("ab", "c") and ("a", "bc") differ.
    EXPECT_NE(h([](Digest& d) { d.update(std::string("ab")), d.update(std::string("c")); }),
        h([](Digest& d) { d.update(std::string("a")), d.update(std::string("bc")); }));
    EXPECT_EQ(
        h([](Digest& d) { d.update_double(0.0); }), h([](Digest& d) { d.update_double(-0.0); }));
    EXPECT_NE(h([](Digest& d) { d.update_double(1.0); }),
        h([](Digest& d) { d.update_double(std::nextafter(1.0, 2.0)); }));
    EXPECT_NE(h([](Digest& d) { d.update_int(1); }), h([](Digest& d) { d.update_int(2); }));
    EXPECT_EQ(h([](Digest& d) { d.update_int(42); }), h([](Digest& d) { d.update_int(42); }));
}

TEST(Cache, DefaultDirectory)
{
    const char* saved = std::getenv("MERLFIT_CACHE");
    std::string keep = saved ? saved : "";
    setenv("MERLFIT_CACHE", "/some/where", 1);
    EXPECT_EQ(default_cache_dir(), "/some/where");
    unsetenv("MERLFIT_CACHE");
    setenv("XDG_CACHE_HOME", "/xdg", 1);
    EXPECT_EQ(default_cache_dir(), "/xdg/merlfit");
    unsetenv("XDG_CACHE_HOME");
    setenv("HOME", "/home/u", 1);
    EXPECT_EQ(default_cache_dir(), "/home/u/.cache/merlfit");
    if (saved)
        setenv("MERLFIT_CACHE", keep.c_str(), 1);
}

TEST(Cache, RoundTripAndBadEntries)
{
    std::string root = temp_dir(), dir = root + "/nested/cache";
    std::vector<char> blob(300000);
    for (std::size_t i = 0; i < blob.size(); ++i)
        blob[i] = char(i * 7);
    std::vector<char> got;
    EXPECT_FALSE(cache_read(dir, "basis", "abc", got)); // absent (and no directory)
    std::string err;
    ASSERT_TRUE(cache_write(dir, "basis", "abc", blob, err)) << err;
    ASSERT_TRUE(cache_read(dir, "basis", "abc", got));
    EXPECT_EQ(got, blob);
    EXPECT_FALSE(cache_read(dir, "basis", "abd", got));
    EXPECT_FALSE(cache_read(dir, "probe", "abc", got));
    // Overwrite, and an empty payload.
    ASSERT_TRUE(cache_write(dir, "basis", "abc", std::vector<char>(5, 'x'), err)) << err;
    ASSERT_TRUE(cache_read(dir, "basis", "abc", got));
    EXPECT_EQ(got, std::vector<char>(5, 'x'));
    ASSERT_TRUE(cache_write(dir, "basis", "empty", {}, err)) << err;
    got = {'q'};
    ASSERT_TRUE(cache_read(dir, "basis", "empty", got));
    EXPECT_TRUE(got.empty());

    ASSERT_TRUE(cache_write(dir, "basis", "k", blob, err)) << err;
    std::string path = dir + "/basis-k.bin";
    // Corrupt one payload byte: absent.
    {
        std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(1000);
        f.put('\x5a' ^ blob[1000 - 32]);
    }
    got.clear();
    EXPECT_FALSE(cache_read(dir, "basis", "k", got));
    EXPECT_TRUE(got.empty());
    // Truncated: absent.
    ASSERT_TRUE(cache_write(dir, "basis", "k", blob, err)) << err;
    ASSERT_EQ(truncate(path.c_str(), 5000), 0);
    EXPECT_FALSE(cache_read(dir, "basis", "k", got));
    // Wrong magic: absent.
    ASSERT_TRUE(cache_write(dir, "basis", "k", blob, err)) << err;
    {
        std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(0);
        f.put('X');
    }
    EXPECT_FALSE(cache_read(dir, "basis", "k", got));
    // No temporary files are left behind.
    EXPECT_NE(std::system(("ls '" + dir + "' | grep -q tmp").c_str()), 0);
    // Invalid names and an unusable directory are errors on write.
    EXPECT_FALSE(cache_write(dir, "a/b", "k", blob, err));
    EXPECT_FALSE(cache_write(dir, "basis", "", blob, err));
    EXPECT_FALSE(cache_write(path + "/sub", "basis", "k", blob, err)); // under a file
    EXPECT_NE(err.find("basis-k.bin"), std::string::npos) << err;
    std::system(("rm -rf '" + root + "'").c_str());
}
