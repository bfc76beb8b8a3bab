// Relighting a weighted mixture of basis BRDFs: the weighted materials are
// combined into one 3-channel table over the used bins, which is rendered
// once; no basis image and no pair list is built. Only materials with a
// non-zero weight are read, and only at the bins the pixels reach.

#include "bin_trig.h"
#include "memory.h"
#include "mixture_cache.h"
#include "render_pairs.h"
#include "simd4.h"

#include <OpenImageIO/parallel.h>
#include <OpenImageIO/strutil.h>
#include <OpenImageIO/timer.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <memory>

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
    // Blocks of bins in parallel, each summing every used material over its
    // own rows of the table (so one material still uses every core). Per
    // material one pass over the block: each bin's three values times the
    // 3×3 weights into the three channel planes, in the same order of
    // additions as nine passes, one per weight, over interleaved sums (which
    // cost a relight of 99 MERL files with dense weights 0.25 s more).
    constexpr std::size_t kBlockBins = 16384;
    const std::size_t nblocks = (nbins + kBlockBins - 1) / kBlockBins;
    const int threads = detail::worker_count(nblocks, nthreads);
    std::vector<std::vector<float>> vals(threads);
    std::vector<std::vector<double>> acc(threads);
    std::vector<std::string> errs(threads);
    std::atomic<bool> failed{false};
    table.assign(3 * nbins, 0.0f);
    parallel_for_each(nblocks, threads, [&](std::size_t blk, int worker) {
        if (failed)
            return;
        const std::size_t b0 = blk * kBlockBins, nb = std::min(kBlockBins, nbins - b0);
        auto& v = vals[worker];
        auto& a = acc[worker];
        v.resize(3 * nb);
        a.assign(3 * nb, 0.0); // channel-planar: a[c·nb + b]
        double* const ar = a.data();
        double* const ag = ar + nb;
        double* const ab = ag + nb;
        for (const std::size_t m : used) {
            if (!basis.gather(m, bins.data() + b0, nb, v.data(), errs[worker])) {
                failed = true;
                return;
            }
            double w[3][3]; // w[c][ch]: channel ch of material m into output c
            for (int c = 0; c < 3; ++c)
                for (int ch = 0; ch < 3; ++ch)
                    w[c][ch] = weights[c][3 * m + ch];
            const float *s0 = v.data(), *s1 = s0 + nb, *s2 = s1 + nb;
            std::size_t b = 0;
            // Four bins at a time, the same operations as one at a time (the
            // compiler left this loop scalar: 15% of a relight of 99 files).
            const Double4 zero = {};
            Double4 w4[3][3];
            for (int c = 0; c < 3; ++c)
                for (int ch = 0; ch < 3; ++ch)
                    w4[c][ch] = zero + w[c][ch];
            for (; b + 4 <= nb; b += 4) {
                Double4 x0 = load4(s0 + b), x1 = load4(s1 + b), x2 = load4(s2 + b);
                x0 = x0 > zero ? x0 : zero; // missing → 0
                x1 = x1 > zero ? x1 : zero;
                x2 = x2 > zero ? x2 : zero;
                double* const out[3] = {ar + b, ag + b, ab + b};
                for (int c = 0; c < 3; ++c) {
                    Double4 sum;
                    std::memcpy(&sum, out[c], sizeof sum);
                    sum = sum + w4[c][0] * x0 + w4[c][1] * x1 + w4[c][2] * x2;
                    std::memcpy(out[c], &sum, sizeof sum);
                }
            }
            for (; b < nb; ++b) {
                const double x0 = std::max(0.0f, s0[b]); // missing → 0
                const double x1 = std::max(0.0f, s1[b]);
                const double x2 = std::max(0.0f, s2[b]);
                ar[b] = ar[b] + w[0][0] * x0 + w[0][1] * x1 + w[0][2] * x2;
                ag[b] = ag[b] + w[1][0] * x0 + w[1][1] * x1 + w[1][2] * x2;
                ab[b] = ab[b] + w[2][0] * x0 + w[2][1] * x1 + w[2][2] * x2;
            }
        }
        for (std::size_t b = 0; b < nb; ++b)
            for (int c = 0; c < 3; ++c)
                table[3 * (b0 + b) + std::size_t(c)] = float(a[std::size_t(c) * nb + b]);
    });
    if (failed) {
        for (auto& e : errs)
            if (!e.empty())
                error = "render_mixture: " + e;
        return false;
    }
    return true;
}

namespace {

// Whether the centre of a bin has wi or wo below the horizon: in the half
// frame turned by θh, z = cosθh cosθd ∓ sinθh sinθd cosφd.
bool below_horizon(uint32_t bin)
{
    const BinTrig<double>& t = bin_trig<double>();
    const int k = int(bin % kMerlPhiD), j = int((bin / kMerlPhiD) % kMerlThetaD),
              i = int(bin / (kMerlPhiD * kMerlThetaD));
    return t.cth[i] * t.ctd[j] <= t.sth[i] * t.std_[j] * std::abs(t.cpd[k]);
}

} // namespace

bool flat_distances(const Basis& basis, const MixtureWeights& weights, int nthreads,
    std::vector<float>& scratch, std::vector<float>& out, std::string& error, const float* whole)
{
    // Profiles along θh from the mirror (θh index 0) at every 5th θd and
    // four φd; each channel of each profile bounds the distance by the first
    // θh bin whose value leaves ±kFlatVariation of the mirror's value. 0.3
    // keeps every single render of the synthetic materials within the basis
    // images' error (bench_transport: worst 0.42% under the sky, 0.79%
    // indoors, against 0.50% and 0.90%).
    constexpr double kFlatVariation = 0.3;
    constexpr int kStep = 5, kWindow = 10; // θd of the profiles; θd reach of each
    std::vector<uint32_t> bins;
    for (int kd = 0; kd < kMerlThetaD; kd += kStep)
        for (int kp : {0, 45, 90, 135})
            for (int kh = 0; kh < kMerlThetaH; ++kh)
                bins.push_back(merl_bin_index(kh, kd, kp));
    if (whole) {
        scratch.resize(3 * bins.size());
        for (std::size_t k = 0; k < bins.size(); ++k)
            for (int c = 0; c < 3; ++c)
                scratch[3 * k + std::size_t(c)] = whole[3 * std::size_t(bins[k]) + std::size_t(c)];
    } else if (!mixture_table(basis, weights, bins, nthreads, scratch, error)) {
        return false;
    }
    const std::size_t per_kd = bins.size() / ((kMerlThetaD + kStep - 1) / kStep);
    std::vector<double> theta((kMerlThetaD + kStep - 1) / kStep, kPi / 2);
    for (std::size_t p0 = 0; p0 < bins.size(); p0 += kMerlThetaH)
        for (int c = 0; c < 3; ++c) {
            const float* v = &scratch[p0 * 3 + c];
            const double top = v[0];
            if (!(top > 0))
                continue; // dark (or missing) at the mirror: nothing to resolve there
            double& t = theta[p0 / per_kd];
            for (int kh = 1; kh < kMerlThetaH; ++kh) {
                if (below_horizon(bins[p0 + kh]))
                    break; // the profile ends (a missing value is no variation)
                if (std::abs(v[3 * kh] - top) > kFlatVariation * top) {
                    const double u = double(kh) / kMerlThetaH;
                    t = std::min(t, u * u * kPi / 2);
                    break;
                }
            }
        }
    // Per θd of the mirror light, the profiles within kWindow of it (cells
    // about the mirror see nearby θd); a light at angle α from the mirror
    // direction has θh ≈ α/2.
    out.assign(kMerlThetaD, 0.0f);
    for (int kd = 0; kd < kMerlThetaD; ++kd) {
        double t = kPi / 2;
        for (std::size_t g = 0; g < theta.size(); ++g)
            if (std::abs(int(g) * kStep - kd) <= kWindow)
                t = std::min(t, theta[g]);
        out[kd] = float(2 * t);
    }
    return true;
}

} // namespace detail

namespace {

// Pixels per chunk: leaves of one chunk are held at once (≈ 300 per pixel
// at the default quality, 16 bytes each), so memory stays bounded at every
// quality; the chunk shrinks when its pixels hold more. 2^18 leaves (4 MB)
// stay in cache from the walk to the sums.
constexpr std::size_t kChunkPixels = 1024;
constexpr std::size_t kFirstChunkPixels = 64;
constexpr std::size_t kChunkLeaves = std::size_t(1) << 18;

// A mixture of MERL files and materials evaluated bin by bin (a list
// basis) gathers its bins as the chunks reach them, those of materials read
// by the page (Basis::bins_per_read) in whole aligned runs: each chunk's new
// bins lie scattered over the whole table, and reading only them cost every
// chunk thousands of small reads. The table keeps every bin of a run read,
// so later chunks find theirs there. Measured (bench_transport, single
// render of a file, before whole_table_first): runs of 128 or 256 bins 33 ms,
// 512 36 ms, 2048 43 ms, 8192 56 ms; bins one by one 59 ms.

/// Whether any of material m's channels has a weight in any channel.
bool uses_material(const MixtureWeights& weights, std::size_t m)
{
    for (int c = 0; c < 3; ++c)
        for (int ch = 0; ch < 3; ++ch)
            if (weights[c][3 * m + ch] != 0.0f)
                return true;
    return false;
}

/// The run of bins gathered together for the used materials (the longest
/// any of them reads at once).
uint32_t read_run(const Basis& basis, const MixtureWeights& weights)
{
    uint32_t run = 1;
    for (std::size_t m = 0; m < basis.materials(); ++m)
        if (uses_material(weights, m))
            run = std::max(run, basis.bins_per_read(m));
    return std::clamp<uint32_t>(run, 1, 1u << 16);
}

/// Whether the mixture's whole table is made before the walk, rather than
/// its values at the bins as the chunks reach them:
/// - when every material it uses is read by the page (MERL files), read in
///   whole windows: the bins a render reaches are half the table, spread all
///   over it, and reading them chunk by chunk cost a read per run of bins,
///   material and channel (and the profiles of flat_distances one per θh
///   plane and θd). Measured, 128² under builtin:indoor: a fitted mixture of
///   99 MERL files (signed weights) relit in 1.76–1.80 s (670k reads), and in
///   0.48–0.49 s whole; a single material (m_paper_blue under builtin:sky)
///   rendered in 0.15 s, and in 0.12 s whole (merltool --runstats, render
///   stage);
/// - when it is one material (a --render of a procedural or neural-BRDF
///   one): evaluating every bin in one parallel pass costs less than marking
///   and collecting the bins each chunk reaches. Measured (render stage, 128²
///   under builtin:sky): synth-gold-glossy 0.157–0.162 → 0.112–0.116 s,
///   synth-diffuse-blue 0.083–0.085 → 0.067–0.070 s. Mixtures of several
///   evaluated materials keep the chunks' bins: a fitted estimate of the
///   synthetic basis relit in 0.23 s that way, 0.28 s whole.
bool whole_table_first(const Basis& basis, const MixtureWeights& weights)
{
    std::size_t used = 0;
    bool paged = true;
    for (std::size_t m = 0; m < basis.materials(); ++m)
        if (uses_material(weights, m)) {
            ++used;
            paged = paged && basis.bins_per_read(m) > 1;
        }
    return used == 1 || (used > 1 && paged);
}

/// The mixture's table at every MERL bin (whole_table_first): from the cache of
/// options.cache_dir when it holds it (`hit`), else gathered from the files
/// and stored there (unless options.store_mixture_table is false). Reading
/// 99 files whole was most of a relight of a fitted estimate: its stage
/// takes 0.12 s from the cache instead of 0.34 s. A single material is not
/// stored: its file (35 MB) reads as fast as the entry (17.5 MB), so entries
/// of renders of materials would only fill the cache.
bool whole_mixture_table(const Basis& basis, const MixtureWeights& weights,
    const RenderOptions& options, std::vector<float>& table, bool& hit, std::string& error)
{
    std::size_t used = 0;
    for (std::size_t m = 0; m < basis.materials(); ++m)
        used += uses_material(weights, m);
    std::string key;
    if (!options.cache_dir.empty() && used > 1) {
        key = detail::mixture_table_key(basis, weights);
        hit = detail::mixture_table_read(options.cache_dir, key, table);
        if (hit)
            return true;
    }
    std::vector<uint32_t> all(kMerlBins);
    for (uint32_t b = 0; b < kMerlBins; ++b)
        all[b] = b;
    if (!detail::mixture_table(basis, weights, all, options.nthreads, table, error))
        return false;
    if (!key.empty() && options.store_mixture_table) {
        std::string ignored; // best effort: a full or read-only cache costs time only
        detail::mixture_table_write(options.cache_dir, key, table, ignored);
    }
    return true;
}

/// `fresh` (increasing, each bin once, none marked 1 in `filled` yet) becomes
/// every bin of the runs of `run` bins it touches, all marked 1. The runs are
/// new: every bin reached before was filled with its whole run.
void whole_runs(std::vector<uint32_t>& fresh, uint32_t run, std::atomic<uint8_t>* filled)
{
    if (run <= 1)
        return;
    std::vector<uint32_t> runs;
    for (uint32_t bin : fresh)
        if (runs.empty() || runs.back() != bin / run)
            runs.push_back(bin / run);
    fresh.clear();
    for (uint32_t r : runs)
        for (uint32_t bin = r * run; bin < std::min(uint32_t(kMerlBins), (r + 1) * run); ++bin) {
            filled[bin].store(1, std::memory_order_relaxed);
            fresh.push_back(bin);
        }
}

} // namespace

bool render_mixture(const Basis& basis, const MixtureWeights& weights, const Probe& probe,
    const ReflectanceMap& geometry, const RenderOptions& options, std::vector<float>& rgb,
    std::string& error, RenderStats* stats)
{
    RenderStats local;
    RenderStats& st = stats ? *stats : local;
    st = RenderStats();
    OIIO::Timer timer;
    // Refused up front with the figures rather than failing mid-way: the
    // chunks bound the leaves, so the image, the pixel order and the one
    // table over all MERL bins are what grows.
    if (!check_memory(uint64_t(geometry.size()) * 32 + uint64_t(kMerlBins) * 13,
            "render_mixture: a map of " + std::to_string(geometry.size()) + " used pixels", error))
        return false;
    // Progress by chunk of pixels.
    auto progress = [&](double f) {
        if (options.progress)
            options.progress("render", f);
    };
    progress(0.0);
    detail::PixelLights lights;
    if (!detail::check_geometry(geometry, error) || !lights.init(probe, options, error))
        return false;
    // The weights are checked before any work (an empty bin list gathers
    // nothing); then the mixture's flat distance sets how finely the walk
    // resolves the mirror direction (none when the grid is forced).
    std::vector<float> values;
    if (!detail::mixture_table(basis, weights, {}, options.nthreads, values, error))
        return false;
    // MERL files or one material: the whole table first (see
    // whole_table_first), else the bins as the chunks reach them.
    const bool whole = !geometry.pixels.empty() && whole_table_first(basis, weights);
    std::vector<float> whole_table;
    if (whole) {
        st.seconds_pairs += timer.lap(); // the environment hierarchy
        detail::reserve_huge(whole_table, 3 * std::size_t(kMerlBins));
        if (!whole_mixture_table(basis, weights, options, whole_table, st.cache_hit, error))
            return false;
        st.bins += kMerlBins;
        st.seconds_gather += timer.lap();
    }
    if (options.env_width <= 0) {
        std::vector<float> flat;
        if (!detail::flat_distances(basis, weights, options.nthreads, values, flat, error,
                whole ? whole_table.data() : nullptr))
            return false;
        lights.set_flat_distances(std::move(flat));
        if (!whole)
            st.bins += values.size() / 3;
    }
    const std::size_t n = geometry.size();
    st.pixels = n;
    st.texels = lights.lit_cells();
    st.env_width = lights.env_width();
    st.seconds_pairs += timer.lap();

    // Pixel chunks end to end: leaves of the chunk, the mixture at the bins
    // not seen before (one 3-channel table over all MERL bins, filled as the
    // chunks reach new bins), then each pixel's sum.
    detail::HugeVector<float> table(whole ? 0 : 3 * kMerlBins, 0.0f);
    const float* const tab = whole ? whole_table.data() : table.data();
    // Which bins the table holds (not needed when it holds them all).
    std::unique_ptr<std::atomic<uint8_t>[]> filled(
        whole ? nullptr : new std::atomic<uint8_t>[kMerlBins]());
    const std::vector<uint32_t> order = detail::tile_order(geometry);
    const int threads = thread_count(options.nthreads);
    // Each worker appends its pixels' leaves to one buffer of its own, kept
    // from chunk to chunk (per-pixel vectors reallocated and faulted in new
    // pages all the time), and small enough to stay in cache for the sums.
    struct alignas(64) Worker { // a cache line of its own: the walk grows its vectors all the time
        detail::HugeVector<detail::Leaf> leaves;
        std::vector<uint32_t> marked; ///< bins this worker marked new
        detail::WalkScratch walk;
    };
    std::vector<Worker> workers(threads);
    struct Span {
        std::size_t offset;
        uint32_t count;
        int worker;
    };
    std::vector<Span> spans(std::min(n, kChunkPixels));
    std::vector<uint32_t> fresh;
    const uint32_t run = read_run(basis, weights);
    rgb.assign(3 * n, 0.0f);
    // A small first chunk measures the density of leaves before a buffer
    // grows (at quality 4 a pixel holds thousands).
    std::size_t chunk = std::min(n, kFirstChunkPixels);
    for (std::size_t p0 = 0, count = 0; p0 < n; p0 += count) {
        count = std::min(chunk, n - p0);
        // Leaves of each pixel; bins not seen before are marked 2 on the way
        // and listed by the worker that marks them.
        for (Worker& w : workers) {
            w.leaves.clear();
            w.marked.clear();
        }
        detail::parallel_for_each(count, threads, [&](std::size_t k, int worker) {
            Worker& w = workers[worker];
            const std::size_t at = w.leaves.size();
            lights.leaves(geometry.normals[order[p0 + k]], w.leaves, w.walk);
            spans[k] = {at, uint32_t(w.leaves.size() - at), worker};
            if (whole)
                return; // every bin is in the table already
            for (std::size_t i = at; i < w.leaves.size(); ++i) {
                const uint32_t bin = w.leaves[i].bin;
                // A plain store, not an exchange (a locked instruction per
                // new bin, and both cores fight over the lines): a bin that
                // both workers mark at once is listed twice, once kept.
                if (filled[bin].load(std::memory_order_relaxed) == 0) {
                    filled[bin].store(2, std::memory_order_relaxed);
                    w.marked.push_back(bin);
                }
            }
        });
        // The marks in increasing order, once each: sorted when few (later
        // chunks reach few new bins), else collected by one sweep over all bins.
        fresh.clear();
        std::size_t held = 0;
        for (const Worker& w : workers) {
            held += w.leaves.size();
            fresh.insert(fresh.end(), w.marked.begin(), w.marked.end());
        }
        if (fresh.size() < kMerlBins / 64) {
            std::sort(fresh.begin(), fresh.end());
            fresh.erase(std::unique(fresh.begin(), fresh.end()), fresh.end());
            for (uint32_t bin : fresh)
                filled[bin].store(1, std::memory_order_relaxed);
        } else {
            const std::size_t marked = fresh.size();
            fresh.clear();
            for (uint32_t bin = 0; bin < kMerlBins && fresh.size() < marked; ++bin)
                if (filled[bin].load(std::memory_order_relaxed) == 2) {
                    filled[bin].store(1, std::memory_order_relaxed);
                    fresh.push_back(bin);
                }
        }
        st.pairs += held;
        st.seconds_pairs += timer.lap();
        whole_runs(fresh, run, filled.get());
        if (!fresh.empty()) {
            if (!detail::mixture_table(basis, weights, fresh, options.nthreads, values, error))
                return false;
            for (std::size_t k = 0; k < fresh.size(); ++k)
                for (int c = 0; c < 3; ++c)
                    table[std::size_t(fresh[k]) * 3 + c] = values[k * 3 + c];
            st.bins += fresh.size();
        }
        st.seconds_gather += timer.lap();
        detail::parallel_for_each(count, threads, [&](std::size_t k, int) {
            double acc[3] = {0, 0, 0};
            const Span& sp = spans[k];
            const detail::Leaf* first = workers[sp.worker].leaves.data() + sp.offset;
            for (const detail::Leaf* l = first; l != first + sp.count; ++l) {
                const float* row = tab + std::size_t(l->bin) * 3;
                for (int c = 0; c < 3; ++c)
                    acc[c] += double(l->w[c]) * row[c];
            }
            const std::size_t p = order[p0 + k];
            for (int c = 0; c < 3; ++c)
                rgb[p * 3 + c] = float(acc[c]);
        });
        st.seconds_product += timer.lap();
        progress(double(p0 + count) / double(n));
        // Next chunk: about kChunkLeaves leaves at this chunk's density.
        const std::size_t per_pixel
            = std::max<std::size_t>(1, held / std::max<std::size_t>(1, count));
        chunk = std::clamp<std::size_t>(kChunkLeaves / per_pixel, 16, spans.size());
    }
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
