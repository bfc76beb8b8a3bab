#pragma once
/// \file synth.h
/// Private: the procedural synthetic basis behind "builtin:synth[:count=N]".

#include <merlfit/basis.h>
#include <merlfit/geometry.h>

#include <memory>
#include <string>
#include <vector>

namespace merlfit {

/// Number of materials of the full synthetic database (the default count).
constexpr int kSynthMaterials = 100;

/// Names of the synthetic analytic materials of a count-N database, in order.
std::vector<std::string> synth_material_names(int count = 100);

/// Analytic value (1/sr, linear Rec.709) of synthetic material `index` (of a
/// count-N database), channel c, at Rusinkiewicz angles; < 0 marks a missing
/// (below-horizon) measurement as in measured MERL files.
double synth_value(int index, int count, int c, double theta_h, double theta_d, double phi_d);

/// All three channels (1/sr) of synthetic material `index` at the direction pair
/// (wi, wo) in the local frame (z = normal; need not be unit). Returns false and
/// sets rgb to -1 when either direction is below the horizon.
bool synth_eval(int index, int count, const Vec3& wi, const Vec3& wo, double rgb[3]);

/// Opens "builtin:synth" or "builtin:synth:count=N" (1 ≤ N ≤ 100); nullptr and
/// `error` for anything else.
std::shared_ptr<Basis> open_builtin_basis(const std::string& spec, std::string& error);

} // namespace merlfit
