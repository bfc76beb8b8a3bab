// Material classes (classes.h): a lighting-independent clustering of the 3n
// single-channel basis BRDFs.
//
// 1. Bins: a fixed lattice of MERL bins (every θh index, every 3rd θd index,
//    every 12th φd index), keeping only bins above both horizons and measured
//    in every material and channel (one missing value drops the bin for all).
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

#include <merlfit/estimate.h>
#include <merlfit/merlfit.h>

#include "cache.h"
#include "solver.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <mutex>
#include <random>
#include <thread>

namespace merlfit {

namespace {

constexpr int kFormatVersion = 1;
constexpr int kThetaDStep = 3;
constexpr int kPhiDStep = 12;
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
    std::vector<int> theta_h; // θh index
    std::vector<double> theta_d;
};

BinSet lattice()
{
    BinSet s;
    for (int i = 0; i < kMerlThetaH; ++i)
        for (int j = 0; j < kMerlThetaD; j += kThetaDStep)
            for (int k = 0; k < kMerlPhiD; k += kPhiDStep) {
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
                s.geo.push_back(std::sqrt(ci * co * J));
                s.theta_h.push_back(i);
                s.theta_d.push_back(td);
            }
    return s;
}

/// Per-BRDF statistics for the naming rule.
struct BrdfStats {
    double albedo = 0; // cosine-weighted mean reflectance (1 for ρ = 1/π)
    double diffuse = 0; // π × mean ρ off specular (θh > 40°, θd < 60°)
    double peak = 0; // mean ρ near the specular direction (θh < ~0.5°, θd < 45°)
    double grazing = 0; // the same at θd in [65°, 80°] (Fresnel rise)
};

// ---- small serialiser for the cache blob ----
struct Writer {
    std::vector<char> b;
    void raw(const void* p, std::size_t n)
    {
        const char* c = static_cast<const char*>(p);
        b.insert(b.end(), c, c + n);
    }
    void i64(int64_t v) { raw(&v, sizeof v); }
    void f64(double v) { raw(&v, sizeof v); }
    void str(const std::string& s)
    {
        i64(int64_t(s.size()));
        raw(s.data(), s.size());
    }
    void vec(const std::vector<double>& v)
    {
        i64(int64_t(v.size()));
        raw(v.data(), v.size() * sizeof(double));
    }
    void ivec(const std::vector<int>& v)
    {
        i64(int64_t(v.size()));
        for (int x : v)
            i64(x);
    }
};
struct Reader {
    const std::vector<char>& b;
    std::size_t pos = 0;
    bool ok = true;
    bool raw(void* p, std::size_t n)
    {
        if (!ok || pos + n > b.size())
            return ok = false;
        std::memcpy(p, b.data() + pos, n);
        pos += n;
        return true;
    }
    int64_t i64()
    {
        int64_t v = 0;
        raw(&v, sizeof v);
        return v;
    }
    double f64()
    {
        double v = 0;
        raw(&v, sizeof v);
        return v;
    }
    std::string str()
    {
        int64_t n = i64();
        if (n < 0 || std::size_t(n) > b.size())
            ok = false;
        if (!ok)
            return {};
        std::string s(static_cast<std::size_t>(n), '\0');
        raw(&s[0], std::size_t(n));
        return s;
    }
    std::vector<double> vec()
    {
        int64_t n = i64();
        if (n < 0 || std::size_t(n) * sizeof(double) > b.size())
            ok = false;
        if (!ok)
            return {};
        std::vector<double> v(static_cast<std::size_t>(n));
        raw(v.data(), v.size() * sizeof(double));
        return v;
    }
    std::vector<int> ivec()
    {
        int64_t n = i64();
        if (n < 0 || std::size_t(n) * 8 > b.size())
            ok = false;
        if (!ok)
            return {};
        std::vector<int> v(static_cast<std::size_t>(n));
        for (int& x : v)
            x = int(i64());
        return v;
    }
};

std::vector<char> serialise(const ClassModel& m)
{
    Writer w;
    w.str("merlfit-classes");
    w.i64(kFormatVersion);
    w.i64(m.dims);
    w.str(m.basis_digest);
    w.i64(int64_t(m.classes.size()));
    for (const MaterialClass& c : m.classes) {
        w.str(c.name);
        w.ivec(c.members);
        w.f64(c.prior);
        w.vec(c.mean);
        w.vec(c.cov);
    }
    w.ivec(m.assignment);
    w.vec(m.projection);
    w.vec(m.offset);
    return w.b;
}

bool deserialise(const std::vector<char>& blob, ClassModel& m)
{
    Reader r{blob};
    if (r.str() != "merlfit-classes" || r.i64() != kFormatVersion)
        return false;
    m = ClassModel();
    m.dims = int(r.i64());
    m.basis_digest = r.str();
    int64_t n = r.i64();
    if (!r.ok || n < 0 || n > 4096)
        return false;
    m.classes.resize(std::size_t(n));
    for (MaterialClass& c : m.classes) {
        c.name = r.str();
        c.members = r.ivec();
        c.prior = r.f64();
        c.mean = r.vec();
        c.cov = r.vec();
    }
    m.assignment = r.ivec();
    m.projection = r.vec();
    m.offset = r.vec();
    return r.ok && r.pos == blob.size();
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
        Eigen::VectorXd d = chol.triangularView<Eigen::Lower>().solve(x - mean);
        return log_norm - 0.5 * d.squaredNorm();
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
    std::vector<double> lp(K);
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
                Eigen::VectorXd m = Eigen::VectorXd::Zero(N);
                for (int i = 0; i < n; ++i)
                    m += R(i, j) * x[i];
                m /= nj;
                Eigen::MatrixXd C = Eigen::MatrixXd::Zero(N, N);
                for (int i = 0; i < n; ++i) {
                    Eigen::VectorXd d = x[i] - m;
                    C += R(i, j) * d * d.transpose();
                }
                gj.mean = m;
                gj.cov = C / nj + floor;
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
        for (int i = 0; i < n; ++i) {
            for (int j = 0; j < K; ++j)
                lp[j] = std::log(mix.comp[j].prior) + mix.comp[j].log_pdf(x[i]);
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

/// Naming rule on the members' median statistics:
///   sharpness s = π·peak / max(diffuse, 1e-3): specular peak over the
///     off-specular level (θh > 40°);
///   Fresnel rise r: the near-specular excess over the diffuse floor at
///     θd 65–80° over the same excess at θd < 45°. Dielectrics rise several-fold toward grazing
///     (Fresnel from ~4% to 100%), conductors stay nearly flat.
///   s < 4            → "diffuse"        (no specular highlight)
///   r < 2            → "metal"          (highlight without a dielectric Fresnel rise)
///   s ≥ 200          → "specular-paint" (sharp highlight over a diffuse base)
///   otherwise        → "glossy-plastic" (broad highlight over a diffuse base)
std::string name_class(
    const std::vector<BrdfStats>& st, const std::vector<int>& members, double& sharpness)
{
    std::vector<double> s, r;
    for (int k : members) {
        const BrdfStats& b = st[k];
        s.push_back(kPi * b.peak / std::max(b.diffuse, 1e-3));
        // Specular excess over the diffuse floor at both θd.
        double floor = b.diffuse / kPi, sp = b.peak - floor, sg = b.grazing - floor;
        r.push_back(sp > 1e-6 ? std::max(0.0, sg) / sp : 1.0);
    }
    auto median = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v.empty() ? 0.0 : v[v.size() / 2];
    };
    double ms = median(s), mr = median(r);
    sharpness = ms;
    if (ms < 4)
        return "diffuse";
    if (mr < 2)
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
    d.update_int(kThetaDStep);
    d.update_int(kPhiDStep);
    return d.hex();
}

} // namespace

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

bool build_class_model(
    const Basis& basis, const ClassModelOptions& options, ClassModel& model, std::string& error)
{
    const int n3 = int(basis.brdfs());
    const int N = options.dims, K = options.components;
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
    const std::string key = model_key(basis, options);
    CacheLock build_lock; // concurrent builders take turns (cache.h)
    if (!options.cache_dir.empty()) {
        auto read_cached = [&] {
            std::vector<char> blob;
            ClassModel cached;
            if (cache_read(options.cache_dir, "classes", key, blob) && deserialise(blob, cached)
                && cached.basis_digest == basis.digest() && cached.dims == N
                && int(cached.assignment.size()) == n3) {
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

    // 1. Gather every material on the lattice (threads over materials).
    BinSet lat = lattice();
    const std::size_t nb = lat.bins.size();
    const std::size_t nm = basis.materials();
    std::vector<float> raw(nm * 3 * nb);
    {
        std::atomic<std::size_t> next{0};
        std::mutex mu;
        std::string first_error;
        int nt = int(std::min<std::size_t>(std::size_t(thread_count(options.nthreads)), nm));
        auto work = [&]() {
            for (;;) {
                std::size_t m = next++;
                if (m >= nm)
                    return;
                std::string e;
                if (!basis.gather(m, lat.bins.data(), nb, raw.data() + m * 3 * nb, e)) {
                    std::lock_guard<std::mutex> lock(mu);
                    if (first_error.empty())
                        first_error = e;
                }
            }
        };
        std::vector<std::thread> th;
        for (int t = 1; t < nt; ++t)
            th.emplace_back(work);
        work();
        for (auto& t : th)
            t.join();
        if (!first_error.empty()) {
            error = "build_class_model: " + first_error;
            return false;
        }
    }
    // 2. Keep bins measured (and finite) in every material and channel.
    std::vector<char> keep(nb, 1);
    for (std::size_t k = 0; k < nm * 3; ++k) {
        const float* col = raw.data() + k * nb;
        for (std::size_t b = 0; b < nb; ++b)
            if (!(col[b] >= 0) || !std::isfinite(col[b]))
                keep[b] = 0;
    }
    std::vector<std::size_t> kept;
    for (std::size_t b = 0; b < nb; ++b)
        if (keep[b])
            kept.push_back(b);
    const std::size_t nk = kept.size();
    if (nk < std::size_t(N) * 4) {
        error = "build_class_model: only " + std::to_string(nk) + " of " + std::to_string(nb)
            + " lattice bins are measured in every material of \"" + basis.source() + "\"";
        return false;
    }
    // Statistics for the names, and the basis mean per bin.
    std::vector<BrdfStats> stats(n3);
    std::vector<double> mean_bin(nk, 0.0);
    {
        double norm = 0;
        for (std::size_t a = 0; a < nk; ++a)
            norm += lat.cosw[kept[a]] / kPi;
        for (int k = 0; k < n3; ++k) {
            const float* col = raw.data() + std::size_t(k) * nb;
            double alb = 0, dsum = 0, psum = 0, gsum = 0;
            int dn = 0, pn = 0, gn = 0;
            for (std::size_t a = 0; a < nk; ++a) {
                std::size_t b = kept[a];
                double v = col[b];
                mean_bin[a] += v / n3;
                alb += v * lat.cosw[b];
                if (lat.theta_h[b] >= 60 && lat.theta_d[b] < kPi / 3) { // θh > 40°
                    dsum += v;
                    ++dn;
                }
                if (lat.theta_h[b] <= 6 && lat.theta_d[b] < kPi / 4) { // θh < 0.4°
                    psum += v;
                    ++pn;
                }
            }
            stats[k].albedo = norm > 0 ? alb / norm : 0;
            stats[k].diffuse = dn ? kPi * dsum / dn : 0;
            stats[k].peak = pn ? psum / pn : 0;
            stats[k].grazing = gn ? gsum / gn : 0;
        }
    }
    double mean_all = 0;
    for (double v : mean_bin)
        mean_all += v / double(nk);
    const double eps = 1e-3 * mean_all + 1e-30;
    // 3. Weighted columns, Gram, eigen-decomposition.
    std::vector<float> X(std::size_t(n3) * nk);
    for (int k = 0; k < n3; ++k) {
        const float* col = raw.data() + std::size_t(k) * nb;
        float* dst = X.data() + std::size_t(k) * nk;
        for (std::size_t a = 0; a < nk; ++a)
            dst[a] = float(
                col[kept[a]] * lat.geo[kept[a]] / std::pow(mean_bin[a] + eps, kCompression));
    }
    raw.clear();
    raw.shrink_to_fit();
    std::vector<double> gram;
    solver::gram_from_columns(X.data(), nk, n3, gram);
    solver::Spectrum spec;
    if (!solver::spectrum(gram, n3, spec, error)) {
        error = "build_class_model: " + error;
        return false;
    }
    // Largest N eigenpairs (values ascending in spec).
    ClassModel out;
    out.dims = N;
    out.basis_digest = basis.digest();
    out.projection.assign(std::size_t(N) * n3, 0.0);
    out.offset.assign(N, 0.0);
    for (int i = 0; i < N; ++i) {
        int e = n3 - 1 - i;
        double s = std::sqrt(std::max(0.0, spec.values[e]));
        const double* v = spec.vectors.data() + std::size_t(e) * n3;
        double sum = 0;
        for (int k = 0; k < n3; ++k)
            sum += v[k];
        double sign = sum < 0 ? -1.0 : 1.0; // deterministic orientation
        for (int k = 0; k < n3; ++k)
            out.projection[std::size_t(i) * n3 + k] = sign * s * v[k];
    }
    // 4. Points z_k (column k of the projection), standardised for EM.
    std::vector<Eigen::VectorXd> pts(n3, Eigen::VectorXd(N));
    Eigen::VectorXd mu = Eigen::VectorXd::Zero(N), sd(N);
    for (int k = 0; k < n3; ++k) {
        for (int i = 0; i < N; ++i)
            pts[k][i] = out.projection[std::size_t(i) * n3 + k];
        mu += pts[k] / n3;
    }
    for (int i = 0; i < N; ++i) {
        double v = 0;
        for (int k = 0; k < n3; ++k)
            v += (pts[k][i] - mu[i]) * (pts[k][i] - mu[i]) / n3;
        sd[i] = v > 0 ? std::sqrt(v) : 1.0;
    }
    std::vector<Eigen::VectorXd> u(n3);
    for (int k = 0; k < n3; ++k)
        u[k] = (pts[k] - mu).cwiseQuotient(sd);
    const int Keff = std::min(K, n3);
    Mixture best;
    for (int r = 0; r < kRestarts; ++r) {
        Mixture m = fit_gmm(u, Keff, 0x6d65726cull + 7919ull * uint64_t(r));
        if (m.loglik > best.loglik + 1e-9 * std::abs(best.loglik) || best.comp.empty())
            best = std::move(m);
    }
    // 5. Assignment.
    std::vector<int> assign(n3, 0);
    std::vector<double> lp(Keff);
    for (int k = 0; k < n3; ++k) {
        int arg = 0;
        for (int j = 0; j < Keff; ++j) {
            lp[j] = std::log(best.comp[j].prior) + best.comp[j].log_pdf(u[k]);
            if (lp[j] > lp[arg])
                arg = j;
        }
        assign[k] = arg;
    }
    // Kept components, back in z units: m = μ + sd∘m_u, C = diag(sd) C_u diag(sd).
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
            if (assign[k] == j)
                t.c.members.push_back(k);
        if (t.c.members.empty())
            continue;
        const Gaussian& g = best.comp[j];
        t.c.prior = g.prior;
        prior_sum += g.prior;
        t.c.mean.resize(N);
        t.c.cov.resize(std::size_t(N) * N);
        for (int i = 0; i < N; ++i) {
            t.c.mean[i] = mu[i] + sd[i] * g.mean[i];
            for (int q = 0; q < N; ++q)
                t.c.cov[std::size_t(i) * N + q] = sd[i] * g.cov(i, q) * sd[q];
        }
        t.c.name = name_class(stats, t.c.members, t.sharp);
        remap[j] = int(tmp.size());
        tmp.push_back(std::move(t));
    }
    // Order classes by sharpness (diffuse first), then uniquify names.
    std::vector<int> order(tmp.size());
    for (std::size_t i = 0; i < order.size(); ++i)
        order[i] = int(i);
    std::stable_sort(
        order.begin(), order.end(), [&](int a, int b) { return tmp[a].sharp < tmp[b].sharp; });
    std::vector<int> rank(tmp.size());
    for (std::size_t i = 0; i < order.size(); ++i)
        rank[order[i]] = int(i);
    // Names shared by several classes get a suffix by sharpness rank.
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
        out.assignment[k] = rank[remap[assign[k]]];

    if (!options.cache_dir.empty()) {
        std::string e;
        cache_write(options.cache_dir, "classes", key, serialise(out), e); // best effort
    }
    model = std::move(out);
    return true;
}

} // namespace merlfit
