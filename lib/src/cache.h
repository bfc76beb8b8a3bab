#pragma once
/// \file cache.h
/// Private. Content digests (xxHash XXH3-128) and an on-disk cache of precomputations
/// keyed by such digests; entries are written atomically.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <type_traits>
#include <vector>

namespace merlfit {

/// Incremental XXH3-128 digest.
class Digest {
public:
    Digest();
    ~Digest();
    Digest(const Digest&) = delete;
    Digest& operator=(const Digest&) = delete;

    void update(const void* data, std::size_t bytes);
    void update(const std::string& s); ///< length-prefixed
    void update_double(double v);
    void update_int(int64_t v);
    /// update_int or update_double of each value in order (integers as
    /// int64, floating point as double).
    template <class... T> void update_values(T... values) { (update_value(values), ...); }
    /// 32 hex digits of everything updated so far.
    std::string hex() const;

private:
    template <class T> void update_value(T v)
    {
        static_assert(std::is_arithmetic<T>::value || std::is_enum<T>::value, "a number");
        if constexpr (std::is_floating_point<T>::value)
            update_double(double(v));
        else
            update_int(int64_t(v));
    }

    void* m_state;
};

/// Reads entry `kind`-`key` of `dir`; false if absent or unreadable (never an
/// error), or larger than this process may allocate (memory.h).
bool cache_read(const std::string& dir, const std::string& kind, const std::string& key,
                std::vector<char>& blob);
class BlobReader;

/// Reads entry `kind`-`key` of `dir` whose payload (blob.h, tagged `tag`,
/// `version`) ends in an array of floats, straight into `values`: no second
/// copy of a large array (the basis images, 46 MB for 100 materials, were
/// held twice at a warm fit's peak). `head` reads the fields before the
/// array's count (within the payload's first 4 KiB) and returns the count
/// they call for; the entry is absent (false) unless that is the count
/// stored and the array ends the payload, which is checked before anything
/// of the entry's size is allocated. `values` is unspecified after a false
/// return.
bool cache_read_floats(const std::string& dir, const std::string& kind, const std::string& key,
    const std::string& tag, int64_t version, const std::function<int64_t(BlobReader&)>& head,
    std::vector<float>& values);
/// Writes entry `kind`-`key` of `dir` whole or not at all (creates `dir`),
/// then evicts least-recently-used entries while the directory holds more than
/// cache_size_limit() bytes (never the entry just written). An entry larger than
/// the limit is not written (false, with the sizes in `error`).
bool cache_write(const std::string& dir, const std::string& kind, const std::string& key,
    const std::vector<char>& blob, std::string& error);

/// Default size limit of a cache directory in bytes: 10 GiB.
constexpr uint64_t kDefaultCacheSizeLimit = uint64_t(10) << 30;

/// Size limit of a cache directory in bytes (0 = unlimited): the value of
/// set_cache_size_limit(), else $MERLFIT_CACHE_LIMIT (parse_byte_size()), else
/// kDefaultCacheSizeLimit.
uint64_t cache_size_limit();
/// Sets the size limit of this process's cache writes (0 = unlimited).
void set_cache_size_limit(uint64_t bytes);
/// Parses "N", "N[KMGT]" or "N[KMGT]iB" (powers of 1024; "2.5G" works) into
/// bytes; false for anything else, negative or overflowing values.
bool parse_byte_size(const std::string& text, uint64_t& bytes);

/// Evicts entries of `dir` (oldest use first; a read counts as a use) until
/// they take at most `limit` bytes, keeping the entry named `keep` ("" keeps
/// none); removes temporary files of writes killed more than an hour ago.
/// Returns the bytes the entries take afterwards.
uint64_t cache_trim(const std::string& dir, uint64_t limit, const std::string& keep = "");

/// Exclusive claim on building entry `kind`-`key` of `dir`, shared by threads
/// and processes (also on NFS) through an advisory lock on "<kind>-<key>.lock".
/// A second builder waits, then reads what the first one wrote instead of
/// computing it again. The kernel drops the lock of a killed process, so a
/// lock is never stale; a lock that cannot be had within the timeout (a hung
/// holder, a file system without locks) leaves held() false and the caller
/// builds anyway: entries are written atomically, so that costs time only.
class CacheLock {
public:
    CacheLock() = default;
    /// Waits up to `timeout_s` seconds (< 0: cache_lock_timeout()).
    CacheLock(const std::string& dir, const std::string& kind, const std::string& key,
              double timeout_s = -1);
    ~CacheLock();
    CacheLock(const CacheLock&) = delete;
    CacheLock& operator=(const CacheLock&) = delete;
    /// Takes the lock (releasing one held before); returns held().
    bool acquire(const std::string& dir, const std::string& kind, const std::string& key,
                 double timeout_s = -1);
    void release();
    bool held() const { return m_fd >= 0; }
    /// Seconds spent waiting for another holder in acquire().
    double waited() const { return m_waited; }

private:
    int m_fd = -1;
    double m_waited = 0;
};

/// Longest wait for a build lock in seconds: $MERLFIT_CACHE_LOCK_TIMEOUT, else 1800.
double cache_lock_timeout();

} // namespace merlfit
