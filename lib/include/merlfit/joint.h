#pragma once
/// \file joint.h
/// Joint fit of one BRDF to several reflectance maps of the same material,
/// each under its own probe (and its own mask, size and exposure).
///
/// The views' systems are stacked: the least-squares rows of view v (its used
/// pixels, 3 channels) weighted by α_v, i.e. G = Σ α_v G_v, b = Σ α_v b_v,
/// and the class solve and the MAP selection run once over every pixel of
/// every map. One map is the one-view case: α = 1.
///
/// Weighting rule: the noise of a map is taken as relative to its own level
/// (σ_v = noise_sigma × RMS_v, as in the single fit), so each row is
/// weighted by 1/σ_v²: α_v = s̄²/s_v², s_v² the mean square of map v's
/// values, s̄² that of all maps together. A map 8× dimmer (−3 EV) gets the
/// same say per pixel as a bright one, and every pixel counts once: a map
/// with more used pixels carries proportionally more weight.

#include <merlfit/error.h>
#include <merlfit/estimate.h>
#include <merlfit/render.h>
#include <merlfit/scene.h>

#include <string>
#include <vector>

namespace merlfit {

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

} // namespace merlfit
