#pragma once
/// \file mixture_cache.h
/// Private. The on-disk cache of a mixture's whole table (render_mixture of
/// MERL files reads every bin of every file it uses, 35 MB each, before the
/// walk; stored for mixtures of two materials or more): the three channels of Σ weights × values at every MERL bin, missing
/// bins 0, as render_mixture uses it, keyed by the basis digest and the
/// weights' bits. A relight of the same estimate under another probe, later
/// or in another process, then reads 17.5 MB instead of the files.

#include <merlfit/basis.h>
#include <merlfit/render.h>

#include <string>
#include <vector>

namespace merlfit {
namespace detail {

/// Cache key of the whole table of `weights` (sized for `basis`) over `basis`.
std::string mixture_table_key(const Basis& basis, const MixtureWeights& weights);
/// The entry `key` of `dir` into `table` (3 values per MERL bin); false when
/// absent or not an entry of ours (then `table` is unspecified).
bool mixture_table_read(const std::string& dir, const std::string& key, std::vector<float>& table);
/// Stores `table` as entry `key` of `dir` (whole or not at all).
bool mixture_table_write(const std::string& dir, const std::string& key,
    const std::vector<float>& table, std::string& error);

} // namespace detail
} // namespace merlfit
