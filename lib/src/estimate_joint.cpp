// Joint fit (estimate.h): the normal equations of several (map, probe) views,
// each weighted by its own noise level, summed into one fit problem solved by
// the single-map stages of estimate_problem.h.

#include <merlfit/estimate.h>

#include "estimate_problem.h"

#include <chrono>
#include <cmath>

namespace merlfit {

namespace {

std::string view_label(const std::vector<JointView>& views, std::size_t v)
{
    return "map " + std::to_string(v + 1) + " \"" + views[v].name + "\"";
}

} // namespace

bool view_weights(const std::vector<JointView>& views, std::vector<double>& weights, Error& error)
{
    weights.clear();
    if (views.empty()) {
        error = {ErrorKind::InvalidInput, "estimate_brdf_joint: no map to fit"};
        return false;
    }
    const std::size_t k3 = views[0].images ? views[0].images->brdfs : 0;
    std::vector<double> ms(views.size());
    double yy_all = 0, n_all = 0;
    for (std::size_t v = 0; v < views.size(); ++v) {
        const JointView& jv = views[v];
        if (!jv.images || !jv.map) {
            error = {ErrorKind::InvalidInput,
                "estimate_brdf_joint: " + view_label(views, v) + " has no basis images or values"};
            return false;
        }
        const std::size_t P = jv.images->pixels;
        if (P == 0 || jv.images->brdfs != k3 || jv.map->rgb.size() != 3 * P
            || jv.images->values.size() != 3 * k3 * P) {
            error = {ErrorKind::InvalidInput,
                "estimate_brdf_joint: " + view_label(views, v) + ": "
                    + std::to_string(jv.map->rgb.size() / 3) + " used pixels, basis images of "
                    + std::to_string(P) + " pixels × " + std::to_string(jv.images->brdfs)
                    + " BRDFs (map 1: " + std::to_string(k3) + ")"};
            return false;
        }
        double yy = 0;
        for (float x : jv.map->rgb)
            yy += double(x) * x;
        if (!std::isfinite(yy)) {
            error = {ErrorKind::InvalidInput,
                "estimate_brdf_joint: " + view_label(views, v) + " has non-finite values"};
            return false;
        }
        if (!(yy > 0)) {
            error = {ErrorKind::NoSignal,
                "estimate_brdf_joint: no signal: " + view_label(views, v) + " is black at all "
                    + std::to_string(P) + " used pixels"};
            return false;
        }
        ms[v] = yy / (3.0 * double(P));
        yy_all += yy;
        n_all += 3.0 * double(P);
    }
    const double pooled = yy_all / n_all;
    for (std::size_t v = 0; v < views.size(); ++v)
        weights.push_back(views.size() == 1 ? 1.0 : pooled / ms[v]);
    return true;
}

std::vector<double> view_rmse(const std::vector<JointView>& views, const MixtureWeights& weights)
{
    std::vector<double> out;
    for (const JointView& v : views) {
        std::vector<float> re = rerender(*v.images, weights);
        double num = 0, den = 0;
        for (std::size_t i = 0; i < re.size() && i < v.map->rgb.size(); ++i) {
            double d = double(re[i]) - v.map->rgb[i];
            num += d * d;
            den += double(v.map->rgb[i]) * v.map->rgb[i];
        }
        out.push_back(den > 0 ? std::sqrt(num / den) : 0.0);
    }
    return out;
}

bool estimate_brdf_joint(const std::vector<JointView>& views, const ClassModel& model,
    const EstimateOptions& options, Estimate& estimate, Error& error)
{
    auto t0 = std::chrono::steady_clock::now();
    estimate = Estimate();
    estimate.method = options.method;
    std::vector<double> alpha;
    if (!view_weights(views, alpha, error))
        return false;
    detail::FitProblem sum;
    for (std::size_t v = 0; v < views.size(); ++v) {
        detail::FitProblem one;
        double seconds = 0;
        if (!detail::validate_fit_inputs(*views[v].images, *views[v].map, model, options, error)
            || !detail::build_fit_problem(
                *views[v].images, *views[v].map, options, one, seconds, error)) {
            if (views.size() > 1)
                error.message = view_label(views, v) + ": " + error.message;
            return false;
        }
        estimate.seconds_gram += seconds;
        if (views.size() == 1) {
            sum = std::move(one);
            break;
        }
        const double a = alpha[v];
        if (v == 0) {
            sum.brdfs = one.brdfs;
            sum.lambda = one.lambda;
            for (int c = 0; c < 3; ++c) {
                sum.sys[c].k = one.sys[c].k;
                sum.sys[c].gram.assign(one.sys[c].gram.size(), 0.0);
                sum.sys[c].rhs.assign(one.sys[c].rhs.size(), 0.0);
            }
        }
        sum.pixels += one.pixels;
        sum.sigma2 += a * one.sigma2 * double(one.pixels); // Σ_v α_v σ_v² m_v, averaged below
        for (int c = 0; c < 3; ++c) {
            solver::NormalSystem& s = sum.sys[c];
            for (std::size_t i = 0; i < s.gram.size(); ++i)
                s.gram[i] += a * one.sys[c].gram[i];
            for (std::size_t i = 0; i < s.rhs.size(); ++i)
                s.rhs[i] += a * one.sys[c].rhs[i];
            s.yy += a * one.sys[c].yy;
        }
        sum.yy_all += a * one.yy_all;
        for (const std::string& w : one.warnings)
            sum.warnings.push_back(view_label(views, v) + ": " + w);
    }
    if (views.size() > 1) {
        // Noise per data point of the weighted views: the given relative noise
        // over all views, else each view's own (estimated) noise, averaged.
        if (!std::isnan(options.noise_sigma)) {
            const double sigma = std::max(options.noise_sigma, 1e-6);
            sum.sigma2 = sigma * sigma * sum.yy_all / (3.0 * double(sum.pixels));
        } else {
            sum.sigma2 /= double(sum.pixels);
        }
        sum.noise = std::sqrt(sum.sigma2 * 3.0 * double(sum.pixels) / sum.yy_all);
    }
    if (!detail::solve_fit_problem(sum, model, options, estimate, error))
        return false;
    double num = 0;
    for (std::size_t v = 0; v < views.size(); ++v) {
        std::vector<float> re = rerender(*views[v].images, estimate.weights);
        for (std::size_t i = 0; i < re.size(); ++i) {
            double d = double(re[i]) - views[v].map->rgb[i];
            num += alpha[v] * d * d;
        }
        if (v + 1 == views.size())
            estimate.rerendered = std::move(re);
    }
    estimate.rmse = std::sqrt(num / sum.yy_all);
    estimate.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return true;
}

} // namespace merlfit
