// Basis images: the shared pairs times the basis values at the used bins.
//
// Materials go in blocks of kBlock: the block's values at the used bins are
// gathered (in parallel over its materials) into one bin-major float table of
// 3·kBlock values per bin. The pairs come in tiles of up to 2048 positions
// sorted by bin, so each tile reads its rows of the table forward and
// accumulates into ≤ 2048 × 72 floats (590 KB) that stay in L2: per pair, nine 8-wide FMAs
// (3 light channels × 24 values). Neighbouring pixels share few bins (2.3
// pairs per row read at 1024 positions, 1.3 at 64), so smaller tiles would
// read the table more often than their L1 accumulators save. Float partial
// sums are flushed into double every kFlushEntries pairs, so the error does
// not grow with the pair count.

#include "cache.h"
#include "memory.h"
#include "render_pairs.h"

#include <OpenImageIO/parallel.h>
#include <OpenImageIO/strutil.h>
#include <OpenImageIO/timer.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <memory>

namespace merlfit {

// render_cache.cpp
bool basis_images_read(const std::string& dir, const std::string& key, std::size_t pixels,
    std::size_t brdfs, BasisImages& images);
bool basis_images_write(const std::string& dir, const BasisImages& images, std::string& error);

namespace {

constexpr int kBlock = 8; // materials per block
constexpr int kRow = 3 * kBlock; // floats per bin row (24 = three 8-wide vectors)

typedef float v8f __attribute__((vector_size(32)));

struct AlignedFree {
    void operator()(float* p) const { std::free(p); }
};
using AlignedFloats = std::unique_ptr<float[], AlignedFree>;

AlignedFloats aligned_floats(std::size_t n)
{
    std::size_t bytes = ((n * sizeof(float) + 63) / 64) * 64;
    return AlignedFloats(
        static_cast<float*>(std::aligned_alloc(64, std::max<std::size_t>(bytes, 64))));
}

} // namespace

namespace {

// Float partial sums of a tile are flushed into double every kFlushEntries
// pairs, so the error does not grow with the pair count.
constexpr std::size_t kFlushEntries = 65536;
constexpr std::size_t kAccWidth = 3 * kRow; // light channels × row

// acc[slot][c·kRow + k] = Σ w_c · row[k] over the tile's pairs (sorted by
// bin, so the table is read forward): per pair, nine 8-wide FMAs into
// accumulators that stay in L2.
void tile_product(const std::vector<detail::PairSet::Entry>& entries, const float* table,
    std::size_t slots, float* acc, double* total)
{
    const std::size_t n = slots * kAccWidth;
    std::fill_n(acc, n, 0.0f);
    std::fill_n(total, n, 0.0);
    for (std::size_t e0 = 0; e0 < entries.size(); e0 += kFlushEntries) {
        const std::size_t e1 = std::min(entries.size(), e0 + kFlushEntries);
        for (std::size_t e = e0; e < e1; ++e) {
            const detail::PairSet::Entry& en = entries[e];
            const float* row = table + std::size_t(en.bin()) * kRow;
            const v8f v0 = *reinterpret_cast<const v8f*>(row);
            const v8f v1 = *reinterpret_cast<const v8f*>(row + 8);
            const v8f v2 = *reinterpret_cast<const v8f*>(row + 16);
            v8f* a = reinterpret_cast<v8f*>(acc + std::size_t(en.slot()) * kAccWidth);
            for (int c = 0; c < 3; ++c) {
                const float w = en.w[c];
                const v8f wc = {w, w, w, w, w, w, w, w};
                a[3 * c + 0] += wc * v0;
                a[3 * c + 1] += wc * v1;
                a[3 * c + 2] += wc * v2;
            }
        }
        for (std::size_t k = 0; k < n; ++k) {
            total[k] += acc[k];
            acc[k] = 0.0f;
        }
    }
}

} // namespace

bool render_basis_images(const Basis& basis, const Probe& probe, const ReflectanceMap& geometry,
    const RenderOptions& options, BasisImages& images, std::string& error, RenderStats* stats)
{
    RenderStats local;
    RenderStats& st = stats ? *stats : local;
    st = RenderStats();
    const std::size_t nmat = basis.materials(), brdfs = basis.brdfs(), npix = geometry.size();
    if (nmat == 0) {
        error = "render_basis_images: the basis \"" + basis.source() + "\" has no material";
        return false;
    }
    // Refused up front with the figures rather than failing mid-way.
    if (!check_memory(render_memory_bytes(npix, options.quality, brdfs),
            "render_basis_images: a map of " + std::to_string(npix) + " used pixels at quality "
                + std::to_string(options.quality) + " with " + std::to_string(brdfs)
                + " basis BRDFs",
            error))
        return false;
    if (npix == 0) {
        error = "render_basis_images: the map has no used pixel";
        return false;
    }

    OIIO::Timer timer;
    // The key is also the images' digest (the estimator keys its Gram cache
    // by it), so it is computed with or without a cache directory.
    const std::string key = basis_images_key(basis, probe, geometry, options);
    // Concurrent builders of the same images (farm tasks sharing the cache)
    // take turns: the second waits for the first and reads what it wrote.
    CacheLock build_lock;
    if (!options.cache_dir.empty()) {
        bool hit = basis_images_read(options.cache_dir, key, npix, brdfs, images);
        if (!hit && build_lock.acquire(options.cache_dir, "basis-images", key))
            hit = basis_images_read(options.cache_dir, key, npix, brdfs, images);
        st.seconds_cache += timer.lap();
        if (hit) {
            st.cache_hit = true;
            st.pixels = npix;
            return true;
        }
    }

    detail::PairSet pairs;
    if (!detail::build_pairs(probe, geometry, options, pairs, error))
        return false;
    st.seconds_pairs = timer.lap();
    st.pixels = npix;
    st.texels = pairs.cells;
    st.pairs = pairs.pairs;
    st.bins = pairs.bins.size();
    st.env_width = pairs.env_width;
    if (options.progress)
        options.progress("basis images", 0.0);

    images = BasisImages();
    images.pixels = npix;
    images.brdfs = brdfs;
    images.values.assign(3 * brdfs * npix, 0.0f);
    images.digest = key;

    const std::size_t nbins = pairs.bins.size();
    const int threads = thread_count(options.nthreads);
    AlignedFloats table = aligned_floats(std::max<std::size_t>(nbins, 1) * kRow);
    const int gather_threads = std::min(kBlock, threads);

    // Per worker: one tile's float and double accumulators.
    std::vector<AlignedFloats> acc_f;
    std::vector<std::vector<double>> acc_d(threads);
    for (int w = 0; w < threads; ++w) {
        acc_f.push_back(aligned_floats(pairs.tile_size * kAccWidth));
        acc_d[w].resize(pairs.tile_size * kAccWidth);
    }
    // One buffer per material of a block (3·nbins floats, channel-planar).
    std::vector<std::vector<float>> scratch(kBlock);
    const std::size_t nblocks = (nmat + kBlock - 1) / kBlock;
    for (std::size_t blk = 0; blk < nblocks; ++blk) {
        const std::size_t m0 = blk * kBlock, mcount = std::min<std::size_t>(kBlock, nmat - m0);
        // Gather the block's materials (in parallel over materials), then
        // interleave them into the bin-major table (in parallel over bins).
        std::string gather_error;
        std::atomic<bool> failed{false};
        detail::parallel_for_each(mcount, gather_threads, [&](std::size_t mi, int) {
            std::vector<float>& vals = scratch[mi];
            vals.resize(3 * nbins);
            std::string err;
            if (!basis.gather(m0 + mi, pairs.bins.data(), nbins, vals.data(), err)) {
                if (!failed.exchange(true))
                    gather_error = err;
            }
        });
        if (failed) {
            error = "render_basis_images: " + gather_error;
            return false;
        }
        OIIO::parallel_for_chunked(
            0, int64_t(nbins), 4096,
            [&](int64_t b0, int64_t b1) {
                for (int64_t bin = b0; bin < b1; ++bin) {
                    float* row = table.get() + std::size_t(bin) * kRow;
                    for (std::size_t mi = 0; mi < std::size_t(kBlock); ++mi)
                        for (int ch = 0; ch < 3; ++ch)
                            row[mi * 3 + ch] = mi < mcount
                                ? std::max(0.0f, scratch[mi][ch * nbins + bin])
                                : 0.0f; // missing (< 0) and padding → 0
                }
            },
            OIIO::paropt(thread_count(options.nthreads)));
        st.seconds_gather += timer.lap();

        // Product: tiles in parallel, each walking its pairs in bin order.
        detail::parallel_for_each(pairs.tiles.size(), threads, [&](std::size_t tile, int worker) {
            double* total = acc_d[worker].data();
            const std::size_t p0 = std::min(npix, tile * pairs.tile_size);
            const std::size_t p1 = std::min(npix, p0 + pairs.tile_size);
            tile_product(pairs.tiles[tile], table.get(), p1 - p0, acc_f[worker].get(), total);
            for (std::size_t pos = p0; pos < p1; ++pos) {
                const double* v = total + (pos - p0) * kAccWidth;
                const uint32_t p = pairs.order[pos];
                for (int c = 0; c < 3; ++c)
                    for (std::size_t k = 0; k < 3 * mcount; ++k)
                        images.column(c, 3 * m0 + k)[p] = float(v[c * kRow + k]);
            }
        });
        st.seconds_product += timer.lap();
        if (options.progress)
            options.progress("basis images", double(blk + 1) / nblocks);
    }

    if (!options.cache_dir.empty()) {
        std::string err;
        // A cache that cannot be written is not an error of the rendering.
        basis_images_write(options.cache_dir, images, err);
        st.seconds_cache += timer.lap();
    }
    return true;
}

MixtureWeights material_weights(const Basis& basis, std::size_t m)
{
    MixtureWeights w;
    for (int c = 0; c < 3; ++c) {
        w[c].assign(basis.brdfs(), 0.0f);
        if (m < basis.materials())
            w[c][3 * m + c] = 1.0f;
    }
    return w;
}

} // namespace merlfit
