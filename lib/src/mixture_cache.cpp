// On-disk cache of the whole tables of mixtures of MERL files (mixture_cache.h).

#include "mixture_cache.h"

#include "blob.h"
#include "cache.h"

#include <merlfit/merl.h>

namespace merlfit {
namespace detail {

namespace {
constexpr const char* kKind = "mixture-table";
constexpr const char* kTag = "merlfit-mixture-table";
// Bump when mixture_table changes its values (its order of additions) for
// the same basis and weights.
constexpr int64_t kFormatVersion = 1;
constexpr std::size_t kValues = 3 * std::size_t(kMerlBins);
} // namespace

std::string mixture_table_key(const Basis& basis, const MixtureWeights& weights)
{
    Digest d;
    d.update(std::string(kKind));
    d.update_int(kFormatVersion);
    d.update(basis.digest());
    d.update_int(int64_t(basis.brdfs()));
    for (const std::vector<float>& w : weights) {
        d.update_int(int64_t(w.size()));
        d.update(w.data(), w.size() * sizeof(float));
    }
    return d.hex();
}

namespace {
// No field before the values: their count is the only one possible.
int64_t mixture_head(BlobReader&) { return int64_t(kValues); }
} // namespace

bool mixture_table_from_blob(const std::vector<char>& blob, std::vector<float>& table)
{
    std::vector<float> values;
    if (!floats_from_blob(blob, kTag, kFormatVersion, mixture_head, values)
        || !all_finite(values.data(), values.size()))
        return false;
    table = std::move(values);
    return true;
}

bool mixture_table_read(const std::string& dir, const std::string& key, std::vector<float>& table)
{
    // Sums of finite weights times measured values are finite: anything
    // else is not an entry of ours.
    return cache_read_floats(dir, kKind, key, kTag, kFormatVersion, mixture_head, table)
        && all_finite(table.data(), table.size());
}

bool mixture_table_write(const std::string& dir, const std::string& key,
    const std::vector<float>& table, std::string& error)
{
    BlobWriter w(kTag, kFormatVersion);
    w.array(table.data(), table.size());
    return cache_write(dir, kKind, key, w.bytes(), error);
}

} // namespace detail
} // namespace merlfit
