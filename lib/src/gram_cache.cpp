// The Gram matrices a fit reuses (gram_cache.h): GramCache, the process-wide
// default, and the disk entries.

#include "gram_cache.h"

#include "blob.h"
#include "cache.h"
#include "gram.h"

#include <chrono>
#include <cmath>

namespace merlfit {

namespace detail {

namespace {

// The entry of `key` in `map`, made by `make` (null on failure) when absent:
// outside the lock, as making one is slow; of two threads making the same
// entry, the first to finish wins.
template <class T, class Make>
std::shared_ptr<const T> memo(std::mutex& mutex,
    std::unordered_map<std::string, std::shared_ptr<const T>>& map, const std::string& key,
    Make make)
{
    {
        std::lock_guard<std::mutex> lock(mutex);
        auto it = map.find(key);
        if (it != map.end())
            return it->second;
    }
    std::shared_ptr<const T> made = make();
    if (!made)
        return made;
    std::lock_guard<std::mutex> lock(mutex);
    return map.emplace(key, std::move(made)).first->second;
}

} // namespace

std::shared_ptr<const solver::Spectrum> GramSet::spectrum(
    int c, const std::vector<int>& idx, const solver::NormalSystem& sub, std::string& error)
{
    std::string key(1, char('0' + c));
    key.append(reinterpret_cast<const char*>(idx.data()), idx.size() * sizeof(int));
    return memo(m_mutex, m_spectra, key, [&]() -> std::shared_ptr<const solver::Spectrum> {
        auto s = std::make_shared<solver::Spectrum>();
        if (!solver::spectrum(sub.gram, sub.k, *s, error))
            return nullptr;
        return s;
    });
}

std::shared_ptr<const solver::Inequalities> GramSet::lattice_rows(
    const std::string& key, const std::function<solver::Inequalities()>& make)
{
    return memo(m_mutex, m_rows, key,
        [&]() { return std::make_shared<const solver::Inequalities>(make()); });
}

std::shared_ptr<const solver::RidgeFactor> GramSet::ridge_factor(int c, const std::vector<int>& idx,
    const solver::NormalSystem& sub, const solver::Regulariser& reg)
{
    std::string key(1, char('0' + c));
    key.append(reinterpret_cast<const char*>(idx.data()), idx.size() * sizeof(int));
    key.append(reinterpret_cast<const char*>(reg.diag.data()), reg.diag.size() * sizeof(double));
    {
        std::lock_guard<std::mutex> lock(m_mutex);
        auto it = m_factors.find(key);
        if (it != m_factors.end())
            return it->second;
    }
    auto made = std::make_shared<const solver::RidgeFactor>(sub, reg);
    std::lock_guard<std::mutex> lock(m_mutex);
    if (m_factors.size() >= kMaxRidgeFactors && !m_factors.count(key))
        m_factors.clear();
    return m_factors.emplace(key, std::move(made)).first->second;
}

namespace {

constexpr int kGramFormat = 2; // 2: blob.h fields

std::vector<char> gram_blob(const GramSet& g)
{
    BlobWriter w("merlfit-gram", kGramFormat);
    w.i64(int64_t(g.pixels));
    w.i64(int64_t(g.brdfs));
    for (int c = 0; c < 3; ++c)
        w.vec(g.gram[c]);
    return std::move(w.bytes());
}

} // namespace

// A Gram entry is used only when it could be one: k×k per channel, finite,
// symmetric, a non-negative diagonal and |g_ij| <= sqrt(g_ii g_jj)
// (Cauchy-Schwarz); anything else is rebuilt.
bool gram_set_from_blob(const std::vector<char>& b, GramSet& g)
{
    BlobReader r(b, "merlfit-gram", kGramFormat);
    if (std::size_t(r.i64()) != g.pixels || std::size_t(r.i64()) != g.brdfs)
        return false;
    const std::size_t k = g.brdfs;
    for (int c = 0; c < 3; ++c) {
        std::vector<double> m = r.vec<double>();
        if (!r.ok || m.size() != k * k || !all_finite(m.data(), m.size()))
            return false;
        for (std::size_t i = 0; i < k; ++i) {
            if (!(m[i * k + i] >= 0))
                return false;
            for (std::size_t j = 0; j < i; ++j)
                if (m[i * k + j] != m[j * k + i]
                    || std::fabs(m[i * k + j])
                        > 1.000001 * std::sqrt(m[i * k + i] * m[j * k + j]) + 1e-300)
                    return false;
        }
        g.gram[c] = std::move(m);
    }
    return r.done();
}

namespace {

// Images without a digest (rendered without a cache) are keyed by their
// values: hashing 3·k·P floats costs far less than the k²·P Gram.
std::string images_key(const BasisImages& images)
{
    if (!images.digest.empty())
        return images.digest;
    Digest d;
    d.update(std::string("merlfit-basis-images-values"));
    d.update_int(int64_t(images.pixels));
    d.update_int(int64_t(images.brdfs));
    d.update(images.values.data(), images.values.size() * sizeof(float));
    return "values-" + d.hex();
}

void trim(GramStore& s)
{
    while (s.entries.size() > s.capacity)
        s.entries.pop_back();
}

/// The entry of `key` with images of this size, moved to the front; null
/// when absent. The store's mutex must be held.
std::shared_ptr<GramSet> find_entry(GramStore& store, const std::string& key, const BasisImages& images)
{
    for (auto it = store.entries.begin(); it != store.entries.end(); ++it)
        if (it->first == key && it->second->pixels == images.pixels
            && it->second->brdfs == images.brdfs) {
            store.entries.splice(store.entries.begin(), store.entries, it);
            return it->second;
        }
    return nullptr;
}

} // namespace

std::shared_ptr<GramSet> gram_held(const BasisImages& images, GramCache* cache)
{
    GramStore& store = (cache ? *cache : default_gram_cache()).store();
    const std::string key = images_key(images);
    std::lock_guard<std::mutex> lock(store.mutex);
    return find_entry(store, key, images);
}

std::shared_ptr<GramSet> gram_for(const BasisImages& images, GramCache* cache,
    const std::string& cache_dir, int nthreads, double& seconds)
{
    auto t0 = std::chrono::steady_clock::now();
    GramStore& store = (cache ? *cache : default_gram_cache()).store();
    const std::string key = images_key(images);
    auto find = [&]() { return find_entry(store, key, images); };
    {
        std::lock_guard<std::mutex> lock(store.mutex);
        if (auto found = find()) {
            seconds = 0;
            return found;
        }
    }
    auto g = std::make_shared<GramSet>();
    g->pixels = images.pixels;
    g->brdfs = images.brdfs;
    const std::string disk_key = key + "-v" + std::to_string(kGramFormat);
    std::vector<char> blob;
    bool loaded = !cache_dir.empty() && cache_read(cache_dir, "gram", disk_key, blob)
        && gram_set_from_blob(blob, *g);
    CacheLock build_lock; // concurrent builders take turns (cache.h)
    if (!loaded && !cache_dir.empty() && build_lock.acquire(cache_dir, "gram", disk_key))
        loaded = cache_read(cache_dir, "gram", disk_key, blob) && gram_set_from_blob(blob, *g);
    if (!loaded) {
        solver::GramScratch scratch; // one set of panels for the three channels
        for (int c = 0; c < 3; ++c)
            solver::gram_from_columns(images.column(c, 0), images.pixels, int(images.brdfs),
                g->gram[c], nthreads, &scratch);
        if (!cache_dir.empty()) {
            std::string e;
            cache_write(cache_dir, "gram", disk_key, gram_blob(*g), e); // best effort
        }
    }
    {
        // Another fit may have built the same set meanwhile: keep one.
        std::lock_guard<std::mutex> lock(store.mutex);
        if (auto found = find())
            g = found;
        else
            store.entries.emplace_front(key, g);
        trim(store);
    }
    seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return g;
}

} // namespace detail

GramCache::GramCache(std::size_t capacity)
    : m_store(std::make_shared<detail::GramStore>())
{
    m_store->capacity = capacity;
}

std::size_t GramCache::capacity() const
{
    std::lock_guard<std::mutex> lock(m_store->mutex);
    return m_store->capacity;
}

void GramCache::set_capacity(std::size_t sets)
{
    std::lock_guard<std::mutex> lock(m_store->mutex);
    m_store->capacity = sets;
    detail::trim(*m_store);
}

std::size_t GramCache::size() const
{
    std::lock_guard<std::mutex> lock(m_store->mutex);
    return m_store->entries.size();
}

void GramCache::clear()
{
    std::lock_guard<std::mutex> lock(m_store->mutex);
    m_store->entries.clear();
}

GramCache& default_gram_cache()
{
    static GramCache cache(6);
    return cache;
}

} // namespace merlfit
