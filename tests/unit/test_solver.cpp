// Solver on the Gram form against independent references: a long double SVD
// of the stacked matrix, brute-force enumeration of NNLS active sets, and the
// closed forms of the ridge path (λ → 0, λ → ∞).

#include "solver.h"
#include "stats.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

using namespace merlfit::solver;

namespace {

/// Uniform numbers in [-1, 1) of a seed.
struct Rng : merlfit_test::Rng {
    using merlfit_test::Rng::Rng;
    double next() { return symmetric(); }
};

/// A least-squares problem kept both as Y (column-major) and as its Gram form.
struct Problem {
    int m = 0, k = 0;
    std::vector<double> Y, y;
    NormalSystem sys;

    void finish()
    {
        sys.k = k;
        sys.gram.assign(std::size_t(k) * k, 0.0);
        sys.rhs.assign(k, 0.0);
        sys.yy = 0;
        for (int i = 0; i < k; ++i) {
            for (int j = 0; j < k; ++j) {
                long double s = 0;
                for (int p = 0; p < m; ++p)
                    s += (long double)Y[std::size_t(i) * m + p] * Y[std::size_t(j) * m + p];
                sys.gram[std::size_t(i) * k + j] = double(s);
            }
            long double s = 0;
            for (int p = 0; p < m; ++p)
                s += (long double)Y[std::size_t(i) * m + p] * y[p];
            sys.rhs[i] = double(s);
        }
        for (int p = 0; p < m; ++p)
            sys.yy += y[p] * y[p];
    }
};

Problem random_problem(int m, int k, uint64_t seed, double noise = 0.1)
{
    Problem pr;
    pr.m = m;
    pr.k = k;
    Rng rng(seed);
    pr.Y.resize(std::size_t(m) * k);
    for (double& v : pr.Y)
        v = rng.next();
    std::vector<double> w(k);
    for (double& v : w)
        v = rng.next();
    pr.y.assign(m, 0.0);
    for (int p = 0; p < m; ++p) {
        for (int j = 0; j < k; ++j)
            pr.y[p] += pr.Y[std::size_t(j) * m + p] * w[j];
        pr.y[p] += noise * rng.next();
    }
    pr.finish();
    return pr;
}

/// Columns t^j / (1 + j t) on [0, 1]: smooth, nearly dependent (Hilbert-like).
Problem hilbert_like(int m, int k, uint64_t seed)
{
    Problem pr;
    pr.m = m;
    pr.k = k;
    Rng rng(seed);
    pr.Y.resize(std::size_t(m) * k);
    for (int j = 0; j < k; ++j)
        for (int p = 0; p < m; ++p) {
            double t = (p + 0.5) / m;
            pr.Y[std::size_t(j) * m + p] = 1.0 / (1.0 + j + t * (j + 1));
        }
    pr.y.resize(m);
    for (int p = 0; p < m; ++p)
        pr.y[p] = std::exp(-double(p) / m) + 0.01 * rng.next();
    pr.finish();
    return pr;
}

double norm(const std::vector<double>& a)
{
    double s = 0;
    for (double v : a)
        s += v * v;
    return std::sqrt(s);
}

double rel_diff(const std::vector<double>& a, const std::vector<double>& b)
{
    double num = 0, den = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
        num += (a[i] - b[i]) * (a[i] - b[i]);
        den += b[i] * b[i];
    }
    return std::sqrt(num / std::max(den, 1e-300));
}

/// ||Y w − y||² evaluated explicitly in long double (not from the Gram form).
double direct_residual(const Problem& pr, const std::vector<double>& w)
{
    long double s = 0;
    for (int p = 0; p < pr.m; ++p) {
        long double r = -pr.y[p];
        for (int j = 0; j < pr.k; ++j)
            r += (long double)pr.Y[std::size_t(j) * pr.m + p] * w[j];
        s += r * r;
    }
    return double(s);
}

double direct_objective(const Problem& pr, const Regulariser& reg, const std::vector<double>& w)
{
    double f = direct_residual(pr, w);
    for (int j = 0; j < pr.k && !reg.diag.empty(); ++j) {
        double d = w[j] - (reg.mean.empty() ? 0.0 : reg.mean[j]);
        f += reg.diag[j] * d * d;
    }
    return f;
}

Regulariser ridge(int k, double t, double mu = 0)
{
    Regulariser r;
    r.diag.assign(k, t);
    r.mean.assign(k, mu);
    return r;
}

} // namespace

TEST(Solver, WellConditionedMatchesReference)
{
    Problem pr = random_problem(60, 8, 1);
    for (double t : {0.0, 1e-3, 1.0, 100.0}) {
        Regulariser reg = ridge(pr.k, t, 0.3);
        std::vector<double> w, ref;
        SolveReport rep;
        std::string err;
        ASSERT_TRUE(solve_regularised(pr.sys, reg, w, rep, err)) << err;
        ASSERT_TRUE(solve_reference(pr.Y, pr.m, pr.k, pr.y, reg, ref));
        EXPECT_EQ(rep.path, "cholesky");
        EXPECT_LT(rep.condition, 1e3);
        EXPECT_LT(rel_diff(w, ref), 1e-12) << "t=" << t;
    }
}

TEST(Solver, IllConditionedAgreesWithLongDoubleSvd)
{
    // cond(Y) ~ 1e7 (k = 7): Gram condition ~1e14, beyond the Cholesky limit
    // without regularisation; the fallback must still reach the optimum.
    Problem pr = hilbert_like(200, 7, 2);
    std::vector<double> w, ref;
    SolveReport rep;
    std::string err;
    Regulariser none;
    ASSERT_TRUE(solve_regularised(pr.sys, none, w, rep, err)) << err;
    ASSERT_TRUE(solve_reference(pr.Y, pr.m, pr.k, pr.y, none, ref));
    // The Gram form cannot resolve singular values of Y below ~1e-6 of the
    // largest: the truncated solve gives up a little misfit for a much smaller
    // norm than the exact (noise-fitting) least-squares solution.
    EXPECT_TRUE(rep.fell_back);
    double fw = direct_residual(pr, w), fref = direct_residual(pr, ref);
    EXPECT_LE(fw, fref * 1.01);
    EXPECT_GE(fw, fref * (1 - 1e-9));
    double nw = 0, nref = 0;
    for (int j = 0; j < pr.k; ++j) {
        nw += w[j] * w[j];
        nref += ref[j] * ref[j];
    }
    EXPECT_LT(nw, nref);
    // Mildly regularised: unique, well-defined solution; tight agreement.
    for (double t : {1e-10, 1e-8, 1e-6}) {
        double scale = 0;
        for (int j = 0; j < pr.k; ++j)
            scale += pr.sys.gram[std::size_t(j) * pr.k + j] / pr.k;
        Regulariser reg = ridge(pr.k, t * scale);
        ASSERT_TRUE(solve_regularised(pr.sys, reg, w, rep, err)) << err;
        ASSERT_TRUE(solve_reference(pr.Y, pr.m, pr.k, pr.y, reg, ref));
        EXPECT_LT(rel_diff(w, ref), 1e-4) << "t=" << t << " path " << rep.path;
        EXPECT_LE(direct_objective(pr, reg, w), direct_objective(pr, reg, ref) * (1 + 1e-9));
    }
}

TEST(Solver, FallbackTakenOnlyWhenExpected)
{
    Problem good = random_problem(50, 6, 3);
    std::vector<double> w;
    SolveReport rep;
    std::string err;
    ASSERT_TRUE(solve_regularised(good.sys, Regulariser(), w, rep, err));
    EXPECT_EQ(rep.path, "cholesky");
    EXPECT_FALSE(rep.fell_back);

    Problem bad = hilbert_like(200, 9, 4); // Gram condition far above 1e12
    ASSERT_TRUE(solve_regularised(bad.sys, Regulariser(), w, rep, err));
    EXPECT_EQ(rep.path, "svd");
    EXPECT_TRUE(rep.fell_back);
    EXPECT_GT(rep.condition, kMaxCondition);
    EXPECT_LT(rep.rank, bad.k);
    for (double v : w)
        EXPECT_TRUE(std::isfinite(v));
}

TEST(Solver, DuplicateColumnsSplitEvenly)
{
    Problem pr = random_problem(40, 5, 5);
    // Column 4 := column 1 exactly.
    for (int p = 0; p < pr.m; ++p)
        pr.Y[std::size_t(4) * pr.m + p] = pr.Y[std::size_t(1) * pr.m + p];
    pr.finish();
    std::vector<double> w, ref;
    SolveReport rep;
    std::string err;
    ASSERT_TRUE(solve_regularised(pr.sys, Regulariser(), w, rep, err)) << err;
    EXPECT_TRUE(rep.fell_back);
    EXPECT_EQ(rep.rank, 4);
    ASSERT_TRUE(solve_reference(pr.Y, pr.m, pr.k, pr.y, Regulariser(), ref, 1e-12));
    EXPECT_NEAR(w[1], w[4], 1e-9 * std::abs(w[1]));
    EXPECT_NEAR(w[1] + w[4], ref[1] + ref[4], 1e-8);
    EXPECT_NEAR(direct_residual(pr, w), direct_residual(pr, ref), 1e-9 * pr.sys.yy);
    // Non-negative solve on the same system: KKT holds, duplicates harmless.
    ASSERT_TRUE(solve_nonnegative(pr.sys, Regulariser(), w, rep, err)) << err;
    for (double v : w)
        EXPECT_GE(v, 0.0);
}

TEST(Solver, ZeroColumnsExcluded)
{
    Problem pr = random_problem(40, 5, 6);
    for (int p = 0; p < pr.m; ++p)
        pr.Y[std::size_t(2) * pr.m + p] = 0;
    pr.finish();
    std::vector<double> w;
    SolveReport rep;
    std::string err;
    ASSERT_TRUE(solve_regularised(pr.sys, Regulariser(), w, rep, err)) << err;
    EXPECT_EQ(rep.excluded, 1);
    EXPECT_EQ(rep.path, "cholesky");
    EXPECT_EQ(w[2], 0.0);
    NormalSystem sub = restrict_system(pr.sys, {0, 1, 3, 4});
    std::vector<double> ws;
    ASSERT_TRUE(solve_regularised(sub, Regulariser(), ws, rep, err));
    EXPECT_NEAR(w[0], ws[0], 1e-12);
    EXPECT_NEAR(w[4], ws[3], 1e-12);
    // With a prior, an unknown without data goes to its prior mean.
    Regulariser reg = ridge(pr.k, 1e-3, 0.7);
    ASSERT_TRUE(solve_regularised(pr.sys, reg, w, rep, err));
    EXPECT_NEAR(w[2], 0.7, 1e-12);
}

TEST(Solver, LambdaPathContinuousAndTendsToPrior)
{
    Problem pr = hilbert_like(120, 6, 7);
    double scale = 0;
    for (int j = 0; j < pr.k; ++j)
        scale += pr.sys.gram[std::size_t(j) * pr.k + j] / pr.k;
    std::vector<double> mu(pr.k);
    for (int j = 0; j < pr.k; ++j)
        mu[j] = 0.1 * (j + 1);
    double prev_res = -1, prev_dist = 1e300;
    std::vector<double> prev_w;
    for (int e = -14; e <= 12; ++e) {
        for (double f : {1.0, 1.02}) {
            double lam = f * std::pow(10.0, e);
            Regulariser reg;
            reg.mean = mu;
            reg.diag.assign(pr.k, lam * scale);
            std::vector<double> w;
            SolveReport rep;
            std::string err;
            ASSERT_TRUE(solve_regularised(pr.sys, reg, w, rep, err)) << err;
            double res = direct_residual(pr, w);
            double dist = rel_diff(w, mu);
            // Misfit grows and distance to the prior shrinks along the path.
            EXPECT_GE(res, prev_res * (1 - 1e-6) - 1e-12 * pr.sys.yy) << "lambda " << lam;
            EXPECT_LE(dist, prev_dist * (1 + 1e-6) + 1e-9) << "lambda " << lam;
            if (f != 1.0) { // a 2% step in λ moves w by little
                EXPECT_LT(rel_diff(w, prev_w), 0.05) << "lambda " << lam;
            }
            prev_res = res;
            prev_dist = dist;
            prev_w = w;
        }
    }
    EXPECT_LT(rel_diff(prev_w, mu), 1e-9); // λ = 1e12: the prior mean
}

namespace {

/// The set bits of `mask` among its lowest n.
std::vector<int> bits_of(int mask, int n)
{
    std::vector<int> out;
    for (int j = 0; j < n; ++j)
        if (mask & (1 << j))
            out.push_back(j);
    return out;
}

/// Brute force: every active set, unconstrained solve of the passive part,
/// keep the feasible one with the smallest objective.
std::vector<double> nnls_brute(const Problem& pr, const Regulariser& reg)
{
    const int k = pr.k;
    double best = 1e300;
    std::vector<double> best_w(k, 0.0);
    for (int mask = 0; mask < (1 << k); ++mask) {
        const std::vector<int> idx = bits_of(mask, k);
        std::vector<double> Ys, ws;
        for (int j : idx)
            Ys.insert(Ys.end(), pr.Y.begin() + std::size_t(j) * pr.m,
                pr.Y.begin() + std::size_t(j + 1) * pr.m);
        Regulariser rs;
        if (!reg.diag.empty())
            for (int j : idx) {
                rs.diag.push_back(reg.diag[j]);
                rs.mean.push_back(reg.mean[j]);
            }
        // Inactive coordinates sit at 0: their prior term is a constant.
        if (!idx.empty() && !solve_reference(Ys, pr.m, int(idx.size()), pr.y, rs, ws))
            continue;
        std::vector<double> w(k, 0.0);
        bool feasible = true;
        for (std::size_t a = 0; a < idx.size(); ++a) {
            w[idx[a]] = ws[a];
            feasible = feasible && ws[a] >= 0;
        }
        if (!feasible)
            continue;
        double f = direct_objective(pr, reg, w);
        if (f < best) {
            best = f;
            best_w = w;
        }
    }
    return best_w;
}

/// Optimum of min ||Y w − y||² + ridge s.t. A w ≥ 0 by enumeration of the
/// active rows: on each set S of at most k rows the equality-constrained
/// optimum (A_S w = 0 imposed as rows of weight 1e6 in the long double SVD);
/// the feasible one with the smallest objective.
std::vector<double> constrained_brute(
    const Problem& pr, const Regulariser& reg, const Inequalities& A)
{
    const int k = pr.k, rows = A.rows;
    double best = 1e300;
    std::vector<double> best_w(k, 0.0);
    for (int mask = 0; mask < (1 << rows); ++mask) {
        const std::vector<int> set = bits_of(mask, rows);
        if (int(set.size()) > k)
            continue;
        const int m = pr.m + int(set.size());
        std::vector<double> Y(std::size_t(m) * k), y(pr.y);
        y.resize(std::size_t(m), 0.0);
        for (int j = 0; j < k; ++j) {
            for (int p = 0; p < pr.m; ++p)
                Y[std::size_t(j) * m + p] = pr.Y[std::size_t(j) * pr.m + p];
            for (std::size_t a = 0; a < set.size(); ++a)
                Y[std::size_t(j) * m + pr.m + a] = 1e6 * A.values[std::size_t(set[a]) * k + j];
        }
        std::vector<double> w;
        if (!solve_reference(Y, m, k, y, reg, w))
            continue;
        bool feasible = true;
        for (int b = 0; b < rows; ++b) {
            double v = 0, n = 0;
            for (int j = 0; j < k; ++j) {
                v += A.values[std::size_t(b) * k + j] * w[j];
                n += std::abs(A.values[std::size_t(b) * k + j] * w[j]);
            }
            feasible = feasible && v >= -1e-9 * std::max(n, 1e-300);
        }
        double f = direct_objective(pr, reg, w);
        if (feasible && f < best) {
            best = f;
            best_w = w;
        }
    }
    return best_w;
}

/// `rows` rows of k values offset + spread·u, u uniform in [−1, 1].
Inequalities random_rows(int rows, int k, uint64_t seed, double offset, double spread)
{
    Rng rng(seed);
    Inequalities A;
    A.rows = rows;
    for (int i = 0; i < rows * k; ++i)
        A.values.push_back(offset + spread * rng.symmetric());
    return A;
}

} // namespace

TEST(Solver, ConstrainedMatchesBruteForce)
{
    // Random rows (some columns negative) so that several are active at the
    // optimum; with and without a ridge.
    int active_seen = 0;
    for (uint64_t seed = 40; seed < 48; ++seed) {
        Problem pr = random_problem(30, 4, seed, 1.0);
        Inequalities A = random_rows(7, pr.k, seed * 7 + 1, 0.3, 1.0);
        for (double t : {0.0, 0.5}) {
            Regulariser reg;
            if (t > 0)
                reg = ridge(pr.k, t, 0.1);
            std::vector<double> w;
            SolveReport rep;
            std::string err;
            ASSERT_TRUE(solve_constrained(pr.sys, reg, A, w, rep, err)) << err;
            EXPECT_EQ(rep.path, "qp");
            active_seen += rep.rank;
            std::vector<double> ref = constrained_brute(pr, reg, A), free;
            ASSERT_TRUE(solve_regularised(pr.sys, reg, free, rep, err)) << err;
            // Relative to the unconstrained optimum: the cone may be {0}.
            std::vector<double> d(w);
            for (std::size_t i = 0; i < d.size(); ++i)
                d[i] -= ref[i];
            EXPECT_LT(norm(d), 1e-6 * norm(free)) << "seed " << seed << " t " << t;
            EXPECT_LE(direct_objective(pr, reg, w), direct_objective(pr, reg, ref) * (1 + 1e-9));
        }
    }
    EXPECT_GT(active_seen, 8); // the constraints did bind
}

TEST(Solver, ConstrainedWithIdentityRowsIsNnls)
{
    // A = I: w ≥ 0, the problem of solve_nonnegative (another algorithm).
    for (uint64_t seed = 50; seed < 54; ++seed) {
        Problem pr = random_problem(40, 9, seed, 1.0);
        Regulariser reg = ridge(pr.k, 1e-2, -0.05);
        Inequalities I;
        I.rows = pr.k;
        I.values.assign(std::size_t(pr.k) * pr.k, 0.0);
        for (int i = 0; i < pr.k; ++i)
            I.values[std::size_t(i) * pr.k + i] = 1;
        std::vector<double> wq, wn;
        SolveReport rq, rn;
        std::string err;
        ASSERT_TRUE(solve_constrained(pr.sys, reg, I, wq, rq, err)) << err;
        ASSERT_TRUE(solve_nonnegative(pr.sys, reg, wn, rn, err)) << err;
        EXPECT_LT(rel_diff(wq, wn), 1e-8) << "seed " << seed;
        for (double v : wq)
            EXPECT_GE(v, -1e-9);
    }
}

TEST(Solver, ConstrainedOverManyRowsIsTheOptimumOfItsBindingRows)
{
    // Thousands of rows (a lattice): every row holds at the solution, some
    // bind, and the problem restricted to the binding rows has the same
    // optimum (the rows that never entered the working set change nothing).
    for (uint64_t seed = 60; seed < 63; ++seed) {
        Problem pr = random_problem(60, 12, seed, 1.0);
        Inequalities A = random_rows(3000, pr.k, seed * 5 + 3, 1.0, 0.9);
        Regulariser reg = ridge(pr.k, 1e-3, 0.05);
        std::vector<double> w, wb;
        SolveReport rep;
        std::string err;
        ASSERT_TRUE(solve_constrained(pr.sys, reg, A, w, rep, err)) << err;
        Inequalities binding;
        double scale = norm(w);
        for (int b = 0; b < A.rows; ++b) {
            double v = 0, size = 0;
            for (int j = 0; j < pr.k; ++j) {
                v += A.values[std::size_t(b) * pr.k + j] * w[j];
                size += std::abs(A.values[std::size_t(b) * pr.k + j]);
            }
            EXPECT_GE(v, -1e-8 * size * scale) << "row " << b;
            if (std::abs(v) <= 1e-8 * size * scale) {
                ++binding.rows;
                binding.values.insert(binding.values.end(),
                    A.values.begin() + std::ptrdiff_t(b) * pr.k,
                    A.values.begin() + std::ptrdiff_t(b + 1) * pr.k);
            }
        }
        EXPECT_GT(binding.rows, 0) << "seed " << seed;
        EXPECT_GT(scale, 1e-3) << "seed " << seed; // not the trivial cone {0}
        ASSERT_TRUE(solve_constrained(pr.sys, reg, binding, wb, rep, err)) << err;
        EXPECT_LT(rel_diff(w, wb), 1e-7) << "seed " << seed;
    }
}

TEST(Solver, ConstrainedEndsOnDegenerateRows)
{
    // Half the rows negated: A_b w ≥ 0 and −A_b w ≥ 0 leave only w = 0.
    // A tolerance relative to the shrinking iterate alone kept finding
    // round-off violations until every row had entered (2000/8 rounds, each
    // dual larger: 17 s); the tolerance has a floor now, and the rounds a
    // bound (8 + (8n + 64)/8 = 28 here) whose error names the counts.
    Problem pr = random_problem(36, 12, 70, 1.0);
    Inequalities A = random_rows(2000, pr.k, 71, 1.0, 0.9);
    for (int b = 0; b < A.rows; b += 2)
        for (int j = 0; j < pr.k; ++j)
            A.values[std::size_t(b) * pr.k + j] *= -1;
    Regulariser reg = ridge(pr.k, 1e-3, 0.05);
    std::vector<double> w;
    SolveReport rep;
    std::string err;
    const bool ok = solve_constrained(pr.sys, reg, A, w, rep, err);
    if (ok) {
        EXPECT_LT(norm(w), 1e-9) << "the only feasible point is 0";
    } else {
        EXPECT_EQ(rep.iterations, 28);
        EXPECT_NE(err.find("no optimum after 28 rounds"), std::string::npos) << err;
        EXPECT_NE(err.find("of 2000 rows in the working set"), std::string::npos) << err;
        EXPECT_NE(err.find("12 unknowns"), std::string::npos) << err;
    }
}

TEST(Solver, ConstrainedBlockBoundsChangeNoBit)
{
    // Blocks of rows that provably hold are skipped by the scan (bounds of
    // bound_blocks); the solve is the same to the bit, also when the rows
    // bind and with a row count that is not a multiple of the block, and a
    // non-finite value is still found.
    for (uint64_t seed = 90; seed < 94; ++seed) {
        Problem pr = random_problem(60, 14, seed, 1.0);
        Inequalities A = random_rows(1003, pr.k, seed * 11 + 1, seed % 2 ? 1.0 : 0.3, 0.9);
        Regulariser reg = ridge(pr.k, 1e-3, 0.05);
        Inequalities B = A;
        bound_blocks(B);
        EXPECT_EQ(B.block_lo.size(), std::size_t(1003 / kBoundRows) * std::size_t(pr.k));
        std::vector<double> wa, wb;
        SolveReport ra, rb;
        std::string ea, eb;
        ASSERT_TRUE(solve_constrained(pr.sys, reg, A, wa, ra, ea)) << ea;
        ASSERT_TRUE(solve_constrained(pr.sys, reg, B, wb, rb, eb)) << eb;
        EXPECT_EQ(wa, wb) << "seed " << seed;
        EXPECT_EQ(ra.iterations, rb.iterations);
        EXPECT_EQ(ra.rank, rb.rank);
    }
    Problem pr = random_problem(40, 6, 95, 1.0);
    Inequalities A = random_rows(64, pr.k, 96, 1.0, 0.5);
    A.values[std::size_t(13) * pr.k + 2] = NAN;
    bound_blocks(A);
    std::vector<double> w;
    SolveReport rep;
    std::string err;
    EXPECT_FALSE(solve_constrained(pr.sys, Regulariser(), A, w, rep, err));
    EXPECT_NE(err.find("finite constraint values"), std::string::npos) << err;
}

TEST(Solver, RidgeFactorGivesTheBitsOfTheFreeFunctions)
{
    // One factor for ridge_dof and solve_constrained (the signed class
    // solve's two uses): the bits of ridge_dof, which factors on its own, and
    // a solve after dof() that is the free function's; also where an unknown
    // is excluded (a zero column without prior) or the ridge is 0.
    for (uint64_t seed = 80; seed < 86; ++seed) {
        Problem pr = random_problem(50, 10, seed, 1.0);
        if (seed == 84)
            for (int j = 0; j < pr.k; ++j) {
                pr.sys.gram[std::size_t(j)] = pr.sys.gram[std::size_t(j) * pr.k] = 0;
                pr.sys.rhs[0] = 0;
            }
        Inequalities A = random_rows(500, pr.k, seed * 3 + 1, 0.4, 1.0);
        for (double t : {0.0, 1e-3, 0.5}) {
            Regulariser reg;
            if (t > 0) {
                reg = ridge(pr.k, t, 0.05);
                if (seed == 84)
                    reg.diag[0] = 0;
            }
            const RidgeFactor f(pr.sys, reg);
            EXPECT_EQ(f.dof(), ridge_dof(pr.sys, reg)) << "seed " << seed << " t " << t;
            std::vector<double> wf, w;
            SolveReport rf, r;
            std::string ef, e;
            const bool okf = f.solve_constrained(pr.sys, reg, A, wf, rf, ef);
            ASSERT_EQ(okf, solve_constrained(pr.sys, reg, A, w, r, e)) << ef << " / " << e;
            EXPECT_EQ(wf, w) << "seed " << seed << " t " << t;
            EXPECT_EQ(rf.iterations, r.iterations);
            EXPECT_EQ(rf.excluded, r.excluded);
            EXPECT_EQ(rf.fell_back, r.fell_back);
        }
    }
}

TEST(Solver, RidgeFactorServesEveryMapOfItsGram)
{
    // A factor depends on G and D alone: made from one map's system, it
    // solves another map's (its own b, yᵀy and prior mean) with the bits of
    // the free function; a map with a non-finite b is an error that leaves
    // the factor good for the next; another D is an error.
    Problem pr = random_problem(60, 9, 120, 1.0);
    const Regulariser reg = ridge(pr.k, 1e-2, 0.1);
    const RidgeFactor f(pr.sys, reg);
    Inequalities A = random_rows(300, pr.k, 121, 0.4, 1.0);
    bound_blocks(A);
    for (uint64_t seed = 122; seed < 126; ++seed) {
        Problem other = random_problem(60, 9, seed, 1.0);
        NormalSystem sys = pr.sys; // the same G
        sys.rhs = other.sys.rhs;
        sys.yy = other.sys.yy;
        Regulariser r = reg;
        for (double& m : r.mean)
            m = 0.01 * double(seed - 120);
        std::vector<double> wf, w;
        SolveReport rf, rr;
        std::string ef, e;
        const bool okf = f.solve_constrained(sys, r, A, wf, rf, ef);
        ASSERT_EQ(okf, solve_constrained(sys, r, A, w, rr, e)) << ef << " / " << e;
        EXPECT_EQ(wf, w) << "seed " << seed;
        EXPECT_EQ(rf.iterations, rr.iterations);
        EXPECT_EQ(rf.condition, rr.condition);
        EXPECT_EQ(f.dof(), ridge_dof(sys, r));
        if (seed == 123) {
            sys.rhs[4] = NAN;
            EXPECT_FALSE(f.solve_constrained(sys, r, A, wf, rf, ef));
            EXPECT_NE(ef.find("non-finite"), std::string::npos) << ef;
        }
    }
    Regulariser other_ridge = reg;
    other_ridge.diag[2] *= 2;
    std::vector<double> w;
    SolveReport rep;
    std::string err;
    EXPECT_FALSE(f.solve_constrained(pr.sys, other_ridge, A, w, rep, err));
    EXPECT_NE(err.find("another ridge"), std::string::npos) << err;
}

TEST(Solver, ConstrainedRejectsBadRows)
{
    Problem pr = random_problem(20, 3, 5);
    Inequalities A;
    A.rows = 2;
    A.values = {1, 2, 3, 4, 5}; // 5 values for 2 rows of 3
    std::vector<double> w;
    SolveReport rep;
    std::string err;
    EXPECT_FALSE(solve_constrained(pr.sys, Regulariser(), A, w, rep, err));
    EXPECT_NE(err.find("2 rows of 3"), std::string::npos) << err;
    A.values = {1, 2, 3, 4, 5, NAN};
    EXPECT_FALSE(solve_constrained(pr.sys, Regulariser(), A, w, rep, err));
    // Also where the value multiplies an unknown without data (excluded,
    // fixed at 0), and where every unknown is excluded.
    NormalSystem zero_first = pr.sys;
    for (int j = 0; j < 3; ++j)
        zero_first.gram[std::size_t(j)] = zero_first.gram[std::size_t(j) * 3] = 0;
    zero_first.rhs[0] = 0;
    A.values = {1, 2, 3, NAN, 5, 6};
    EXPECT_FALSE(solve_constrained(zero_first, Regulariser(), A, w, rep, err));
    EXPECT_NE(err.find("finite constraint values"), std::string::npos) << err;
    A.values = {1, 2, 3, 4, 5, 6};
    EXPECT_TRUE(solve_constrained(zero_first, Regulariser(), A, w, rep, err)) << err;
    EXPECT_EQ(rep.excluded, 1);
    NormalSystem none = pr.sys;
    std::fill(none.gram.begin(), none.gram.end(), 0.0);
    std::fill(none.rhs.begin(), none.rhs.end(), 0.0);
    A.values = {1, 2, 3, 4, INFINITY, 6};
    EXPECT_FALSE(solve_constrained(none, Regulariser(), A, w, rep, err));
}

TEST(Solver, NnlsMatchesBruteForceAndKkt)
{
    for (uint64_t seed = 10; seed < 16; ++seed) {
        Problem pr = random_problem(30, 7, seed, 1.0);
        for (double t : {0.0, 0.5}) {
            Regulariser reg;
            if (t > 0)
                reg = ridge(pr.k, t, -0.2 + 0.1 * double(seed % 5));
            std::vector<double> w;
            SolveReport rep;
            std::string err;
            ASSERT_TRUE(solve_nonnegative(pr.sys, reg, w, rep, err)) << err;
            std::vector<double> ref = nnls_brute(pr, reg);
            EXPECT_LT(rel_diff(w, ref), 1e-9) << "seed " << seed << " t " << t;
            // KKT: gradient g = (b + Dμ) − (G + D) w is ≤ 0 where w = 0, ≈ 0 where w > 0.
            double gmax = 0;
            for (int i = 0; i < pr.k; ++i)
                gmax = std::max(gmax, std::abs(pr.sys.rhs[i]));
            for (int i = 0; i < pr.k; ++i) {
                EXPECT_GE(w[i], 0.0);
                double g = pr.sys.rhs[i];
                for (int j = 0; j < pr.k; ++j)
                    g -= pr.sys.gram[std::size_t(i) * pr.k + j] * w[j];
                if (!reg.diag.empty())
                    g += reg.diag[i] * (reg.mean[i] - w[i]);
                if (w[i] > 0)
                    EXPECT_NEAR(g, 0.0, 1e-9 * gmax);
                else
                    EXPECT_LE(g, 1e-9 * gmax);
            }
        }
    }
}

TEST(Solver, NnlsWarmStartEndsAtTheSameOptimum)
{
    // solve_constrained starts each round's dual from the last round's
    // multipliers. From any start (the optimum, a wrong support, entries
    // that are negative, NaN or of the wrong count, which are ignored) the
    // solve ends at the optimum of a cold start; from the optimum it enters
    // nothing.
    for (uint64_t seed = 30; seed < 36; ++seed) {
        Problem pr = random_problem(30, 8, seed, 1.0);
        const Regulariser reg = ridge(pr.k, 0.3, 0.05);
        std::vector<double> cold, w;
        SolveReport rep;
        std::string err;
        ASSERT_TRUE(solve_nonnegative(pr.sys, reg, cold, rep, err)) << err;
        const std::vector<double> ref = nnls_brute(pr, reg);
        ASSERT_LT(rel_diff(cold, ref), 1e-9) << "seed " << seed;
        ASSERT_TRUE(solve_nonnegative(pr.sys, reg, w, rep, err, nullptr, &cold)) << err;
        EXPECT_LT(rel_diff(w, cold), 1e-12) << "seed " << seed;
        EXPECT_EQ(rep.iterations, 0) << "seed " << seed;
        std::vector<double> wrong(std::size_t(pr.k));
        for (int i = 0; i < pr.k; ++i)
            wrong[std::size_t(i)] = cold[std::size_t(i)] > 0 ? 0.0 : 1.0 + i;
        wrong[0] = -1.0;
        wrong[1] = std::numeric_limits<double>::quiet_NaN();
        ASSERT_TRUE(solve_nonnegative(pr.sys, reg, w, rep, err, nullptr, &wrong)) << err;
        EXPECT_LT(rel_diff(w, ref), 1e-9) << "seed " << seed;
        const std::vector<double> short_start(std::size_t(pr.k - 1), 1.0);
        ASSERT_TRUE(solve_nonnegative(pr.sys, reg, w, rep, err, nullptr, &short_start)) << err;
        EXPECT_EQ(w, cold) << "seed " << seed;
    }
}

TEST(Solver, NnlsPathFeasibleDescendingAndEndsAtOptimum)
{
    // The path behind the BIC early stop: every iterate is feasible, one
    // variable enters per outer iteration, the objective falls along it and
    // the last iterate is the returned optimum.
    for (uint64_t seed = 20; seed < 24; ++seed) {
        Problem pr = random_problem(40, 9, seed, 0.5);
        Regulariser reg = ridge(pr.k, 1e-3, 0.1);
        std::vector<double> w;
        std::vector<std::vector<double>> path;
        SolveReport rep;
        std::string err;
        ASSERT_TRUE(solve_nonnegative(pr.sys, reg, w, rep, err, &path)) << err;
        ASSERT_FALSE(path.empty());
        EXPECT_EQ(int(path.size()), rep.iterations);
        double prev = direct_objective(pr, reg, std::vector<double>(std::size_t(pr.k), 0.0));
        for (const std::vector<double>& x : path) {
            ASSERT_EQ(int(x.size()), pr.k);
            for (double v : x)
                EXPECT_GE(v, 0.0);
            double f = direct_objective(pr, reg, x);
            EXPECT_LT(f, prev * (1 + 1e-12)) << "seed " << seed;
            prev = f;
        }
        EXPECT_LT(rel_diff(path.back(), w), 1e-12) << "seed " << seed;
    }
}

TEST(Solver, MinNormMatchesReferenceOnRankDeficient)
{
    // Rank 4 of 6: columns 4, 5 are combinations of the others.
    Problem pr = random_problem(50, 6, 20);
    for (int p = 0; p < pr.m; ++p) {
        pr.Y[std::size_t(4) * pr.m + p] = pr.Y[p] + 2 * pr.Y[std::size_t(1) * pr.m + p];
        pr.Y[std::size_t(5) * pr.m + p]
            = pr.Y[std::size_t(2) * pr.m + p] - pr.Y[std::size_t(3) * pr.m + p];
    }
    pr.finish();
    std::vector<double> w, ref;
    SolveReport rep;
    std::string err;
    ASSERT_TRUE(solve_min_norm(pr.sys, w, rep, err)) << err;
    ASSERT_TRUE(solve_reference(pr.Y, pr.m, pr.k, pr.y, Regulariser(), ref, 1e-10));
    EXPECT_EQ(rep.rank, 4);
    EXPECT_EQ(rep.path, "cod");
    EXPECT_LT(rel_diff(w, ref), 1e-8);
}

TEST(Solver, GcvMinimisesIndependentScore)
{
    Problem pr = hilbert_like(150, 8, 30);
    // Noisier data so that GCV has an interior optimum.
    Rng rng(31);
    for (double& v : pr.y)
        v += 0.05 * rng.next();
    pr.finish();
    Spectrum spec;
    std::string err;
    ASSERT_TRUE(spectrum(pr.sys.gram, pr.k, spec, err)) << err;
    std::vector<double> g = pr.sys.rhs; // μ = 0
    double t = gcv_ridge(spec, g, pr.sys.yy, pr.m, 1e-12, 1e2);
    // Independent GCV score: explicit residual and trace of the hat matrix.
    auto score = [&](double tt) {
        Regulariser reg = ridge(pr.k, tt);
        std::vector<double> w;
        solve_reference(pr.Y, pr.m, pr.k, pr.y, reg, w);
        double rss = direct_residual(pr, w);
        double tr = 0; // tr H = Σ_j [(G + tI)⁻¹ G]_jj, column j by a solve
        for (int j = 0; j < pr.k; ++j) {
            Problem col = pr;
            for (int p = 0; p < pr.m; ++p)
                col.y[p] = pr.Y[std::size_t(j) * pr.m + p];
            std::vector<double> c;
            solve_reference(col.Y, col.m, col.k, col.y, reg, c);
            tr += c[j];
        }
        return pr.m * rss / ((pr.m - tr) * (pr.m - tr));
    };
    double at = score(t);
    for (double f : {0.3, 0.6, 1.7, 3.0})
        EXPECT_LE(at, score(t * f) * (1 + 1e-6)) << "t " << t << " f " << f;
    EXPECT_GT(t, 1e-12);
    EXPECT_LT(t, 1e2);
}

TEST(Solver, RejectsNonFinite)
{
    Problem pr = random_problem(20, 3, 40);
    pr.sys.rhs[1] = std::nan("");
    std::vector<double> w;
    SolveReport rep;
    std::string err;
    EXPECT_FALSE(solve_regularised(pr.sys, Regulariser(), w, rep, err));
    EXPECT_NE(err.find("non-finite"), std::string::npos) << err;
    EXPECT_FALSE(solve_nonnegative(pr.sys, Regulariser(), w, rep, err));
    EXPECT_FALSE(solve_min_norm(pr.sys, w, rep, err));
}

TEST(Solver, RidgeDofIsTheTraceOfTheHatMatrix)
{
    // tr((G + tI)⁻¹G) = Σ e_i / (e_i + t) over the eigenvalues of G.
    Problem pr = random_problem(30, 6, 61);
    Spectrum spec;
    std::string err;
    ASSERT_TRUE(spectrum(pr.sys.gram, pr.k, spec, err)) << err;
    for (double t : {0.0, 0.3, 3.0, 1e9}) {
        double ref = 0;
        for (double e : spec.values)
            ref += e / (e + t);
        EXPECT_NEAR(ridge_dof(pr.sys, ridge(pr.k, t)), ref, 1e-9 * pr.k) << "t " << t;
    }
    EXPECT_NEAR(ridge_dof(pr.sys, Regulariser()), double(pr.k), 1e-9);
}
