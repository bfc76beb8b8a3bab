// Uncertainty of an estimate (estimate.h, Uncertainty): class posterior, Laplace
// posterior of the weights on the active set, basis jackknife, predicted
// per-pixel σ.

#include <merlfit/estimate.h>

#include "basis_subset.h"
#include "cache.h"
#include "estimate_problem.h"
#include "gram.h"
#include "gram_cache.h"
#include "parallel.h"
#include "random.h"
#include "solver.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <sstream>

namespace merlfit {

namespace {

// Hessian eigenvalues below this fraction of the largest carry no
// information (a pseudo-inverse drops them, as the min-norm solve does).
constexpr double kEigenFloor = 1e-12;
// Gibbs sweeps of the non-negative posterior sample: burn-in, then one
// sample every kThinSweeps (neighbouring sweeps are strongly correlated).
constexpr int kBurnInSweeps = 100;
constexpr int kThinSweeps = 10;
// Materials carrying less of the estimate's image than this are not held
// out by the basis jackknife (their term is that small; it saves solves).
constexpr double kMinJackknifeShare = 0.01;

/// The weighted normal equations of one channel over a member set (members
/// with a black basis image in every view dropped), and the estimate there.
struct ChannelSystem {
    std::vector<int> index; ///< basis BRDF of each unknown
    std::vector<double> gram, rhs, w;
    double rss = 0; ///< weighted ||Y ŵ − y||²
};

bool channel_system(const std::vector<JointView>& views, const std::vector<double>& alpha, int c,
    const std::vector<int>& members, const std::vector<float>& weights, GramCache* grams,
    ChannelSystem& out, std::string& error)
{
    const std::size_t m = members.size();
    std::vector<double> gram(m * m, 0.0), rhs(m, 0.0);
    double rss = 0;
    for (std::size_t v = 0; v < views.size(); ++v) {
        const BasisImages& img = *views[v].images;
        const std::size_t P = img.pixels;
        std::vector<float> cols(m * P);
        for (std::size_t i = 0; i < m; ++i)
            std::copy_n(img.column(c, std::size_t(members[i])), P, cols.data() + i * P);
        std::vector<double> y(P), fit(P, 0.0), g, b;
        for (std::size_t p = 0; p < P; ++p)
            y[p] = views[v].map->rgb[3 * p + std::size_t(c)];
        // The members' block of the fit's Gram matrix when it is still held
        // (every fit of this process keeps its set), else their own.
        if (const auto held = detail::gram_held(img, grams)) {
            const std::vector<double>& full = held->gram[c];
            const std::size_t k3 = img.brdfs;
            g.resize(m * m);
            for (std::size_t i = 0; i < m; ++i)
                for (std::size_t j = 0; j < m; ++j)
                    g[i * m + j] = full[std::size_t(members[i]) * k3 + std::size_t(members[j])];
        } else {
            solver::gram_from_columns(cols.data(), P, int(m), g);
        }
        solver::rhs_from_columns(cols.data(), P, int(m), y.data(), b);
        for (std::size_t i = 0; i < m; ++i) {
            const double wi = weights[std::size_t(members[i])];
            if (wi != 0)
                for (std::size_t p = 0; p < P; ++p)
                    fit[p] += wi * cols[i * P + p];
        }
        double r = 0;
        for (std::size_t p = 0; p < P; ++p)
            r += (fit[p] - y[p]) * (fit[p] - y[p]);
        rss += alpha[v] * r;
        for (std::size_t i = 0; i < m * m; ++i)
            gram[i] += alpha[v] * g[i];
        for (std::size_t i = 0; i < m; ++i)
            rhs[i] += alpha[v] * b[i];
    }
    for (double x : gram)
        if (!std::isfinite(x)) {
            error = "weight_posterior: non-finite basis images of channel "
                + std::string(1, "RGB"[c]);
            return false;
        }
    std::vector<std::size_t> keep;
    for (std::size_t i = 0; i < m; ++i)
        if (gram[i * m + i] > 0)
            keep.push_back(i);
    out = ChannelSystem();
    out.rss = rss;
    const std::size_t k = keep.size();
    out.gram.resize(k * k);
    for (std::size_t i = 0; i < k; ++i) {
        out.index.push_back(members[keep[i]]);
        out.rhs.push_back(rhs[keep[i]]);
        out.w.push_back(weights[std::size_t(members[keep[i]])]);
        for (std::size_t j = 0; j < k; ++j)
            out.gram[i * k + j] = gram[keep[i] * m + keep[j]];
    }
    return true;
}

double quadratic(const std::vector<double>& a, const std::vector<double>& x)
{
    const std::size_t k = x.size();
    double s = 0;
    for (std::size_t i = 0; i < k; ++i) {
        double r = 0;
        for (std::size_t j = 0; j < k; ++j)
            r += a[i * k + j] * x[j];
        s += x[i] * r;
    }
    return s;
}

/// Standard normal conditioned on z ≥ a: rejection from the normal for
/// a ≤ 0.5, else from an exponential (Robert 1995). Seeded (random.h), so σ
/// images are reproducible.
double normal_above(detail::SplitMix64& rng, double a)
{
    if (a <= 0.5) {
        for (;;) {
            double z = rng.normal();
            if (z >= a)
                return z;
        }
    }
    const double lam = 0.5 * (a + std::sqrt(a * a + 4));
    for (;;) {
        double z = a - std::log(rng.uniform()) / lam;
        if (rng.uniform() <= std::exp(-0.5 * (z - lam) * (z - lam)))
            return z;
    }
}

/// Posterior sample of w ≥ 0 under exp(−(wᵀHw − 2bᵀw)/(2σ²)) by Gibbs
/// sweeps (each weight from its truncated-normal conditional), started at the
/// estimate ŵ. Returns (w_s − ŵ)/√S for S samples: factors whose outer
/// products sum to the second moment about ŵ (the spread and the offset of
/// the estimate from the posterior bulk, both of which a relit image shows).
std::vector<std::vector<double>> truncated_sample(const std::vector<double>& h,
    const std::vector<double>& b, const std::vector<double>& w0, double s2, uint64_t seed)
{
    const std::size_t k = w0.size();
    std::vector<double> w = w0, hw(k, 0.0);
    for (std::size_t i = 0; i < k; ++i)
        for (std::size_t j = 0; j < k; ++j)
            hw[i] += h[i * k + j] * w[j];
    detail::SplitMix64 rng(seed);
    std::vector<std::vector<double>> out;
    const double norm = 1.0 / std::sqrt(double(kPosteriorSamples));
    const int sweeps = kBurnInSweeps + kPosteriorSamples * kThinSweeps;
    for (int t = 1; t <= sweeps; ++t) {
        for (std::size_t i = 0; i < k; ++i) {
            const double hii = h[i * k + i];
            const double mean = (b[i] - (hw[i] - hii * w[i])) / hii;
            const double sd = std::sqrt(s2 / hii);
            const double wn = mean + sd * normal_above(rng, -mean / sd);
            const double d = wn - w[i];
            if (d != 0 && std::isfinite(d)) {
                for (std::size_t j = 0; j < k; ++j)
                    hw[j] += d * h[j * k + i];
                w[i] = wn;
            }
        }
        if (t > kBurnInSweeps && (t - kBurnInSweeps) % kThinSweeps == 0) {
            std::vector<double> f(k);
            for (std::size_t i = 0; i < k; ++i)
                f[i] = (w[i] - w0[i]) * norm;
            out.push_back(std::move(f));
        }
    }
    return out;
}

/// Laplace factors of an unconstrained solve: √(σ²/λ_i) v_i for the
/// eigenpairs of H, least constrained first (they matter most under a light
/// the fit did not see), at most kMaxSigmaFactors.
bool laplace_factors(const std::vector<double>& h, double s2, std::vector<std::vector<double>>& out,
    std::string& error)
{
    const int k = int(std::lround(std::sqrt(double(h.size()))));
    solver::Spectrum spec;
    if (!solver::spectrum(h, k, spec, error))
        return false;
    const double top = spec.values.empty() ? 0.0 : spec.values.back();
    for (int i = 0; i < k && int(out.size()) < kMaxSigmaFactors; ++i) {
        const double lam = spec.values[std::size_t(i)];
        if (!(lam > kEigenFloor * top))
            continue;
        const double scale = std::sqrt(s2 / lam);
        std::vector<double> f(static_cast<std::size_t>(k), 0.0);
        for (int j = 0; j < k; ++j)
            f[std::size_t(j)] = scale * spec.vectors[std::size_t(i) * k + j];
        out.push_back(std::move(f));
    }
    return true;
}

/// Share of the estimate's image in channel c carried by each material of
/// the system: Σ over its members of |ŵ_a|·||image_a||, normalised to sum 1.
std::vector<double> material_shares(const ChannelSystem& sys)
{
    const std::size_t k = sys.index.size();
    std::vector<double> share(k, 0.0);
    double sum = 0;
    for (std::size_t a = 0; a < k; ++a) {
        const double v = std::fabs(sys.w[a]) * std::sqrt(sys.gram[a * k + a]);
        for (std::size_t t = 0; t < k; ++t)
            if (sys.index[t] / 3 == sys.index[a] / 3)
                share[t] += v;
        sum += v;
    }
    for (double& v : share)
        v = sum > 0 ? v / sum : 0.0;
    return share;
}

/// Basis jackknife of channel c: each material the estimate is made of held
/// out in turn, its channel-c image fitted from the other materials as the
/// channel's own solve would (w ≥ 0; signed under the lattice rows when
/// `plausible`, else signed with the ridge alone). The
/// error factor e_t − w over the basis BRDFs, scaled so the held-out image
/// has the map's energy and weighted by the material's share of the
/// estimate: its image under any light is the error the estimate would show
/// there were that material missing from the basis — what a material near
/// the basis but not in it shows.
bool jackknife_factors(const ChannelSystem& sys, int c, bool nonneg, bool plausible, double ridge,
    const ClassModel& model, double energy, std::size_t k3, int nthreads,
    std::vector<std::vector<double>>& out, std::string& error)
{
    const std::size_t k = sys.index.size();
    const std::size_t rows = model.lattice.size() / std::max<std::size_t>(k3, 1);
    const std::vector<double> share = material_shares(sys);
    // The lattice rows over all k members, gathered once with their block
    // bounds and shared by every held-out material: its own columns are
    // left out of its system instead (a zero column without a ridge is not
    // an unknown of the solve, so its rows' values there count for nothing).
    const bool with_rows = !nonneg && plausible && rows > 0;
    // The held-out materials, then their solves in parallel (each is
    // independent and single-threaded, so the factors are the same on any
    // thread count), kept in the order of the held-out materials.
    std::vector<std::size_t> targets;
    for (std::size_t t = 0; t < k; ++t) {
        const int target = sys.index[t];
        const double gtt = sys.gram[t * k + t];
        if (target % 3 == c && gtt > 0 && share[t] >= kMinJackknifeShare)
            targets.push_back(t);
    }
    solver::Inequalities all_rows;
    if (with_rows && !targets.empty()) {
        all_rows.rows = int(rows);
        all_rows.values.resize(rows * k);
        for (std::size_t b = 0; b < rows; ++b)
            for (std::size_t a = 0; a < k; ++a)
                all_rows.values[b * k + a] = model.lattice[b * k3 + std::size_t(sys.index[a])];
        solver::bound_blocks(all_rows);
    }
    std::vector<std::vector<double>> factors(targets.size());
    std::vector<std::string> errors(targets.size());
    std::vector<char> solved(targets.size(), 0);
    detail::parallel_for_each(targets.size(), nthreads, [&](std::size_t n, int) {
        const std::size_t t = targets[n];
        const int target = sys.index[t];
        const double gtt = sys.gram[t * k + t];
        // The members of other materials fit the held-out image; the held-out
        // material's own columns are zero, without a ridge.
        std::vector<char> rest(k, 0);
        bool any = false;
        for (std::size_t a = 0; a < k; ++a) {
            rest[a] = sys.index[a] / 3 != target / 3;
            any = any || rest[a];
        }
        solved[n] = !any; // nothing to fit it from: no factor
        if (!any)
            return;
        solver::NormalSystem ns;
        ns.k = int(k);
        ns.yy = gtt;
        ns.gram.assign(k * k, 0.0);
        ns.rhs.assign(k, 0.0);
        solver::Regulariser reg;
        reg.diag.assign(k, 0.0);
        for (std::size_t i = 0; i < k; ++i) {
            if (!rest[i])
                continue;
            ns.rhs[i] = sys.gram[i * k + t];
            reg.diag[i] = ridge;
            for (std::size_t j = 0; j < k; ++j)
                if (rest[j])
                    ns.gram[i * k + j] = sys.gram[i * k + j];
        }
        std::vector<double> w;
        solver::SolveReport rep;
        std::string& e = errors[n];
        bool ok = true;
        if (nonneg)
            ok = solver::solve_nonnegative(ns, reg, w, rep, e);
        else if (with_rows)
            ok = solver::solve_constrained(ns, reg, all_rows, w, rep, e);
        else
            ok = solver::solve_regularised(ns, reg, w, rep, e);
        if (!ok)
            return;
        solved[n] = 1;
        const double s = std::sqrt(share[t] * energy / gtt);
        std::vector<double>& f = factors[n];
        f.assign(k, 0.0);
        f[t] = s;
        for (std::size_t i = 0; i < k; ++i)
            if (rest[i])
                f[i] = -s * w[i];
    });
    for (std::size_t n = 0; n < targets.size(); ++n) {
        if (!solved[n]) {
            error = errors[n];
            return false;
        }
        if (!factors[n].empty())
            out.push_back(std::move(factors[n]));
    }
    return true;
}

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

namespace {

/// Σ_v α_v Σ_p y_vc(p)²: the weighted energy of channel c over the views.
double channel_energy(const std::vector<JointView>& views, const std::vector<double>& alpha, int c)
{
    double yy = 0;
    for (std::size_t v = 0; v < views.size(); ++v) {
        const std::vector<float>& rgb = views[v].map->rgb;
        for (std::size_t i = std::size_t(c); i < rgb.size(); i += 3)
            yy += alpha[v] * double(rgb[i]) * rgb[i];
    }
    return yy;
}

} // namespace

bool weight_posterior(const BasisImages& images, const ReflectanceMap& map,
    const Estimate& estimate, const ClassModel& model, const EstimateOptions& options,
    WeightPosterior& posterior, std::string& error)
{
    return weight_posterior({{&images, &map, "map"}}, estimate, model, options, posterior, error);
}

bool weight_posterior(const std::vector<JointView>& views, const Estimate& estimate,
    const ClassModel& model, const EstimateOptions& options, WeightPosterior& posterior,
    std::string& error)
{
    posterior = WeightPosterior();
    std::vector<double> alpha;
    Error why;
    if (!view_weights(views, alpha, why)) {
        error = "weight_posterior: " + why.message;
        return false;
    }
    const std::size_t k3 = views[0].images->brdfs;
    for (int c = 0; c < 3; ++c)
        if (estimate.weights[c].size() != k3) {
            error = "weight_posterior: " + std::to_string(estimate.weights[c].size())
                + " weights for " + std::to_string(k3) + " basis BRDFs";
            return false;
        }
    const bool classes = estimate.method == EstimateMethod::Classes;
    if (classes
        && (estimate.class_index < 0
            || std::size_t(estimate.class_index) >= model.classes.size())) {
        error = "weight_posterior: class " + std::to_string(estimate.class_index)
            + " is not in the class model (" + std::to_string(model.classes.size()) + " classes)";
        return false;
    }
    std::vector<int> members;
    if (classes) {
        const auto& own = model.classes[std::size_t(estimate.class_index)].members;
        members = options.whole_materials ? detail::material_closure(own, k3) : own;
    } else {
        for (std::size_t k = 0; k < k3; ++k)
            members.push_back(int(k));
    }
    // Per channel: the class solve may have kept its signed alternative ("qp").
    auto nonneg = [&](int c) {
        return classes ? estimate.channel[c].path.compare(0, 4, "nnls") == 0
                       : estimate.method == EstimateMethod::Nnls;
    };
    // Weighted totals, as the joint fit sees them (one view: α = 1).
    double yy_all = 0, pixels = 0;
    for (std::size_t v = 0; v < views.size(); ++v) {
        for (float x : views[v].map->rgb)
            yy_all += alpha[v] * double(x) * x;
        pixels += double(views[v].images->pixels);
    }
    // The relative noise the fit used: given, else the one estimated from the maps.
    const double rel = std::isnan(options.noise_sigma) ? estimate.noise : options.noise_sigma;
    const double noise = std::isfinite(rel) ? std::max(rel, 1e-6) : 0.01;
    const double sigma0 = noise * noise * yy_all / (3.0 * pixels);
    double var_total = 0;
    for (int c = 0; c < 3; ++c) {
        posterior.mean[c] = estimate.weights[c];
        posterior.noise_sigma[c] = std::sqrt(sigma0);
        ChannelSystem sys;
        if (!channel_system(
                views, alpha, c, members, estimate.weights[c], options.gram_cache, sys, error))
            return false;
        const int k = int(sys.index.size());
        posterior.active[c] = k;
        if (k == 0)
            continue;
        int p = 0;
        for (double x : sys.w)
            p += x != 0 ? 1 : 0;
        double s2 = sigma0;
        if (pixels > p && sys.rss / (pixels - p) > s2)
            s2 = sys.rss / (pixels - p);
        posterior.noise_sigma[c] = std::sqrt(s2);
        const double yy_c = channel_energy(views, alpha, c);
        if (yy_c > 0 && s2 > sigma0) {
            posterior.misfit[c] = std::sqrt((s2 - sigma0) * pixels / yy_c);
            var_total += kMisfitScale * kMisfitScale * (s2 - sigma0) * pixels;
        }
        std::vector<double> h = sys.gram;
        const double ridge = estimate.channel[c].ridge;
        for (int i = 0; i < k; ++i)
            h[std::size_t(i) * k + i] += ridge;
        std::vector<std::vector<double>> f;
        if (nonneg(c))
            f = truncated_sample(h, sys.rhs, sys.w, s2, 0x6a09e667f3bcc908ull + uint64_t(c));
        else if (!laplace_factors(h, s2, f, error)) {
            error = "weight_posterior: channel " + std::string(1, "RGB"[c]) + ": " + error;
            return false;
        }
        std::vector<std::vector<double>> jk;
        if (!jackknife_factors(sys, c, nonneg(c), classes && options.plausible, ridge, model, yy_c,
                k3, options.nthreads, jk, error)) {
            error
                = "weight_posterior: channel " + std::string(1, "RGB"[c]) + ", jackknife: " + error;
            return false;
        }
        // Both sets over the 3n basis BRDFs, and their variance in the re-rendering.
        auto keep = [&](const std::vector<std::vector<double>>& set, double scale,
                        std::vector<std::vector<float>>& dst) {
            for (const std::vector<double>& x : set) {
                std::vector<float> full(k3, 0.0f);
                for (int i = 0; i < k; ++i)
                    full[std::size_t(sys.index[std::size_t(i)])] = float(x[std::size_t(i)]);
                dst.push_back(std::move(full));
                var_total += scale * scale * quadratic(sys.gram, x);
            }
        };
        keep(f, 1.0, posterior.factors[c]);
        keep(jk, kJackknifeScale, posterior.jackknife[c]);
    }
    posterior.relative_sigma = yy_all > 0 ? std::sqrt(var_total / yy_all) : 0.0;
    return true;
}

std::vector<float> pixel_sigma(const BasisImages& images, const WeightPosterior& posterior,
    double misfit_scale, double jackknife_scale)
{
    const std::size_t P = images.pixels;
    std::vector<double> var(3 * P, 0.0);
    // Per channel the weight vectors and the scale² of their squared images.
    struct Term {
        const std::vector<float>* f;
        double scale2;
    };
    std::array<std::vector<Term>, 3> terms;
    const double j2 = jackknife_scale * jackknife_scale;
    for (int c = 0; c < 3; ++c) {
        for (const std::vector<float>& f : posterior.factors[c])
            terms[c].push_back({&f, 1.0});
        if (j2 > 0)
            for (const std::vector<float>& f : posterior.jackknife[c])
                terms[c].push_back({&f, j2});
        const double e = misfit_scale * posterior.misfit[c];
        if (e > 0)
            terms[c].push_back({&posterior.mean[c], e * e});
    }
    // Blocks of pixels in parallel, every term's image of a block at once:
    // each basis column's block is read once for all terms (per term, a pass
    // over all 3n columns read the 46 MB of basis images again), and every
    // pixel's sums run in the same order as one term at a time.
    constexpr std::size_t kBlockPixels = 512;
    detail::parallel_for_chunks(P, kBlockPixels, 0, [&](std::size_t p0, std::size_t p1) {
        const std::size_t n = p1 - p0;
        std::vector<double> acc;
        for (int c = 0; c < 3; ++c) {
            const std::vector<Term>& ts = terms[std::size_t(c)];
            acc.assign(ts.size() * n, 0.0); // acc[t·n + q]: term t at pixel p0 + q
            for (std::size_t k = 0; k < images.brdfs; ++k) {
                const float* col = images.column(c, k) + p0;
                for (std::size_t t = 0; t < ts.size(); ++t) {
                    const std::vector<float>& f = *ts[t].f;
                    if (k >= f.size() || f[k] == 0.0f)
                        continue;
                    const double fk = f[k];
                    double* a = acc.data() + t * n;
                    for (std::size_t q = 0; q < n; ++q)
                        a[q] += fk * col[q];
                }
            }
            for (std::size_t t = 0; t < ts.size(); ++t) {
                const double* a = acc.data() + t * n;
                for (std::size_t q = 0; q < n; ++q)
                    var[3 * (p0 + q) + std::size_t(c)] += ts[t].scale2 * a[q] * a[q];
            }
        }
    });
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
        auto touches = [&](const std::vector<float>& f) {
            return f.size() == basis.brdfs()
                && (f[3 * m] != 0.0f || f[3 * m + 1] != 0.0f || f[3 * m + 2] != 0.0f);
        };
        bool used = false;
        for (int c = 0; c < 3 && !used; ++c) {
            used = posterior.misfit[c] > 0 && touches(posterior.mean[c]);
            for (const auto& f : posterior.factors[c])
                used = used || touches(f);
            for (const auto& f : posterior.jackknife[c])
                used = used || touches(f);
        }
        if (used)
            mats.push_back(m);
    }
    if (mats.empty()) {
        sigma.assign(3 * geometry.size(), 0.0f);
        return true;
    }
    auto restrict = [&](const std::vector<float>& f) {
        std::vector<float> g(3 * mats.size(), 0.0f);
        if (f.size() == basis.brdfs())
            for (std::size_t i = 0; i < mats.size(); ++i)
                for (int ch = 0; ch < 3; ++ch)
                    g[3 * i + ch] = f[3 * mats[i] + ch];
        return g;
    };
    WeightPosterior sub;
    for (int c = 0; c < 3; ++c) {
        for (const auto& f : posterior.factors[c])
            sub.factors[c].push_back(restrict(f));
        for (const auto& f : posterior.jackknife[c])
            sub.jackknife[c].push_back(restrict(f));
        sub.mean[c] = restrict(posterior.mean[c]);
        sub.misfit[c] = posterior.misfit[c];
    }
    // Only the materials the posterior touches; `basis` outlives the render,
    // so the subset does not own it.
    const std::shared_ptr<Basis> subset = detail::subset_basis(
        std::shared_ptr<const Basis>(std::shared_ptr<const Basis>(), &basis), mats);
    BasisImages img;
    if (!render_basis_images(*subset, probe, geometry, options, img, error)) {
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
    const std::vector<float> none(basis.brdfs(), 0.0f);
    // Adds the squared render of w[c] × scale[c] to var.
    auto add_render = [&](const MixtureWeights& w, const double scale[3]) {
        std::vector<float> rgb;
        if (!render_mixture_directional(
                basis, w, to_light, intensity, geometry, rgb, error, nthreads))
            return false;
        for (std::size_t k = 0; k < var.size() && k < rgb.size(); ++k)
            var[k] += scale[k % 3] * scale[k % 3] * double(rgb[k]) * rgb[k];
        return true;
    };
    // One render per factor index (its R, G, B channels at once), × s.
    using Factors = std::array<std::vector<std::vector<float>>, 3>;
    auto add_factors = [&](const Factors& set, double s) {
        const double scales[3] = {s, s, s};
        const std::size_t n = std::max({set[0].size(), set[1].size(), set[2].size()});
        for (std::size_t i = 0; i < n; ++i) {
            MixtureWeights w;
            for (int c = 0; c < 3; ++c)
                w[c] = i < set[c].size() ? set[c][i] : none;
            if (!add_render(w, scales))
                return false;
        }
        return true;
    };
    if (!add_factors(posterior.factors, 1.0)
        || (kJackknifeScale > 0 && !add_factors(posterior.jackknife, kJackknifeScale)))
        return false;
    double scale[3];
    MixtureWeights mean;
    for (int c = 0; c < 3; ++c) {
        scale[c] = kMisfitScale * posterior.misfit[c];
        mean[c] = posterior.mean[c].size() == basis.brdfs() ? posterior.mean[c] : none;
    }
    if ((scale[0] > 0 || scale[1] > 0 || scale[2] > 0) && !add_render(mean, scale))
        return false;
    sigma.resize(var.size());
    for (std::size_t k = 0; k < var.size(); ++k)
        sigma[k] = float(std::sqrt(var[k]));
    return true;
}

bool append_sigma_channels(const OIIO::ImageBuf& image, const ReflectanceMap& geometry,
    const std::vector<float>& sigma, OIIO::ImageBuf& out, std::string& error)
{
    const OIIO::ImageSpec& in = image.spec();
    const int w = geometry.width;
    if (in.width != w || in.height != w || in.nchannels < 1
        || sigma.size() != 3 * geometry.size()) {
        error = "append_sigma_channels: image " + std::to_string(in.width) + "x"
            + std::to_string(in.height) + " with " + std::to_string(in.nchannels)
            + " channels, map " + std::to_string(w) + "x" + std::to_string(w) + " with "
            + std::to_string(geometry.size()) + " used pixels, " + std::to_string(sigma.size())
            + " sigma values";
        return false;
    }
    const int nc = in.nchannels;
    std::vector<float> px(std::size_t(w) * w * std::size_t(nc));
    image.get_pixels(OIIO::ROI(0, w, 0, w, 0, 1, 0, nc), OIIO::TypeDesc::FLOAT, px.data());
    OIIO::ImageSpec spec = in;
    spec.set_format(OIIO::TypeDesc::FLOAT);
    spec.channelformats.clear();
    spec.nchannels = nc + 3;
    for (const char* name : kSigmaChannels)
        spec.channelnames.push_back(name);
    std::vector<float> all(std::size_t(w) * w * std::size_t(nc + 3), 0.0f);
    for (std::size_t i = 0; i < std::size_t(w) * w; ++i)
        std::copy_n(&px[i * std::size_t(nc)], nc, &all[i * std::size_t(nc + 3)]);
    for (std::size_t p = 0; p < geometry.size(); ++p)
        for (int c = 0; c < 3; ++c)
            all[std::size_t(geometry.pixels[p]) * std::size_t(nc + 3) + std::size_t(nc + c)]
                = sigma[3 * p + std::size_t(c)];
    out.reset(spec);
    if (!out.set_pixels(
            OIIO::ROI(0, w, 0, w, 0, 1, 0, nc + 3), OIIO::TypeDesc::FLOAT, all.data())) {
        error = "append_sigma_channels: " + out.geterror();
        return false;
    }
    return true;
}

} // namespace merlfit
