#pragma once
/// \file gram_cache.h
/// Private: the Gram matrices of one set of basis images and where a fit
/// finds them (GramCache in memory, then the disk cache, else built).

#include <merlfit/estimate.h>

#include "solver.h"

#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

namespace merlfit {
namespace detail {

/// Gram matrices of one set of basis images, plus what every map of a batch
/// fitted against them needs again, made on first use: eigen-decompositions
/// of member blocks (for GCV), a class model's lattice rows over a class, and
/// the factors of the signed class solves.
struct GramSet {
    std::size_t pixels = 0, brdfs = 0;
    std::vector<double> gram[3];

    /// Spectrum of the block `idx` (system `sub`) of channel c, computed once.
    std::shared_ptr<const solver::Spectrum> spectrum(
        int c, const std::vector<int>& idx, const solver::NormalSystem& sub, std::string& error);

    /// The rows `make()` returns, made once per `key` (which must name the
    /// lattice's values and the members).
    std::shared_ptr<const solver::Inequalities> lattice_rows(
        const std::string& key, const std::function<solver::Inequalities()>& make);

    /// The RidgeFactor of the block `idx` (system `sub`) of channel c under
    /// the ridge reg.diag, made once. At most kMaxRidgeFactors are kept (each
    /// holds k² doubles); one more replaces them all, as a new setting of λ
    /// makes a new set.
    std::shared_ptr<const solver::RidgeFactor> ridge_factor(int c, const std::vector<int>& idx,
        const solver::NormalSystem& sub, const solver::Regulariser& reg);
    static constexpr std::size_t kMaxRidgeFactors = 24;

private:
    std::mutex m_mutex;
    std::unordered_map<std::string, std::shared_ptr<const solver::Spectrum>> m_spectra;
    std::unordered_map<std::string, std::shared_ptr<const solver::Inequalities>> m_rows;
    std::unordered_map<std::string, std::shared_ptr<const solver::RidgeFactor>> m_factors;
};

/// What a GramCache holds: sets by key, most recently used first.
struct GramStore {
    mutable std::mutex mutex;
    std::size_t capacity = 0;
    std::list<std::pair<std::string, std::shared_ptr<GramSet>>> entries;
};

/// Reads a disk entry of Gram matrices into `g`, whose pixels and brdfs say
/// what it must hold; false when the bytes are not such an entry (the caller
/// builds the matrices then).
bool gram_set_from_blob(const std::vector<char>& bytes, GramSet& g);

/// The Gram matrices of `images` when `cache` (the process-wide one when
/// null) holds them, else null: nothing is read or built.
std::shared_ptr<GramSet> gram_held(const BasisImages& images, GramCache* cache);

/// The Gram matrices of `images`: from `cache` (the process-wide one when
/// null), else from the disk cache `cache_dir` (when not empty), else built
/// on `nthreads` workers and kept in both. `seconds` receives the time spent
/// (0 when found in memory).
std::shared_ptr<GramSet> gram_for(const BasisImages& images, GramCache* cache,
    const std::string& cache_dir, int nthreads, double& seconds);

} // namespace detail
} // namespace merlfit
