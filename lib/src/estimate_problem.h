#pragma once
/// \file estimate_problem.h
/// Private: the stages of estimate_brdf along its data flow, for the unit tests
/// and for fits that build their normal equations another way (a joint fit
/// over several maps sums the G, b and yy of each map).
///
///   validate_fit_inputs → build_fit_problem → solve_fit_problem → rmse
///
/// solve_fit_problem: baselines solve all 3n BRDFs at once; the classes
/// method solves one candidate per class (the channel solves of all classes
/// at once, on every worker), scores it (selection error) and keeps the
/// smallest.

#include <merlfit/estimate.h>

#include "solver.h"

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

namespace merlfit {
namespace detail {

struct GramSet; // Gram matrices of one set of basis images (gram_cache.h)

/// The normal equations of a fit over the 3n basis BRDFs, per observed channel.
struct FitProblem {
    std::size_t pixels = 0; ///< data points per channel (summed over maps for a joint fit)
    std::size_t brdfs = 0; ///< 3n
    solver::NormalSystem sys[3]; ///< G_c, b_c, yy_c
    double yy_all = 0; ///< Σ_c yy_c
    /// Relative noise σ / RMS (EstimateOptions::noise_sigma, else estimated from the map).
    double noise = 0;
    /// Noise variance per data point, absolute units of the map: (noise × RMS of the map)².
    double sigma2 = 0;
    double lambda = 0; ///< relative λ (user's or kDefaultLambda)
    std::shared_ptr<GramSet> gram; ///< caches spectra for GCV; may be null
    std::vector<std::string> warnings; ///< found while building (e.g. black basis channel)
};

/// Every channel of every material with a channel in `members` (sorted), of
/// k3 basis BRDFs: the members of a class candidate with whole_materials.
inline std::vector<int> material_closure(const std::vector<int>& members, std::size_t k3)
{
    std::vector<char> in(k3, 0);
    for (int k : members)
        for (int c = 0; c < 3; ++c)
            if (std::size_t(k / 3 * 3 + c) < k3)
                in[std::size_t(k / 3 * 3 + c)] = 1;
    std::vector<int> out;
    for (std::size_t k = 0; k < k3; ++k)
        if (in[k])
            out.push_back(int(k));
    return out;
}

/// Checks sizes, the class model (classes method) and λ; the map values are
/// checked by build_fit_problem.
bool validate_fit_inputs(const BasisImages& images, const ReflectanceMap& map,
    const ClassModel& model, const EstimateOptions& options, Error& error);

/// Gram (cached by the images' digest), right-hand sides and noise scale of
/// one map. `seconds_gram` receives the Gram time (0 when cached).
bool build_fit_problem(const BasisImages& images, const ReflectanceMap& map,
    const EstimateOptions& options, FitProblem& problem, double& seconds_gram, Error& error);

/// Weights, candidates, chosen class, λ and per-channel solves of the problem
/// into `estimate` (everything but rmse, seconds and seconds_gram).
bool solve_fit_problem(const FitProblem& problem, const ClassModel& model,
    const EstimateOptions& options, Estimate& estimate, Error& error);

} // namespace detail
} // namespace merlfit
