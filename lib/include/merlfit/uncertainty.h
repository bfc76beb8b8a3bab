#pragma once
/// \file uncertainty.h
/// How sure an estimate is: the class posterior from the MAP selection errors,
/// the posterior spread of the weights (Laplace approximation on the active
/// set of the solve) and from it the predicted standard deviation of every
/// pixel of a re-rendering, a relit image or a directional render.
///
/// Model (the solve's own): map noise Gaussian with variance σ² per value,
/// σ = noise_sigma × RMS of the map, raised to the residual's own level when
/// the fit leaves more than that (RSS/(m − p) > σ²: misfit the basis cannot
/// explain counts as noise); the solve's penalty; the unknowns the solve could
/// use (every channel of the chosen class's materials; all 3n for baselines).
/// The negative log posterior of channel c is F(w)/(2σ²),
/// F = ||Y w − y||² + (w − μ)ᵀD(w − μ). Unconstrained solves: Laplace,
/// Cov(w) = σ² (G + D)⁻¹. Non-negative solves: a Gaussian with the bound is
/// wrong near the boundary (most weights sit at 0, and the directions the fit
/// cannot see are bounded only by w ≥ 0), so the posterior on w ≥ 0 is
/// sampled (Gibbs sweeps of truncated normals, kPosteriorSamples samples) and
/// its second moment about the estimate is used.
///
/// Basis misfit: the weights' spread covers the noise of the map, not what no
/// mixture of the basis can represent. Where the fit leaves more residual than
/// the noise (a material far from the basis), the excess ε_c (RMS of the
/// residual beyond the noise, relative to the RMS of channel c) is carried to
/// every prediction as a relative error of the estimate's own image:
/// σ² = σ_weights² + (kMisfitScale · ε_c · value)². kMisfitScale is measured,
/// not assumed (README, "Measured joint fit and calibration of σ"): the error
/// of a relit image grows beyond the fit's residual because the new light
/// reaches directions the map did not constrain.

#include <merlfit/estimate.h>
#include <merlfit/joint.h>
#include <merlfit/render.h>

#include <OpenImageIO/imagebuf.h>

#include <array>
#include <string>
#include <vector>

namespace merlfit {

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

/// The same for a joint fit of `views` (joint.h): the Hessian and the residual
/// sum over the views with their weights α_v.
bool weight_posterior(const std::vector<JointView>& views, const Estimate& estimate,
    const ClassModel& model, const EstimateOptions& options, WeightPosterior& posterior,
    std::string& error);

/// Predicted σ (3 per used pixel) of the mixture's image given basis images at
/// those pixels (the fit's own, or any other probe's); `misfit_scale` scales
/// the basis-misfit term (0: the weights' spread alone).
std::vector<float> pixel_sigma(const BasisImages& images, const WeightPosterior& posterior,
    double misfit_scale = kMisfitScale);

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

} // namespace merlfit
