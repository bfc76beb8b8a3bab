// Material classes (classes.h): a lighting-independent clustering of the 3n
// single-channel basis BRDFs.
//
// 1. Bins: a fixed lattice of MERL bins (at the specular peak every θh index
//    with every 3rd θd and 12th φd index; away from it every 3rd θh and θd
//    index with every 4th φd index), keeping only bins above both horizons
//    and measured in every material and channel (one missing value drops the
//    bin for all).
// 2. Weighting (linear in ρ, so reduced coordinates stay linear in the
//    weights): x_kb = ρ_kb · sqrt(cosθi cosθo · J_b) / sqrt(ρ̄_b + ε), where J_b
//    is the Rusinkiewicz measure cosθd sinθh sinθd dθh of the bin (the 4-D
//    measure dωi dωo up to constants, φh integrated out) and ρ̄_b the mean of
//    all basis BRDFs at b. The first factor makes ||x||² the cosine-weighted
//    L2 norm of the BRDF over all direction pairs; dividing by sqrt(ρ̄_b) is
//    the linear analogue of a square-root (variance-stabilising) compression:
//    for a BRDF near the basis mean, ρ/sqrt(ρ̄) ≈ sqrt(ρ), so mirror-like peaks
//    do not drown the off-specular shape. No logarithm.
// 3. SVD through the 3n×3n Gram XᵀX (eigen-decomposition): N kept dimensions,
//    UNCENTRED so z(w) = S_N V_Nᵀ w is linear in the mixture weights (offset
//    0) and the first axis carries overall magnitude.
// 4. Gaussian mixture by EM in standardised coordinates, k-means++ starts from
//    fixed seeds (best log-likelihood of 8), covariance floor 1e-3 (in units of
//    each axis' variance), empty components re-seeded at the worst-fit point.
// 5. Each BRDF goes to its most probable component; empty classes are dropped.
// 6. Names from member statistics (see name_class below).
// 7. The plausibility lattice (ClassModel::lattice): the values of every BRDF
//    at a coarser subset of the kept bins, for the signed class solve.

#include <merlfit/estimate.h>
#include <merlfit/merlfit.h>

#include "blob.h"
#include "cache.h"
#include "gram.h"
#include "huge_pages.h"
#include "parallel.h"
#include "solver.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <mutex>
#include <random>

namespace merlfit {

namespace {

// 2: names from cosine-weighted grazing statistics; 3: blob.h fields (int32
// member lists); 4: the plausibility lattice; 5, 6: that lattice dense at
// the specular peak, sparse elsewhere; 7: the class lattice in whole θh
// slices away from the peak
constexpr int kFormatVersion = 7;
constexpr int kLatticeFormat = 1; // the lattice values' cache entries (lattice_values)
/// θh indices below this (θh < 0.7°) are the specular peak: the class
/// lattice takes each of them, and the plausibility lattice all their bins.
constexpr int kPeak = 8;
constexpr int kThetaDStep = 3;
constexpr int kPhiDStepAtPeak = 12;
/// Away from the peak every 3rd θh index, with φd three times as dense: each
/// bin stands for the same measure as at the peak (3·3·4 = 1·3·12 index
/// steps) and each region keeps its number of bins. A θh index is one
/// contiguous slice of 16 200 bins of a MERL file, so the lattice's read
/// covers 35 of the 90 slices; with every θh index it read every page
/// (a first class model of 99 MERL files: 0.32 → 0.20 s, README.md).
constexpr int kThetaHStepAway = 3;
constexpr int kPhiDStepAway = 4;
constexpr double kCovFloor = 1e-3;
constexpr int kRestarts = 8;
/// Exponent p of the per-bin compression ρ / (ρ̄_b + ε)^p (see the top).
constexpr double kCompression = 0.5;

/// Cosines of the incident and outgoing angles of a bin centre.
void bin_cosines(double th, double td, double pd, double& ci, double& co)
{
    // Half vector at (θh, φh = 0); wi, wo at ±(θd, φd) around it.
    double a = std::cos(th) * std::cos(td), b = std::sin(th) * std::sin(td) * std::cos(pd);
    ci = a - b;
    co = a + b;
}

struct BinSet {
    std::vector<uint32_t> bins;
    std::vector<double> geo; // sqrt(cosθi cosθo J_b)
    std::vector<double> cosw; // cosθi cosθo J_b (albedo integrals)
    std::vector<double> cosines; // cosθi cosθo
    std::vector<int> theta_h; // θh index
    std::vector<double> theta_d;
    std::vector<char> plausibility; // bin of the coarser lattice kept in the model
};

/// The plausibility lattice (ClassModel::lattice): at the specular peak
/// (θh index below kPeak), where a signed mixture of sharp lobes dips
/// first, every bin of the class lattice (every 3rd θd, every 12th φd);
/// elsewhere every 6th θh, every 6th θd and every 24th φd index: 4791 rows
/// over the bins above both horizons, a sixth of the class lattice's, and
/// all of them bins of it.
/// Measured on the neural-BRDF set (bench_accuracy --measured, relit median
/// over all 51): 3.65% against 3.79% with every θh index below 12 and every
/// 3rd after away from the peak (6407 rows): the rows away from the peak bind
/// the clear coats' relighting more than they guard their BRDF.
bool plausibility_bin(int i, int j, int k)
{
    return i < kPeak || (i % 6 == 0 && j % 6 == 0 && k % 24 == 0);
}

BinSet lattice()
{
    BinSet s;
    for (int i = 0; i < kMerlThetaH; ++i) {
        if (i >= kPeak && i % kThetaHStepAway != 0)
            continue;
        const int phi_step = i < kPeak ? kPhiDStepAtPeak : kPhiDStepAway;
        for (int j = 0; j < kMerlThetaD; j += kThetaDStep)
            for (int k = 0; k < kMerlPhiD; k += phi_step) {
                uint32_t bin = merl_bin_index(i, j, k);
                double th, td, pd;
                merl_bin_center(bin, th, td, pd);
                double ci, co;
                bin_cosines(th, td, pd, ci, co);
                if (ci <= 1e-3 || co <= 1e-3)
                    continue;
                // dθh of the square-root spaced θh index: θh = (u)² π/2.
                double u = (i + 0.5) / kMerlThetaH;
                double dth = 2 * u * (0.5 * kPi) / kMerlThetaH;
                double J = std::cos(td) * std::sin(th) * std::sin(td) * dth;
                s.bins.push_back(bin);
                s.cosw.push_back(ci * co * J);
                s.cosines.push_back(ci * co);
                s.geo.push_back(std::sqrt(ci * co * J));
                s.theta_h.push_back(i);
                s.theta_d.push_back(td);
                s.plausibility.push_back(plausibility_bin(i, j, k) ? 1 : 0);
            }
    }
    return s;
}

/// Per-BRDF statistics for the naming rule.
struct BrdfStats {
    double albedo = 0; // cosine-weighted mean reflectance (1 for ρ = 1/π)
    double diffuse = 0; // π × mean ρ off specular (θh > 40°, θd < 60°)
    double peak = 0; // mean cosθi cosθo ρ near the specular direction (θh < 0.5°, θd < 45°)
    double peak_cos = 1; // mean cosθi cosθo there
    double grazing = 0; // the same at θd in [65°, 80°] (Fresnel rise)
    double grazing_cos = 1;
};

// ---- cache entry (blob.h) ----
std::vector<char> serialise(const ClassModel& m)
{
    BlobWriter w("merlfit-classes", kFormatVersion);
    w.i64(m.dims);
    w.str(m.basis_digest);
    w.i64(int64_t(m.classes.size()));
    for (const MaterialClass& c : m.classes) {
        w.str(c.name);
        w.vec(c.members);
        w.f64(c.prior);
        w.vec(c.mean);
        w.vec(c.cov);
    }
    w.vec(m.assignment);
    w.vec(m.projection);
    w.vec(m.offset);
    w.vec(m.lattice);
    return std::move(w.bytes());
}

bool deserialise(const std::vector<char>& blob, ClassModel& m)
{
    BlobReader r(blob, "merlfit-classes", kFormatVersion);
    m = ClassModel();
    m.dims = int(r.i64());
    m.basis_digest = r.str();
    int64_t n = r.i64();
    if (!r.ok || n < 0 || n > 4096)
        return false;
    m.classes.resize(std::size_t(n));
    for (MaterialClass& c : m.classes) {
        c.name = r.str();
        c.members = r.vec<int>();
        c.prior = r.f64();
        c.mean = r.vec<double>();
        c.cov = r.vec<double>();
    }
    m.assignment = r.vec<int>();
    m.projection = r.vec<double>();
    m.offset = r.vec<double>();
    m.lattice = r.vec<float>();
    return r.done();
}

// A read entry is used only if its content is what build_class_model makes
// for a basis of n3 BRDFs and N dims: the checksum cannot tell a stale or
// forged entry (a member index out of range would read out of bounds).
bool valid_model(const ClassModel& m, int N, std::size_t n3)
{
    const std::size_t dn = std::size_t(N);
    if (m.dims != N || m.classes.empty() || m.assignment.size() != n3
        || m.projection.size() != dn * n3 || m.offset.size() != dn
        || !all_finite(m.projection.data(), m.projection.size())
        || !all_finite(m.offset.data(), m.offset.size()) || m.lattice.size() % n3 != 0)
        return false;
    for (float v : m.lattice)
        if (!(v >= 0 && v <= FLT_MAX))
            return false;
    std::vector<char> seen(n3, 0);
    for (const MaterialClass& c : m.classes) {
        if (!(c.prior >= 0 && c.prior <= 1) || c.mean.size() != dn || c.cov.size() != dn * dn
            || !all_finite(c.mean.data(), dn) || !all_finite(c.cov.data(), dn * dn))
            return false;
        for (int k : c.members) {
            if (k < 0 || std::size_t(k) >= n3 || seen[std::size_t(k)])
                return false;
            seen[std::size_t(k)] = 1;
        }
    }
    for (int a : m.assignment)
        if (a < 0 || std::size_t(a) >= m.classes.size())
            return false;
    return true;
}

// ---- Gaussian mixture ----
struct Gaussian {
    Eigen::VectorXd mean;
    Eigen::MatrixXd cov;
    Eigen::MatrixXd chol; // lower factor of cov
    double log_norm = 0; // −½ (N log 2π + log det C)
    double prior = 0;

    bool factor()
    {
        Eigen::LLT<Eigen::MatrixXd> llt(cov);
        if (llt.info() != Eigen::Success)
            return false;
        chol = llt.matrixL();
        double logdet = 0;
        for (int i = 0; i < chol.rows(); ++i)
            logdet += 2 * std::log(chol(i, i));
        log_norm = -0.5 * (double(cov.rows()) * std::log(2 * kPi) + logdet);
        return std::isfinite(log_norm);
    }
    double log_pdf(const Eigen::VectorXd& x) const
    {
        // Forward substitution L d = x − mean with no temporaries: EM calls
        // this for every point, component and iteration of every restart.
        constexpr int kStack = 16;
        const int N = int(mean.size());
        double stack[kStack];
        std::vector<double> heap(N > kStack ? std::size_t(N) : 0);
        double* d = N > kStack ? heap.data() : stack;
        double q = 0;
        for (int i = 0; i < N; ++i) {
            double r = x[i] - mean[i];
            for (int k = 0; k < i; ++k)
                r -= chol(i, k) * d[k];
            d[i] = r / chol(i, i);
            q += d[i] * d[i];
        }
        return log_norm - 0.5 * q;
    }
};

double log_sum_exp(const std::vector<double>& v)
{
    double mx = -std::numeric_limits<double>::infinity();
    for (double x : v)
        mx = std::max(mx, x);
    if (!std::isfinite(mx))
        return mx;
    double s = 0;
    for (double x : v)
        s += std::exp(x - mx);
    return mx + std::log(s);
}

struct Mixture {
    std::vector<Gaussian> comp;
    double loglik = -std::numeric_limits<double>::infinity();
};

/// Uniform double in [0, 1) from a 64-bit engine (portable, unlike the
/// standard distributions).
double uniform01(std::mt19937_64& g) { return double(g() >> 11) * (1.0 / 9007199254740992.0); }

/// k-means++ seeds then Lloyd iterations; returns labels.
std::vector<int> kmeans(const std::vector<Eigen::VectorXd>& x, int K, uint64_t seed)
{
    const int n = int(x.size());
    std::mt19937_64 g(seed);
    std::vector<Eigen::VectorXd> c;
    c.push_back(x[std::size_t(g() % uint64_t(n))]);
    std::vector<double> d2(n);
    while (int(c.size()) < K) {
        double tot = 0;
        for (int i = 0; i < n; ++i) {
            double best = std::numeric_limits<double>::infinity();
            for (const auto& cc : c)
                best = std::min(best, (x[i] - cc).squaredNorm());
            d2[i] = best;
            tot += best;
        }
        int pick = 0;
        if (tot > 0) {
            double u = uniform01(g) * tot, acc = 0;
            for (int i = 0; i < n; ++i) {
                acc += d2[i];
                if (acc >= u) {
                    pick = i;
                    break;
                }
            }
        } else {
            pick = int(g() % uint64_t(n));
        }
        c.push_back(x[pick]);
    }
    std::vector<int> lab(n, 0);
    for (int it = 0; it < 50; ++it) {
        bool changed = false;
        for (int i = 0; i < n; ++i) {
            int best = 0;
            double bd = std::numeric_limits<double>::infinity();
            for (int j = 0; j < K; ++j) {
                double d = (x[i] - c[j]).squaredNorm();
                if (d < bd) {
                    bd = d;
                    best = j;
                }
            }
            changed = changed || lab[i] != best;
            lab[i] = best;
        }
        for (int j = 0; j < K; ++j) {
            Eigen::VectorXd s = Eigen::VectorXd::Zero(x[0].size());
            int cnt = 0;
            for (int i = 0; i < n; ++i)
                if (lab[i] == j) {
                    s += x[i];
                    ++cnt;
                }
            if (cnt)
                c[j] = s / cnt;
        }
        if (!changed && it > 0)
            break;
    }
    return lab;
}

Mixture fit_gmm(const std::vector<Eigen::VectorXd>& x, int K, uint64_t seed)
{
    const int n = int(x.size());
    const int N = int(x[0].size());
    const Eigen::MatrixXd floor = kCovFloor * Eigen::MatrixXd::Identity(N, N);
    std::vector<int> lab = kmeans(x, K, seed);
    Mixture mix;
    mix.comp.resize(K);
    // Responsibilities from the k-means labels.
    Eigen::MatrixXd R = Eigen::MatrixXd::Zero(n, K);
    for (int i = 0; i < n; ++i)
        R(i, lab[i]) = 1;
    std::vector<double> lp(K), log_prior(K);
    double prev = -std::numeric_limits<double>::infinity();
    for (int it = 0; it < 300; ++it) {
        // M step.
        for (int j = 0; j < K; ++j) {
            Gaussian& gj = mix.comp[j];
            double nj = R.col(j).sum();
            if (nj < 0.5) {
                // Empty component: re-seed at the point the mixture explains worst.
                int worst = 0;
                double wl = std::numeric_limits<double>::infinity();
                for (int i = 0; i < n; ++i) {
                    for (int q = 0; q < K; ++q)
                        lp[q] = mix.comp[q].prior > 0 && mix.comp[q].chol.size()
                            ? std::log(mix.comp[q].prior) + mix.comp[q].log_pdf(x[i])
                            : -std::numeric_limits<double>::infinity();
                    double l = log_sum_exp(lp);
                    if (l < wl) {
                        wl = l;
                        worst = i;
                    }
                }
                gj.mean = x[worst];
                gj.cov = 0.1 * Eigen::MatrixXd::Identity(N, N) + floor;
                gj.prior = 1.0 / n;
            } else {
                // In place, without a temporary per point (this loop runs for
                // every point, component and iteration of every restart).
                Eigen::VectorXd& m = gj.mean;
                m.setZero(N);
                for (int i = 0; i < n; ++i)
                    m += R(i, j) * x[i];
                m /= nj;
                Eigen::MatrixXd& C = gj.cov;
                C.setZero(N, N);
                for (int i = 0; i < n; ++i) {
                    const double r = R(i, j);
                    for (int a = 0; a < N; ++a) {
                        const double da = r * (x[i][a] - m[a]);
                        for (int b = 0; b <= a; ++b)
                            C(a, b) += da * (x[i][b] - m[b]);
                    }
                }
                for (int a = 0; a < N; ++a)
                    for (int b = 0; b <= a; ++b)
                        C(b, a) = C(a, b) = C(a, b) / nj + floor(a, b);
                gj.prior = nj / n;
            }
            if (!gj.factor()) {
                gj.cov = Eigen::MatrixXd::Identity(N, N);
                gj.factor();
            }
        }
        double ps = 0;
        for (auto& gj : mix.comp)
            ps += gj.prior;
        for (auto& gj : mix.comp)
            gj.prior /= ps;
        // E step.
        double ll = 0;
        for (int j = 0; j < K; ++j)
            log_prior[j] = std::log(mix.comp[j].prior);
        for (int i = 0; i < n; ++i) {
            for (int j = 0; j < K; ++j)
                lp[j] = log_prior[j] + mix.comp[j].log_pdf(x[i]);
            double l = log_sum_exp(lp);
            ll += l;
            for (int j = 0; j < K; ++j)
                R(i, j) = std::exp(lp[j] - l);
        }
        mix.loglik = ll;
        if (std::abs(ll - prev) < 1e-10 * std::max(1.0, std::abs(ll)))
            break;
        prev = ll;
    }
    return mix;
}

/// Naming rule on the members' median statistics (all cosine-weighted at
/// the specular direction θh < 0.5°, which cancels the 1/(cosθi cosθo) rise
/// every microfacet lobe has toward grazing):
///   sharpness s = π·(peak/peak_cos) / max(diffuse, 1e-3): the specular peak
///     over the off-specular level (θh > 40°);
///   Fresnel rise r: the specular excess over the diffuse floor at θd 65–80°
///     over the same at θd < 45°. Dielectrics rise several-fold toward
///     grazing (Fresnel from ~4% toward 100%), conductors stay flat;
///   diffuse share f = diffuse / albedo: a conductor has no diffuse base.
///   s < 4                → "diffuse"        (no specular highlight)
///   r < 2 and f < 0.4    → "metal"          (highlight, no dielectric rise, no base)
///   s ≥ 200              → "specular-paint" (sharp highlight over a diffuse base)
///   otherwise            → "glossy-plastic" (broad highlight over a diffuse base)
std::string name_class(
    const std::vector<BrdfStats>& st, const std::vector<int>& members, double& sharpness)
{
    std::vector<double> s, r, f;
    for (int k : members) {
        const BrdfStats& b = st[k];
        s.push_back(kPi * b.peak / b.peak_cos / std::max(b.diffuse, 1e-3));
        const double floor = b.diffuse / kPi;
        const double sp = b.peak - floor * b.peak_cos, sg = b.grazing - floor * b.grazing_cos;
        r.push_back(sp > 1e-6 ? std::max(0.0, sg) / sp : 1.0);
        f.push_back(b.albedo > 1e-9 ? b.diffuse / b.albedo : 1.0);
    }
    auto median = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v.empty() ? 0.0 : v[v.size() / 2];
    };
    const double ms = median(s), mr = median(r), mf = median(f);
    sharpness = ms;
    if (ms < 4)
        return "diffuse";
    if (mr < 2 && mf < 0.4)
        return "metal";
    if (ms >= 200)
        return "specular-paint";
    return "glossy-plastic";
}

std::string model_key(const Basis& basis, const ClassModelOptions& o)
{
    Digest d;
    d.update(std::string("merlfit-classes"));
    d.update_int(kFormatVersion);
    d.update(basis.digest());
    d.update_int(o.dims);
    d.update_int(o.components);
    d.update_int(kPeak);
    d.update_int(kThetaDStep);
    d.update_int(kPhiDStepAtPeak);
    d.update_int(kThetaHStepAway);
    d.update_int(kPhiDStepAway);
    return d.hex();
}

} // namespace

namespace {

constexpr const char* kLatticeTag = "merlfit-lattice";

// The fields of a lattice entry before its values: the count they call for, or -1.
int64_t lattice_head(BlobReader& r, std::size_t brdfs, std::size_t bins)
{
    if (std::size_t(r.i64()) != brdfs || std::size_t(r.i64()) != bins)
        return -1;
    return int64_t(brdfs * bins);
}

} // namespace

bool detail::lattice_from_blob(
    const std::vector<char>& blob, std::size_t brdfs, std::size_t bins, std::vector<float>& values)
{
    std::vector<float> v;
    if (!floats_from_blob(blob, kLatticeTag, kLatticeFormat,
            [&](BlobReader& r) { return lattice_head(r, brdfs, bins); }, v)
        || !all_finite(v.data(), v.size()))
        return false;
    values = std::move(v);
    return true;
}

bool detail::class_model_from_blob(
    const std::vector<char>& blob, int dims, std::size_t brdfs, ClassModel& model)
{
    return deserialise(blob, model) && valid_model(model, dims, brdfs);
}

double ClassModel::neg_log_component(std::size_t j, const std::vector<double>& z) const
{
    const int N = dims;
    const MaterialClass& c = classes[j];
    if (int(c.mean.size()) != N || int(c.cov.size()) != N * N || int(z.size()) != N
        || !(c.prior > 0))
        return std::numeric_limits<double>::infinity();
    Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> C(
        c.cov.data(), N, N);
    Eigen::LLT<Eigen::MatrixXd> llt{Eigen::MatrixXd(C)};
    if (llt.info() != Eigen::Success)
        return std::numeric_limits<double>::infinity();
    Eigen::VectorXd d(N);
    for (int i = 0; i < N; ++i)
        d[i] = z[i] - c.mean[i];
    Eigen::MatrixXd L = llt.matrixL();
    Eigen::VectorXd s = L.triangularView<Eigen::Lower>().solve(d);
    double logdet = 0;
    for (int i = 0; i < N; ++i)
        logdet += 2 * std::log(L(i, i));
    return -std::log(c.prior) + 0.5 * (N * std::log(2 * kPi) + logdet) + 0.5 * s.squaredNorm();
}

double ClassModel::neg_log_prior(const std::vector<double>& z) const
{
    std::vector<double> lp;
    lp.reserve(classes.size());
    for (std::size_t j = 0; j < classes.size(); ++j) {
        double nl = neg_log_component(j, z);
        if (std::isfinite(nl))
            lp.push_back(-nl);
    }
    if (lp.empty())
        return std::numeric_limits<double>::infinity();
    return -log_sum_exp(lp);
}

namespace {

/// Every material's values on the lattice: raw[(m·3 + c)·nb + b] (threads over materials).
bool gather_lattice(const Basis& basis, const BinSet& lat, int nthreads, std::vector<float>& raw,
    std::string& error)
{
    const std::size_t nb = lat.bins.size(), nm = basis.materials();
    detail::reserve_huge(raw, nm * 3 * nb); // filled once: fewer page faults
    raw.assign(nm * 3 * nb, 0.0f);
    std::mutex mu;
    std::string first_error;
    detail::parallel_for_each(nm, nthreads, [&](std::size_t m, int) {
        std::string e;
        if (!basis.gather(m, lat.bins.data(), nb, raw.data() + m * 3 * nb, e)) {
            std::lock_guard<std::mutex> lock(mu);
            if (first_error.empty())
                first_error = e;
        }
    });
    if (!first_error.empty()) {
        error = "build_class_model: " + first_error;
        return false;
    }
    return true;
}

/// Cache key of the lattice values of `basis`.
std::string lattice_key(const Basis& basis, const BinSet& lat)
{
    Digest d;
    d.update(std::string("merlfit-lattice"));
    d.update_int(kLatticeFormat);
    d.update(basis.digest());
    d.update_int(int64_t(basis.brdfs()));
    d.update(lat.bins.data(), lat.bins.size() * sizeof(uint32_t));
    return d.hex();
}

std::vector<char> lattice_blob(const std::vector<float>& raw, std::size_t brdfs, std::size_t bins)
{
    BlobWriter w(kLatticeTag, kLatticeFormat);
    w.i64(int64_t(brdfs));
    w.i64(int64_t(bins));
    w.vec(raw);
    return std::move(w.bytes());
}

/// The lattice values of `basis` (raw, as gather_lattice). An exclusion
/// (Basis::subset_of) with a cache directory takes its materials' planes of
/// the whole basis's values, kept in the cache by the first exclusion, which
/// gathers the whole basis (it falls back to its own materials when a
/// material it leaves out cannot be read): every leave-one-out class model
/// after it reads no MERL file.
bool lattice_values(const Basis& basis, const BinSet& lat, const ClassModelOptions& options,
    std::vector<float>& raw, std::string& error)
{
    std::vector<std::size_t> kept;
    const Basis* whole = options.cache_dir.empty() ? nullptr : basis.subset_of(kept);
    if (!whole)
        return gather_lattice(basis, lat, options.nthreads, raw, error);
    const std::size_t nb = lat.bins.size(), plane = 3 * nb;
    const std::string key = lattice_key(*whole, lat);
    std::vector<float> all;
    // Read straight into `all` (one 37 MB array, not the entry's bytes and a copy).
    if (!cache_read_floats(options.cache_dir, "lattice", key, kLatticeTag, kLatticeFormat,
            [&](BlobReader& r) { return lattice_head(r, whole->brdfs(), nb); }, all)
        || !all_finite(all.data(), all.size())) {
        all.clear();
        std::string whole_error;
        if (!gather_lattice(*whole, lat, options.nthreads, all, whole_error))
            return gather_lattice(basis, lat, options.nthreads, raw, error);
        std::string e;
        cache_write(options.cache_dir, "lattice", key, lattice_blob(all, whole->brdfs(), nb),
            e); // best effort
    }
    // The kept planes move to the front in place (a subset keeps its whole
    // basis's order, so each plane lands on one already moved or left out):
    // no second 37 MB array.
    for (std::size_t m = 0; m < kept.size(); ++m) {
        if (kept[m] >= whole->materials() || (m > 0 && kept[m] <= kept[m - 1]))
            return gather_lattice(basis, lat, options.nthreads, raw, error);
        if (kept[m] != m)
            std::copy_n(all.data() + kept[m] * plane, plane, all.data() + m * plane);
    }
    all.resize(kept.size() * plane);
    raw = std::move(all);
    return true;
}

/// Lattice positions measured (and finite) in every material and channel.
std::vector<std::size_t> measured_everywhere(const std::vector<float>& raw, std::size_t nb)
{
    std::vector<char> keep(nb, 1);
    for (std::size_t k = 0; k < raw.size() / nb; ++k) {
        const float* col = raw.data() + k * nb;
        for (std::size_t b = 0; b < nb; ++b)
            if (!(col[b] >= 0) || !std::isfinite(col[b]))
                keep[b] = 0;
    }
    std::vector<std::size_t> kept;
    for (std::size_t b = 0; b < nb; ++b)
        if (keep[b])
            kept.push_back(b);
    return kept;
}

/// Naming statistics of every basis BRDF (see BrdfStats), and the mean of
/// all basis BRDFs at each kept bin.
void brdf_statistics(const std::vector<float>& raw, const BinSet& lat,
    const std::vector<std::size_t>& kept, int nthreads, std::vector<BrdfStats>& stats,
    std::vector<double>& mean_bin)
{
    const std::size_t nb = lat.bins.size(), nk = kept.size(), n3 = raw.size() / nb;
    stats.assign(n3, BrdfStats());
    mean_bin.assign(nk, 0.0);
    double norm = 0;
    for (std::size_t a = 0; a < nk; ++a)
        norm += lat.cosw[kept[a]] / kPi;
    detail::parallel_for_chunks(nk, 4096, nthreads, [&](std::size_t a0, std::size_t a1) {
        for (std::size_t k = 0; k < n3; ++k) {
            const float* col = raw.data() + k * nb;
            for (std::size_t a = a0; a < a1; ++a)
                mean_bin[a] += col[kept[a]] / double(n3);
        }
    });
    detail::parallel_for_each(n3, nthreads, [&](std::size_t k, int) {
        const float* col = raw.data() + k * nb;
        double alb = 0, dsum = 0, psum = 0, pcos = 0, gsum = 0, gcos = 0;
        int dn = 0, pn = 0, gn = 0;
        for (std::size_t a = 0; a < nk; ++a) {
            const std::size_t b = kept[a];
            const double v = col[b], cc = lat.cosines[b];
            alb += v * lat.cosw[b];
            if (lat.theta_h[b] >= 60 && lat.theta_d[b] < kPi / 3) { // θh > 40°
                dsum += v;
                ++dn;
            }
            if (lat.theta_h[b] <= 6) { // θh < 0.5°: the specular direction
                if (lat.theta_d[b] < kPi / 4) {
                    psum += v * cc;
                    pcos += cc;
                    ++pn;
                } else if (lat.theta_d[b] >= kPi * 65 / 180 && lat.theta_d[b] <= kPi * 80 / 180) {
                    gsum += v * cc;
                    gcos += cc;
                    ++gn;
                }
            }
        }
        BrdfStats& s = stats[k];
        s.albedo = norm > 0 ? alb / norm : 0;
        s.diffuse = dn ? kPi * dsum / dn : 0;
        s.peak = pn ? psum / pn : 0;
        s.peak_cos = pn ? pcos / pn : 1;
        s.grazing = gn ? gsum / gn : 0;
        s.grazing_cos = gn ? gcos / gn : 1;
    });
}

/// Uncentred SVD of the weighted columns: the N×3n projection (largest N
/// eigenpairs of the Gram XᵀX, deterministic orientation).
bool reduced_projection(const std::vector<float>& raw, const BinSet& lat,
    const std::vector<std::size_t>& kept, const std::vector<double>& mean_bin, int N, int nthreads,
    std::vector<double>& projection, std::string& error)
{
    const std::size_t nb = lat.bins.size(), nk = kept.size();
    const int n3 = int(raw.size() / nb);
    double mean_all = 0;
    for (double v : mean_bin)
        mean_all += v / double(nk);
    const double eps = 1e-3 * mean_all + 1e-30;
    // The weight of each kept bin: its measure over the compressed mean BRDF.
    std::vector<double> scale(nk);
    for (std::size_t a = 0; a < nk; ++a)
        scale[a] = lat.geo[kept[a]] / std::pow(mean_bin[a] + eps, kCompression);
    // The weighted columns x = float(ρ · scale) are made panel by panel as
    // the Gram needs them, never stored whole (37 MB of fresh memory for 100
    // materials).
    std::vector<double> gram;
    solver::gram_from_rows(
        nk, n3,
        [&](int k, std::size_t r0, std::size_t n, double* out) {
            const float* col = raw.data() + std::size_t(k) * nb;
            for (std::size_t a = r0; a < r0 + n; ++a)
                out[a - r0] = double(float(col[kept[a]] * scale[a]));
        },
        gram, nthreads);
    solver::Spectrum spec;
    if (!solver::spectrum(gram, n3, spec, error)) {
        error = "build_class_model: " + error;
        return false;
    }
    projection.assign(std::size_t(N) * n3, 0.0);
    for (int i = 0; i < N; ++i) {
        int e = n3 - 1 - i; // values ascending
        double s = std::sqrt(std::max(0.0, spec.values[e]));
        const double* v = spec.vectors.data() + std::size_t(e) * n3;
        double sum = 0;
        for (int k = 0; k < n3; ++k)
            sum += v[k];
        double sign = sum < 0 ? -1.0 : 1.0;
        for (int k = 0; k < n3; ++k)
            projection[std::size_t(i) * n3 + k] = sign * s * v[k];
    }
    return true;
}

/// Values of every BRDF at the kept bins of the plausibility lattice, row-major.
std::vector<float> plausibility_lattice(
    const std::vector<float>& raw, const BinSet& lat, const std::vector<std::size_t>& kept)
{
    const std::size_t nb = lat.bins.size(), n3 = raw.size() / nb;
    std::vector<std::size_t> rows;
    for (std::size_t b : kept)
        if (lat.plausibility[b])
            rows.push_back(b);
    std::vector<float> out(rows.size() * n3);
    // 16 columns at a time, so that each row's values land in one cache line
    // and each column is read in order (value by value, every read came from
    // another column, 120 KB away). With the lattice made once per process:
    // an exclusion's class model from the cached lattice values took
    // 0.138–0.150 s, now 0.132–0.136 s (six runs each, alternating).
    constexpr std::size_t kColumns = 16;
    for (std::size_t k0 = 0; k0 < n3; k0 += kColumns) {
        const std::size_t k1 = std::min(n3, k0 + kColumns);
        for (std::size_t r = 0; r < rows.size(); ++r)
            for (std::size_t k = k0; k < k1; ++k)
                out[r * n3 + k] = raw[k * nb + rows[r]];
    }
    return out;
}

/// The Gaussian mixture of the points z_k (columns of the projection),
/// fitted in standardised coordinates (best of kRestarts), with the
/// standardisation μ, sd and each point's most probable component.
struct FittedMixture {
    Mixture mix;
    Eigen::VectorXd mu, sd;
    std::vector<int> assign;
};

FittedMixture fit_mixture(const std::vector<double>& projection, int N, int n3, int K, int nthreads)
{
    FittedMixture f;
    std::vector<Eigen::VectorXd> pts(n3, Eigen::VectorXd(N));
    f.mu = Eigen::VectorXd::Zero(N);
    f.sd = Eigen::VectorXd(N);
    for (int k = 0; k < n3; ++k) {
        for (int i = 0; i < N; ++i)
            pts[k][i] = projection[std::size_t(i) * n3 + k];
        f.mu += pts[k] / n3;
    }
    for (int i = 0; i < N; ++i) {
        double v = 0;
        for (int k = 0; k < n3; ++k)
            v += (pts[k][i] - f.mu[i]) * (pts[k][i] - f.mu[i]) / n3;
        f.sd[i] = v > 0 ? std::sqrt(v) : 1.0;
    }
    std::vector<Eigen::VectorXd> u(n3);
    for (int k = 0; k < n3; ++k)
        u[k] = (pts[k] - f.mu).cwiseQuotient(f.sd);
    const int Keff = std::min(K, n3);
    // The restarts are independent: fitted in parallel, chosen in order.
    std::vector<Mixture> fits(kRestarts);
    detail::parallel_for_each(std::size_t(kRestarts), nthreads, [&](std::size_t r, int) {
        fits[r] = fit_gmm(u, Keff, 0x6d65726cull + 7919ull * uint64_t(r));
    });
    for (Mixture& m : fits)
        if (m.loglik > f.mix.loglik + 1e-9 * std::abs(f.mix.loglik) || f.mix.comp.empty())
            f.mix = std::move(m);
    f.assign.assign(n3, 0);
    for (int k = 0; k < n3; ++k) {
        int arg = 0;
        double best = -std::numeric_limits<double>::infinity();
        for (int j = 0; j < Keff; ++j) {
            double lp = std::log(f.mix.comp[j].prior) + f.mix.comp[j].log_pdf(u[k]);
            if (lp > best) {
                best = lp;
                arg = j;
            }
        }
        f.assign[k] = arg;
    }
    return f;
}

/// Non-empty components as named classes in z units (m = μ + sd∘m_u,
/// C = diag(sd) C_u diag(sd)), ordered by sharpness (diffuse first), names
/// shared by several classes suffixed by sharpness rank; the assignment in
/// that order.
void named_classes(
    const FittedMixture& f, const std::vector<BrdfStats>& stats, int N, ClassModel& out)
{
    const int n3 = int(f.assign.size()), Keff = int(f.mix.comp.size());
    struct Tmp {
        MaterialClass c;
        double sharp = 0;
    };
    std::vector<Tmp> tmp;
    std::vector<int> remap(Keff, -1);
    double prior_sum = 0;
    for (int j = 0; j < Keff; ++j) {
        Tmp t;
        for (int k = 0; k < n3; ++k)
            if (f.assign[k] == j)
                t.c.members.push_back(k);
        if (t.c.members.empty())
            continue;
        const Gaussian& g = f.mix.comp[j];
        t.c.prior = g.prior;
        prior_sum += g.prior;
        t.c.mean.resize(N);
        t.c.cov.resize(std::size_t(N) * N);
        for (int i = 0; i < N; ++i) {
            t.c.mean[i] = f.mu[i] + f.sd[i] * g.mean[i];
            for (int q = 0; q < N; ++q)
                t.c.cov[std::size_t(i) * N + q] = f.sd[i] * g.cov(i, q) * f.sd[q];
        }
        t.c.name = name_class(stats, t.c.members, t.sharp);
        remap[j] = int(tmp.size());
        tmp.push_back(std::move(t));
    }
    std::vector<int> order(tmp.size());
    for (std::size_t i = 0; i < order.size(); ++i)
        order[i] = int(i);
    std::stable_sort(
        order.begin(), order.end(), [&](int a, int b) { return tmp[a].sharp < tmp[b].sharp; });
    std::vector<int> rank(tmp.size());
    for (std::size_t i = 0; i < order.size(); ++i)
        rank[order[i]] = int(i);
    std::map<std::string, int> total, seen;
    for (const Tmp& t : tmp)
        ++total[t.c.name];
    for (int idx : order) {
        MaterialClass c = tmp[idx].c;
        c.prior /= prior_sum;
        int g = total[c.name], r = seen[c.name]++;
        static const char* const two[] = {"rough", "sharp"};
        static const char* const three[] = {"rough", "glossy", "sharp"};
        static const char* const four[] = {"rough", "glossy", "sharp", "mirror"};
        if (g == 2)
            c.name += std::string("-") + two[r];
        else if (g == 3)
            c.name += std::string("-") + three[r];
        else if (g == 4)
            c.name += std::string("-") + four[r];
        else if (g > 4)
            c.name += "-" + std::to_string(r + 1);
        out.classes.push_back(std::move(c));
    }
    out.assignment.resize(n3);
    for (int k = 0; k < n3; ++k)
        out.assignment[k] = rank[remap[f.assign[k]]];
}

bool check_class_options(const Basis& basis, const ClassModelOptions& o, std::string& error)
{
    const int n3 = int(basis.brdfs()), N = o.dims, K = o.components;
    if (N < 1 || K < 1) {
        error = "build_class_model: dims " + std::to_string(N) + " and components "
            + std::to_string(K) + " must be at least 1";
        return false;
    }
    if (n3 == 0) {
        error = "build_class_model: empty basis \"" + basis.source() + "\"";
        return false;
    }
    if (N > n3) {
        error = "build_class_model: " + std::to_string(N) + " dims exceed the " + std::to_string(n3)
            + " basis BRDFs of \"" + basis.source() + "\"";
        return false;
    }
    return true;
}

} // namespace

bool build_class_model(
    const Basis& basis, const ClassModelOptions& options, ClassModel& model, std::string& error)
{
    if (!check_class_options(basis, options, error))
        return false;
    const int n3 = int(basis.brdfs()), N = options.dims;
    const std::string key = model_key(basis, options);
    CacheLock build_lock; // concurrent builders take turns (cache.h)
    if (!options.cache_dir.empty()) {
        auto read_cached = [&] {
            std::vector<char> blob;
            ClassModel cached;
            if (cache_read(options.cache_dir, "classes", key, blob)
                && detail::class_model_from_blob(blob, N, std::size_t(n3), cached)
                && cached.basis_digest == basis.digest()) {
                model = std::move(cached);
                return true;
            }
            return false;
        };
        if (read_cached())
            return true;
        if (build_lock.acquire(options.cache_dir, "classes", key) && read_cached())
            return true;
    }
    // Lattice → features (statistics, reduced coordinates) → mixture → names.
    static const BinSet lat = lattice(); // fixed: made once per process
    std::vector<float> raw;
    if (!lattice_values(basis, lat, options, raw, error))
        return false;
    const std::vector<std::size_t> kept = measured_everywhere(raw, lat.bins.size());
    if (kept.size() < std::size_t(N) * 4) {
        error = "build_class_model: only " + std::to_string(kept.size()) + " of "
            + std::to_string(lat.bins.size()) + " lattice bins are measured in every material of \""
            + basis.source() + "\"";
        return false;
    }
    std::vector<BrdfStats> stats;
    std::vector<double> mean_bin;
    brdf_statistics(raw, lat, kept, options.nthreads, stats, mean_bin);
    ClassModel out;
    out.dims = N;
    out.basis_digest = basis.digest();
    out.offset.assign(N, 0.0);
    if (!reduced_projection(raw, lat, kept, mean_bin, N, options.nthreads, out.projection, error))
        return false;
    out.lattice = plausibility_lattice(raw, lat, kept);
    raw.clear();
    raw.shrink_to_fit();
    named_classes(
        fit_mixture(out.projection, N, n3, options.components, options.nthreads), stats, N, out);
    if (!options.cache_dir.empty()) {
        std::string e;
        cache_write(options.cache_dir, "classes", key, serialise(out), e); // best effort
    }
    model = std::move(out);
    return true;
}

} // namespace merlfit
