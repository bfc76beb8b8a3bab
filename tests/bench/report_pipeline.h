#pragma once
/// \file report_pipeline.h
/// Settings of report_tradeoffs and the library calls shared by its
/// measurements: probes, bases, subsets of basis images, solve summaries.

#include "cache.h"
#include "report_util.h"

#include <merlfit/merlfit.h>

#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace report {

/// One point of the sweep: every knob that trades accuracy for time.
struct Setting {
    std::string name; ///< e.g. "quality=0", "map=32", "lambda=auto"
    std::string knob; ///< default, quality, map, count, lambda, method, cross
    int quality = merlfit::kDefaultQuality;
    int map_res = 128;
    int count = 100;
    std::string lambda_rule = "default"; ///< default, auto or the value
    double lambda = std::numeric_limits<double>::quiet_NaN();
    bool lambda_auto = false;
    merlfit::EstimateMethod method = merlfit::EstimateMethod::Classes;
    bool nonnegative = true; ///< classes method: w >= 0 inside the class solve
    bool is_default = false;
};

struct Config {
    bool quick = false;
    bool fork = true;
    bool keep_temp = false;
    std::string out_dir = "report";
    std::string probe1 = "builtin:sky";
    std::string probe2 = "builtin:indoor";
    int probe_width = 1024; ///< lat-long width of built-in probes given without one
    std::string tmp_dir;
    std::string command_line;
    int nthreads = 0;
    Setting base; ///< the default setting
    std::vector<int> qualities, maps, counts;
    std::vector<std::string> lambdas; ///< "default", "auto" or numbers
    std::vector<merlfit::EstimateMethod> methods;
    std::vector<std::pair<int, int>> cross; ///< (quality, map) pairs
    int heldouts = 6;
    double noise = 0.01; ///< relative Gaussian noise of the noisy leave-one-out maps
    int eval_res = 64; ///< map size of the relit comparison
    int ref_quality = merlfit::kMaxQuality; ///< converged reference and truths
    std::vector<int> scaling_widths; ///< probe widths of the scaling sweep
    int scaling_map = 64; ///< map size of the scaling sweep
    int big_probe_width = 4096; ///< lat-long width of the large-probe check
    int stability_count = 12;
    int stability_map = 32;
    /// Direction toward the directional light of the second relighting.
    merlfit::Vec3 light_dir = merlfit::normalize({0.5, 0.7, 0.5});
};

inline std::string synth_spec(int count) { return "builtin:synth:count=" + std::to_string(count); }

/// Throws a message naming the call when a library call fails.
inline void require(bool ok, const std::string& what, const std::string& error)
{
    if (!ok)
        throw std::runtime_error(what + ": " + error);
}
inline void require(bool ok, const std::string& what, const merlfit::Error& error)
{
    require(ok, what, error.message);
}

/// The two probes of the report, in the working space of the bundled config
/// (or $OCIO).
struct Lighting {
    merlfit::Probe probe1, probe2;
};

/// A built-in probe spec without a width gets `width`; other specs unchanged.
inline std::string probe_spec(const std::string& spec, int width)
{
    if (spec.rfind("builtin:", 0) == 0 && spec.find(":width=") == std::string::npos)
        return spec + ":width=" + std::to_string(width);
    return spec;
}

inline Lighting load_lighting(const Config& cfg)
{
    merlfit::ColorContext colors;
    if (!colors.ok())
        throw std::runtime_error("ColorContext: " + colors.error());
    Lighting l;
    merlfit::Error err;
    for (auto [spec, probe] :
        {std::make_pair(cfg.probe1, &l.probe1), std::make_pair(cfg.probe2, &l.probe2)}) {
        std::string full = probe_spec(spec, cfg.probe_width);
        require(
            merlfit::load_probe(full, {}, colors, *probe, err), "load_probe \"" + full + "\"", err);
    }
    return l;
}

inline std::shared_ptr<merlfit::Basis> open_basis(
    const std::string& spec, const std::vector<std::string>& exclude = {})
{
    std::string err;
    auto b = merlfit::Basis::open(spec, exclude, err);
    require(b != nullptr, "Basis::open \"" + spec + "\"", err);
    return b;
}

inline Json probe_info(const merlfit::Probe& p)
{
    double peak = 0, sum = 0;
    for (float v : p.rgb) {
        peak = std::max(peak, double(v));
        sum += v;
    }
    return {{"name", p.name}, {"width", p.width}, {"height", p.height},
        {"layout", p.layout == merlfit::ProbeLayout::Angular ? "angular" : "latlong"},
        {"peak", peak}, {"mean", p.rgb.empty() ? 0.0 : sum / double(p.rgb.size())}};
}

/// Deterministic spread of bins used to tell whether two materials are the same.
inline std::vector<uint32_t> probe_bins(std::size_t n = 4096)
{
    std::vector<uint32_t> bins(n);
    for (std::size_t i = 0; i < n; ++i)
        bins[i] = uint32_t((i * 2654435761ull + 12345) % merlfit::kMerlBins);
    return bins;
}

/// Materials of `basis` whose values equal material `m` of `other` at a spread
/// of bins: the ones a leave-one-out run of that material must drop.
inline std::vector<std::string> matching_materials(
    const merlfit::Basis& basis, const merlfit::Basis& other, std::size_t m)
{
    std::vector<uint32_t> bins = probe_bins();
    std::string err;
    std::vector<float> ref(3 * bins.size()), v(3 * bins.size());
    require(other.gather(m, bins.data(), bins.size(), ref.data(), err), "Basis::gather", err);
    double scale = 0;
    for (float x : ref)
        scale = std::max(scale, double(std::fabs(x)));
    std::vector<std::string> same;
    for (std::size_t k = 0; k < basis.materials(); ++k) {
        require(basis.gather(k, bins.data(), bins.size(), v.data(), err), "Basis::gather", err);
        double diff = 0;
        for (std::size_t i = 0; i < v.size(); ++i)
            diff = std::max(diff, double(std::fabs(v[i] - ref[i])));
        if (diff <= 1e-6 * scale + 1e-12)
            same.push_back(basis.names()[k]);
    }
    return same;
}

/// Basis images of the materials `keep` (indices into the basis of `full`), in
/// that order: what rendering the smaller basis gives, without rendering it.
inline merlfit::BasisImages subset_images(
    const merlfit::BasisImages& full, const std::vector<std::size_t>& keep, const std::string& tag)
{
    merlfit::BasisImages out;
    out.pixels = full.pixels;
    out.brdfs = 3 * keep.size();
    out.values.resize(3 * out.brdfs * out.pixels);
    for (int c = 0; c < 3; ++c)
        for (std::size_t j = 0; j < keep.size(); ++j)
            for (int ch = 0; ch < 3; ++ch) {
                const float* src = full.column(c, 3 * keep[j] + ch);
                std::copy(src, src + full.pixels, out.column(c, 3 * j + ch));
            }
    merlfit::Digest d;
    d.update(full.digest);
    d.update(tag);
    out.digest = d.hex();
    return out;
}

/// Indices of the materials of `full` not named in `drop`, and the check that
/// they are in the order of the smaller basis.
inline std::vector<std::size_t> kept_materials(
    const merlfit::Basis& full, const merlfit::Basis& smaller)
{
    std::vector<std::size_t> keep;
    std::size_t j = 0;
    for (std::size_t k = 0; k < full.materials() && j < smaller.materials(); ++k)
        if (full.names()[k] == smaller.names()[j]) {
            keep.push_back(k);
            ++j;
        }
    if (keep.size() != smaller.materials())
        throw std::runtime_error(
            "kept_materials: the smaller basis is not an ordered subset of " + full.source());
    return keep;
}

inline bool weights_finite(const merlfit::MixtureWeights& w)
{
    for (const auto& c : w)
        for (float x : c)
            if (!std::isfinite(x))
                return false;
    return true;
}

/// Condition estimate, solver paths and λ of the chosen candidate (or of the
/// single solve of a baseline).
inline Json solve_summary(const merlfit::Estimate& e)
{
    const merlfit::Candidate* chosen = nullptr;
    for (const auto& c : e.candidates)
        if (c.class_index == e.class_index)
            chosen = &c;
    if (!chosen && !e.candidates.empty())
        chosen = &e.candidates.front();
    double cond = std::numeric_limits<double>::quiet_NaN();
    std::set<std::string> paths;
    std::vector<double> lambdas;
    if (chosen) {
        cond = 0;
        for (const auto& ch : chosen->channel) {
            cond = std::max(cond, ch.condition);
            if (!ch.path.empty())
                paths.insert(ch.path);
            lambdas.push_back(ch.lambda);
        }
    }
    std::string path;
    for (const auto& p : paths)
        path += (path.empty() ? "" : "/") + p;
    return {{"class", e.class_name}, {"class_index", e.class_index}, {"lambda", num(e.lambda)},
        {"channel_lambda", lambdas}, {"condition", num(cond)}, {"path", path.empty() ? "-" : path},
        {"rmse", num(e.rmse)}, {"candidates", e.candidates.size()}, {"warnings", e.warnings},
        {"weights_finite", weights_finite(e.weights)}};
}

inline merlfit::EstimateOptions estimate_options(const Setting& s, int nthreads)
{
    merlfit::EstimateOptions o;
    o.method = s.method;
    o.lambda = s.lambda;
    o.lambda_auto = s.lambda_auto;
    o.nonnegative = s.nonnegative;
    o.nthreads = nthreads;
    return o;
}

} // namespace report
