// Regularised least squares on Gram matrices (see solver.h), with Eigen's
// factorisations.

#include "solver.h"

#include "gram.h"
#include "simd4.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <sstream>

namespace merlfit {
namespace solver {

using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

template <class T> bool all_finite(const std::vector<T>& v)
{
    for (T x : v)
        if (!std::isfinite(x))
            return false;
    return true;
}

// Squared column norms below this fraction of the largest count as zero
// columns: a column 1e-14 times smaller than the largest carries nothing a
// float image can resolve.
constexpr double kZeroColumn = 1e-28;

/// The equilibrated regularised system Ã x = r̃ over the kept unknowns.
struct Equilibrated {
    std::vector<int> keep; // original index of each kept unknown
    VectorXd scale; // w = scale ∘ x
    MatrixXd A;
    VectorXd r;
};

/// The kept unknowns, their scales and Ã of equilibrate(): what depends on
/// G and D alone (r̃ is left empty).
Equilibrated equilibrate_matrix(const NormalSystem& sys, const Regulariser& reg, int& excluded)
{
    const int k = sys.k;
    std::vector<double> diag(k);
    double amax = 0;
    for (int i = 0; i < k; ++i) {
        double d = reg.diag.empty() ? 0.0 : reg.diag[i];
        diag[i] = sys.gram[std::size_t(i) * k + i] + d;
        amax = std::max(amax, diag[i]);
    }
    Equilibrated e;
    for (int i = 0; i < k; ++i)
        if (diag[i] > 0 && diag[i] > kZeroColumn * amax)
            e.keep.push_back(i);
    excluded = k - int(e.keep.size());
    const int n = int(e.keep.size());
    e.scale.resize(n);
    e.A.resize(n, n);
    for (int a = 0; a < n; ++a)
        e.scale[a] = 1.0 / std::sqrt(diag[e.keep[a]]);
    // In tiles: G is read by rows and Ã (column-major) written by columns,
    // each a few cache lines per tile instead of one per value.
    constexpr int kTile = 16;
    for (int a0 = 0; a0 < n; a0 += kTile)
        for (int c0 = 0; c0 < n; c0 += kTile)
            for (int c = c0; c < std::min(n, c0 + kTile); ++c) {
                const int j = e.keep[c];
                for (int a = a0; a < std::min(n, a0 + kTile); ++a) {
                    const int i = e.keep[a];
                    double v = sys.gram[std::size_t(i) * k + j];
                    if (i == j)
                        v += reg.diag.empty() ? 0.0 : reg.diag[i];
                    e.A(a, c) = v * e.scale[a] * e.scale[c];
                }
            }
    return e;
}

/// r̃ of the kept unknowns `keep` (scales `scale`): (b + Dμ) scaled.
VectorXd equilibrated_rhs(const std::vector<int>& keep, const VectorXd& scale,
    const NormalSystem& sys, const Regulariser& reg)
{
    const int n = int(keep.size());
    VectorXd r(n);
    for (int a = 0; a < n; ++a) {
        int i = keep[a];
        double d = reg.diag.empty() ? 0.0 : reg.diag[i];
        double mu = reg.mean.empty() ? 0.0 : reg.mean[i];
        r[a] = (sys.rhs[i] + d * mu) * scale[a];
    }
    return r;
}

Equilibrated equilibrate(const NormalSystem& sys, const Regulariser& reg, int& excluded)
{
    Equilibrated e = equilibrate_matrix(sys, reg, excluded);
    e.r = equilibrated_rhs(e.keep, e.scale, sys, reg);
    return e;
}

/// Truncated pseudo-inverse solve of a symmetric PSD system through its
/// eigen-decomposition (= its SVD). Eigenvalues below rel·max are dropped.
VectorXd eigen_solve(const MatrixXd& A, const VectorXd& r, double rel, double& condition, int& rank)
{
    Eigen::SelfAdjointEigenSolver<MatrixXd> es(A);
    const VectorXd& ev = es.eigenvalues();
    const MatrixXd& Q = es.eigenvectors();
    double emax = ev.size() ? std::max(ev.maxCoeff(), 0.0) : 0.0;
    double emin = ev.size() ? ev.minCoeff() : 0.0;
    condition = emin > 0 ? emax / emin : std::numeric_limits<double>::infinity();
    VectorXd qr = Q.transpose() * r;
    rank = 0;
    for (int i = 0; i < ev.size(); ++i) {
        if (ev[i] > rel * emax && ev[i] > 0) {
            qr[i] /= ev[i];
            ++rank;
        } else {
            qr[i] = 0;
        }
    }
    return Q * qr;
}

/// Cholesky of an equilibrated system with condition estimate; falls back
/// to the truncated eigen solve. Returns x.
VectorXd factor_solve(const MatrixXd& A, const VectorXd& r, SolveReport& report)
{
    const int n = int(A.rows());
    if (n == 0) {
        report.condition = 1;
        report.rank = 0;
        return VectorXd();
    }
    Eigen::LLT<MatrixXd> llt(A);
    if (llt.info() == Eigen::Success) {
        double rc = llt.rcond();
        double cond = rc > 0 ? 1.0 / rc : std::numeric_limits<double>::infinity();
        if (cond <= kMaxCondition) {
            VectorXd x = llt.solve(r);
            if (x.allFinite()) {
                report.condition = cond;
                report.rank = n;
                return x;
            }
        }
    }
    report.fell_back = true;
    double cond = 0;
    int rank = 0;
    VectorXd x = eigen_solve(A, r, 1.0 / kMaxCondition, cond, rank);
    report.condition = cond;
    report.rank = rank;
    return x;
}

using detail::Double4;
using detail::load4;

/// v = A w for `rows` row-major float rows of k values: four rows at once,
/// each summed in four lanes, so that every load of w serves four rows; the
/// last rows % 4 rows one by one.
/// (Four named sums: kept in an array inside the solve, they went through
/// the stack on every step.)
/// With the block bounds of Inequalities (lo, hi, abs_max), a block of
/// kBoundRows rows whose lower bound Σ_j (w_j > 0 ? lo_j : hi_j)·w_j exceeds
/// 1e-10·max|A|·Σ_j |w_j| (far above the round-off of either sum) is not
/// scanned: each of its v is set to that bound, > 0 like the exact value.
/// The rows that are scanned get the bits of the scan without bounds.
__attribute__((noinline)) void row_products(const float* A, int rows, std::size_t k,
    const double* w, double* v, const float* lo = nullptr, const float* hi = nullptr,
    float abs_max = 0)
{
    auto sum = [](Double4 s) { return (s[0] + s[1]) + (s[2] + s[3]); };
    std::vector<double> wp, wn;
    double margin = 0;
    if (lo) {
        wp.resize(k);
        wn.resize(k);
        double l1 = 0;
        for (std::size_t j = 0; j < k; ++j) {
            wp[j] = std::max(w[j], 0.0);
            wn[j] = std::min(w[j], 0.0);
            l1 += std::abs(w[j]);
        }
        // Above the round-off of either sum: Σ_j |A_bj w_j| ≤ max|A| · Σ_j |w_j|.
        margin = 1e-10 * double(abs_max) * l1;
    }
    const int bounded = lo ? rows / kBoundRows * kBoundRows : 0;
    int b = 0;
    for (; b + 4 <= rows; b += 4) {
        if (b < bounded && b % kBoundRows == 0) {
            const float* l = lo + std::size_t(b / kBoundRows) * k;
            const float* h = hi + std::size_t(b / kBoundRows) * k;
            // In four independent lanes of sums (any order bounds the same
            // way; one chain of adds was as slow as scanning the rows).
            Double4 q0 = {}, q1 = {}, q2 = {}, q3 = {};
            std::size_t j = 0;
            for (; j + 8 <= k; j += 8) {
                Double4 p0, n0, p1, n1;
                std::memcpy(&p0, wp.data() + j, sizeof p0);
                std::memcpy(&n0, wn.data() + j, sizeof n0);
                std::memcpy(&p1, wp.data() + j + 4, sizeof p1);
                std::memcpy(&n1, wn.data() + j + 4, sizeof n1);
                q0 += load4(l + j) * p0;
                q1 += load4(h + j) * n0;
                q2 += load4(l + j + 4) * p1;
                q3 += load4(h + j + 4) * n1;
            }
            double lb = sum((q0 + q1) + (q2 + q3));
            for (; j < k; ++j)
                lb += double(l[j]) * wp[j] + double(h[j]) * wn[j];
            if (lb > margin) {
                for (int i = 0; i < kBoundRows; ++i)
                    v[b + i] = lb;
                b += kBoundRows - 4;
                continue;
            }
        }
        const float* r = A + std::size_t(b) * k;
        Double4 s0 = {}, s1 = {}, s2 = {}, s3 = {};
        std::size_t a = 0;
        for (; a + 4 <= k; a += 4) {
            Double4 wa;
            std::memcpy(&wa, w + a, sizeof wa);
            s0 += load4(r + a) * wa;
            s1 += load4(r + k + a) * wa;
            s2 += load4(r + 2 * k + a) * wa;
            s3 += load4(r + 3 * k + a) * wa;
        }
        const Double4 s[4] = {s0, s1, s2, s3};
        for (std::size_t i = 0; i < 4; ++i) {
            double t = sum(s[i]);
            for (std::size_t c = a; c < k; ++c)
                t += double(r[i * k + c]) * w[c];
            v[b + int(i)] = t;
        }
    }
    for (; b < rows; ++b) {
        const float* r = A + std::size_t(b) * k;
        double t = 0;
        for (std::size_t c = 0; c < k; ++c)
            t += double(r[c]) * w[c];
        v[b] = t;
    }
}

} // namespace

void bound_blocks(Inequalities& ineq)
{
    ineq.block_lo.clear();
    ineq.block_hi.clear();
    ineq.abs_max = 0;
    for (float x : ineq.values)
        ineq.abs_max = std::isfinite(x) ? std::max(ineq.abs_max, std::abs(x))
                                        : std::numeric_limits<float>::infinity();
    if (ineq.rows <= 0 || ineq.values.size() % std::size_t(ineq.rows) != 0)
        return;
    const std::size_t k = ineq.values.size() / std::size_t(ineq.rows);
    const std::size_t blocks = std::size_t(ineq.rows / kBoundRows);
    ineq.block_lo.assign(blocks * k, std::numeric_limits<float>::infinity());
    ineq.block_hi.assign(blocks * k, -std::numeric_limits<float>::infinity());
    for (std::size_t g = 0; g < blocks; ++g) {
        float* lo = ineq.block_lo.data() + g * k;
        float* hi = ineq.block_hi.data() + g * k;
        for (std::size_t b = g * kBoundRows; b < (g + 1) * kBoundRows; ++b) {
            const float* r = ineq.values.data() + b * k;
            for (std::size_t j = 0; j < k; ++j) {
                const float x = r[j];
                lo[j] = std::isfinite(x) ? std::min(lo[j], x)
                                         : -std::numeric_limits<float>::infinity();
                hi[j] = std::isfinite(x) ? std::max(hi[j], x)
                                         : std::numeric_limits<float>::infinity();
            }
        }
    }
}

namespace {

/// Norm of row b of A diag(scale) (row_products' layout), summed in four
/// lanes where row_products takes b in a block of four rows, else in order.
/// Only a violated row needs its norm: most rows never do.
double row_norm(const float* A, int rows, std::size_t k, int b, const double* scale)
{
    const float* r = A + std::size_t(b) * k;
    double n = 0;
    std::size_t a = 0;
    if (b < rows / 4 * 4) {
        Double4 q = {};
        for (; a + 4 <= k; a += 4) {
            Double4 sa;
            std::memcpy(&sa, scale + a, sizeof sa);
            const Double4 x = load4(r + a);
            q += (x * sa) * (x * sa);
        }
        n = (q[0] + q[1]) + (q[2] + q[3]);
    }
    for (; a < k; ++a) {
        const double x = double(r[a]) * scale[a];
        n += x * x;
    }
    return std::sqrt(n);
}

std::string fmt(double v)
{
    std::ostringstream s;
    s.precision(4);
    s << v;
    return s.str();
}

bool sizes_error(
    const char* fn, const NormalSystem& sys, const Regulariser& reg, std::string& error)
{
    error = std::string(fn) + ": inconsistent sizes (k " + std::to_string(std::max(sys.k, 0))
        + ", gram " + std::to_string(sys.gram.size()) + ", rhs " + std::to_string(sys.rhs.size())
        + ", mean " + std::to_string(reg.mean.size()) + ", diag " + std::to_string(reg.diag.size())
        + ")";
    return false;
}

bool non_finite_error(const char* fn, std::string& error)
{
    error = std::string(fn) + ": non-finite value in the normal equations";
    return false;
}

/// What check_input asks of G and D (all a RidgeFactor depends on).
bool check_factor_input(
    const char* fn, const NormalSystem& sys, const Regulariser& reg, std::string& error)
{
    const std::size_t k = std::size_t(std::max(sys.k, 0));
    if (sys.gram.size() != k * k || (!reg.diag.empty() && reg.diag.size() != k))
        return sizes_error(fn, sys, reg, error);
    if (!all_finite(sys.gram) || !all_finite(reg.diag))
        return non_finite_error(fn, error);
    for (double d : reg.diag)
        if (d < 0) {
            error = std::string(fn) + ": negative regulariser weight " + fmt(d);
            return false;
        }
    return true;
}

/// What check_input asks of b, yᵀy and μ (what each map brings).
bool check_map_input(
    const char* fn, const NormalSystem& sys, const Regulariser& reg, std::string& error)
{
    const std::size_t k = std::size_t(std::max(sys.k, 0));
    if (sys.rhs.size() != k || (!reg.mean.empty() && reg.mean.size() != k))
        return sizes_error(fn, sys, reg, error);
    if (!all_finite(sys.rhs) || !std::isfinite(sys.yy) || !all_finite(reg.mean))
        return non_finite_error(fn, error);
    return true;
}

bool check_input(
    const char* fn, const NormalSystem& sys, const Regulariser& reg, std::string& error)
{
    return check_factor_input(fn, sys, reg, error) && check_map_input(fn, sys, reg, error);
}

} // namespace

NormalSystem restrict_system(const NormalSystem& sys, const std::vector<int>& index)
{
    NormalSystem out;
    out.k = int(index.size());
    out.yy = sys.yy;
    out.rhs.resize(index.size());
    out.gram.resize(index.size() * index.size());
    for (std::size_t a = 0; a < index.size(); ++a) {
        out.rhs[a] = sys.rhs[index[a]];
        for (std::size_t c = 0; c < index.size(); ++c)
            out.gram[a * index.size() + c] = sys.gram[std::size_t(index[a]) * sys.k + index[c]];
    }
    return out;
}

double residual(const NormalSystem& sys, const std::vector<double>& w)
{
    const int k = sys.k;
    // Only the nonzero weights (a sparse path iterate has few): a zero
    // weight adds exactly 0 to every sum, so the value is that of the full sums.
    std::vector<int> nz;
    for (int i = 0; i < k; ++i)
        if (w[i] != 0)
            nz.push_back(i);
    // (Gw)_i of four rows at once: each its own sum in the order of j, four
    // chains of adds in flight instead of one.
    const std::size_t p = nz.size();
    std::vector<double> g(p);
    auto row = [&](std::size_t t) { return sys.gram.data() + std::size_t(nz[t]) * k; };
    std::size_t t = 0;
    for (; t + 4 <= p; t += 4) {
        const double *r0 = row(t), *r1 = row(t + 1), *r2 = row(t + 2), *r3 = row(t + 3);
        double g0 = 0, g1 = 0, g2 = 0, g3 = 0;
        for (int j : nz) {
            const double wj = w[j];
            g0 += r0[j] * wj;
            g1 += r1[j] * wj;
            g2 += r2[j] * wj;
            g3 += r3[j] * wj;
        }
        g[t] = g0;
        g[t + 1] = g1;
        g[t + 2] = g2;
        g[t + 3] = g3;
    }
    for (; t < p; ++t) {
        double gi = 0;
        for (int j : nz)
            gi += row(t)[j] * w[j];
        g[t] = gi;
    }
    double wgw = 0, bw = 0;
    for (t = 0; t < p; ++t) {
        const int i = nz[t];
        wgw += w[i] * g[t];
        bw += sys.rhs[i] * w[i];
    }
    return std::max(0.0, wgw - 2 * bw + sys.yy);
}

double objective(const NormalSystem& sys, const Regulariser& reg, const std::vector<double>& w)
{
    double f = residual(sys, w);
    if (!reg.diag.empty())
        for (int i = 0; i < sys.k; ++i) {
            double d = w[i] - (reg.mean.empty() ? 0.0 : reg.mean[i]);
            f += reg.diag[i] * d * d;
        }
    return f;
}

bool solve_regularised(const NormalSystem& sys, const Regulariser& reg, std::vector<double>& w,
    SolveReport& report, std::string& error)
{
    report = SolveReport();
    if (!check_input("solve_regularised", sys, reg, error))
        return false;
    Equilibrated e = equilibrate(sys, reg, report.excluded);
    VectorXd x = factor_solve(e.A, e.r, report);
    report.path = e.keep.empty() ? "none" : (report.fell_back ? "svd" : "cholesky");
    w.assign(std::size_t(sys.k), 0.0);
    for (std::size_t a = 0; a < e.keep.size(); ++a)
        w[e.keep[a]] = x[Eigen::Index(a)] * e.scale[Eigen::Index(a)];
    if (!all_finite(w)) {
        error = "solve_regularised: non-finite solution (condition " + fmt(report.condition) + ")";
        return false;
    }
    return true;
}

bool solve_nonnegative(const NormalSystem& sys, const Regulariser& reg, std::vector<double>& w,
    SolveReport& report, std::string& error, std::vector<std::vector<double>>* path,
    const std::vector<double>* start)
{
    if (path)
        path->clear();
    report = SolveReport();
    if (!check_input("solve_nonnegative", sys, reg, error))
        return false;
    Equilibrated e = equilibrate(sys, reg, report.excluded);
    const int n = int(e.keep.size());
    VectorXd x = VectorXd::Zero(n);
    std::vector<char> passive(n, 0);
    double rmax = n ? e.r.cwiseAbs().maxCoeff() : 0.0;
    // KKT tolerance on the equilibrated gradient (unit-diagonal Ã).
    const double tol = 1e-11 * rmax;
    int blocked = -1; // an index that just failed to enter (anti-cycling)
    const int max_outer = 3 * n + 10;
    SolveReport sub;
    bool any_fallback = false;
    double last_cond = 1;
    // Solves on the passive set, stepping back toward x while a passive
    // variable would turn negative (Lawson–Hanson's inner loop); x stays
    // feasible throughout.
    auto settle = [&]() {
        for (int inner = 0; inner < 3 * n + 10; ++inner) {
            std::vector<int> P;
            for (int i = 0; i < n; ++i)
                if (passive[i])
                    P.push_back(i);
            const int p = int(P.size());
            MatrixXd App(p, p);
            VectorXd rp(p);
            for (int a = 0; a < p; ++a) {
                rp[a] = e.r[P[a]];
                for (int c = 0; c < p; ++c)
                    App(a, c) = e.A(P[a], P[c]);
            }
            sub = SolveReport();
            VectorXd z = factor_solve(App, rp, sub);
            any_fallback = any_fallback || sub.fell_back;
            last_cond = sub.condition;
            bool feasible = true;
            for (int a = 0; a < p; ++a)
                if (!(z[a] > 0)) {
                    feasible = false;
                    break;
                }
            if (feasible) {
                for (int a = 0; a < p; ++a)
                    x[P[a]] = z[a];
                break;
            }
            // Step from x toward z until the first passive variable hits 0;
            // that one (and any other at or below 0) leaves the passive set.
            double alpha = 1;
            int hit = -1;
            for (int a = 0; a < p; ++a)
                if (!(z[a] > 0)) {
                    double xi = x[P[a]];
                    double den = xi - z[a];
                    double t = den > 0 ? xi / den : 0.0;
                    if (t < alpha || hit < 0) {
                        alpha = std::min(alpha, t);
                        hit = a;
                    }
                }
            alpha = std::max(0.0, alpha);
            for (int a = 0; a < p; ++a) {
                x[P[a]] += alpha * (z[a] - x[P[a]]);
                if (a == hit || x[P[a]] <= 0) {
                    x[P[a]] = 0;
                    passive[P[a]] = 0;
                }
            }
        }
    };
    // A warm start: its positive entries are the first passive set.
    if (start && start->size() == std::size_t(sys.k)) {
        bool any = false;
        for (int a = 0; a < n; ++a) {
            const double v = (*start)[std::size_t(e.keep[a])];
            if (v > 0 && std::isfinite(v)) {
                x[a] = v / e.scale[a];
                passive[a] = 1;
                any = true;
            }
        }
        if (any)
            settle();
    }
    int outer = 0;
    for (; outer < max_outer && rmax > 0; ++outer) {
        VectorXd g = e.r - e.A * x;
        int j = -1;
        double best = tol;
        for (int i = 0; i < n; ++i)
            if (!passive[i] && i != blocked && g[i] > best) {
                best = g[i];
                j = i;
            }
        if (j < 0)
            break;
        passive[j] = 1;
        settle();
        if (!passive[j]) {
            // j could not stay positive: skip it until another variable enters.
            blocked = j;
        } else {
            blocked = -1;
        }
        if (path) {
            std::vector<double> it(std::size_t(sys.k), 0.0);
            for (int a = 0; a < n; ++a)
                it[e.keep[a]] = std::max(0.0, x[a]) * e.scale[a];
            path->push_back(std::move(it));
        }
    }
    report.iterations = outer;
    report.fell_back = any_fallback;
    report.condition = last_cond;
    int active = 0;
    for (int i = 0; i < n; ++i)
        active += passive[i] ? 1 : 0;
    report.rank = active;
    report.path = n == 0 ? "none" : (any_fallback ? "nnls+svd" : "nnls");
    w.assign(std::size_t(sys.k), 0.0);
    for (int a = 0; a < n; ++a)
        w[e.keep[a]] = std::max(0.0, x[a]) * e.scale[a];
    if (!all_finite(w)) {
        error = "solve_nonnegative: non-finite solution (condition " + fmt(report.condition) + ")";
        return false;
    }
    return true;
}

double ridge_dof(const NormalSystem& sys, const Regulariser& reg)
{
    const int k = sys.k;
    Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> G(
        sys.gram.data(), k, k);
    if (reg.diag.empty())
        return double(k);
    MatrixXd H = G;
    for (int i = 0; i < k; ++i)
        H(i, i) += reg.diag[std::size_t(i)];
    // tr(H⁻¹G) = k − Σ d_i (H⁻¹)_ii, the diagonal of H⁻¹ from the columns of
    // L⁻¹ (H equilibrated to unit diagonal, H = LLᵀ): a third of the work of
    // solving for H⁻¹G.
    VectorXd sc(k);
    for (int i = 0; i < k; ++i)
        sc[i] = H(i, i) > 0 ? 1.0 / std::sqrt(H(i, i)) : 1.0;
    const MatrixXd He = sc.asDiagonal() * H * sc.asDiagonal();
    Eigen::LLT<MatrixXd> llt(He);
    double dof = NAN;
    if (llt.info() == Eigen::Success) {
        const MatrixXd Linv = llt.matrixL().solve(MatrixXd::Identity(k, k));
        dof = double(k);
        for (int i = 0; i < k; ++i)
            dof -= reg.diag[std::size_t(i)] * sc[i] * sc[i] * Linv.col(i).squaredNorm();
    } else {
        Eigen::LDLT<MatrixXd> ldlt(H);
        dof = ldlt.solve(MatrixXd(G)).trace();
    }
    return std::isfinite(dof) ? std::min(std::max(dof, 0.0), double(k)) : double(k);
}

struct RidgeFactor::Impl {
    int k = 0;
    bool valid = false; // check_factor_input passed
    std::string error; // its message otherwise
    int excluded = 0;
    std::vector<int> keep; // of equilibrate()
    VectorXd scale;
    std::vector<double> diag; // D
    Eigen::LLT<MatrixXd> llt; // of Ã (when an unknown is kept)
    // Ã with a ridge of 1e-10 where Ã is singular or nearly (no ridge): the
    // smallest that makes the problem strictly convex, so its optimum is unique.
    bool ridged_used = false;
    Eigen::LLT<MatrixXd> ridged;
    double rcond = 0; // of the factor solves use
    // dof(): made on first use where it needs llt alone, else here.
    mutable std::once_flag dof_made;
    mutable double dof = NAN;
    bool dof_from_llt = false;

    Impl(const NormalSystem& sys, const Regulariser& reg)
        : k(sys.k)
        , diag(reg.diag)
    {
        valid = check_factor_input("solve_constrained", sys, reg, error);
        const std::size_t kk = std::size_t(std::max(k, 0));
        const bool sizes
            = sys.gram.size() == kk * kk && (reg.diag.empty() || reg.diag.size() == kk);
        if (valid) {
            Equilibrated e = equilibrate_matrix(sys, reg, excluded);
            keep = std::move(e.keep);
            scale = std::move(e.scale);
            if (!keep.empty()) {
                llt.compute(e.A);
                rcond = llt.info() == Eigen::Success ? llt.rcond() : 0.0;
                if (!(rcond * kMaxCondition >= 1)) {
                    ridged_used = true;
                    e.A.diagonal().array() += 1e-10;
                    ridged.compute(e.A);
                    rcond = ridged.info() == Eigen::Success ? ridged.rcond() : 0.0;
                }
            }
        }
        // ridge_dof's matrix is the equilibrated one when no unknown is
        // excluded (its scale is 1/sqrt(H_ii) too): then its factor is this
        // one, bit for bit.
        dof_from_llt
            = !reg.diag.empty() && valid && int(keep.size()) == k && llt.info() == Eigen::Success;
        if (!dof_from_llt)
            dof = reg.diag.empty() || !sizes ? double(k) : ridge_dof(sys, reg);
    }
};

RidgeFactor::RidgeFactor(const NormalSystem& sys, const Regulariser& reg)
    : m_impl(std::make_unique<Impl>(sys, reg))
{
}

RidgeFactor::~RidgeFactor() = default;

double RidgeFactor::dof() const
{
    const Impl& m = *m_impl;
    if (!m.dof_from_llt)
        return m.dof;
    std::call_once(m.dof_made, [&m]() {
        const int k = m.k;
        const MatrixXd Linv = m.llt.matrixL().solve(MatrixXd::Identity(k, k));
        double dof = double(k);
        for (int i = 0; i < k; ++i)
            dof -= m.diag[std::size_t(i)] * m.scale[i] * m.scale[i] * Linv.col(i).squaredNorm();
        m.dof = std::isfinite(dof) ? std::min(std::max(dof, 0.0), double(k)) : double(k);
    });
    return m.dof;
}

bool solve_constrained(const NormalSystem& sys, const Regulariser& reg, const Inequalities& ineq,
    std::vector<double>& w, SolveReport& report, std::string& error)
{
    return RidgeFactor(sys, reg).solve_constrained(sys, reg, ineq, w, report, error);
}

bool RidgeFactor::solve_constrained(const NormalSystem& sys, const Regulariser& reg,
    const Inequalities& ineq, std::vector<double>& w, SolveReport& report, std::string& error) const
{
    const Impl& m = *m_impl;
    report = SolveReport();
    if (!m.valid) {
        error = m.error;
        return false;
    }
    if (sys.k != m.k || reg.diag != m.diag) {
        error = "solve_constrained: a factor made for " + std::to_string(m.k)
            + " unknowns and its ridge given a system of " + std::to_string(sys.k)
            + (sys.k == m.k ? " unknowns and another ridge" : " unknowns");
        return false;
    }
    if (!check_map_input("solve_constrained", sys, reg, error))
        return false;
    const int k = m.k;
    auto bad_rows = [&]() {
        error = "solve_constrained: " + std::to_string(ineq.values.size())
            + " finite constraint values expected as " + std::to_string(ineq.rows) + " rows of "
            + std::to_string(k);
        return false;
    };
    if (ineq.rows < 0 || ineq.values.size() != std::size_t(ineq.rows) * std::size_t(k))
        return bad_rows();
    report.excluded = m.excluded;
    const int n = int(m.keep.size());
    w.assign(std::size_t(k), 0.0);
    report.path = n == 0 ? "none" : "qp";
    if (n == 0)
        return all_finite(ineq.values) || bad_rows();
    if (m.ridged_used) {
        report.fell_back = true;
        if (m.ridged.info() != Eigen::Success) {
            error = "solve_constrained: the system is not positive semi-definite";
            return false;
        }
    }
    const Eigen::LLT<MatrixXd>& llt = m.ridged_used ? m.ridged : m.llt;
    const double rc = m.rcond;
    report.condition = rc > 0 ? 1.0 / rc : std::numeric_limits<double>::infinity();
    const VectorXd xu = llt.solve(equilibrated_rhs(m.keep, m.scale, sys, reg));
    // The rows stay as given (no copy: a lattice has thousands): a round
    // scans A w in original units, and only a violated row is scaled to
    // equilibrated units and unit norm (the feasible set is the same), to
    // rank it and to join the working set. Rows without a kept unknown hold
    // trivially.
    // A non-finite value makes its row's A w non-finite (w is finite, and
    // NaN·0 is NaN): the first round's scan finds it without a pass of its own.
    auto row = [&](int b) { return ineq.values.data() + std::size_t(b) * std::size_t(k); };
    auto scaled_row = [&](int b) {
        VectorXd r(n);
        for (int a = 0; a < n; ++a)
            r[a] = row(b)[m.keep[a]] * m.scale[a];
        return r;
    };
    VectorXd x = xu, wk = VectorXd::Zero(k), scale = VectorXd::Zero(k);
    for (int a = 0; a < n; ++a)
        scale[m.keep[a]] = m.scale[a];
    // Norms of the rows of scaled_row, made when a row is first violated (< 0: not yet).
    std::vector<double> norms(std::size_t(ineq.rows), -1.0);
    MatrixXd V(n, 0), Q(0, 0); // over the working set (below)
    VectorXd c(0);
    std::vector<char> in_set(std::size_t(ineq.rows), 0);
    std::vector<double> lambda;
    // The most violated rows join 8 at a time: most of a larger batch never
    // binds but enlarges every later dual. With max(8, n/4) (up to 48 rows a
    // round for a class of 192 members) a batch of 200 measured-like maps on
    // one core estimated in 2.01-2.10 s, with 8 in 1.85-1.91 s (a round
    // more on average, working sets of at most 152 rows instead of 277 on
    // the 51 measured materials, the same weights).
    constexpr std::size_t add_per_round = 8;
    // Each round's dual grows with the working set: rounds enough for a set
    // of 8n + 64 rows, far beyond what any optimum of n unknowns needs (at
    // most n rows bind; the lattices of the measured materials' fits end
    // within 19 rounds and 152 rows). A degenerate set of rows ends there
    // with an error instead of entering every row.
    const int max_rounds = 8 + (8 * n + 64) / int(add_per_round);
    const std::size_t bound_values = std::size_t(ineq.rows / kBoundRows) * std::size_t(k);
    const bool bounds = ineq.block_lo.size() == bound_values && ineq.block_hi.size() == bound_values
        && bound_values > 0 && std::isfinite(ineq.abs_max);
    for (;;) {
        for (int a = 0; a < n; ++a)
            wk[m.keep[a]] = x[a] * m.scale[a];
        VectorXd v(ineq.rows);
        row_products(ineq.values.data(), ineq.rows, std::size_t(k), wk.data(), v.data(),
            bounds ? ineq.block_lo.data() : nullptr, bounds ? ineq.block_hi.data() : nullptr,
            ineq.abs_max);
        if (report.iterations == 0 && !v.allFinite())
            return bad_rows();
        // Relative to the iterate, but not below 1e-15 of the free optimum:
        // where the rows leave only w ≈ 0, x shrinks to round-off, and so
        // would a tolerance relative to it alone.
        const double tol = 1e-9 * std::max(x.norm(), 1e-6 * xu.norm());
        std::vector<std::pair<double, int>> violated;
        for (int b = 0; b < ineq.rows; ++b) {
            if (in_set[std::size_t(b)] || !(v[b] < 0))
                continue;
            double& norm = norms[std::size_t(b)];
            if (norm < 0)
                norm = row_norm(ineq.values.data(), ineq.rows, std::size_t(k), b, scale.data());
            if (norm > 0 && v[b] < -tol * norm)
                violated.emplace_back(v[b] / norm, b);
        }
        if (violated.empty())
            break;
        if (report.iterations >= max_rounds) {
            error = "solve_constrained: no optimum after " + std::to_string(report.iterations)
                + " rounds: " + std::to_string(V.cols()) + " of " + std::to_string(ineq.rows)
                + " rows in the working set, " + std::to_string(violated.size())
                + " still violated, " + std::to_string(n) + " unknowns";
            return false;
        }
        const std::size_t add = std::min(add_per_round, violated.size());
        std::partial_sort(violated.begin(), violated.begin() + std::ptrdiff_t(add), violated.end());
        const Eigen::Index s0 = V.cols(), na = Eigen::Index(add);
        MatrixXd B(na, n); // the rows joining the set
        for (std::size_t i = 0; i < add; ++i) {
            const int b = violated[i].second;
            in_set[std::size_t(b)] = 1;
            const VectorXd r = scaled_row(b);
            B.row(Eigen::Index(i)) = r.transpose() / r.norm();
        }
        // Dual of the QP over the set: x = xu + Ã⁻¹B_Sᵀλ with λ ≥ 0 minimising
        // ½λᵀ(B_S Ã⁻¹ B_Sᵀ)λ + λᵀB_S xu; with Ã = LLᵀ and V = L⁻¹B_Sᵀ the
        // Gram of the dual is VᵀV. V, VᵀV and B_S xu grow by the new rows alone.
        const int s = int(s0 + na);
        V.conservativeResize(n, s);
        V.rightCols(na) = llt.matrixL().solve(B.transpose());
        Q.conservativeResize(s, s);
        Q.rightCols(na) = V.transpose() * V.rightCols(na);
        Q.bottomLeftCorner(na, s0) = Q.topRightCorner(s0, na).transpose();
        c.conservativeResize(s);
        c.tail(na) = B * xu;
        NormalSystem dual;
        dual.k = s;
        dual.gram.resize(std::size_t(s) * s);
        dual.rhs.resize(std::size_t(s));
        for (int i = 0; i < s; ++i) {
            dual.rhs[std::size_t(i)] = -c[i];
            for (int j = 0; j < s; ++j)
                dual.gram[std::size_t(i) * s + j] = Q(i, j);
        }
        // From the last round's multipliers (the new rows at 0): its optimum
        // is feasible here and its passive set mostly stays, so the dual
        // enters only what the new rows change.
        std::vector<double> start = lambda;
        start.resize(std::size_t(s), 0.0);
        SolveReport dual_report;
        if (!solve_nonnegative(dual, Regulariser(), lambda, dual_report, error, nullptr, &start)) {
            error = "solve_constrained: dual: " + error;
            return false;
        }
        report.fell_back = report.fell_back || dual_report.fell_back;
        const VectorXd lam = Eigen::Map<const VectorXd>(lambda.data(), s);
        x = xu + llt.matrixU().solve(V * lam);
        ++report.iterations;
    }
    report.rank = int(std::count_if(lambda.begin(), lambda.end(), [](double l) { return l > 0; }));
    for (int a = 0; a < n; ++a)
        w[m.keep[a]] = x[a] * m.scale[a];
    if (!all_finite(w)) {
        error = "solve_constrained: non-finite solution (condition " + fmt(report.condition) + ")";
        return false;
    }
    return true;
}

bool solve_min_norm(
    const NormalSystem& sys, std::vector<double>& w, SolveReport& report, std::string& error)
{
    report = SolveReport();
    Regulariser none;
    if (!check_input("solve_min_norm", sys, none, error))
        return false;
    const int k = sys.k;
    w.assign(std::size_t(k), 0.0);
    if (k == 0) {
        report.path = "none";
        return true;
    }
    Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> G(
        sys.gram.data(), k, k);
    Eigen::Map<const VectorXd> b(sys.rhs.data(), k);
    Eigen::CompleteOrthogonalDecomposition<MatrixXd> cod;
    cod.setThreshold(1e-13);
    cod.compute(G);
    VectorXd x = cod.solve(b);
    report.path = "cod";
    report.rank = int(cod.rank());
    report.excluded = k - report.rank;
    // Condition of the kept part from the triangular factor's diagonal.
    const MatrixXd& qtz = cod.matrixQTZ();
    double dmax = 0, dmin = std::numeric_limits<double>::infinity();
    for (int i = 0; i < report.rank; ++i) {
        double d = std::abs(qtz(i, i));
        dmax = std::max(dmax, d);
        dmin = std::min(dmin, d);
    }
    report.condition = report.rank > 0 && dmin > 0 ? dmax / dmin : 1.0;
    report.fell_back = report.rank < k;
    for (int i = 0; i < k; ++i)
        w[i] = x[i];
    if (!all_finite(w)) {
        error = "solve_min_norm: non-finite solution";
        return false;
    }
    return true;
}

bool spectrum(const std::vector<double>& gram, int k, Spectrum& out, std::string& error)
{
    out = Spectrum();
    out.k = k;
    if (gram.size() != std::size_t(k) * k || !all_finite(gram)) {
        error = "spectrum: bad or non-finite Gram matrix";
        return false;
    }
    if (k == 0)
        return true;
    Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> G(
        gram.data(), k, k);
    MatrixXd Gd = G;
    Eigen::SelfAdjointEigenSolver<MatrixXd> es(Gd);
    if (es.info() != Eigen::Success) {
        error = "spectrum: eigen-decomposition did not converge";
        return false;
    }
    out.values.resize(k);
    out.vectors.resize(std::size_t(k) * k);
    for (int i = 0; i < k; ++i) {
        out.values[i] = es.eigenvalues()[i];
        for (int r = 0; r < k; ++r)
            out.vectors[std::size_t(i) * k + r] = es.eigenvectors()(r, i);
    }
    return true;
}

double gcv_ridge(const Spectrum& spec, const std::vector<double>& g, double r0, double m,
    double t_lo, double t_hi, int steps, double* best_score)
{
    const int k = spec.k;
    double emax = 0;
    for (double e : spec.values)
        emax = std::max(emax, e);
    // Projections of g on the eigenvectors with a nonzero eigenvalue.
    std::vector<double> e, g2;
    double explained = 0;
    for (int i = 0; i < k; ++i) {
        double ei = spec.values[i];
        if (!(ei > 1e-14 * emax))
            continue;
        double gi = 0;
        const double* q = spec.vectors.data() + std::size_t(i) * k;
        for (int r = 0; r < k; ++r)
            gi += q[r] * g[r];
        e.push_back(ei);
        g2.push_back(gi * gi);
        explained += gi * gi / ei;
    }
    const double rss0 = std::max(0.0, r0 - explained);
    auto score = [&](double t) {
        double rss = rss0, tr = 0;
        for (std::size_t i = 0; i < e.size(); ++i) {
            double d = e[i] + t;
            rss += g2[i] * t * t / (e[i] * d * d);
            tr += e[i] / d;
        }
        double dof = m - tr;
        if (!(dof > 0))
            return std::numeric_limits<double>::infinity();
        return m * rss / (dof * dof);
    };
    steps = std::max(steps, 3);
    double llo = std::log(t_lo), lhi = std::log(t_hi);
    int best_i = 0;
    double best = std::numeric_limits<double>::infinity();
    std::vector<double> s(steps);
    for (int i = 0; i < steps; ++i) {
        s[i] = score(std::exp(llo + (lhi - llo) * i / (steps - 1)));
        if (s[i] < best) {
            best = s[i];
            best_i = i;
        }
    }
    // Golden-section refinement in log t between the neighbours of the best.
    double a = llo + (lhi - llo) * std::max(0, best_i - 1) / (steps - 1);
    double b = llo + (lhi - llo) * std::min(steps - 1, best_i + 1) / (steps - 1);
    const double phi = 0.5 * (std::sqrt(5.0) - 1);
    double c = b - phi * (b - a), d = a + phi * (b - a);
    double fc = score(std::exp(c)), fd = score(std::exp(d));
    for (int it = 0; it < 40; ++it) {
        if (fc < fd) {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = score(std::exp(c));
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = score(std::exp(d));
        }
    }
    double lt = fc < fd ? c : d;
    double fl = std::min(fc, fd);
    if (!(fl <= best)) {
        lt = llo + (lhi - llo) * best_i / (steps - 1);
        fl = best;
    }
    if (best_score)
        *best_score = fl;
    return std::exp(lt);
}

bool solve_reference(const std::vector<double>& Y, int m, int k, const std::vector<double>& y,
    const Regulariser& reg, std::vector<double>& w, double rcond)
{
    using MatL = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
    using VecL = Eigen::Matrix<long double, Eigen::Dynamic, 1>;
    if (Y.size() != std::size_t(m) * k || y.size() != std::size_t(m))
        return false;
    const bool regd = !reg.diag.empty();
    const int rows = m + (regd ? k : 0);
    MatL A = MatL::Zero(rows, k);
    VecL r = VecL::Zero(rows);
    for (int j = 0; j < k; ++j)
        for (int i = 0; i < m; ++i)
            A(i, j) = Y[std::size_t(j) * m + i];
    for (int i = 0; i < m; ++i)
        r[i] = y[i];
    if (regd)
        for (int j = 0; j < k; ++j) {
            long double s = std::sqrt((long double)reg.diag[j]);
            A(m + j, j) = s;
            r[m + j] = s * (reg.mean.empty() ? 0.0L : (long double)reg.mean[j]);
        }
    Eigen::JacobiSVD<MatL> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
    svd.setThreshold((long double)rcond);
    VecL x = svd.solve(r);
    w.resize(k);
    for (int j = 0; j < k; ++j)
        w[j] = double(x[j]);
    return all_finite(w);
}

} // namespace solver
} // namespace merlfit
