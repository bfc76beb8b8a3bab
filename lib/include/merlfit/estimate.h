#pragma once
/// \file estimate.h
/// The fit (Cooper, Bieron & Peers 2019): material classes of a basis
/// (lighting-independent: SVD of the 3n basis BRDFs, N kept dimensions, a
/// K-component Gaussian mixture fitted by EM, each basis BRDF assigned to its
/// most likely component), the per-class regularised solve and MAP class
/// selection, baselines and numerical safeguards, and the estimate an image
/// carries (SPEC §5: an EstimateRecord written into and read back from an
/// OIIO::ImageSpec, so that a stored estimate can be relit without solving
/// again; arrays are float, as OpenEXR drops int and double arrays), the
/// joint fit of several maps and how sure an estimate is (class posterior,
/// weight posterior, predicted σ of any rendering).

#include <merlfit/basis.h>
#include <merlfit/error.h>
#include <merlfit/render.h>
#include <merlfit/scene.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>

#include <array>
#include <limits>
#include <memory>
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

struct EstimateOptions;
/// Sets the method, λ and noise of `options` as the front ends spell them
/// (merltool's --estimate modifiers, the Python module's arguments): `method`
/// classes|lsq|tikhonov|nnls; `lambda` "" (the default), "auto" or a number in
/// [0, 3.4e38]; `noise` the map's relative noise (> 0), NaN to estimate it from
/// the map. False, with a message naming the value, on a bad one or on a λ that
/// can affect nothing (lsq and nnls have no regularisation).
bool estimate_options_from(const std::string& method, const std::string& lambda, double noise,
    EstimateOptions& options, std::string& error);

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

namespace detail {
struct GramStore;
}

/// The Gram matrices G_c = Y_cᵀY_c of basis images kept between fits: the
/// one step of a fit whose cost grows with (3n)² × pixels, shared by every
/// further map fitted against the same images (keyed by BasisImages::digest,
/// or by the values when it is empty). Holds at most capacity() sets (3 × 9n²
/// doubles each, with what their maps reuse: each class model's lattice rows,
/// eigen-decompositions for GCV, at most 24 factors of the signed class
/// solves), the least recently used dropped first; thread-safe; copies
/// share one store. A caller that fits batches owns one and passes it in
/// EstimateOptions::gram_cache.
class GramCache {
public:
    explicit GramCache(std::size_t capacity = 6);
    std::size_t capacity() const;
    /// Keeps at most `sets` (dropping the least recently used); 0 keeps none.
    void set_capacity(std::size_t sets);
    std::size_t size() const; ///< sets held
    void clear();

    detail::GramStore& store() const { return *m_store; } ///< the library's side
private:
    std::shared_ptr<detail::GramStore> m_store;
};

/// The cache of fits whose options name none (6 sets, for the process).
GramCache& default_gram_cache();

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
    /// Where the Gram matrices are kept in memory between fits; null: default_gram_cache().
    GramCache* gram_cache = nullptr;
};

/// The solve of one observed channel.
struct ChannelSolve {
    double lambda = 0; ///< λ used (relative)
    double condition = 0; ///< condition estimate of the solved system
    std::string path; ///< "cholesky", "svd" (fallback), "cod" (lsq), "nnls", "nnls+svd", with
                      ///< "+aic" or "+bic" after an early stop (SparseStop), "qp" (signed
                      ///< plausible), "none"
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
    /// (class_probabilities); empty for baselines.
    std::vector<double> class_probabilities;
    std::vector<std::string> warnings;
    double seconds = 0;
    ChannelSolve channel[3]; ///< solves of the returned weights (per observed channel)
    double seconds_gram = 0; ///< part of `seconds` spent on Gram matrices (0 when cached)
    /// The re-rendering of the (last) map from its basis images with `weights`
    /// (rerender), 3 per used pixel: what `rmse` measures, kept so that its
    /// image needs no second pass over the basis images.
    std::vector<float> rerendered;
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
/// When the chosen fit's residual per degree of freedom is below this × the
/// noise estimated from the map, the classes are solved again with the
/// residual's noise (see solve_fit_problem).
constexpr double kNoiseRefit = 0.9;
/// …and when it is at least this relative noise: below, the residual is at
/// the level of the basis images' render error at the default quality (worst
/// image 0.5%, README "Probes, quality and the cache"), not the map's noise.
constexpr double kNoiseRefitFloor = 2.5e-3;

/// Re-rendering of an estimate from its basis images: 3 per used pixel.
std::vector<float> rerender(const BasisImages& images, const MixtureWeights& weights);

/// The same at some of the images' pixels: 3 per entry of `rows`, each an
/// index into the images' pixels (a masked map's pixels among those of its
/// whole disk). Empty if an index is out of range.
std::vector<float> rerender(
    const BasisImages& images, const MixtureWeights& weights, const std::vector<uint32_t>& rows);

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
    std::vector<float> map_weights; ///< merlfit:map_weights, α of each map (view_weights)
    std::vector<float> map_rmse; ///< merlfit:map_rmse, relative RMSE of each map's re-rendering
    /// merlfit:uncertainty, RMS predicted σ of the fit's re-rendering relative
    /// to the RMS of the map(s) (WeightPosterior::relative_sigma); < 0: not computed, not written.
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

// ---- Joint fit over several maps -------------------------------------------
// Joint fit of one BRDF to several reflectance maps of the same material,
// each under its own probe (and its own mask, size and exposure).
//
// The views' systems are stacked: the least-squares rows of view v (its used
// pixels, 3 channels) weighted by α_v, i.e. G = Σ α_v G_v, b = Σ α_v b_v,
// and the class solve and the MAP selection run once over every pixel of
// every map. One map is the one-view case: α = 1.
//
// Weighting rule: the noise of a map is taken as relative to its own level
// (σ_v = noise_sigma × RMS_v, as in the single fit), so each row is
// weighted by 1/σ_v²: α_v = s̄²/s_v², s_v² the mean square of map v's
// values, s̄² that of all maps together. A map 8× dimmer (−3 EV) gets the
// same say per pixel as a bright one, and every pixel counts once: a map
// with more used pixels carries proportionally more weight.

/// One view: the map's values and the basis images at its used pixels.
struct JointView {
    const BasisImages* images = nullptr;
    const ReflectanceMap* map = nullptr;
    std::string name; ///< for messages (the map's file name)
};

/// The weight α_v of every view (the rule above; 1 for a single view).
/// Fails, naming the view, when sizes do not match or a value is not finite
/// (InvalidInput) or a map is black (NoSignal).
bool view_weights(const std::vector<JointView>& views, std::vector<double>& weights, Error& error);

/// Relative RMSE of the estimate's re-rendering of each view (unweighted).
std::vector<double> view_rmse(const std::vector<JointView>& views, const MixtureWeights& weights);

/// Fits one estimate to every view: the normal equations of each view (its
/// Gram cached as for a single fit) summed with the weights α_v, then the
/// class solve and selection once. estimate.rmse is over all views, each
/// weighted by α_v. One view gives exactly estimate_brdf's result.
bool estimate_brdf_joint(const std::vector<JointView>& views, const ClassModel& model,
    const EstimateOptions& options, Estimate& estimate, Error& error);

// ---- Uncertainty --------------------------------------------------------------
// How sure an estimate is: the class posterior from the MAP selection errors,
// the posterior spread of the weights (Laplace approximation on the active
// set of the solve) and from it the predicted standard deviation of every
// pixel of a re-rendering, a relit image or a directional render.
//
// Model (the solve's own): map noise Gaussian with variance σ² per value,
// σ = noise_sigma × RMS of the map, raised to the residual's own level when
// the fit leaves more than that (RSS/(m − p) > σ²: misfit the basis cannot
// explain counts as noise); the solve's penalty; the unknowns the solve could
// use (every channel of the chosen class's materials; all 3n for baselines).
// The negative log posterior of channel c is F(w)/(2σ²),
// F = ||Y w − y||² + (w − μ)ᵀD(w − μ). Unconstrained solves: Laplace,
// Cov(w) = σ² (G + D)⁻¹. Non-negative solves: a Gaussian with the bound is
// wrong near the boundary (most weights sit at 0, and the directions the fit
// cannot see are bounded only by w ≥ 0), so the posterior on w ≥ 0 is
// sampled (Gibbs sweeps of truncated normals, kPosteriorSamples samples) and
// its second moment about the estimate is used.
//
// Basis misfit: the weights' spread covers the noise of the map, not what no
// mixture of the basis can represent. Where the fit leaves more residual than
// the noise (a material far from the basis), the excess ε_c (RMS of the
// residual beyond the noise, relative to the RMS of channel c) is carried to
// every prediction as a relative error of the estimate's own image:
// σ² = σ_weights² + (kMisfitScale · ε_c · value)²: the error of a relit
// image grows beyond the fit's residual because the new light reaches
// directions the map did not constrain.
//
// Basis jackknife: a material near the basis but not in it can fit the map
// to the noise (a signed solve especially) and still be wrong under another
// light, which neither the noise nor the residual shows. The basis itself
// says how large that error is: each material the estimate is made of (its
// share of the estimate's image at least 1%) is held out in turn, its image
// under the fitting light(s) fitted from the other materials of the system
// by the channel's own kind of solve (w ≥ 0, or signed with the lattice
// rows), and the error of that fit, scaled to the map's energy and weighted
// by the material's share, is a factor like the weights' (its image under
// any light is that error there): σ² += kJackknifeScale² Σ (image)².
// Both scales are measured, not assumed (README, "Measured joint fit and
// calibration of σ"), on one half of the measured materials and checked on
// the others.

/// Posterior probability of every class candidate, from its selection error E
/// (a negative log posterior): p_j ∝ exp(−(E_j − E_min)/T). T ≥ 1 is the
/// misfit of the best candidate, T = max(1, RSS/(σ²(m − p))) with m =
/// `observations` (3 × used pixels) and p its non-zero weights: when the fit
/// leaves T times the assumed noise, the errors are T times overconfident.
/// Empty for no candidates; otherwise sums to 1.
std::vector<double> class_probabilities(
    const std::vector<Candidate>& candidates, double observations);

/// A warning when the two most probable classes are close (the runner-up has
/// at least kCloseClassRatio of the winner's probability); empty otherwise.
constexpr double kCloseClassRatio = 0.2;
std::string close_classes_warning(const Estimate& estimate);

/// Cap on the factors kept per channel (see WeightPosterior::factors).
constexpr int kMaxSigmaFactors = 32;
/// Posterior samples of a non-negative solve (one factor each).
constexpr int kPosteriorSamples = 32;
/// Scale of the basis-misfit term (see above), from the held-out benchmark.
constexpr double kMisfitScale = 3.0;
/// Scale of the basis-jackknife term (see above), from the held-out benchmark.
constexpr double kJackknifeScale = 1.0;

/// Posterior covariance of the weights of each observed channel c as a
/// factorisation Cov_c = Σ_i f_ci f_ciᵀ, each f_ci a vector over the 3n basis
/// BRDFs (zero off the solve's unknowns), so the variance of any linear image
/// of the weights (a pixel under any light) is Σ_i (image of f_ci)². Factors
/// are scaled sample deviations (non-negative solves) or scaled Hessian
/// eigenvectors, least constrained first, at most kMaxSigmaFactors.
struct WeightPosterior {
    std::array<std::vector<std::vector<float>>, 3> factors;
    double noise_sigma[3] = {0, 0, 0}; ///< σ of each channel's values (map units)
    int active[3] = {0, 0, 0}; ///< unknowns of each channel's posterior
    /// The estimate's weights (the image the misfit term scales).
    std::array<std::vector<float>, 3> mean;
    /// ε_c: residual beyond the noise, relative to the RMS of channel c (0 when
    /// the fit is within the noise).
    double misfit[3] = {0, 0, 0};
    /// Basis jackknife of each channel (see above): one factor over the 3n
    /// basis BRDFs per material held out, e_t − w scaled by √(share · energy
    /// of the map / energy of the material's image); σ² += kJackknifeScale²
    /// Σ (image of factor)².
    std::array<std::vector<std::vector<float>>, 3> jackknife;
    /// Scalar summary: RMS predicted σ of the re-rendering over the used
    /// pixels and channels, relative to the RMS of the map (as merlfit:rmse).
    double relative_sigma = 0;

    /// Most factors of any channel (the renders relit_sigma needs).
    std::size_t rank() const;
};

/// The posterior of `estimate`, fitted from `images` and `map` with `options`.
/// Fails on mismatched sizes or a failed decomposition.
bool weight_posterior(const BasisImages& images, const ReflectanceMap& map,
    const Estimate& estimate, const ClassModel& model, const EstimateOptions& options,
    WeightPosterior& posterior, std::string& error);

/// The same for a joint fit of `views`: the Hessian and the residual
/// sum over the views with their weights α_v.
bool weight_posterior(const std::vector<JointView>& views, const Estimate& estimate,
    const ClassModel& model, const EstimateOptions& options, WeightPosterior& posterior,
    std::string& error);

/// Predicted σ (3 per used pixel) of the mixture's image given basis images at
/// those pixels (the fit's own, or any other probe's); `misfit_scale` and
/// `jackknife_scale` scale the basis-misfit and basis-jackknife terms (both 0:
/// the weights' spread alone).
std::vector<float> pixel_sigma(const BasisImages& images, const WeightPosterior& posterior,
    double misfit_scale = kMisfitScale, double jackknife_scale = kJackknifeScale);

/// Predicted σ (3 per used pixel of `geometry`) of the estimate relit under
/// `probe`: basis images of just the materials the factors touch are rendered
/// once, then as pixel_sigma.
bool relit_sigma(const Basis& basis, const WeightPosterior& posterior, const Probe& probe,
    const ReflectanceMap& geometry, const RenderOptions& options, std::vector<float>& sigma,
    std::string& error);

/// Predicted σ of the estimate under one directional light (as
/// render_mixture_directional): one render per factor.
bool directional_sigma(const Basis& basis, const WeightPosterior& posterior, const Vec3& to_light,
    double intensity, const ReflectanceMap& geometry, std::vector<float>& sigma, std::string& error,
    int nthreads = 0);

/// Channel names of the σ of an image (SPEC §7).
constexpr const char* kSigmaChannels[3] = {"sigma.R", "sigma.G", "sigma.B"};

/// `image` (RGBA of `geometry`, as map_to_image) with three more float
/// channels sigma.R, sigma.G, sigma.B: `sigma` (3 per used pixel) on used
/// pixels, 0 elsewhere; metadata kept. Fails when the sizes do not match.
bool append_sigma_channels(const OIIO::ImageBuf& image, const ReflectanceMap& geometry,
    const std::vector<float>& sigma, OIIO::ImageBuf& out, std::string& error);

/// One map of a fit: its basis images (rendered at its used pixels under its
/// probe), its values and the probe that lights it.
struct FitMap {
    const BasisImages* images = nullptr;
    const ReflectanceMap* map = nullptr;
    std::string name; ///< the map's file (messages, merlfit:map_names)
    const Probe* probe = nullptr;
    std::string probe_key; ///< probe_key() of the probe (merlfit:probe, merlfit:probes)
};

/// An estimate and the record an image carrying it stores.
struct FitResult {
    Estimate estimate;
    EstimateRecord record;
    std::vector<double> map_weights; ///< α of each map (joint fit; empty otherwise)
    std::vector<double> map_rmse; ///< relative RMSE of each map (joint fit; empty otherwise)
};

/// The fit of --estimate: estimate_brdf of one map, or, with `joint`,
/// estimate_brdf_joint of every map (above), then its complete record
/// (weights, basis names and digest, class, λ, errors, probabilities, maps
/// and probes, the last map's probe with its rotation and digest,
/// `working_space`, version). Errors as those functions, the map and probe
/// named in the message of a single fit.
bool fit_estimate(const std::vector<FitMap>& maps, bool joint, const Basis& basis,
    const ClassModel& model, const EstimateOptions& options, const std::string& working_space,
    FitResult& result, Error& error);

} // namespace merlfit
