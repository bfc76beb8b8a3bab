// Estimation (estimate.h): per-class regularised solve and MAP selection,
// baselines, and the numerical safeguards around them.
//
// For observed channel c the data are y_c (used pixels) and the basis images
// Y_c (pixels × 3n). Everything works on the Gram form: G_c = Y_cᵀY_c is
// computed once per set of basis images (kept in memory, and on disk when a
// cache directory is given, keyed by BasisImages::digest); per map only
// b_c = Y_cᵀy_c and yy_c are new.
//
// Class j: its members M are, by default, every channel of every material
// with a channel assigned to j (whole materials: the R channel of a red
// plastic is best explained by the R, G and B channels of the other
// plastics, which a per-channel clustering scatters over classes); with
// whole_materials = false, only the assigned single-channel BRDFs (the
// paper's recipe). For channel c:
//   min_w ||Y_M w − y||² + λ_eff/Σ_j² · ||w − μ_j||²   (w ≥ 0 by default)
//   μ_j  = β·1 on M with β = 1ᵀb_M / 1ᵀG_M 1 (≥ 0): the class-mean BRDF
//          (1/|M|)Σ_M ρ_k scaled by its best least-squares fit to y, so the
//          prior follows the map's exposure;
//   Σ_j² = (1/|M|)(1 − 1/|M|), floored at 1/(2|M|): the variance of one
//          coefficient over the members seen as indicator weight vectors
//          (weights are dimensionless multipliers of basis BRDFs);
//   λ_eff = λ · median_k∈M G_kk: relative to the median squared norm of the
//          members' basis images (robust to a few mirror-bright columns), so
//          probe and map scaled together leave the weights unchanged and
//          map × s gives weights × s. Members with a black basis image are
//          left out (weight 0).
// λ is the user's, kDefaultLambda, or chosen per class and channel by GCV.
// Signed alternative (signed_alternative, default): each channel is also
// solved with signed weights at λ = kSignedLambda (the paper's), the mixture
// BRDF kept ≥ 0 at the class model's lattice bins (solver::solve_constrained:
// plausible without w ≥ 0) and the members from other channels of the class's
// materials damped toward 0 (ridge × kForeignRidge); of the two solves the
// one with the smaller Akaike criterion RSS/σ² + 2·dof is kept (dof: positive
// weights, or tr((G + D)⁻¹G)); the signed solve is skipped where its 2·dof
// alone reaches the non-negative one's criterion (RSS ≥ 0). The lattice rows
// over a class's members are built once for its three channels. Measured: the
// sparse non-negative solve wins on the synthetic set (mixtures of analytic
// lobes with exact copies), the signed one on measured materials, whose clear
// coats no non-negative mix has.
// Sparse early stop (sparse_stop, default Akaike): the Lawson–Hanson active
// set enters one member per outer iteration; of the iterates on that path
// (supports of p positive weights, p growing) the one with the smallest
//   IC = m·log(F/m) + c·p   (m used pixels; c = 2 Akaike, c = log m Bayesian)
// is kept, F the solve's objective RSS + λ-term (≈ RSS at the default λ; as
// λ → ∞ only the full support reaches μ_j, so the limit stays μ_j). Without
// noise RSS keeps falling by orders of magnitude and the full optimum wins;
// with noise, members that only explain noise lower m·log F by about one
// each, less than c, and stay at zero. Akaike's criterion estimates the
// prediction error (asymptotically leave-one-out), which is what relighting
// needs; Bayesian's selects sparser supports. Measured (bench_accuracy, 100
// materials, 1% noise) the Akaike stop is what makes the class solve beat
// NNLS on both the relit and the BRDF-space error, also over the held-out
// materials without an exact scaled copy in the basis.
// Selection error of candidate j (smaller is better):
//   E_j = Σ_c ||Y_c w_c − y_c||² / (2σ²) + Σ_c P(z(w_c)) − log π_j,
//   σ = noise_sigma × RMS of the map values, z = projection·w + offset, and
//   P the negative log density of the mixture (or of component j).

#include <merlfit/estimate.h>

#include "cache.h"
#include "estimate_problem.h"
#include "gram.h"
#include "gram_cache.h"
#include "parallel.h"
#include "solver.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include <algorithm>
#include <atomic>
#include <cfloat>
#include <chrono>
#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>

namespace merlfit {

namespace {

using detail::FitProblem;
using detail::gram_for;
using detail::GramSet;

// Residuals below this fraction of ||y||² are round-off (float maps, Gram
// form): the early stop (AIC or BIC) treats them as equal, so it does not
// chase noise in the last digits (which would break the invariance to probe
// scale).
constexpr double kRssFloor = 1e-12;
constexpr double kLambdaLo = 1e-9, kLambdaHi = 1e3; // GCV search range (relative)
// Ridge factor of the foreign members of a signed class solve (ridge_for):
// measured on the neural-BRDF set, 1000 keeps the BRDF error of per-channel
// classes and the relit error of whole materials.
constexpr double kForeignRidge = 1000;

std::string fmt(double v)
{
    std::ostringstream s;
    s.precision(3);
    s << v;
    return s.str();
}

const char* channel_name(int c) { return c == 0 ? "R" : c == 1 ? "G" : "B"; }

std::vector<double> reduced(const ClassModel& model, const std::vector<float>& w)
{
    const int N = model.dims;
    const std::size_t k = w.size();
    std::vector<double> z(N, 0.0);
    for (int i = 0; i < N; ++i) {
        double s = model.offset.empty() ? 0.0 : model.offset[i];
        const double* row = model.projection.data() + std::size_t(i) * k;
        for (std::size_t j = 0; j < k; ++j)
            s += row[j] * w[j];
        z[i] = s;
    }
    return z;
}

struct Solved {
    std::vector<double> w;
    ChannelSolve info;
    bool fell_back = false;
    int rank = 0, k = 0;
};

/// How one member subset of one channel is solved.
struct SubsetSolve {
    bool use_prior = false; ///< ridge toward the class-mean prior μ_j (else toward 0)
    bool nonnegative = false;
    SparseStop stop = SparseStop::None; ///< early stop on the non-negative path
    double lambda = 0; ///< relative λ
    bool lambda_auto = false; ///< λ by GCV instead
    double noise2 = 0; ///< noise variance per data point (absolute), for the early stop
    /// Rows of ClassModel::lattice over the members (lattice_rows, built
    /// once per class): they stay ≥ 0 in a plausible signed solve; null:
    /// no such constraint.
    const solver::Inequalities* lattice = nullptr;
    /// The class's own members (sorted): the others are foreign (see ridge_for).
    const std::vector<int>* own = nullptr;
    /// With `nonnegative`: also the signed solve at `signed_lambda`, the one
    /// with the smaller Akaike criterion kept.
    bool signed_alternative = false;
    double signed_lambda = 0;
};

/// Rows of a row-major table of `values` (`columns` per row) over the columns
/// `idx`: the plausibility lattice over a class's members, or those rows over
/// a channel's informative members.
template <class T>
solver::Inequalities lattice_rows(
    const std::vector<T>& values, std::size_t columns, const std::vector<int>& idx)
{
    solver::Inequalities q;
    q.rows = columns ? int(values.size() / columns) : 0;
    q.values.resize(std::size_t(q.rows) * idx.size());
    for (std::size_t b = 0; b < std::size_t(q.rows); ++b)
        for (std::size_t a = 0; a < idx.size(); ++a)
            q.values[b * idx.size() + a] = values[b * columns + std::size_t(idx[a])];
    // Bounds of blocks of rows: a scan skips the blocks that hold (most of
    // them: the mixture is well inside the lattice's cone).
    solver::bound_blocks(q);
    return q;
}

/// The lattice rows over a class's `members` (k3 basis BRDFs), from the Gram
/// set's cache when there is one: they depend on the class model alone, and
/// copying them costs more than a solve. `lattice_key` is a digest of the
/// lattice's values (lattice_digest).
std::shared_ptr<const solver::Inequalities> class_lattice_rows(GramSet* gs,
    const std::string& lattice_key, const ClassModel& model, std::size_t k3,
    const std::vector<int>& members)
{
    auto make = [&]() { return lattice_rows(model.lattice, k3, members); };
    if (!gs)
        return std::make_shared<const solver::Inequalities>(make());
    std::string key = lattice_key;
    key.append(reinterpret_cast<const char*>(members.data()), members.size() * sizeof(int));
    return gs->lattice_rows(key, make);
}

/// A class model's lattice is named by its values, hashed in kLatticePieces
/// pieces on every worker (reading the lattice is the cost of each map's
/// look-up): lattice_piece(i) for each i, the hex digests joined in order.
constexpr std::size_t kLatticePieces = 4;

std::string lattice_piece(const ClassModel& model, std::size_t i)
{
    const std::size_t n = model.lattice.size(), per = (n + kLatticePieces - 1) / kLatticePieces;
    const std::size_t b = std::min(n, i * per), e = std::min(n, b + per);
    Digest d;
    d.update(std::string("merlfit-class-lattice"));
    d.update_values(model.assignment.size(), i, b, e);
    d.update(model.lattice.data() + b, (e - b) * sizeof(float));
    return d.hex();
}

/// The members with a non-black basis image (the others carry no information
/// and keep weight 0), their system, and the scale of λ.
struct Informative {
    std::vector<int> idx; ///< basis BRDF indices
    std::vector<std::size_t> pos; ///< their positions in the member list
    solver::NormalSystem sub;
    double scale = 0; ///< median squared norm of their basis images
};

Informative informative_members(const solver::NormalSystem& full, const std::vector<int>& members)
{
    Informative in;
    std::vector<double> diag;
    for (std::size_t a = 0; a < members.size(); ++a) {
        double g = full.gram[std::size_t(members[a]) * full.k + members[a]];
        if (g > 0) {
            in.idx.push_back(members[a]);
            in.pos.push_back(a);
            diag.push_back(g);
        }
    }
    if (in.idx.empty())
        return in;
    in.sub = solver::restrict_system(full, in.idx);
    // Median, robust to a few very bright columns (e.g. mirror peaks).
    std::nth_element(diag.begin(), diag.begin() + diag.size() / 2, diag.end());
    in.scale = diag[diag.size() / 2];
    return in;
}

/// Class prior of a subset: mean μ = β·1 with β the best non-negative fit of
/// the class-mean BRDF; returns Σ_j² (1 without a prior).
double class_prior(const solver::NormalSystem& sub, solver::Regulariser& reg)
{
    const int k = sub.k;
    double sb = 0, sg = 0;
    for (int i = 0; i < k; ++i) {
        sb += sub.rhs[i];
        for (int j = 0; j < k; ++j)
            sg += sub.gram[std::size_t(i) * k + j];
    }
    double beta = sg > 0 ? std::max(0.0, sb / sg) : 0.0;
    reg.mean.assign(std::size_t(k), beta);
    return std::max((1.0 / k) * (1.0 - 1.0 / k), 0.5 / k);
}

/// Spectrum of a member block, from the Gram set's cache when there is one.
std::shared_ptr<const solver::Spectrum> block_spectrum(GramSet* gs, int c,
    const std::vector<int>& idx, const solver::NormalSystem& sub, std::string& error)
{
    if (gs)
        return gs->spectrum(c, idx, sub, error);
    auto s = std::make_shared<solver::Spectrum>();
    if (!solver::spectrum(sub.gram, sub.k, *s, error))
        return nullptr;
    return s;
}

/// Relative λ minimising GCV for the ridge toward reg.mean.
bool gcv_lambda(GramSet* gs, int c, const Informative& in, const solver::Regulariser& reg,
    double sigma2, double pixels, double& lambda, std::string& error)
{
    const solver::NormalSystem& sub = in.sub;
    const int k = sub.k;
    std::vector<double> g = sub.rhs;
    double r0 = sub.yy;
    if (!reg.mean.empty()) {
        // g = b − Gμ, r0 = ||y − Yμ||² = yy − 2μᵀb + μᵀGμ.
        double mub = 0, mgm = 0;
        for (int i = 0; i < k; ++i) {
            double gm = 0;
            for (int j = 0; j < k; ++j)
                gm += sub.gram[std::size_t(i) * k + j] * reg.mean[j];
            g[i] -= gm;
            mub += reg.mean[i] * sub.rhs[i];
            mgm += reg.mean[i] * gm;
        }
        r0 = std::max(0.0, sub.yy - 2 * mub + mgm);
    }
    auto spec = block_spectrum(gs, c, in.idx, sub, error);
    if (!spec)
        return false;
    const double unit = in.scale / sigma2;
    double t = solver::gcv_ridge(*spec, g, r0, pixels, kLambdaLo * unit, kLambdaHi * unit);
    lambda = t / unit;
    return true;
}

/// Early stop on the active-set path where the information criterion
/// F/σ² + c·p is smallest (F the objective, σ² the map's noise variance,
/// p positive weights; c = 2 Akaike/Mallows, c = log m Bayesian): a member
/// enters while it lowers F by more than c·σ², whatever the model error left.
std::vector<double> early_stop(const solver::NormalSystem& sub, const solver::Regulariser& reg,
    const std::vector<std::vector<double>>& path, SparseStop stop, double pixels, double noise2)
{
    const double per = stop == SparseStop::Bic ? std::log(pixels) : 2.0;
    const double s2 = std::max(noise2, kRssFloor * sub.yy / pixels);
    auto crit = [&](double f, int p) { return f / s2 + per * p; };
    std::vector<double> zero(std::size_t(sub.k), 0.0);
    double best = crit(solver::objective(sub, reg, zero), 0);
    int arg = -1;
    for (std::size_t t = 0; t < path.size(); ++t) {
        int p = 0;
        for (double v : path[t])
            p += v > 0 ? 1 : 0;
        double cr = crit(solver::objective(sub, reg, path[t]), p);
        if (cr < best) {
            best = cr;
            arg = int(t);
        }
    }
    return arg < 0 ? zero : path[std::size_t(arg)];
}

/// Scale-invariant tie-break among parallel members (cosine > 1 − 1e-9 in
/// the Gram: exact or near copies up to a factor, e.g. Lambertian channels):
/// their images are s_a·u, so the data fix only T = Σ s_a w_a, and which
/// copy the solver used depends on rounding. Where the ridge is negligible
/// (d_a < 1e-6 s_a², the default λ) the whole of T goes to the group's first
/// member (sparse, ≥ 0 whenever T is); else the split is the ridge's own
/// optimum, min Σ (w_a − μ_a)² subject to Σ s_a w_a = T (and w ≥ 0):
/// w_a = μ_a + ν s_a (clamped at 0), ν solving the constraint. Both are the
/// same under any scaling of probe and map.
void split_parallel_members(const solver::NormalSystem& sub, const solver::Regulariser& reg,
    bool nonneg, std::vector<double>& w)
{
    const int k = sub.k;
    auto gram = [&](int a, int b) { return sub.gram[std::size_t(a) * k + b]; };
    std::vector<char> done(std::size_t(k), 0);
    for (int a = 0; a < k; ++a) {
        if (done[a])
            continue;
        std::vector<int> g{a};
        for (int b = a + 1; b < k; ++b)
            if (!done[b] && gram(a, b) > 0
                && gram(a, b) >= (1 - 1e-9) * std::sqrt(gram(a, a) * gram(b, b))) {
                g.push_back(b);
                done[b] = 1;
            }
        if (g.size() < 2)
            continue;
        std::vector<double> sv, mu;
        double t = 0, s2max = 0;
        bool negligible = reg.diag.empty();
        for (int m : g) {
            sv.push_back(std::sqrt(gram(m, m)));
            mu.push_back(reg.mean.empty() ? 0.0 : reg.mean[std::size_t(m)]);
            t += sv.back() * w[std::size_t(m)];
            s2max = std::max(s2max, gram(m, m));
            negligible = negligible || reg.diag[std::size_t(m)] < 1e-6 * gram(m, m);
        }
        if (negligible) {
            for (std::size_t i = 0; i < g.size(); ++i)
                w[std::size_t(g[i])] = i == 0 ? t / sv[0] : 0.0;
            continue;
        }
        auto split = [&](double nu, std::size_t i) {
            double v = mu[i] + nu * sv[i];
            return nonneg ? std::max(v, 0.0) : v;
        };
        auto total = [&](double nu) {
            double s = 0;
            for (std::size_t i = 0; i < g.size(); ++i)
                s += sv[i] * split(nu, i);
            return s;
        };
        // total(ν) is non-decreasing: bracket and bisect (exact when signed).
        double ss = 0, smu = 0;
        for (std::size_t i = 0; i < g.size(); ++i) {
            ss += sv[i] * sv[i];
            smu += sv[i] * mu[i];
        }
        double nu = (t - smu) / ss;
        if (nonneg && std::abs(total(nu) - t) > 1e-12 * std::max(std::abs(t), 1e-300)) {
            double lo = nu, hi = nu, step = std::abs(nu) + 1.0 / std::sqrt(ss);
            while (total(lo) > t)
                lo -= (step *= 2);
            step = std::abs(nu) + 1.0 / std::sqrt(ss);
            while (total(hi) < t)
                hi += (step *= 2);
            for (int it = 0; it < 200; ++it) {
                double mid = 0.5 * (lo + hi);
                (total(mid) < t ? lo : hi) = mid;
            }
            nu = 0.5 * (lo + hi);
        }
        for (std::size_t i = 0; i < g.size(); ++i)
            w[std::size_t(g[i])] = split(nu, i);
    }
}

/// One solve of a subset: its weights, report and regulariser.
struct Attempt {
    std::vector<double> w;
    solver::SolveReport rep;
    solver::Regulariser reg;
    double lambda = 0;
    bool nonneg = false, plausible = false;
};

/// The ridge of one solve (see the top): D = λ_eff/Σ_j² toward the class
/// prior; `foreign` members (other channels of the class's materials, in a
/// signed solve) get kForeignRidge × D toward 0, so they only correct what
/// the class's own members cannot fit.
solver::Regulariser ridge_for(const Informative& in, const solver::Regulariser& prior,
    double sigma2, double lam, const std::vector<char>& foreign)
{
    solver::Regulariser reg = prior;
    if (!(lam > 0 && in.scale > 0)) {
        reg.mean.clear();
        return reg;
    }
    reg.diag.assign(std::size_t(in.sub.k), lam * in.scale / sigma2);
    for (std::size_t a = 0; a < foreign.size(); ++a)
        if (foreign[a]) {
            reg.diag[a] *= kForeignRidge;
            if (!reg.mean.empty())
                reg.mean[a] = 0;
        }
    return reg;
}

/// What the solves of one member subset of one channel share: the
/// informative members, the class prior and λ (prepare_subset).
struct SubsetPrep {
    Informative in;
    solver::Regulariser prior;
    double sigma2 = 1; ///< Σ_j² of the prior (1 without)
    double lam = 0; ///< relative λ (GCV's when lambda_auto)
    std::vector<char> foreign; ///< per informative member (see ridge_for)
};

bool prepare_subset(GramSet* gs, int c, const solver::NormalSystem& full,
    const std::vector<int>& members, const SubsetSolve& how, double pixels, SubsetPrep& p,
    std::string& error)
{
    p.in = informative_members(full, members);
    if (p.in.idx.empty())
        return true;
    const int k = p.in.sub.k;
    p.sigma2 = how.use_prior ? class_prior(p.in.sub, p.prior) : 1.0;
    p.lam = how.lambda;
    if (how.lambda_auto && p.in.scale > 0
        && !gcv_lambda(gs, c, p.in, p.prior, p.sigma2, pixels, p.lam, error))
        return false;
    p.foreign.assign(std::size_t(k), 0);
    if (how.own)
        for (int a = 0; a < k; ++a)
            p.foreign[std::size_t(a)]
                = !std::binary_search(how.own->begin(), how.own->end(), p.in.idx[std::size_t(a)]);
    return true;
}

/// The lattice rows over the informative members of `p` (all of them, unless
/// a basis image is black in this channel: then a copy over those, in `own`).
const solver::Inequalities* subset_rows(const SubsetPrep& p, const solver::Inequalities* rows,
    std::size_t members, solver::Inequalities& own)
{
    if (rows && p.in.idx.size() != members) {
        std::vector<int> pos(p.in.pos.begin(), p.in.pos.end());
        own = lattice_rows(rows->values, members, pos);
        return &own;
    }
    return rows;
}

/// The factor of G + D of a signed solve of `p` under `reg` (ridge_for):
/// through the Gram set of channel c, shared by every map fitted against it,
/// where λ is fixed; its own where GCV chooses λ per map (a new ridge each
/// time), or without a Gram set.
std::shared_ptr<const solver::RidgeFactor> signed_factor(
    GramSet* gs, int c, const SubsetPrep& p, const SubsetSolve& how, const solver::Regulariser& reg)
{
    if (gs && !how.lambda_auto)
        return gs->ridge_factor(c, p.in.idx, p.in.sub, reg);
    return std::make_shared<const solver::RidgeFactor>(p.in.sub, reg);
}

/// One solve of a prepared subset of channel c at relative λ `l`:
/// non-negative (with the early stop on its path), or signed (kept ≥ 0 at
/// `rows` when there are any, through `factor` when given, else
/// signed_factor's).
bool attempt_subset(GramSet* gs, int c, const SubsetPrep& p, const SubsetSolve& how, bool nonneg,
    double l, const solver::Inequalities* rows, double pixels, Attempt& t, std::string& error,
    const solver::RidgeFactor* factor = nullptr)
{
    const solver::NormalSystem& sub = p.in.sub;
    t.lambda = l;
    t.nonneg = nonneg;
    t.reg = ridge_for(p.in, p.prior, p.sigma2, l, nonneg ? std::vector<char>() : p.foreign);
    t.plausible = !nonneg && rows && rows->rows > 0;
    const bool early = nonneg && how.stop != SparseStop::None;
    std::vector<std::vector<double>> path;
    std::shared_ptr<const solver::RidgeFactor> own;
    if (t.plausible && !factor) {
        own = signed_factor(gs, c, p, how, t.reg);
        factor = own.get();
    }
    bool ok = nonneg
        ? solver::solve_nonnegative(sub, t.reg, t.w, t.rep, error, early ? &path : nullptr)
        : t.plausible ? factor->solve_constrained(sub, t.reg, *rows, t.w, t.rep, error)
                      : solver::solve_regularised(sub, t.reg, t.w, t.rep, error);
    if (!ok)
        return false;
    if (early && !path.empty()) {
        t.w = early_stop(sub, t.reg, path, how.stop, pixels, how.noise2);
        t.rep.rank = 0;
        for (double v : t.w)
            t.rep.rank += v > 0 ? 1 : 0;
        t.rep.path += how.stop == SparseStop::Bic ? "+bic" : "+aic";
    }
    if (!t.plausible) // the constrained optimum is unique (strictly convex)
        split_parallel_members(sub, t.reg, nonneg, t.w);
    return true;
}

/// The signed alternative of a non-negative subset solve (how.signed_alternative).
struct SignedAlternative {
    double dof = 0; ///< tr((G + D)⁻¹G) of its ridge
    bool solved = false; ///< false: skipped (it could not have won)
    bool ok = true;
    Attempt t;
    std::string error;
};

/// The λ of the signed alternative.
double signed_lambda_of(const SubsetPrep& p, const SubsetSolve& how)
{
    return how.lambda_auto ? p.lam : how.signed_lambda;
}

/// Akaike's criterion RSS/σ² + 2·dof of the non-negative solve (the
/// expected prediction error), against which the signed alternative is
/// judged; `s2` receives σ², `rss` (when given) the RSS.
double aic_of_nonnegative(const SubsetPrep& p, const SubsetSolve& how, double pixels,
    const Attempt& best, double& s2, double* rss = nullptr)
{
    const solver::NormalSystem& sub = p.in.sub;
    s2 = std::max(how.noise2, kRssFloor * sub.yy / pixels);
    const double positive
        = double(std::count_if(best.w.begin(), best.w.end(), [](double v) { return v > 0; }));
    const double r = solver::residual(sub, best.w);
    if (rss)
        *rss = r;
    return r / s2 + 2 * positive;
}

/// The signed alternative: its dof (known before its solve), then, unless
/// the non-negative solve's criterion is given (`aic_nonneg`) and 2·dof alone
/// reaches it (RSS ≥ 0: e.g. a noise-free map fitted exactly), the solve.
void signed_alternative(GramSet* gs, int c, const SubsetPrep& p, const SubsetSolve& how,
    const solver::Inequalities* rows, double pixels, const double* aic_nonneg, SignedAlternative& s)
{
    const double l = signed_lambda_of(p, how);
    const solver::Regulariser reg = ridge_for(p.in, p.prior, p.sigma2, l, p.foreign);
    // One factor of G + D for the dof and the solve.
    const std::shared_ptr<const solver::RidgeFactor> factor = signed_factor(gs, c, p, how, reg);
    s.dof = factor->dof();
    s.solved = !aic_nonneg || 2 * s.dof < *aic_nonneg;
    if (s.solved)
        s.ok = attempt_subset(gs, c, p, how, false, l, rows, pixels, s.t, s.error, factor.get());
}

/// The subset's result: the non-negative (or only) solve `best`, or the
/// signed alternative where its criterion is smaller. False (with `error`)
/// when the alternative had to be solved and failed.
bool finish_subset(const solver::NormalSystem& full, const std::vector<int>& members,
    const SubsetPrep& p, const SubsetSolve& how, double pixels, Attempt& best,
    SignedAlternative* alt, Solved& out, std::string& error)
{
    const solver::NormalSystem& sub = p.in.sub;
    double rss = -1; // of `best`, once known
    if (alt) {
        double s2 = 0;
        const double aic_nonneg = aic_of_nonnegative(p, how, pixels, best, s2, &rss);
        if (2 * alt->dof < aic_nonneg) {
            if (!alt->solved || !alt->ok) {
                error = alt->error;
                return false;
            }
            const double rss_alt = solver::residual(sub, alt->t.w);
            if (rss_alt / s2 + 2 * alt->dof < aic_nonneg) {
                best = std::move(alt->t);
                rss = rss_alt;
            }
        }
    }
    if (rss < 0)
        rss = solver::residual(sub, best.w);
    out.w.assign(members.size(), 0.0);
    for (std::size_t a = 0; a < p.in.pos.size(); ++a)
        out.w[p.in.pos[a]] = best.w[a];
    out.info.lambda = best.lambda;
    out.info.ridge = best.reg.diag.empty() ? 0.0 : best.reg.diag[0];
    out.info.condition = best.rep.condition;
    out.info.path = best.rep.path;
    out.info.residual = full.yy > 0 ? rss / full.yy : 0.0;
    out.fell_back = best.rep.fell_back;
    out.rank = best.rep.rank;
    out.k = sub.k;
    return true;
}

/// A subset without informative members: weights 0.
void empty_subset(const solver::NormalSystem& full, const std::vector<int>& members,
    const SubsetSolve& how, Solved& out)
{
    out.w.assign(members.size(), 0.0);
    out.k = int(members.size());
    out.info.path = "none";
    out.info.residual = full.yy > 0 ? 1.0 : 0.0;
    out.info.lambda = std::isfinite(how.lambda) ? how.lambda : 0.0;
}

/// One regularised (or non-negative) solve of the member subset `members` of
/// channel c: informative members → prior → λ → solve → early stop, and the
/// signed alternative (how.signed_alternative). solve_classes runs the same
/// steps as separate tasks.
bool solve_subset(GramSet* gs, int c, const solver::NormalSystem& full,
    const std::vector<int>& members, const SubsetSolve& how, double pixels, Solved& out,
    std::string& error)
{
    SubsetPrep p;
    if (!prepare_subset(gs, c, full, members, how, pixels, p, error))
        return false;
    if (p.in.idx.empty()) {
        empty_subset(full, members, how, out);
        return true;
    }
    solver::Inequalities own;
    const solver::Inequalities* rows = subset_rows(p, how.lattice, members.size(), own);
    Attempt best;
    if (!attempt_subset(gs, c, p, how, how.nonnegative, p.lam, rows, pixels, best, error))
        return false;
    SignedAlternative alt;
    const bool with_alt = how.nonnegative && how.signed_alternative;
    if (with_alt) {
        double s2 = 0;
        const double aic_nonneg = aic_of_nonnegative(p, how, pixels, best, s2);
        signed_alternative(gs, c, p, how, rows, pixels, &aic_nonneg, alt);
    }
    return finish_subset(
        full, members, p, how, pixels, best, with_alt ? &alt : nullptr, out, error);
}

std::string fallback_warning(int c, const Solved& s)
{
    return std::string("channel ") + channel_name(c) + ": condition " + fmt(s.info.condition)
        + ", fell back to " + (s.info.path == "cod" ? "COD" : "SVD") + " (rank "
        + std::to_string(s.rank) + " of " + std::to_string(s.k) + ")";
}

} // namespace

bool parse_estimate_method(const std::string& s, EstimateMethod& m)
{
    if (s == "classes")
        m = EstimateMethod::Classes;
    else if (s == "lsq")
        m = EstimateMethod::Lsq;
    else if (s == "tikhonov")
        m = EstimateMethod::Tikhonov;
    else if (s == "nnls")
        m = EstimateMethod::Nnls;
    else
        return false;
    return true;
}

const char* estimate_method_name(EstimateMethod m)
{
    switch (m) {
    case EstimateMethod::Classes:
        return "classes";
    case EstimateMethod::Lsq:
        return "lsq";
    case EstimateMethod::Tikhonov:
        return "tikhonov";
    case EstimateMethod::Nnls:
        return "nnls";
    }
    return "?";
}

namespace {

/// rerender at n pixels, pixel i read from the images' pixel row(i).
template <class Row>
std::vector<float> rerender_at(
    const BasisImages& images, const MixtureWeights& weights, std::size_t n, Row row)
{
    std::vector<float> out(3 * n, 0.0f);
    std::vector<double> acc(n);
    for (int c = 0; c < 3; ++c) {
        std::fill(acc.begin(), acc.end(), 0.0);
        const std::vector<float>& w = weights[c];
        std::vector<std::size_t> used;
        for (std::size_t k = 0; k < images.brdfs && k < w.size(); ++k)
            if (w[k] != 0)
                used.push_back(k);
        // kColumns columns per pass over acc (not one pass per column), each
        // pixel's terms added in column order: the bits of one column at a
        // time. A batch's estimates took 13.3–13.6 ms per map so, against
        // 14.3–14.5 (four or eight columns alike).
        constexpr std::size_t kColumns = 4;
        std::size_t u = 0;
        for (; u + kColumns <= used.size(); u += kColumns) {
            double wq[kColumns];
            const float* cq[kColumns];
            for (std::size_t q = 0; q < kColumns; ++q) {
                wq[q] = w[used[u + q]];
                cq[q] = images.column(c, used[u + q]);
            }
            for (std::size_t p = 0; p < n; ++p) {
                const std::size_t r = row(p);
                double a = acc[p];
                for (std::size_t q = 0; q < kColumns; ++q)
                    a += wq[q] * cq[q][r];
                acc[p] = a;
            }
        }
        for (; u < used.size(); ++u) {
            const double wk = w[used[u]];
            const float* col = images.column(c, used[u]);
            for (std::size_t p = 0; p < n; ++p)
                acc[p] += wk * col[row(p)];
        }
        for (std::size_t p = 0; p < n; ++p)
            out[3 * p + c] = float(acc[p]);
    }
    return out;
}

} // namespace

std::vector<float> rerender(const BasisImages& images, const MixtureWeights& weights)
{
    return rerender_at(images, weights, images.pixels, [](std::size_t p) { return p; });
}

std::vector<float> rerender(
    const BasisImages& images, const MixtureWeights& weights, const std::vector<uint32_t>& rows)
{
    for (uint32_t r : rows)
        if (r >= images.pixels)
            return {};
    return rerender_at(images, weights, rows.size(), [&](std::size_t p) { return rows[p]; });
}

namespace {

/// Map values of channel c, with the count and first index of non-finite ones.
bool map_channels(const ReflectanceMap& map, std::size_t P, std::vector<double> y[3], double yy[3],
    std::string& error)
{
    std::size_t bad = 0, first_bad = 0;
    for (int c = 0; c < 3; ++c) {
        y[c].resize(P);
        yy[c] = 0;
        for (std::size_t p = 0; p < P; ++p) {
            float v = map.rgb[3 * p + c];
            if (!std::isfinite(v)) {
                if (bad++ == 0)
                    first_bad = p;
                v = 0;
            }
            y[c][p] = v;
            yy[c] += double(v) * v;
        }
    }
    if (bad) {
        error = "estimate_brdf: the map has " + std::to_string(bad)
            + " non-finite values (first at used pixel " + std::to_string(first_bad) + ")";
        return false;
    }
    return true;
}

/// Baselines: one solve over all 3n BRDFs per channel.
bool solve_baselines(
    const FitProblem& pb, const EstimateOptions& options, Estimate& estimate, std::string& error)
{
    const std::size_t k3 = pb.brdfs;
    std::vector<int> all(k3);
    for (std::size_t i = 0; i < k3; ++i)
        all[i] = int(i);
    double lam_sum = 0;
    for (int c = 0; c < 3; ++c) {
        estimate.weights[c].assign(k3, 0.0f);
        if (pb.sys[c].yy == 0)
            continue;
        Solved s;
        if (options.method == EstimateMethod::Lsq) {
            solver::SolveReport rep;
            if (!solver::solve_min_norm(pb.sys[c], s.w, rep, error)) {
                error = "estimate_brdf: " + error;
                return false;
            }
            s.info.path = rep.path;
            s.info.condition = rep.condition;
            s.info.residual = solver::residual(pb.sys[c], s.w) / pb.sys[c].yy;
            s.rank = rep.rank;
            s.k = int(k3);
            s.fell_back = false; // rank truncation is what min-norm means
        } else {
            SubsetSolve how;
            how.nonnegative = options.method == EstimateMethod::Nnls;
            how.lambda = how.nonnegative ? 0.0 : pb.lambda;
            how.lambda_auto = !how.nonnegative && options.lambda_auto;
            if (!solve_subset(pb.gram.get(), c, pb.sys[c], all, how, double(pb.pixels), s, error)) {
                error = "estimate_brdf: " + error;
                return false;
            }
        }
        if (s.fell_back)
            estimate.warnings.push_back(fallback_warning(c, s));
        for (std::size_t i = 0; i < k3; ++i)
            estimate.weights[c][i] = float(s.w[i]);
        estimate.channel[c] = s.info;
        lam_sum += s.info.lambda;
    }
    estimate.lambda = lam_sum / 3;
    return true;
}

/// What the candidate of a class solves: its members, and how.
struct ClassSetup {
    std::vector<int> members;
    SubsetSolve how;
    std::shared_ptr<const solver::Inequalities> rows; ///< how.lattice points here
};

/// Class j's members and how they are solved; the lattice rows are looked up
/// later (class_setup_rows), once the lattice's digest is known.
ClassSetup class_setup(
    const FitProblem& pb, const ClassModel& model, std::size_t j, const EstimateOptions& options)
{
    const std::size_t k3 = pb.brdfs;
    const MaterialClass& cl = model.classes[j];
    ClassSetup cs;
    cs.members = options.whole_materials ? detail::material_closure(cl.members, k3) : cl.members;
    SubsetSolve& how = cs.how;
    how.use_prior = true;
    how.nonnegative = options.nonnegative;
    how.stop = options.sparse_stop;
    how.lambda = pb.lambda;
    how.lambda_auto = options.lambda_auto;
    how.noise2 = pb.sigma2;
    how.own = &cl.members;
    how.signed_alternative = options.signed_alternative;
    how.signed_lambda = std::isnan(options.lambda) ? kSignedLambda : pb.lambda;
    return cs;
}

/// The lattice rows over the members, shared by the three channels.
void class_setup_rows(
    const FitProblem& pb, const ClassModel& model, const std::string& lattice_key, ClassSetup& cs)
{
    if (lattice_key.empty() || cs.members.empty())
        return;
    cs.rows = class_lattice_rows(pb.gram.get(), lattice_key, model, pb.brdfs, cs.members);
    cs.how.lattice = cs.rows.get();
}

/// One channel's solve of a class candidate.
struct ChannelResult {
    bool ok = true;
    Solved s;
    std::string error;
};

/// Class j's candidate from the solves of its channels. False (with a
/// warning in `warnings`) when a solve failed or gave non-finite weights.
bool class_candidate(const FitProblem& pb, const ClassModel& model, std::size_t j,
    const ClassSetup& cs, const ChannelResult* solved, Candidate& cand,
    std::vector<std::string>& fallbacks, std::vector<std::string>& warnings)
{
    const MaterialClass& cl = model.classes[j];
    cand.class_index = int(j);
    cand.class_name = cl.name;
    if (cs.members.empty())
        return false;
    for (int c = 0; c < 3; ++c) {
        cand.weights[c].assign(pb.brdfs, 0.0f);
        if (pb.sys[c].yy == 0)
            continue;
        const ChannelResult& r = solved[c];
        if (!r.ok) {
            warnings.push_back("class " + cl.name + ": " + r.error);
            return false;
        }
        for (std::size_t a = 0; a < cs.members.size(); ++a) {
            float v = float(r.s.w[a]);
            if (!std::isfinite(v))
                return false;
            cand.weights[c][cs.members[a]] = v;
        }
        if (r.s.fell_back)
            fallbacks.push_back("class " + cl.name + ", " + fallback_warning(c, r.s));
        cand.channel[c] = r.s.info;
    }
    return true;
}

/// MAP selection error of a solved candidate: residual term + prior term.
void score_candidate(
    const FitProblem& pb, const ClassModel& model, const EstimateOptions& options, Candidate& cand)
{
    double res_sum = 0;
    for (int c = 0; c < 3; ++c)
        if (pb.sys[c].yy > 0)
            res_sum += cand.channel[c].residual * pb.sys[c].yy;
    cand.residual_term = res_sum / (2 * pb.sigma2);
    const std::size_t j = std::size_t(cand.class_index);
    double prior = 0;
    for (int c = 0; c < 3 && options.selection != SelectionPrior::None; ++c) {
        std::vector<double> z = reduced(model, cand.weights[c]);
        prior += options.selection == SelectionPrior::Mixture ? model.neg_log_prior(z)
                                                              : model.neg_log_component(j, z);
    }
    if (options.selection == SelectionPrior::Mixture)
        prior -= std::log(std::max(model.classes[j].prior, 1e-300));
    cand.prior_term = prior;
    cand.error = cand.residual_term + cand.prior_term;
}

/// Classes: every candidate solved and scored; the smallest error wins.
bool solve_classes(const FitProblem& pb, const ClassModel& model, const EstimateOptions& options,
    Estimate& estimate, std::string& error)
{
    int best = -1;
    std::vector<std::vector<std::string>> fallbacks(model.classes.size());
    // Signed solves keep the mixture ≥ 0 at the lattice (none: no constraint).
    const bool is_signed = !options.nonnegative || options.signed_alternative;
    const bool use_lattice = options.plausible && is_signed && !model.lattice.empty();
    const std::size_t classes = model.classes.size();
    std::vector<ClassSetup> setups(classes);
    for (std::size_t j = 0; j < classes; ++j)
        setups[j] = class_setup(pb, model, j, options);
    // The solves of all classes are independent tasks on every worker: for
    // each channel its subset's preparation, then the non-negative (or only)
    // solve, and the signed alternative as a task of its own, which reads
    // the lattice rows of its class, named by the lattice digest (hashed by
    // the first tasks). Everything is gathered in class order below (the
    // same estimate on any number of threads). The largest classes go first,
    // so that the small ones fill in at the end.
    const bool with_alt = options.nonnegative && options.signed_alternative;
    struct ChannelWork {
        std::once_flag prepared;
        bool prep_ok = true;
        std::string prep_error;
        SubsetPrep prep;
        solver::Inequalities own_rows;
        const solver::Inequalities* rows = nullptr;
        std::atomic<bool> primary_done{false};
        bool primary_ok = true;
        std::string primary_error;
        Attempt primary;
        SignedAlternative alt;
    };
    std::vector<ChannelWork> work(3 * classes);
    std::vector<std::once_flag> rows_made(classes);
    std::string pieces[kLatticePieces];
    std::atomic<std::size_t> pieces_done{0};
    std::string lattice_key;
    std::once_flag key_made;
    std::vector<std::size_t> order(classes);
    for (std::size_t j = 0; j < classes; ++j)
        order[j] = j;
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        return setups[a].members.size() > setups[b].members.size();
    });
    enum class Step { Piece, Primary, Signed };
    struct Task {
        Step step;
        std::size_t index; // piece, or 3·class + channel
    };
    std::vector<Task> tasks;
    if (use_lattice)
        for (std::size_t i = 0; i < kLatticePieces; ++i)
            tasks.push_back({Step::Piece, i});
    for (std::size_t j : order) {
        if (setups[j].members.empty())
            continue;
        for (int c = 0; c < 3; ++c)
            if (pb.sys[c].yy != 0)
                tasks.push_back({Step::Primary, 3 * j + std::size_t(c)});
        for (int c = 0; c < 3 && with_alt; ++c)
            if (pb.sys[c].yy != 0)
                tasks.push_back({Step::Signed, 3 * j + std::size_t(c)});
    }
    // The lattice rows a solve of class j needs: after the digest's pieces
    // (tasks before this one, so already taken by a worker), looked up once.
    auto class_rows = [&](std::size_t j) {
        if (!use_lattice)
            return;
        while (pieces_done.load(std::memory_order_acquire) < kLatticePieces)
            std::this_thread::yield();
        std::call_once(key_made, [&]() {
            for (const std::string& h : pieces)
                lattice_key += h;
        });
        std::call_once(
            rows_made[j], [&]() { class_setup_rows(pb, model, lattice_key, setups[j]); });
    };
    const double pixels = double(pb.pixels);
    auto prepare = [&](std::size_t t) {
        ChannelWork& cw = work[t];
        std::call_once(cw.prepared, [&]() {
            const ClassSetup& cs = setups[t / 3];
            const int c = int(t % 3);
            cw.prep_ok = prepare_subset(
                pb.gram.get(), c, pb.sys[c], cs.members, cs.how, pixels, cw.prep, cw.prep_error);
        });
    };
    detail::parallel_for_each(tasks.size(), options.nthreads, [&](std::size_t i, int) {
        const Task& task = tasks[i];
        if (task.step == Step::Piece) {
            pieces[task.index] = lattice_piece(model, task.index);
            pieces_done.fetch_add(1, std::memory_order_release);
            return;
        }
        const std::size_t t = task.index, j = t / 3;
        ChannelWork& cw = work[t];
        const ClassSetup& cs = setups[j];
        prepare(t);
        if (!cw.prep_ok || cw.prep.in.idx.empty())
            return;
        // Rows for a signed solve: the primary one when it is signed, else the alternative.
        const bool needs_rows = task.step == Step::Signed || !cs.how.nonnegative;
        const solver::Inequalities* rows = nullptr;
        solver::Inequalities own;
        if (needs_rows) {
            class_rows(j);
            rows = subset_rows(cw.prep, cs.how.lattice, cs.members.size(), own);
        }
        if (task.step == Step::Primary) {
            cw.primary_ok = attempt_subset(pb.gram.get(), int(t % 3), cw.prep, cs.how,
                cs.how.nonnegative, cw.prep.lam, rows, pixels, cw.primary, cw.primary_error);
            cw.primary_done.store(true, std::memory_order_release);
        } else {
            // The non-negative solve's criterion, when it is done (always on
            // one worker): then the alternative is skipped where it cannot win.
            double s2 = 0, aic = 0;
            const bool known = cw.primary_done.load(std::memory_order_acquire);
            if (known && cw.primary_ok)
                aic = aic_of_nonnegative(cw.prep, cs.how, pixels, cw.primary, s2);
            if (!known || cw.primary_ok)
                signed_alternative(pb.gram.get(), int(t % 3), cw.prep, cs.how, rows, pixels,
                    known ? &aic : nullptr, cw.alt);
        }
    });
    std::vector<ChannelResult> solved(3 * classes);
    for (std::size_t t = 0; t < 3 * classes; ++t) {
        const ClassSetup& cs = setups[t / 3];
        const int c = int(t % 3);
        ChannelWork& cw = work[t];
        ChannelResult& r = solved[t];
        if (cs.members.empty() || pb.sys[c].yy == 0)
            continue;
        if (!cw.prep_ok) {
            r.ok = false;
            r.error = cw.prep_error;
        } else if (cw.prep.in.idx.empty()) {
            empty_subset(pb.sys[c], cs.members, cs.how, r.s);
        } else if (!cw.primary_ok) {
            r.ok = false;
            r.error = cw.primary_error;
        } else {
            r.ok = finish_subset(pb.sys[c], cs.members, cw.prep, cs.how, pixels, cw.primary,
                with_alt ? &cw.alt : nullptr, r.s, r.error);
        }
    }
    for (std::size_t j = 0; j < classes; ++j) {
        Candidate cand;
        if (!class_candidate(
                pb, model, j, setups[j], &solved[3 * j], cand, fallbacks[j], estimate.warnings))
            continue;
        score_candidate(pb, model, options, cand);
        if (!std::isfinite(cand.error)) {
            estimate.warnings.push_back(
                "class " + cand.class_name + ": non-finite selection error");
            continue;
        }
        estimate.candidates.push_back(std::move(cand));
        if (best < 0 || estimate.candidates.back().error < estimate.candidates[best].error)
            best = int(estimate.candidates.size()) - 1;
    }
    if (best < 0) {
        error = "estimate_brdf: no class candidate gave finite weights ("
            + std::to_string(model.classes.size()) + " classes)";
        return false;
    }
    const Candidate& win = estimate.candidates[best];
    estimate.class_index = win.class_index;
    estimate.class_name = win.class_name;
    double lam_sum = 0;
    for (int c = 0; c < 3; ++c) {
        estimate.channel[c] = win.channel[c];
        lam_sum += win.channel[c].lambda;
    }
    estimate.lambda = lam_sum / 3;
    for (const std::string& w : fallbacks[std::size_t(win.class_index)])
        estimate.warnings.push_back(w);
    estimate.class_probabilities
        = class_probabilities(estimate.candidates, 3.0 * double(pb.pixels));
    std::string close = close_classes_warning(estimate);
    if (!close.empty())
        estimate.warnings.push_back(close);
    estimate.weights = win.weights;
    return true;
}

} // namespace

namespace detail {

bool validate_fit_inputs(const BasisImages& images, const ReflectanceMap& map,
    const ClassModel& model, const EstimateOptions& options, Error& error)
{
    const std::size_t P = images.pixels, k3 = images.brdfs;
    if (P == 0 || k3 == 0) {
        error = {ErrorKind::NoSignal,
            "estimate_brdf: no signal: " + std::to_string(P) + " used pixels, " + std::to_string(k3)
                + " basis BRDFs"};
        return false;
    }
    if (map.size() != P || map.rgb.size() != 3 * P || images.values.size() != 3 * k3 * P) {
        error = {ErrorKind::InvalidInput,
            "estimate_brdf: the map has " + std::to_string(map.size()) + " used pixels and "
                + std::to_string(map.rgb.size()) + " values, the basis images " + std::to_string(P)
                + " pixels × " + std::to_string(k3) + " BRDFs ("
                + std::to_string(images.values.size()) + " values)"};
        return false;
    }
    if (options.method == EstimateMethod::Classes
        && (model.assignment.size() != k3 || model.classes.empty()
            || model.projection.size() != std::size_t(model.dims) * k3)) {
        error = {ErrorKind::InvalidInput,
            "estimate_brdf: the class model covers " + std::to_string(model.assignment.size())
                + " basis BRDFs with " + std::to_string(model.classes.size())
                + " classes, the basis images " + std::to_string(k3)};
        return false;
    }
    if (options.method == EstimateMethod::Classes && model.lattice.size() % k3 != 0) {
        error = {ErrorKind::InvalidInput,
            "estimate_brdf: the class model's lattice has " + std::to_string(model.lattice.size())
                + " values, not a multiple of the " + std::to_string(k3) + " basis BRDFs"};
        return false;
    }
    const double lambda = std::isnan(options.lambda) ? kDefaultLambda : options.lambda;
    if (!(lambda >= 0 && lambda <= FLT_MAX)) { // stored as float metadata
        error = {ErrorKind::Usage,
            "estimate_brdf: lambda " + fmt(lambda) + " must be >= 0 and at most 3.4e38"};
        return false;
    }
    return true;
}

bool build_fit_problem(const BasisImages& images, const ReflectanceMap& map,
    const EstimateOptions& options, FitProblem& pb, double& seconds_gram, Error& error)
{
    const std::size_t P = images.pixels, k3 = images.brdfs;
    pb = FitProblem();
    pb.pixels = P;
    pb.brdfs = k3;
    std::vector<double> y[3];
    double yy[3];
    std::string why;
    if (!map_channels(map, P, y, yy, why)) {
        error = {ErrorKind::InvalidInput, why};
        return false;
    }
    pb.yy_all = yy[0] + yy[1] + yy[2];
    if (!(pb.yy_all > 0) || !std::isfinite(pb.yy_all)) {
        error = {ErrorKind::NoSignal,
            "estimate_brdf: no signal: the reflectance map is black at all " + std::to_string(P)
                + " used pixels"};
        return false;
    }
    pb.gram
        = gram_for(images, options.gram_cache, options.cache_dir, options.nthreads, seconds_gram);
    // One parallel pass: the map's noise estimate (one serial task, first),
    // the copies of the Gram matrices, and b_c = Y_cᵀy_c of the three channels
    // in chunks of columns (reading the basis images is the cost; each b_j is
    // summed alone, so its bits do not depend on the chunks or the workers).
    const bool noise_from_map = std::isnan(options.noise_sigma);
    double map_noise = 0;
    constexpr std::size_t kRhsChunk = 12;
    const std::size_t chunks = (k3 + kRhsChunk - 1) / kRhsChunk;
    for (int c = 0; c < 3; ++c) {
        pb.sys[c].k = int(k3);
        pb.sys[c].yy = yy[c];
        pb.sys[c].rhs.resize(k3);
    }
    detail::parallel_for_each(4 + 3 * chunks, options.nthreads, [&](std::size_t t, int) {
        if (t == 0) {
            if (noise_from_map)
                map_noise = estimate_map_noise(map);
        } else if (t < 4) {
            pb.sys[t - 1].gram = pb.gram->gram[t - 1];
        } else {
            const int c = int((t - 4) / chunks);
            const std::size_t j0 = (t - 4) % chunks * kRhsChunk, j1 = std::min(k3, j0 + kRhsChunk);
            solver::rhs_range(images.column(c, 0), P, j0, j1, y[c].data(), pb.sys[c].rhs.data());
        }
    });
    bool any_light = false;
    for (int c = 0; c < 3; ++c) {
        solver::NormalSystem& s = pb.sys[c];
        double tr = 0;
        bool finite = true;
        for (std::size_t i = 0; i < k3; ++i) {
            double g = s.gram[i * k3 + i];
            tr += g;
            finite = finite && std::isfinite(g) && std::isfinite(s.rhs[i]);
        }
        if (!finite) {
            error = {ErrorKind::InvalidInput,
                std::string("estimate_brdf: non-finite values in the basis images of channel ")
                    + channel_name(c)};
            return false;
        }
        if (tr > 0)
            any_light = true;
        else if (yy[c] > 0)
            pb.warnings.push_back(std::string("channel ") + channel_name(c)
                + ": the basis images are black but the map is not; its weights are 0");
    }
    if (!any_light) {
        error = {ErrorKind::NoSignal,
            "estimate_brdf: no signal: every basis image is black at the " + std::to_string(P)
                + " used pixels (is the probe black?)"};
        return false;
    }
    pb.lambda = std::isnan(options.lambda) ? kDefaultLambda : options.lambda;
    pb.noise
        = noise_from_map ? std::max(map_noise, kMinNoise) : std::max(options.noise_sigma, 1e-6);
    pb.sigma2 = pb.noise * pb.noise * pb.yy_all / (3.0 * double(P));
    return true;
}

bool solve_fit_problem(const FitProblem& problem, const ClassModel& model,
    const EstimateOptions& options, Estimate& estimate, Error& error)
{
    estimate.method = options.method;
    estimate.noise = problem.noise;
    estimate.warnings.insert(
        estimate.warnings.end(), problem.warnings.begin(), problem.warnings.end());
    const Estimate before = estimate; // what the caller set, for a second solve
    // Valid inputs that no solve can fit: estimation impossible.
    std::string why;
    const bool classes = options.method == EstimateMethod::Classes;
    bool ok = classes ? solve_classes(problem, model, options, estimate, why)
                      : solve_baselines(problem, options, estimate, why);
    // The noise estimated from the map's own differences also sees its
    // texture and the sphere's curvature (too high on small or mirror-like
    // maps, which keeps the early stop too sparse). When the chosen fit leaves
    // clearly less than that, its residual per degree of freedom is the better
    // estimate, and the classes are solved again with it.
    if (ok && classes && std::isnan(options.noise_sigma)) {
        double rss = 0, dof = 0;
        for (int c = 0; c < 3; ++c) {
            rss += estimate.channel[c].residual * problem.sys[c].yy;
            for (float w : estimate.weights[c])
                dof += w != 0.0f ? 1 : 0;
        }
        // A residual below the basis images' own render error says nothing
        // about the map's noise (a clean map keeps its sparse exact fit).
        const double m = 3.0 * double(problem.pixels);
        const double floor2 = kNoiseRefitFloor * kNoiseRefitFloor * problem.yy_all / m;
        const double resid2 = m > dof ? rss / (m - dof) : problem.sigma2;
        if (resid2 >= floor2 && resid2 < kNoiseRefit * kNoiseRefit * problem.sigma2) {
            FitProblem again = problem;
            again.sigma2 = resid2;
            again.noise = std::sqrt(resid2 * m / problem.yy_all);
            Estimate second = before;
            second.noise = again.noise;
            std::string why2;
            if (solve_classes(again, model, options, second, why2))
                estimate = std::move(second);
        }
    }
    if (!ok)
        error = {ErrorKind::NoSignal, why};
    return ok;
}

} // namespace detail

bool estimate_brdf(const BasisImages& images, const ReflectanceMap& map, const ClassModel& model,
    const EstimateOptions& options, Estimate& estimate, Error& error)
{
    auto t0 = std::chrono::steady_clock::now();
    estimate = Estimate();
    estimate.method = options.method;
    FitProblem problem;
    if (!detail::validate_fit_inputs(images, map, model, options, error)
        || !detail::build_fit_problem(images, map, options, problem, estimate.seconds_gram, error)
        || !detail::solve_fit_problem(problem, model, options, estimate, error))
        return false;
    estimate.rerendered = rerender(images, estimate.weights);
    const std::vector<float>& re = estimate.rerendered;
    double num = 0;
    for (std::size_t i = 0; i < re.size(); ++i) {
        double d = double(re[i]) - map.rgb[i];
        num += d * d;
    }
    estimate.rmse = std::sqrt(num / problem.yy_all);
    estimate.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return true;
}

} // namespace merlfit
