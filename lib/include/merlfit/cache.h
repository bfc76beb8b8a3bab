#pragma once
/// \file cache.h
/// Content digests (xxHash XXH3-128) and an on-disk cache of precomputations
/// keyed by such digests; entries are written atomically.

#include <cstddef>
#include <cstdint>
#include <string>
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
    void update(const std::string& s);  ///< length-prefixed
    void update_double(double v);
    void update_int(int64_t v);
    /// 32 hex digits of everything updated so far.
    std::string hex() const;

private:
    void* m_state;
};

/// Default cache directory: $MERLFIT_CACHE, else $XDG_CACHE_HOME/merlfit, else ~/.cache/merlfit.
std::string default_cache_dir();

/// Reads entry `kind`-`key` of `dir`; false if absent or unreadable (never an error).
bool cache_read(const std::string& dir, const std::string& kind, const std::string& key,
                std::vector<char>& blob);
/// Writes entry `kind`-`key` of `dir` whole or not at all (creates `dir`).
bool cache_write(const std::string& dir, const std::string& kind, const std::string& key,
                 const std::vector<char>& blob, std::string& error);

}  // namespace merlfit
