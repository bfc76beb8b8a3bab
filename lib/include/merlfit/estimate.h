#pragma once
/// \file estimate.h
/// The fit (Cooper, Bieron & Peers 2019): material classes of a basis
/// (lighting-independent: SVD of the 3n basis BRDFs, N kept dimensions, a
/// K-component Gaussian mixture fitted by EM, each basis BRDF assigned to its
/// most likely component), the per-class regularised solve and MAP class
/// selection, baselines and numerical safeguards, and the estimate an image
/// carries (SPEC §5: an EstimateRecord written into and read back from an
/// OIIO::ImageSpec, so that a stored estimate can be relit without solving
/// again; arrays are float, as OpenEXR drops int and double arrays).

#include <merlfit/basis.h>
#include <merlfit/error.h>
#include <merlfit/render.h>
#include <merlfit/scene.h>

#include <OpenImageIO/imageio.h>

#include <limits>
#include <string>
#include <vector>

namespace merlfit {

// ---- Material classes ---------------------------------------------------------

struct ClassModelOptions {
    int dims = 4; ///< N, kept SVD dimensions
    int components = 4; ///< K, Gaussian mixture components = classes
    std::string cache_dir; ///< empty = no cache
    int nthreads = 0;
};

struct MaterialClass {
    std::string name; ///< readable name from the documented rule
    std::vector<int> members; ///< basis BRDF indices (0..3n-1)
    double prior = 0; ///< mixture weight
    std::vector<double> mean; ///< N, component mean in the reduced space
    std::vector<double> cov; ///< N×N row-major, component covariance
};

struct ClassModel {
    int dims = 0;
    std::string basis_digest;
    std::vector<MaterialClass> classes; ///< K entries (possibly fewer if empty ones are dropped)
    std::vector<int> assignment; ///< class of each basis BRDF (3n)
    /// Reduced coordinates of a mixture BRDF Σ w_k ρ_k: z = projection · w + offset,
    /// projection N×3n row-major, offset N. Used for the prior of a candidate.
    std::vector<double> projection;
    std::vector<double> offset;
    /// Values (1/sr) of every basis BRDF at a coarse lattice of bins measured
    /// in every material, row-major (bin b of BRDF k at b·3n + k): the signed
    /// class solve keeps its mixture BRDF ≥ 0 there. Empty: no such constraint.
    std::vector<float> lattice;

    /// Negative log density of reduced coordinates z (N) under the mixture.
    double neg_log_prior(const std::vector<double>& z) const;
    /// −log(π_j N(z; mean_j, cov_j)) of class j alone; +∞ for a degenerate class.
    double neg_log_component(std::size_t j, const std::vector<double>& z) const;
};

/// Builds (or loads from options.cache_dir, keyed by the basis digest, N, K) the class model.
bool build_class_model(
    const Basis& basis, const ClassModelOptions& options, ClassModel& model, std::string& error);

// ---- Estimation -----------------------------------------------------------------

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
/// Default relative λ of a signed class solve (the paper's recipe).
constexpr double kSignedLambda = 1e-6;

struct EstimateOptions {
    EstimateMethod method = EstimateMethod::Classes;
    /// λ, relative to the scale of the basis images (see README); NaN = default.
    double lambda = std::numeric_limits<double>::quiet_NaN();
    bool lambda_auto = false; ///< choose λ per class from the data (GCV)
    /// Relative noise of the map (σ / RMS of its values) for the MAP residual
    /// term and the early stop; NaN (default): estimate_map_noise of the map.
    double noise_sigma = std::numeric_limits<double>::quiet_NaN();
    int nthreads = 0;
    /// Classes method: constrain the class solve to w ≥ 0 (non-negative
    /// mixtures of measured BRDFs are physically plausible BRDFs).
    bool nonnegative = true;
    /// Classes method with signed weights (nonnegative = false): keep the
    /// mixture BRDF of every channel ≥ 0 at the class model's lattice bins
    /// (ClassModel::lattice): physically plausible without forcing w ≥ 0.
    bool plausible = true;
    /// Classes method with `nonnegative`: solve each channel also with signed
    /// weights (plausible, λ = kSignedLambda unless given, the other channels
    /// of the class's materials damped) and keep the solve with the smaller
    /// Akaike criterion RSS/σ² + 2·dof (dof: positive weights, or the trace
    /// of the ridge's hat matrix).
    bool signed_alternative = true;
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
                      ///< "+aic"/"+bic" after an early stop, "qp" (plausible signed), "none"
    double residual = 0; ///< ||Y w − y||² / ||y||²
    double ridge = 0; ///< diagonal D of the solve's penalty (w − μ)ᵀD(w − μ), Gram units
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
    double noise = 0; ///< relative noise of the map used (given or estimated)
    std::vector<Candidate> candidates; ///< every class candidate (classes method)
    /// Posterior probability of every candidate, same order, sums to 1
    /// (uncertainty.h: class_probabilities); empty for baselines.
    std::vector<double> class_probabilities;
    std::vector<std::string> warnings;
    double seconds = 0;
    ChannelSolve channel[3]; ///< solves of the returned weights (per observed channel)
    double seconds_gram = 0; ///< part of `seconds` spent on Gram matrices (0 when cached)
};

/// Fits `map.rgb` given basis images rendered at the same used pixels.
/// ErrorKind::NoSignal when there is nothing to fit (black map, black basis
/// images, too few pixels) or no candidate is finite; InvalidInput when the
/// inputs do not match (sizes, class model of another basis, non-finite values);
/// Usage for an invalid option value.
bool estimate_brdf(const BasisImages& images, const ReflectanceMap& map, const ClassModel& model,
    const EstimateOptions& options, Estimate& estimate, Error& error);

/// Relative noise level σ / RMS of a map's values, estimated from the map
/// alone (median absolute second difference of neighbouring pixels along
/// rows and columns; see map_noise.cpp); 0 for a map too small or black.
double estimate_map_noise(const ReflectanceMap& map);

/// Smallest relative noise the estimator assumes (float maps, Gram form).
constexpr double kMinNoise = 1e-4;

/// Re-rendering of an estimate from its basis images: 3 per used pixel.
std::vector<float> rerender(const BasisImages& images, const MixtureWeights& weights);

// ---- The estimate carried by an image (SPEC §5) -------------------------------

/// Everything SPEC §5 stores about an estimate.
struct EstimateRecord {
    MixtureWeights weights; ///< merlfit:weights:R/G/B, 3n each, basis order
    std::vector<std::string> basis_names; ///< merlfit:basis, material names in basis order
    std::string basis_digest; ///< merlfit:basis_digest
    std::string class_name; ///< merlfit:class ("none" for baselines)
    int class_index = -1; ///< merlfit:class_index (-1 for baselines)
    std::string method; ///< merlfit:method ("classes", "lsq", …)
    float lambda = 0; ///< merlfit:lambda (relative, as EstimateOptions)
    float rmse = 0; ///< merlfit:rmse, relative RMSE of the re-rendering
    std::vector<float> candidate_errors; ///< merlfit:candidate_errors, one per class candidate
    /// merlfit:class_probabilities, class order as candidate_errors, sums to 1
    std::vector<float> class_probabilities;
    int maps = 0; ///< merlfit:maps, maps fitted together (0: not written)
    std::vector<std::string> probes; ///< merlfit:probes, the probe of each map, map order
    std::vector<std::string> map_names; ///< merlfit:map_names, the file of each map
    std::vector<float> map_weights; ///< merlfit:map_weights, α of each map (joint.h)
    std::vector<float> map_rmse; ///< merlfit:map_rmse, relative RMSE of each map's re-rendering
    /// merlfit:uncertainty, RMS predicted σ of the fit's re-rendering relative
    /// to the RMS of the map(s) (uncertainty.h); < 0: not computed, not written.
    float uncertainty = -1;
    std::string probe; ///< merlfit:probe, the probe of the fit
    float probe_rotate = 0; ///< merlfit:probe_rotate, degrees about +Y
    /// merlfit:probe_digest, digest of the fit probe's pixels (probe_digest());
    /// optional (empty: not written; older files have none)
    std::string probe_digest;
    std::string working_space; ///< merlfit:working_space, OCIO space of the solve
    std::string version; ///< merlfit:version of the writer

    /// True when the record holds weights (3n per channel, n = basis_names.size()).
    bool valid() const
    {
        return !basis_names.empty() && weights[0].size() == 3 * basis_names.size()
            && weights[1].size() == weights[0].size() && weights[2].size() == weights[0].size();
    }
};

/// Writes every key of SPEC §5 (and merlfit:method) into `spec`; an empty
/// candidate list (baseline methods) writes no merlfit:candidate_errors.
void write_estimate_metadata(OIIO::ImageSpec& spec, const EstimateRecord& record);

/// True when `spec` carries merlfit:weights:R (an image written with an estimate).
bool has_estimate_metadata(const OIIO::ImageSpec& spec);

/// Reads the record back. Fails, naming the key and the values, when a key is
/// missing or has the wrong type, or when the weight counts do not match 3n
/// for the n names of merlfit:basis, or a weight is not finite.
bool read_estimate_metadata(
    const OIIO::ImageSpec& spec, EstimateRecord& record, std::string& error);

/// Checks that `basis` is the basis the record was fitted with (same names in
/// the same order, same digest); `error` says what differs.
bool check_record_basis(const EstimateRecord& record, const Basis& basis, std::string& error);

} // namespace merlfit
