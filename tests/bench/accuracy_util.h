#pragma once
// Helpers shared by the synthetic and the measured modes of bench_accuracy.

#include <merlfit/estimate.h>
#include <merlfit/render.h>

#include "stats.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace merlfit_bench {

using namespace merlfit;
using merlfit_test::add_noise;
using merlfit_test::median;
using merlfit_test::rel_rmse;

struct Variant {
    std::string name;
    EstimateOptions options;
};

struct Score {
    double relit = 0, directional = 0, brdf = 0, negative = 0, fit = 0, ms = 0;
    std::string cls;
};

/// Lattice of bins for the BRDF-space error with cosine × measure weights.
struct BrdfLattice {
    std::vector<uint32_t> bins;
    std::vector<double> weight; ///< cosθi cosθo × measure
    std::vector<double> cosines; ///< cosθi cosθo
};

/// Weights over a reduced basis (reduced BRDF i is full BRDF column_of[i])
/// spread over the n3 BRDFs of the full basis, zero elsewhere.
template <class Index>
MixtureWeights expand_weights(
    const MixtureWeights& w, const std::vector<Index>& column_of, std::size_t n3)
{
    MixtureWeights f;
    for (int c = 0; c < 3; ++c) {
        f[c].assign(n3, 0.0f);
        for (std::size_t i = 0; i < column_of.size() && i < w[c].size(); ++i)
            f[c][std::size_t(column_of[i])] = w[c][i];
    }
    return f;
}

/// Relative RMSE of weights `wf` relit by `images` against `truth`, and under
/// the directional `light` against `truth_dir` (NaN when that render fails).
inline void relit_errors(const Basis& basis, const MixtureWeights& wf, const BasisImages& images,
    const std::vector<float>& truth, const Vec3& light, const ReflectanceMap& geo,
    const std::vector<float>& truth_dir, double& relit, double& directional)
{
    relit = merlfit_test::rel_rmse(rerender(images, wf), truth);
    std::vector<float> dir;
    std::string err;
    directional = render_mixture_directional(basis, wf, light, kPi, geo, dir, err)
        ? merlfit_test::rel_rmse(dir, truth_dir)
        : NAN;
}

/// The oracle class: the candidate whose weights `score` gives the smallest
/// relit error. Returns its class index (-1 without candidates) and its score
/// in `best` (cls set to the candidate's class name).
template <class S, class Score>
int oracle_candidate(const std::vector<Candidate>& candidates, Score score, S& best)
{
    best.relit = INFINITY;
    int arg = -1;
    for (const Candidate& c : candidates) {
        S cs;
        score(c.weights, cs);
        if (cs.relit < best.relit) {
            best = cs;
            best.cls = c.class_name;
            arg = c.class_index;
        }
    }
    return arg;
}

inline BrdfLattice brdf_lattice()
{
    BrdfLattice L;
    for (int i = 0; i < kMerlThetaH; i += 1)
        for (int j = 0; j < kMerlThetaD; j += 5)
            for (int k = 0; k < kMerlPhiD; k += 15) {
                uint32_t bin = merl_bin_index(i, j, k);
                double th, td, pd;
                merl_bin_center(bin, th, td, pd);
                double a = std::cos(th) * std::cos(td),
                       b = std::sin(th) * std::sin(td) * std::cos(pd);
                double ci = a - b, co = a + b;
                if (ci <= 0.01 || co <= 0.01)
                    continue;
                double u = (i + 0.5) / kMerlThetaH;
                double J = std::cos(td) * std::sin(th) * std::sin(td) * 2 * u;
                L.bins.push_back(bin);
                L.weight.push_back(ci * co * J);
                L.cosines.push_back(ci * co);
            }
    return L;
}

/// True when every channel of material m is, on the lattice, a positive
/// multiple of some basis BRDF of another material (cosine > 1 − 1e-9).
inline bool has_scaled_copy(
    const std::vector<float>& table, const BrdfLattice& lat, std::size_t n3, std::size_t m)
{
    const std::size_t nb = lat.bins.size();
    auto value = [&](std::size_t k, std::size_t b) { return std::max(0.0f, table[k * nb + b]); };
    for (std::size_t c = 0; c < 3; ++c) {
        const std::size_t t = 3 * m + c;
        double tt = 0;
        for (std::size_t b = 0; b < nb; ++b)
            tt += lat.weight[b] * value(t, b) * value(t, b);
        bool found = false;
        for (std::size_t k = 0; k < n3 && !found; ++k) {
            if (k / 3 == m)
                continue;
            double tk = 0, kk = 0;
            for (std::size_t b = 0; b < nb; ++b) {
                tk += lat.weight[b] * value(t, b) * value(k, b);
                kk += lat.weight[b] * value(k, b) * value(k, b);
            }
            found = tt > 0 && kk > 0 && tk / std::sqrt(tt * kk) > 1 - 1e-9;
        }
        if (!found)
            return false;
    }
    return true;
}

/// Every estimation variant the bench compares; `only` (names) restricts the
/// list, "classes" always runs (the oracle comes from it).
inline std::vector<Variant> make_variants(const std::vector<std::string>& only)
{
    std::vector<Variant> variants;
    auto add = [&](const std::string& name, EstimateOptions o) {
        if (name == "classes" || only.empty()
            || std::find(only.begin(), only.end(), name) != only.end())
            variants.push_back({name, o});
    };
    EstimateOptions base;
    add("classes", base);
    EstimateOptions nn = base;
    nn.signed_alternative = false;
    add("classes:nonneg", nn);
    EstimateOptions o = base;
    o.lambda_auto = true;
    add("classes:gcv", o);
    for (double l : {1e-2, 1e-6, 1e-8, 0.0}) {
        o = base;
        o.lambda = l;
        char buf[32];
        std::snprintf(buf, sizeof buf, "classes:l=%g", l);
        add(buf, o);
    }
    // Signed weights with the mixture BRDF ≥ 0 on the class model's lattice.
    for (double l : {1e-6, 1e-4, 1e-8}) {
        o = base;
        o.nonnegative = false;
        o.lambda = l;
        char buf[40];
        std::snprintf(buf, sizeof buf, "classes:plausible:l=%g", l);
        add(buf, o);
        o.whole_materials = false;
        std::snprintf(buf, sizeof buf, "classes:plausible:ch:l=%g", l);
        add(buf, o);
    }
    o = base;
    o.nonnegative = false;
    o.lambda_auto = true;
    add("classes:plausible:gcv", o);
    o = base;
    o.nonnegative = false;
    o.lambda_auto = true;
    o.whole_materials = false;
    add("classes:plausible:ch:gcv", o);
    o = base;
    o.nonnegative = false;
    o.lambda = 1e-7;
    o.whole_materials = false;
    add("classes:plausible:ch:l=1e-7", o);
    o = base;
    o.nonnegative = false;
    o.plausible = false;
    add("classes:ridge", o);
    o.lambda_auto = true;
    add("classes:ridge+gcv", o);
    o = base;
    o.nonnegative = false;
    o.plausible = false;
    o.lambda = 1e-2;
    add("classes:ridge:l=1e-2", o);
    o = base;
    o.selection = SelectionPrior::Component;
    add("classes:component", o);
    o = base;
    o.selection = SelectionPrior::None;
    add("classes:no-prior", o);
    o = base;
    o.whole_materials = false;
    add("classes:channels", o);
    o = base;
    o.sparse_stop = SparseStop::None;
    add("classes:no-stop", o);
    o.sparse_stop = SparseStop::Bic;
    add("classes:bic", o);
    // The paper's recipe: per-channel classes, ridge toward the class prior
    // (relative λ 1e-6), no sign constraint, no early stop.
    o = base;
    o.whole_materials = false;
    o.sparse_stop = SparseStop::None;
    o.nonnegative = false;
    o.plausible = false;
    o.lambda = 1e-6;
    add("classes:paper", o);
    o = EstimateOptions();
    o.method = EstimateMethod::Lsq;
    add("lsq", o);
    o.method = EstimateMethod::Tikhonov;
    add("tikhonov", o);
    o.lambda_auto = true;
    add("tikhonov:gcv", o);
    o = EstimateOptions();
    o.method = EstimateMethod::Nnls;
    add("nnls", o);
    return variants;
}

} // namespace merlfit_bench
