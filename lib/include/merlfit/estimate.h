#pragma once
/// \file estimate.h
/// Per-class regularised solve and MAP class selection (Cooper, Bieron & Peers
/// 2019), baselines, and numerical safeguards.

#include <merlfit/classes.h>
#include <merlfit/reflectance_map.h>
#include <merlfit/render.h>

#include <limits>
#include <string>
#include <vector>

namespace merlfit {

enum class EstimateMethod { Classes, Lsq, Tikhonov, Nnls };

/// Parses "classes", "lsq", "tikhonov", "nnls".
bool parse_estimate_method(const std::string& s, EstimateMethod& m);
const char* estimate_method_name(EstimateMethod m);

/// Which prior enters the MAP selection error of a class candidate.
enum class SelectionPrior {
    Mixture, ///< −log Σ_j π_j N(z) of the candidate's BRDFs, then − log π_j
    Component, ///< −log π_j N(z; m_j, C_j): the candidate's own class density
    None, ///< residual term only
};

/// Early stop of the non-negative class solve (see EstimateOptions::sparse_stop).
enum class SparseStop {
    None, ///< the full non-negative optimum (the paper's recipe has no stop)
    Aic, ///< c = 2: Akaike, the prediction-error criterion (default, best measured)
    Bic, ///< c = log m: Bayesian, sparser
};

/// Default relative λ (see README): λ_eff = λ · median diag(G_members) / Σ_j².
constexpr double kDefaultLambda = 1e-10;

struct EstimateOptions {
    EstimateMethod method = EstimateMethod::Classes;
    /// λ, relative to the scale of the basis images (see README); NaN = default.
    double lambda = std::numeric_limits<double>::quiet_NaN();
    bool lambda_auto = false; ///< choose λ per class from the data (GCV)
    double noise_sigma = 0.01; ///< expected relative noise of the map, for the MAP residual term
    int nthreads = 0;
    /// Classes method: constrain the class solve to w ≥ 0 (non-negative
    /// mixtures of measured BRDFs are physically plausible BRDFs).
    bool nonnegative = true;
    SelectionPrior selection = SelectionPrior::Mixture;
    /// Classes method: a class candidate may use all three channels of every
    /// material with a channel in the class (false: only the class's own
    /// single-channel members, the paper's recipe).
    bool whole_materials = true;
    /// Classes method with `nonnegative`: stop the active-set solve at the
    /// support (set of positive weights, nested as variables enter) with the
    /// smallest information criterion m·log(F/m) + c·p (m used pixels, p
    /// positive weights, F the solve's objective), instead of its full
    /// optimum, so members that only fit noise stay at zero.
    SparseStop sparse_stop = SparseStop::Aic;
    /// Disk cache of the Gram matrices of basis images (keyed by
    /// BasisImages::digest); empty = memory only.
    std::string cache_dir;
};

/// The solve of one observed channel.
struct ChannelSolve {
    double lambda = 0; ///< λ used (relative)
    double condition = 0; ///< condition estimate of the solved system
    std::string path; ///< "cholesky", "svd" (fallback), "cod" (lsq), "nnls", "nnls+svd", with
                      ///< "+bic" after a BIC early stop, "none"
    double residual = 0; ///< ||Y w − y||² / ||y||²
};

/// One class candidate (all three channels).
struct Candidate {
    int class_index = -1;
    std::string class_name;
    double error = 0; ///< MAP selection error (smaller is better)
    double residual_term = 0;
    double prior_term = 0;
    ChannelSolve channel[3];
    MixtureWeights weights; ///< the candidate's weights (zero off the class)
};

struct Estimate {
    EstimateMethod method = EstimateMethod::Classes;
    MixtureWeights weights; ///< weights[c][k] over the 3n basis BRDFs
    int class_index = -1; ///< chosen class (-1 for baselines)
    std::string class_name;
    double lambda = 0; ///< λ reported in metadata (chosen candidate, mean over channels)
    double rmse = 0; ///< relative RMSE of the re-rendering over used pixels
    std::vector<Candidate> candidates; ///< every class candidate (classes method)
    std::vector<std::string> warnings;
    double seconds = 0;
    ChannelSolve channel[3]; ///< solves of the returned weights (per observed channel)
    double seconds_gram = 0; ///< part of `seconds` spent on Gram matrices (0 when cached)
};

/// Fits `map.rgb` given basis images rendered at the same used pixels.
/// Fails (for exit code 3) when there is no signal or no candidate is finite.
bool estimate_brdf(const BasisImages& images, const ReflectanceMap& map, const ClassModel& model,
    const EstimateOptions& options, Estimate& estimate, std::string& error);

/// Re-rendering of an estimate from its basis images: 3 per used pixel.
std::vector<float> rerender(const BasisImages& images, const MixtureWeights& weights);

} // namespace merlfit
