#pragma once
/// \file joint.h
/// Joint fit of one BRDF to several reflectance maps of the same material,
/// each under its own probe (and its own mask, size and exposure).
///
/// The views' systems are stacked: rows of view v (its used pixels, 3
/// channels) are scaled by √α_v and the single-map estimator runs once over
/// all rows, so the class solve and the MAP selection see every pixel of
/// every map. One map is the one-view case: α = 1, nothing scaled.
///
/// Weighting rule: the noise of a map is taken as relative to its own level
/// (σ_v = noise_sigma × RMS_v, as in the single fit), so each row is
/// weighted by 1/σ_v²: α_v = s̄²/s_v², s_v² the mean square of map v's
/// values, s̄² that of all maps together. A map 8× dimmer (−3 EV) gets the
/// same say per pixel as a bright one, and every pixel counts once: a map
/// with more used pixels carries proportionally more weight.

#include <merlfit/estimate.h>
#include <merlfit/reflectance_map.h>
#include <merlfit/render.h>

#include <string>
#include <vector>

namespace merlfit {

/// One view: the map's values and the basis images at its used pixels.
struct JointView {
    const BasisImages* images = nullptr;
    const ReflectanceMap* map = nullptr;
    std::string name; ///< for messages (the map's file name)
};

/// The stacked system of several views.
struct JointStack {
    BasisImages images; ///< every view's rows, view v scaled by √α_v
    ReflectanceMap map; ///< stacked values, same scaling (pixels numbered 0..)
    std::vector<double> weights; ///< α_v per view
    std::vector<std::size_t> offsets; ///< first stacked pixel of each view, then the total
};

/// Stacks `views` (at least one). Fails, naming the view, when sizes do not
/// match, a value is not finite or a map is black (no signal).
bool stack_views(const std::vector<JointView>& views, JointStack& stack, std::string& error);

/// Relative RMSE of the estimate's re-rendering of each view (unweighted).
std::vector<double> view_rmse(const std::vector<JointView>& views, const MixtureWeights& weights);

/// Fits one estimate to every view: stack_views then estimate_brdf on the
/// stack (estimate.rmse is the weighted RMSE over all views).
bool estimate_brdf_joint(const std::vector<JointView>& views, const ClassModel& model,
    const EstimateOptions& options, Estimate& estimate, std::string& error,
    JointStack* stack = nullptr);

} // namespace merlfit
