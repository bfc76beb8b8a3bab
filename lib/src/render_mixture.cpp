// Relighting a weighted mixture of basis BRDFs: the weighted materials are
// combined into one 3-channel table over the used bins, which is rendered
// once; no basis image is built.

#include "memory.h"
#include "render_pairs.h"

#include <OpenImageIO/parallel.h>
#include <OpenImageIO/strutil.h>
#include <OpenImageIO/timer.h>

#include <array>
#include <cmath>

namespace merlfit {
namespace detail {

bool mixture_table(const Basis& basis, const MixtureWeights& weights,
    const std::vector<uint32_t>& bins, int nthreads, std::vector<float>& table, std::string& error)
{
    const std::size_t nmat = basis.materials(), nbins = bins.size();
    for (int c = 0; c < 3; ++c)
        if (weights[c].size() != basis.brdfs()) {
            error = OIIO::Strutil::fmt::format("render_mixture: {} weights for channel {}, the "
                                               "basis has {} BRDFs",
                weights[c].size(), "RGB"[c], basis.brdfs());
            return false;
        }
    // Only materials with a non-zero weight are gathered.
    std::vector<std::size_t> used;
    for (std::size_t m = 0; m < nmat; ++m) {
        bool any = false;
        for (int c = 0; c < 3; ++c)
            for (int ch = 0; ch < 3; ++ch) {
                float w = weights[c][3 * m + ch];
                if (!std::isfinite(w)) {
                    error = OIIO::Strutil::fmt::format("render_mixture: weight {} of channel {} "
                                                       "(material {}) is not finite",
                        3 * m + ch, "RGB"[c], m);
                    return false;
                }
                any = any || w != 0.0f;
            }
        if (any)
            used.push_back(m);
    }
    const int threads = std::max(1, std::min<int>(thread_count(nthreads), int(used.size())));
    std::vector<std::vector<double>> acc(threads, std::vector<double>());
    std::vector<std::vector<float>> vals(threads);
    std::vector<std::string> errs(threads);
    std::atomic<bool> failed{false};
    run_parallel(used.size(), threads, [&](std::size_t u, int worker) {
        if (failed)
            return;
        const std::size_t m = used[u];
        auto& v = vals[worker];
        auto& a = acc[worker];
        v.resize(3 * nbins);
        if (a.empty())
            a.assign(3 * nbins, 0.0);
        if (!basis.gather(m, bins.data(), nbins, v.data(), errs[worker])) {
            failed = true;
            return;
        }
        for (int ch = 0; ch < 3; ++ch) {
            const float* src = v.data() + ch * nbins;
            for (int c = 0; c < 3; ++c) {
                const double w = weights[c][3 * m + ch];
                if (w == 0)
                    continue;
                for (std::size_t b = 0; b < nbins; ++b)
                    a[b * 3 + c] += w * std::max(0.0f, src[b]); // missing → 0
            }
        }
    });
    if (failed) {
        for (auto& e : errs)
            if (!e.empty())
                error = "render_mixture: " + e;
        return false;
    }
    table.assign(3 * nbins, 0.0f);
    for (std::size_t k = 0; k < 3 * nbins; ++k) {
        double s = 0;
        for (auto& a : acc)
            if (!a.empty())
                s += a[k];
        table[k] = float(s);
    }
    return true;
}

} // namespace detail

bool render_mixture(const Basis& basis, const MixtureWeights& weights, const Probe& probe,
    const ReflectanceMap& geometry, const RenderOptions& options, std::vector<float>& rgb,
    std::string& error, RenderStats* stats)
{
    RenderStats local;
    RenderStats& st = stats ? *stats : local;
    st = RenderStats();
    OIIO::Timer timer;
    // Refused up front with the figures rather than failing mid-way.
    if (!check_memory(render_memory_bytes(geometry.size(), options.quality, 0),
            "render_mixture: a map of " + std::to_string(geometry.size())
                + " used pixels at quality " + std::to_string(options.quality),
            error))
        return false;
    // Coarse progress by stage (pairs, table, product: their usual shares).
    auto progress = [&](double f) {
        if (options.progress)
            options.progress("render", f);
    };
    progress(0.0);
    detail::PairSet pairs;
    if (!detail::build_pairs(probe, geometry, options, pairs, error))
        return false;
    st.seconds_pairs = timer.lap();
    progress(0.4);
    st.pixels = geometry.size();
    st.texels = pairs.cells;
    st.pairs = pairs.pairs;
    st.bins = pairs.bins.size();
    st.env_width = pairs.env_width;
    std::vector<float> table;
    if (!detail::mixture_table(basis, weights, pairs.bins, options.nthreads, table, error))
        return false;
    st.seconds_gather = timer.lap();
    progress(0.8);
    rgb.assign(3 * geometry.size(), 0.0f);
    detail::run_parallel(
        pairs.tiles.size(), thread_count(options.nthreads), [&](std::size_t tile, int) {
            std::vector<std::array<double, 3>> acc(pairs.tile_size, {0.0, 0.0, 0.0});
            for (const detail::PairSet::Entry& e : pairs.tiles[tile]) {
                const float* row = &table[std::size_t(e.bin()) * 3];
                double* a = acc[e.slot()].data();
                for (int c = 0; c < 3; ++c)
                    a[c] += double(e.w[c]) * row[c];
            }
            const std::size_t p0 = std::min(geometry.size(), tile * pairs.tile_size);
            const std::size_t p1 = std::min(geometry.size(), p0 + pairs.tile_size);
            for (std::size_t pos = p0; pos < p1; ++pos) {
                const uint32_t p = pairs.order[pos];
                for (int c = 0; c < 3; ++c)
                    rgb[std::size_t(p) * 3 + c] = float(acc[pos - p0][c]);
            }
        });
    st.seconds_product = timer.lap();
    progress(1.0);
    return true;
}

bool render_mixture_directional(const Basis& basis, const MixtureWeights& weights,
    const Vec3& to_light, double intensity, const ReflectanceMap& geometry, std::vector<float>& rgb,
    std::string& error, int nthreads)
{
    double len = length(to_light);
    if (!(len > 0) || !std::isfinite(len) || !std::isfinite(intensity) || intensity < 0) {
        error = OIIO::Strutil::fmt::format("render_mixture_directional: light direction ({}, {}, "
                                           "{}) with intensity {} is not usable",
            to_light.x, to_light.y, to_light.z, intensity);
        return false;
    }
    const Vec3 l = (1.0 / len) * to_light;
    const std::size_t n = geometry.size();
    // The exact bin of (l, wo) at every lit pixel; unlit pixels stay 0.
    std::vector<int64_t> slot(n, -1);
    std::vector<double> cosv(n, 0.0);
    std::vector<uint32_t> bins;
    std::vector<int32_t> compact(kMerlBins, -1);
    for (std::size_t p = 0; p < n; ++p) {
        const Vec3& nrm = geometry.normals[p];
        double c = dot(nrm, l);
        if (!(c > 0))
            continue;
        Vec3 t, b;
        detail::local_frame(nrm, t, b);
        Vec3 wi = {dot(l, t), dot(l, b), c};
        Vec3 wo = {dot(kViewDirection, t), dot(kViewDirection, b), dot(kViewDirection, nrm)};
        uint32_t bin = merl_bin(wi, wo);
        if (compact[bin] < 0) {
            compact[bin] = int32_t(bins.size());
            bins.push_back(bin);
        }
        slot[p] = compact[bin];
        cosv[p] = c;
    }
    std::vector<float> table;
    if (!bins.empty() && !detail::mixture_table(basis, weights, bins, nthreads, table, error)) {
        error = "render_mixture_directional: " + error;
        return false;
    }
    rgb.assign(3 * n, 0.0f);
    for (std::size_t p = 0; p < n; ++p)
        if (slot[p] >= 0)
            for (int c = 0; c < 3; ++c) {
                const float v = float(intensity * cosv[p] * table[std::size_t(slot[p]) * 3 + c]);
                if (!std::isfinite(v)) { // never an Inf pixel
                    error = OIIO::Strutil::fmt::format("render_mixture_directional: intensity {} "
                                                       "overflows float at pixel {}",
                        intensity, geometry.pixels[p]);
                    return false;
                }
                rgb[p * 3 + c] = v;
            }
    return true;
}

} // namespace merlfit
