// Uncertainty of an estimate (uncertainty.h): class posterior, Laplace
// posterior of the weights on the active set, predicted per-pixel σ.

#include <merlfit/cache.h>
#include <merlfit/uncertainty.h>

#include "solver.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>

namespace merlfit {

namespace {

// Hessian eigenvalues below this fraction of the largest carry no
// information (a pseudo-inverse drops them, as the min-norm solve does).
constexpr double kEigenFloor = 1e-12;

/// The materials `index` of `parent`, in that order (for rendering only the
/// basis images a posterior touches).
class SubsetBasis : public Basis {
public:
    SubsetBasis(const Basis& parent, std::vector<std::size_t> index)
        : m_parent(parent)
        , m_index(std::move(index))
    {
        Digest d;
        d.update(std::string("merlfit-subset-basis"));
        d.update(parent.digest());
        for (std::size_t m : m_index) {
            m_names.push_back(parent.names()[m]);
            d.update_int(int64_t(m));
        }
        m_digest = d.hex();
        m_source = parent.source() + " (subset)";
    }

    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        return check_material(m, error) && m_parent.gather(m_index[m], bins, nbins, out, error);
    }

private:
    const Basis& m_parent;
    std::vector<std::size_t> m_index;
};

} // namespace

std::vector<double> class_probabilities(
    const std::vector<Candidate>& candidates, double observations)
{
    std::vector<double> p(candidates.size(), 0.0);
    if (candidates.empty())
        return p;
    std::size_t best = 0;
    for (std::size_t j = 1; j < candidates.size(); ++j)
        if (candidates[j].error < candidates[best].error)
            best = j;
    int nonzero = 0;
    for (const auto& w : candidates[best].weights)
        for (float v : w)
            nonzero += v != 0.0f ? 1 : 0;
    const double dof = std::max(1.0, observations - nonzero);
    const double t = std::max(1.0, 2.0 * candidates[best].residual_term / dof);
    double sum = 0;
    for (std::size_t j = 0; j < candidates.size(); ++j) {
        double d = (candidates[j].error - candidates[best].error) / t;
        p[j] = std::isfinite(d) ? std::exp(-d) : 0.0;
        sum += p[j];
    }
    for (double& v : p)
        v /= sum; // sum ≥ 1: the best term is exp(0)
    return p;
}

std::string close_classes_warning(const Estimate& estimate)
{
    const std::vector<double>& p = estimate.class_probabilities;
    if (p.size() < 2 || p.size() != estimate.candidates.size())
        return std::string();
    std::vector<std::size_t> order(p.size());
    std::iota(order.begin(), order.end(), std::size_t(0));
    std::sort(
        order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return p[a] > p[b]; });
    const std::size_t a = order[0], b = order[1];
    if (!(p[b] >= kCloseClassRatio * p[a]))
        return std::string();
    std::ostringstream s;
    s.precision(2);
    s << "classes " << estimate.candidates[a].class_name << " (p " << p[a] << ") and "
      << estimate.candidates[b].class_name << " (p " << p[b]
      << ") are close: the class choice is uncertain";
    return s.str();
}

std::size_t WeightPosterior::rank() const
{
    return std::max({factors[0].size(), factors[1].size(), factors[2].size()});
}

bool weight_posterior(const BasisImages& images, const ReflectanceMap& map,
    const Estimate& estimate, const EstimateOptions& options, WeightPosterior& posterior,
    std::string& error)
{
    return weight_posterior({{&images, &map, "map"}}, estimate, options, posterior, error);
}

bool weight_posterior(const std::vector<JointView>& views, const Estimate& estimate,
    const EstimateOptions& options, WeightPosterior& posterior, std::string& error)
{
    posterior = WeightPosterior();
    std::vector<double> alpha;
    if (!view_weights(views, alpha, error)) {
        error = "weight_posterior: " + error;
        return false;
    }
    const std::size_t k3 = views[0].images->brdfs;
    for (int c = 0; c < 3; ++c)
        if (estimate.weights[c].size() != k3) {
            error = "weight_posterior: " + std::to_string(estimate.weights[c].size())
                + " weights for " + std::to_string(k3) + " basis BRDFs";
            return false;
        }
    // Weighted totals, as the joint fit sees them (one view: α = 1).
    double yy_all = 0, pixels = 0;
    for (std::size_t v = 0; v < views.size(); ++v) {
        for (float x : views[v].map->rgb)
            yy_all += alpha[v] * double(x) * x;
        pixels += double(views[v].images->pixels);
    }
    const double noise = std::max(options.noise_sigma, 1e-6);
    const double sigma0 = noise * noise * yy_all / (3.0 * pixels);
    double var_total = 0;
    for (int c = 0; c < 3; ++c) {
        const std::vector<float>& w = estimate.weights[c];
        std::vector<int> act;
        for (std::size_t k = 0; k < k3; ++k)
            if (w[k] != 0.0f)
                act.push_back(int(k));
        const int a = int(act.size());
        posterior.active[c] = a;
        posterior.noise_sigma[c] = std::sqrt(sigma0);
        if (a == 0)
            continue;
        // Weighted residual of this channel and Gram of the active columns.
        double rss = 0;
        std::vector<double> h(std::size_t(a) * a, 0.0);
        for (std::size_t v = 0; v < views.size(); ++v) {
            const BasisImages& img = *views[v].images;
            const std::vector<float>& y = views[v].map->rgb;
            const std::size_t P = img.pixels;
            std::vector<double> fit(P, 0.0);
            for (int i = 0; i < a; ++i) {
                const float* col = img.column(c, std::size_t(act[i]));
                const double wi = w[std::size_t(act[i])];
                for (std::size_t p = 0; p < P; ++p)
                    fit[p] += wi * col[p];
            }
            double r = 0;
            for (std::size_t p = 0; p < P; ++p) {
                double d = fit[p] - y[3 * p + c];
                r += d * d;
            }
            rss += alpha[v] * r;
            for (int i = 0; i < a; ++i)
                for (int j = 0; j <= i; ++j) {
                    const float* x = img.column(c, std::size_t(act[i]));
                    const float* z = img.column(c, std::size_t(act[j]));
                    double s = 0;
                    for (std::size_t p = 0; p < P; ++p)
                        s += double(x[p]) * z[p];
                    h[std::size_t(i) * a + j] += alpha[v] * s;
                }
        }
        for (int i = 0; i < a; ++i)
            for (int j = 0; j < i; ++j)
                h[std::size_t(j) * a + i] = h[std::size_t(i) * a + j];
        double s2 = sigma0;
        if (pixels > a && rss / (pixels - a) > s2)
            s2 = rss / (pixels - a);
        posterior.noise_sigma[c] = std::sqrt(s2);
        const double ridge = estimate.channel[c].ridge;
        for (int i = 0; i < a; ++i)
            h[std::size_t(i) * a + i] += ridge;
        solver::Spectrum spec;
        if (!solver::spectrum(h, a, spec, error)) {
            error = "weight_posterior: channel " + std::string(1, "RGB"[c]) + ": " + error;
            return false;
        }
        const double top = spec.values.empty() ? 0.0 : spec.values.back();
        // Ascending eigenvalues: the least constrained directions come first,
        // the ones that matter most under a light the fit did not see.
        for (int i = 0; i < a && int(posterior.factors[c].size()) < kMaxSigmaFactors; ++i) {
            const double lam = spec.values[std::size_t(i)];
            if (!(lam > kEigenFloor * top))
                continue;
            const double scale = std::sqrt(s2 / lam);
            std::vector<float> f(k3, 0.0f);
            for (int j = 0; j < a; ++j)
                f[std::size_t(act[j])] = float(scale * spec.vectors[std::size_t(i) * a + j]);
            posterior.factors[c].push_back(std::move(f));
            // fᵀG f = s2 (λ − D)/λ: the factor's variance in the re-rendering.
            var_total += s2 * std::max(0.0, lam - ridge) / lam;
        }
    }
    posterior.relative_sigma = yy_all > 0 ? std::sqrt(var_total / yy_all) : 0.0;
    return true;
}

std::vector<float> pixel_sigma(const BasisImages& images, const WeightPosterior& posterior)
{
    const std::size_t P = images.pixels;
    std::vector<double> var(3 * P, 0.0), acc(P);
    for (int c = 0; c < 3; ++c)
        for (const std::vector<float>& f : posterior.factors[c]) {
            std::fill(acc.begin(), acc.end(), 0.0);
            for (std::size_t k = 0; k < images.brdfs && k < f.size(); ++k) {
                if (f[k] == 0.0f)
                    continue;
                const double fk = f[k];
                const float* col = images.column(c, k);
                for (std::size_t p = 0; p < P; ++p)
                    acc[p] += fk * col[p];
            }
            for (std::size_t p = 0; p < P; ++p)
                var[3 * p + c] += acc[p] * acc[p];
        }
    std::vector<float> out(3 * P);
    for (std::size_t i = 0; i < out.size(); ++i)
        out[i] = float(std::sqrt(var[i]));
    return out;
}

bool relit_sigma(const Basis& basis, const WeightPosterior& posterior, const Probe& probe,
    const ReflectanceMap& geometry, const RenderOptions& options, std::vector<float>& sigma,
    std::string& error)
{
    // Materials any factor touches, and the factors over just those.
    std::vector<std::size_t> mats;
    for (std::size_t m = 0; m < basis.materials(); ++m) {
        bool used = false;
        for (int c = 0; c < 3 && !used; ++c)
            for (const auto& f : posterior.factors[c])
                if (f.size() == basis.brdfs()
                    && (f[3 * m] != 0.0f || f[3 * m + 1] != 0.0f || f[3 * m + 2] != 0.0f)) {
                    used = true;
                    break;
                }
        if (used)
            mats.push_back(m);
    }
    if (mats.empty()) {
        sigma.assign(3 * geometry.size(), 0.0f);
        return true;
    }
    WeightPosterior sub;
    for (int c = 0; c < 3; ++c)
        for (const auto& f : posterior.factors[c]) {
            std::vector<float> g(3 * mats.size());
            for (std::size_t i = 0; i < mats.size(); ++i)
                for (int ch = 0; ch < 3; ++ch)
                    g[3 * i + ch] = f[3 * mats[i] + ch];
            sub.factors[c].push_back(std::move(g));
        }
    SubsetBasis subset(basis, mats);
    BasisImages img;
    if (!render_basis_images(subset, probe, geometry, options, img, error)) {
        error = "relit_sigma: " + error;
        return false;
    }
    sigma = pixel_sigma(img, sub);
    return true;
}

bool directional_sigma(const Basis& basis, const WeightPosterior& posterior, const Vec3& to_light,
    double intensity, const ReflectanceMap& geometry, std::vector<float>& sigma, std::string& error,
    int nthreads)
{
    std::vector<double> var(3 * geometry.size(), 0.0);
    for (std::size_t i = 0; i < posterior.rank(); ++i) {
        MixtureWeights w;
        for (int c = 0; c < 3; ++c)
            w[c] = i < posterior.factors[c].size() ? posterior.factors[c][i]
                                                   : std::vector<float>(basis.brdfs(), 0.0f);
        std::vector<float> rgb;
        if (!render_mixture_directional(
                basis, w, to_light, intensity, geometry, rgb, error, nthreads))
            return false;
        for (std::size_t k = 0; k < var.size() && k < rgb.size(); ++k)
            var[k] += double(rgb[k]) * rgb[k];
    }
    sigma.resize(var.size());
    for (std::size_t k = 0; k < var.size(); ++k)
        sigma[k] = float(std::sqrt(var[k]));
    return true;
}

} // namespace merlfit
