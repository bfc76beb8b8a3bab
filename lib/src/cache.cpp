/// \file cache.cpp
/// XXH3-128 digests and an on-disk cache of precomputations. An entry is one
/// file "<kind>-<key>.bin": a 32-byte header (magic, format version, payload
/// size, XXH3-64 of the payload) then the payload. A missing, truncated or
/// corrupt entry reads as absent; entries are written to a temporary file in
/// the same directory and renamed, so readers never see half an entry (a task
/// killed mid-write leaves only a temporary file, which cache_trim removes).
/// Concurrent builders serialise on CacheLock (cache_lock.cpp); the directory
/// is kept under a size limit (cache_limit.cpp).

#include <merlfit/merlfit.h>

#include "blob.h"
#include "cache.h"
#include "file_util.h"
#include "huge_pages.h"
#include "memory.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sys/stat.h>
#include <xxhash.h>

namespace merlfit {

Digest::Digest()
    : m_state(XXH3_createState())
{
    XXH3_128bits_reset(static_cast<XXH3_state_t*>(m_state));
}

Digest::~Digest() { XXH3_freeState(static_cast<XXH3_state_t*>(m_state)); }

void Digest::update(const void* data, std::size_t bytes)
{
    XXH3_128bits_update(static_cast<XXH3_state_t*>(m_state), data, bytes);
}

void Digest::update(const std::string& s)
{
    update_int(int64_t(s.size()));
    update(s.data(), s.size());
}

void Digest::update_double(double v)
{
    if (v == 0)
        v = 0; // +0 and -0 hash alike
    update(&v, sizeof v);
}

void Digest::update_int(int64_t v) { update(&v, sizeof v); }

std::string Digest::hex() const
{
    XXH128_hash_t h = XXH3_128bits_digest(static_cast<XXH3_state_t*>(m_state));
    char buf[33];
    std::snprintf(buf, sizeof buf, "%016llx%016llx", (unsigned long long)h.high64,
        (unsigned long long)h.low64);
    return buf;
}

std::string default_cache_dir()
{
    const char* env = std::getenv("MERLFIT_CACHE");
    if (env && *env)
        return env;
    const char* xdg = std::getenv("XDG_CACHE_HOME");
    if (xdg && *xdg)
        return std::string(xdg) + "/merlfit";
    const char* home = std::getenv("HOME");
    if (home && *home)
        return std::string(home) + "/.cache/merlfit";
    return "/tmp/merlfit-cache";
}

namespace {

constexpr char kMagic[8] = {'M', 'F', 'C', 'A', 'C', 'H', 'E', '\0'};
constexpr uint32_t kFormatVersion = 1;

struct EntryHeader {
    char magic[8];
    uint32_t version;
    uint32_t reserved;
    uint64_t payload_bytes;
    uint64_t payload_hash;
};
static_assert(sizeof(EntryHeader) == 32, "cache entry header is 32 bytes");

std::string entry_path(const std::string& dir, const std::string& kind, const std::string& key)
{
    return dir + "/" + kind + "-" + key + ".bin";
}

bool valid_component(const std::string& s)
{
    if (s.empty())
        return false;
    for (char c : s)
        if (c == '/' || c == '\0')
            return false;
    return true;
}

// mkdir -p
bool make_dirs(const std::string& dir, std::string& error)
{
    std::string partial;
    std::size_t pos = 0;
    while (pos <= dir.size()) {
        std::size_t next = dir.find('/', pos);
        if (next == std::string::npos)
            next = dir.size();
        partial = dir.substr(0, next);
        if (!partial.empty() && mkdir(partial.c_str(), 0777) != 0 && errno != EEXIST) {
            error = "cache_write \"" + dir + "\": cannot create \"" + partial
                + "\": " + std::strerror(errno);
            return false;
        }
        pos = next + 1;
    }
    struct stat st;
    if (stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
        error = "cache_write \"" + dir + "\": not a directory";
        return false;
    }
    return true;
}

} // namespace

namespace {

/// Bytes of a payload read before it is accepted: enough for the fields
/// before an array (cache_read_floats).
constexpr std::size_t kPrefixBytes = 4096;

/// Reads the payload of entry `kind`-`key` of `dir` into the memory that
/// `buffer(bytes)` gives (checksum verified), once `accept(prefix, n,
/// bytes)` has approved its first n bytes and its size: an entry is refused
/// before anything of its claimed size is allocated (a sparse file of a
/// terabyte is a valid file).
bool read_entry(const std::string& dir, const std::string& kind, const std::string& key,
    const std::function<bool(const char*, std::size_t, uint64_t)>& accept,
    const std::function<char*(std::size_t)>& buffer)
{
    if (dir.empty() || !valid_component(kind) || !valid_component(key))
        return false;
    const std::string path = entry_path(dir, kind, key);
    struct stat st;
    std::string err;
    int fd = open_regular_file(path, "cache_read", st, err);
    if (fd < 0)
        return false;
    FdCloser closer(fd);
    EntryHeader h;
    bool ok = pread_exact(fd, &h, sizeof h, 0, path, "cache_read", err)
        && std::memcmp(h.magic, kMagic, 8) == 0 && h.version == kFormatVersion
        && h.payload_bytes <= uint64_t(st.st_size)
        && uint64_t(st.st_size) == sizeof(EntryHeader) + h.payload_bytes
        && h.payload_bytes <= memory_available_bytes();
    if (ok) {
        char prefix[kPrefixBytes];
        const std::size_t n = std::size_t(std::min<uint64_t>(h.payload_bytes, kPrefixBytes));
        ok = pread_exact(fd, prefix, n, sizeof h, path, "cache_read", err)
            && accept(prefix, n, h.payload_bytes);
    }
    if (ok) {
        char* data = buffer(std::size_t(h.payload_bytes));
        ok = pread_exact(fd, data, std::size_t(h.payload_bytes), sizeof h, path, "cache_read", err)
            && XXH3_64bits(data, std::size_t(h.payload_bytes)) == h.payload_hash;
    }
    if (ok) {
        // The modification time is the time of last use (cache_limit.cpp).
        const struct timespec times[2] = {{0, UTIME_OMIT}, {0, UTIME_NOW}};
        futimens(fd, times);
    }
    return ok;
}

/// Where the array of floats of a payload starts and its count, from the
/// fields before it (`head`); false unless the count is the one they call for.
bool float_array_at(const char* data, std::size_t n, const std::string& tag, int64_t version,
    const std::function<int64_t(BlobReader&)>& head, std::size_t& at, int64_t& count)
{
    BlobReader r(data, n, tag, version);
    const int64_t want = head(r);
    count = r.i64();
    at = r.position();
    return r.ok && want >= 0 && count == want;
}

} // namespace

bool cache_read(const std::string& dir, const std::string& kind, const std::string& key,
    std::vector<char>& blob)
{
    std::vector<char> data;
    if (!read_entry(
            dir, kind, key, [](const char*, std::size_t, uint64_t) { return true; },
            [&](std::size_t n) {
                data.resize(n);
                return data.data();
            }))
        return false;
    blob.swap(data);
    return true;
}

bool cache_read_floats(const std::string& dir, const std::string& kind, const std::string& key,
    const std::string& tag, int64_t version, const std::function<int64_t(BlobReader&)>& head,
    std::vector<float>& values)
{
    std::size_t at = 0, bytes = 0;
    int64_t count = 0;
    // The array must end the payload exactly, as its fields say.
    auto accept = [&](const char* prefix, std::size_t n, uint64_t payload) {
        return float_array_at(prefix, n, tag, version, head, at, count) && payload >= at
            && (payload - at) % sizeof(float) == 0
            && (payload - at) / sizeof(float) == uint64_t(count);
    };
    values.clear();
    if (!read_entry(dir, kind, key, accept, [&](std::size_t n) {
            bytes = n;
            const std::size_t words = (n + sizeof(float) - 1) / sizeof(float);
            detail::reserve_huge(values, words);
            values.resize(words);
            return reinterpret_cast<char*>(values.data());
        }))
        return false;
    // The fields again from the bytes the checksum covers.
    const char* data = reinterpret_cast<const char*>(values.data());
    std::size_t at_read = 0;
    int64_t count_read = 0;
    if (!float_array_at(data, bytes, tag, version, head, at_read, count_read) || at_read != at
        || count_read != count)
        return false;
    // The array moves to the front of the block it was read into.
    std::memmove(values.data(), data + at, std::size_t(count) * sizeof(float));
    values.resize(std::size_t(count));
    return true;
}

bool cache_write(const std::string& dir, const std::string& kind, const std::string& key,
    const std::vector<char>& blob, std::string& error)
{
    if (!valid_component(kind) || !valid_component(key)) {
        error = "cache_write: invalid entry name \"" + kind + "-" + key + "\"";
        return false;
    }
    if (dir.empty()) {
        error = "cache_write: empty cache directory";
        return false;
    }
    const uint64_t limit = cache_size_limit();
    if (limit != 0 && sizeof(EntryHeader) + blob.size() > limit) {
        error = "cache_write \"" + entry_path(dir, kind, key) + "\": an entry of "
            + std::to_string(sizeof(EntryHeader) + blob.size())
            + " bytes does not fit the cache size limit of " + std::to_string(limit) + " bytes";
        return false;
    }
    if (!make_dirs(dir, error))
        return false;
    EntryHeader h{};
    std::memcpy(h.magic, kMagic, 8);
    h.version = kFormatVersion;
    h.payload_bytes = blob.size();
    h.payload_hash = XXH3_64bits(blob.data(), blob.size());
    const bool ok = write_file_atomic_stdio(
        entry_path(dir, kind, key), "cache_write",
        [&](std::FILE* f) {
            return std::fwrite(&h, sizeof h, 1, f) == 1
                && (blob.empty() || std::fwrite(blob.data(), 1, blob.size(), f) == blob.size());
        },
        error);
    if (ok)
        cache_trim(dir, limit, kind + "-" + key + ".bin");
    return ok;
}

} // namespace merlfit
