#pragma once
// Private: a basis that keeps some materials of another one (Basis::open's
// exclusions, and the materials an uncertainty render needs).

#include <merlfit/basis.h>

#include <cstddef>
#include <memory>
#include <vector>

namespace merlfit {
namespace detail {

/// The materials `keep` of `whole` (increasing indices into it); its
/// subset_of names `whole`, so results cached per material of `whole` (its
/// basis images) serve it.
std::shared_ptr<Basis> subset_basis(
    std::shared_ptr<const Basis> whole, std::vector<std::size_t> keep);

} // namespace detail
} // namespace merlfit
