#pragma once
/// \file synth.h
/// Private: the procedural synthetic basis behind "builtin:synth[:count=N]".

#include <merlfit/basis.h>

#include <memory>
#include <string>

namespace merlfit {

/// Number of materials of the full synthetic database (the default count).
constexpr int kSynthMaterials = 100;

/// Opens "builtin:synth" or "builtin:synth:count=N" (1 ≤ N ≤ 100); nullptr and
/// `error` for anything else.
std::shared_ptr<Basis> open_builtin_basis(const std::string& spec, std::string& error);

} // namespace merlfit
