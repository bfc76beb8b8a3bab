// Digests (streaming XXH3-128 against the one-shot function) and the on-disk
// cache: round trip, absent, corrupt and truncated entries, arrays of floats
// read in place, atomic writes,
// the size limit with LRU eviction and the build lock across threads and processes.

#include "blob.h"
#include "cache.h"

#include <merlfit/merlfit.h>

#include <gtest/gtest.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <csignal>
#include <fcntl.h>
#include <string>
#include <sys/stat.h>
#include <sys/wait.h>
#include <thread>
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

TEST(Cache, FloatArraysReadInPlaceAndOtherShapesAreAbsent)
{
    // cache_read_floats: a payload of blob.h fields whose last field is an
    // array of floats, read once into the array's own vector. Tags of any
    // length put the array at any byte offset; a wrong tag, version, head
    // field or count, bytes after the array or a short array read as absent.
    const std::string root = temp_dir(), dir = root + "/c";
    std::vector<float> values(70001);
    for (std::size_t i = 0; i < values.size(); ++i)
        values[i] = float(i) * 0.25f - 7.0f;
    auto payload = [&](const std::string& tag, int64_t version, int64_t field, int64_t count,
                       std::size_t floats, std::size_t extra) {
        BlobWriter w(tag, version);
        w.i64(field);
        w.i64(count);
        w.raw(values.data(), floats * sizeof(float));
        for (std::size_t i = 0; i < extra; ++i)
            w.bytes().push_back('z');
        return w.bytes();
    };
    auto read = [&](const std::string& tag, std::vector<float>& got) {
        return cache_read_floats(dir, "floats", "k", tag, 3,
            [](BlobReader& r) { return r.i64() == 42 ? int64_t(70001) : int64_t(-1); }, got);
    };
    std::string err;
    for (const std::string tag : {"t", "tag-of-15-chars", "a-tag-of-sixteen", "merlfit-lattice"}) {
        ASSERT_TRUE(cache_write(dir, "floats", "k", payload(tag, 3, 42, 70001, 70001, 0), err))
            << err;
        std::vector<float> got = {1.0f};
        ASSERT_TRUE(read(tag, got)) << tag;
        EXPECT_EQ(got, values) << tag;
        EXPECT_FALSE(read(tag + "x", got)) << "another tag";
    }
    const struct {
        int64_t version, field, count;
        std::size_t floats, extra;
        const char* what;
    } bad[] = {{4, 42, 70001, 70001, 0, "version"}, {3, 41, 70001, 70001, 0, "head field"},
        {3, 42, 70000, 70000, 0, "count"}, {3, 42, 70001, 70000, 0, "short array"},
        {3, 42, 70001, 70001, 1, "a byte after"}, {3, 42, 70001, 70001, 4, "a float after"},
        {3, 42, -1, 0, 0, "negative count"}};
    for (const auto& b : bad) {
        ASSERT_TRUE(cache_write(dir, "floats", "k",
            payload("t", b.version, b.field, b.count, b.floats, b.extra), err)) << err;
        std::vector<float> got;
        EXPECT_FALSE(read("t", got)) << b.what;
    }
    std::system(("rm -rf '" + root + "'").c_str());
}

TEST(Cache, EntriesClaimingMoreThanMemoryAreAbsentWithoutAllocating)
{
    // A sparse file of a terabyte with a valid header is a valid file: it is
    // refused by its size (more than this process may allocate), and an
    // array entry by the size its fields call for, before any allocation.
    const std::string root = temp_dir(), dir = root + "/c";
    std::string err;
    BlobWriter w("t", 3);
    w.i64(42);
    w.i64(70001);
    w.raw(std::vector<float>(70001, 1.0f).data(), 70001 * sizeof(float));
    for (const char* kind : {"generic", "floats"}) {
        ASSERT_TRUE(cache_write(dir, kind, "k", w.bytes(), err)) << err;
        const std::string path = dir + "/" + kind + "-k.bin";
        const uint64_t claimed = uint64_t(1) << 40;
        {
            std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
            f.seekp(16);
            f.write(reinterpret_cast<const char*>(&claimed), sizeof claimed);
        }
        if (truncate(path.c_str(), off_t(claimed + 32)) != 0)
            GTEST_SKIP() << "this file system holds no sparse file of a terabyte: "
                         << std::strerror(errno);
    }
    std::vector<char> got;
    EXPECT_FALSE(cache_read(dir, "generic", "k", got));
    std::vector<float> values;
    EXPECT_FALSE(cache_read_floats(dir, "floats", "k", "t", 3,
        [](BlobReader& r) { return r.i64() == 42 ? int64_t(70001) : int64_t(-1); }, values));
    EXPECT_LT(values.capacity(), std::size_t(1) << 20);
    // The same for a claim this process could allocate: refused by the
    // array's count, not read.
    const uint64_t claimed = uint64_t(64) << 20;
    const std::string path = dir + "/floats-k.bin";
    {
        std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(16);
        f.write(reinterpret_cast<const char*>(&claimed), sizeof claimed);
    }
    ASSERT_EQ(truncate(path.c_str(), off_t(claimed + 32)), 0);
    EXPECT_FALSE(cache_read_floats(dir, "floats", "k", "t", 3,
        [](BlobReader& r) { return r.i64() == 42 ? int64_t(70001) : int64_t(-1); }, values));
    EXPECT_LT(values.capacity(), std::size_t(1) << 20);
    std::system(("rm -rf '" + root + "'").c_str());
}

TEST(Cache, ByteSizes)
{
    uint64_t b = 0;
    EXPECT_TRUE(parse_byte_size("0", b) && b == 0);
    EXPECT_TRUE(parse_byte_size("1234", b) && b == 1234);
    EXPECT_TRUE(parse_byte_size("2K", b) && b == 2048);
    EXPECT_TRUE(parse_byte_size("1.5MiB", b) && b == 1572864);
    EXPECT_TRUE(parse_byte_size("10G", b) && b == (uint64_t(10) << 30));
    EXPECT_TRUE(parse_byte_size("1TB", b) && b == (uint64_t(1) << 40));
    for (const char* bad : {"", "-1", "G", "12Q", "1e30", "nan", "3 G"})
        EXPECT_FALSE(parse_byte_size(bad, b)) << bad;

    const char* saved = std::getenv("MERLFIT_CACHE_LIMIT");
    std::string keep = saved ? saved : "";
    unsetenv("MERLFIT_CACHE_LIMIT");
    EXPECT_EQ(cache_size_limit(), kDefaultCacheSizeLimit);
    setenv("MERLFIT_CACHE_LIMIT", "3M", 1);
    EXPECT_EQ(cache_size_limit(), uint64_t(3) << 20);
    set_cache_size_limit(77);
    EXPECT_EQ(cache_size_limit(), 77u); // the process setting wins over the environment
    set_cache_size_limit(kDefaultCacheSizeLimit);
    if (saved)
        setenv("MERLFIT_CACHE_LIMIT", keep.c_str(), 1);
    else
        unsetenv("MERLFIT_CACHE_LIMIT");
}

TEST(Cache, LeastRecentlyUsedEviction)
{
    std::string dir = temp_dir();
    const std::vector<char> blob(1000 - 32, 'e'); // entries of 1000 bytes on disk
    set_cache_size_limit(3500);
    std::string err;
    // Distinct, increasing times of use without sleeping.
    auto age = [&](const std::string& key, int seconds_ago) {
        struct timespec t[2];
        clock_gettime(CLOCK_REALTIME, &t[0]);
        t[0].tv_sec -= seconds_ago;
        t[1] = t[0];
        utimensat(AT_FDCWD, (dir + "/e-" + key + ".bin").c_str(), t, 0);
    };
    for (int k = 0; k < 3; ++k) {
        ASSERT_TRUE(cache_write(dir, "e", std::to_string(k), blob, err)) << err;
        age(std::to_string(k), 100 - k); // 0 oldest, 2 newest
    }
    std::vector<char> got;
    ASSERT_TRUE(cache_read(dir, "e", "0", got)); // a use: 0 becomes the newest
    ASSERT_TRUE(cache_write(dir, "e", "3", blob, err)) << err; // 4000 > 3500: one goes
    EXPECT_TRUE(cache_read(dir, "e", "0", got));
    EXPECT_FALSE(cache_read(dir, "e", "1", got)); // least recently used
    EXPECT_TRUE(cache_read(dir, "e", "2", got));
    EXPECT_TRUE(cache_read(dir, "e", "3", got));
    EXPECT_LE(cache_trim(dir, 3500), 3500u);

    // An entry larger than the whole limit is refused with the sizes; nothing is evicted for it.
    EXPECT_FALSE(cache_write(dir, "e", "big", std::vector<char>(5000), err));
    EXPECT_NE(err.find("3500"), std::string::npos) << err;
    EXPECT_TRUE(cache_read(dir, "e", "2", got));

    // Temporary files of killed writes go once an hour old; fresh ones stay.
    for (const char* name : {"/e-9.bin.tmp.old123", "/e-9.bin.tmp.new123"})
        std::ofstream(dir + name) << "partial";
    struct timespec old[2];
    clock_gettime(CLOCK_REALTIME, &old[0]);
    old[0].tv_sec -= 7200;
    old[1] = old[0];
    utimensat(AT_FDCWD, (dir + "/e-9.bin.tmp.old123").c_str(), old, 0);
    cache_trim(dir, 0);
    EXPECT_NE(access((dir + "/e-9.bin.tmp.old123").c_str(), F_OK), 0);
    EXPECT_EQ(access((dir + "/e-9.bin.tmp.new123").c_str(), F_OK), 0);
    EXPECT_FALSE(cache_read(dir, "e", "9", got)); // a partial write is never an entry

    // Limit 0: unlimited.
    set_cache_size_limit(0);
    for (int k = 10; k < 20; ++k)
        ASSERT_TRUE(cache_write(dir, "e", std::to_string(k), blob, err)) << err;
    EXPECT_TRUE(cache_read(dir, "e", "10", got));
    set_cache_size_limit(kDefaultCacheSizeLimit);
    std::system(("rm -rf '" + dir + "'").c_str());
}

TEST(CacheLock, ExcludesOtherProcessesAndRecoversFromKilledHolders)
{
    std::string dir = temp_dir() + "/locks";
    int ready[2];
    ASSERT_EQ(pipe(ready), 0);
    pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
        CacheLock lock(dir, "basis-images", "k1", 5);
        char c = lock.held() ? 'y' : 'n';
        (void)!write(ready[1], &c, 1);
        pause(); // holds the lock until killed
        _exit(0);
    }
    char c = 0;
    ASSERT_EQ(read(ready[0], &c, 1), 1);
    ASSERT_EQ(c, 'y');
    // Held by the child: a short wait times out, another key is free.
    CacheLock busy(dir, "basis-images", "k1", 0.2);
    EXPECT_FALSE(busy.held());
    EXPECT_GE(busy.waited(), 0.2);
    CacheLock other(dir, "basis-images", "k2", 0.2);
    EXPECT_TRUE(other.held());
    // The holder is killed (a task cancelled mid-render): the lock is free at once.
    kill(child, SIGKILL);
    waitpid(child, nullptr, 0);
    CacheLock after(dir, "basis-images", "k1", 5);
    EXPECT_TRUE(after.held());
    EXPECT_LT(after.waited(), 1.0);
    close(ready[0]);
    close(ready[1]);
    std::system(("rm -rf '" + dir + "'").c_str());
}

TEST(CacheLock, SecondBuilderWaitsAndReadsTheFirstOnesEntry)
{
    std::string dir = temp_dir();
    // Four threads need the same entry: one builds it, the others read it.
    std::atomic<int> built{0}, read_back{0};
    auto task = [&] {
        std::vector<char> got;
        if (cache_read(dir, "x", "k", got)) {
            read_back++;
            return;
        }
        CacheLock lock(dir, "x", "k", 10);
        EXPECT_TRUE(lock.held());
        if (cache_read(dir, "x", "k", got)) {
            read_back++;
            return;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(200)); // the expensive build
        std::string err;
        EXPECT_TRUE(cache_write(dir, "x", "k", std::vector<char>(100, 'b'), err)) << err;
        built++;
    };
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t)
        threads.emplace_back(task);
    for (auto& t : threads)
        t.join();
    EXPECT_EQ(built.load(), 1);
    EXPECT_EQ(read_back.load(), 3);
    // Eviction removes the lock file with its entry when no one holds it.
    cache_trim(dir, 1);
    EXPECT_NE(access((dir + "/x-k.lock").c_str(), F_OK), 0);
    CacheLock again(dir, "x", "k", 1);
    EXPECT_TRUE(again.held());
    std::system(("rm -rf '" + dir + "'").c_str());
}
