// Basis images: the shared pairs times the basis values at the used bins.
//
// Materials go in blocks of kBlock: the block's values at the used bins are
// gathered (in parallel over chunks of bins) into one bin-major float table of
// 3·kBlock values per bin, filled and used one range of kRangeBins bins at a
// time (so its memory is bounded at any quality). The pairs come in tiles of up to 2048 positions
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
constexpr std::size_t kGatherChunk = 4096; // bins per gather task (its scratch and rows stay in L2)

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
constexpr std::size_t kPrefetch = 24; // pairs ahead whose table row is fetched
// Bins per range of the table (24 MB of rows): the table of a block is filled
// and used one range at a time, so its memory does not grow with the bins.
constexpr std::size_t kRangeBins = std::size_t(1) << 18;

using Entry = detail::PairSet::Entry;

/// One tile's running sums over the ranges of a block.
struct TileSums {
    AlignedFloats acc; ///< float partial sums: acc[slot][c·kRow + k]
    std::vector<double> total; ///< where acc is flushed every kFlushEntries pairs
    std::size_t unflushed = 0; ///< pairs added to acc since the last flush
    std::size_t next = 0; ///< first entry not added yet (entries are sorted by bin)

    void reset(std::size_t n)
    {
        std::fill_n(acc.get(), n, 0.0f);
        total.assign(n, 0.0);
        unflushed = next = 0;
    }
    void flush(std::size_t n)
    {
        for (std::size_t k = 0; k < n; ++k) {
            total[k] += acc[k];
            acc[k] = 0.0f;
        }
        unflushed = 0;
    }
};

// Adds the tile's pairs of bins below `end` to its sums; `table` holds the
// rows of bins from `first` on. Per pair (read forward in bin order), nine
// 8-wide FMAs into accumulators that stay in L2.
void tile_product(const std::vector<Entry>& entries, uint32_t first, uint32_t end,
    const float* table, std::size_t slots, TileSums& sums)
{
    const std::size_t n = slots * kAccWidth;
    float* acc = sums.acc.get();
    const std::size_t stop = std::size_t(
        std::partition_point(entries.begin() + std::ptrdiff_t(sums.next), entries.end(),
            [end](const Entry& en) { return en.bin() < end; })
        - entries.begin());
    std::size_t e = sums.next;
    while (e < stop) {
        const std::size_t e1 = std::min(stop, e + (kFlushEntries - sums.unflushed));
        sums.unflushed += e1 - e;
        for (; e < e1; ++e) {
            // The rows are read forward but sparsely: the hardware does not
            // foresee them (without this the loop waits on the row loads).
            if (e + kPrefetch < stop) {
                const float* ahead
                    = table + std::size_t(entries[e + kPrefetch].bin() - first) * kRow;
                __builtin_prefetch(ahead);
                __builtin_prefetch(ahead + 16);
            }
            const Entry& en = entries[e];
            const float* row = table + std::size_t(en.bin() - first) * kRow;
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
        if (sums.unflushed == kFlushEntries)
            sums.flush(n);
    }
    sums.next = e;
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

    const std::size_t nbins = pairs.bins.size(), ntiles = pairs.tiles.size();
    const int threads = thread_count(options.nthreads);
    const std::size_t range_bins = std::min(std::max<std::size_t>(nbins, 1), kRangeBins);
    AlignedFloats table = aligned_floats(range_bins * kRow);
    std::vector<TileSums> sums(ntiles);
    for (TileSums& t : sums) {
        t.acc = aligned_floats(pairs.tile_size * kAccWidth);
        t.total.resize(pairs.tile_size * kAccWidth);
    }
    auto tile_slots = [&](std::size_t tile) {
        const std::size_t p0 = std::min(npix, tile * pairs.tile_size);
        return std::min(npix, p0 + pairs.tile_size) - p0;
    };
    // Per worker: one chunk's values of every material of a block (channel-planar).
    std::vector<std::vector<float>> scratch(threads, std::vector<float>(kBlock * 3 * kGatherChunk));
    const std::size_t nblocks = (nmat + kBlock - 1) / kBlock;
    for (std::size_t blk = 0; blk < nblocks; ++blk) {
        const std::size_t m0 = blk * kBlock, mcount = std::min<std::size_t>(kBlock, nmat - m0);
        for (std::size_t tile = 0; tile < ntiles; ++tile)
            sums[tile].reset(tile_slots(tile) * kAccWidth);
        for (std::size_t r0 = 0; r0 < nbins; r0 += range_bins) {
            const std::size_t r1 = std::min(nbins, r0 + range_bins);
            // Per chunk of bins: the block's materials are gathered into the
            // worker's scratch, then interleaved into the table's rows while
            // both are in L2 (no whole-material copy).
            std::string gather_error;
            std::atomic<bool> failed{false};
            const std::size_t nchunks = (r1 - r0 + kGatherChunk - 1) / kGatherChunk;
            detail::parallel_for_each(nchunks, threads, [&](std::size_t chunk, int worker) {
                const std::size_t b0 = r0 + chunk * kGatherChunk, n = std::min(kGatherChunk, r1 - b0);
                float* vals = scratch[std::size_t(worker)].data();
                for (std::size_t mi = 0; mi < mcount && !failed; ++mi) {
                    std::string err;
                    if (!basis.gather(m0 + mi, pairs.bins.data() + b0, n, vals + mi * 3 * n, err)
                        && !failed.exchange(true))
                        gather_error = err;
                }
                if (failed)
                    return;
                for (std::size_t k = 0; k < n; ++k) {
                    float* row = table.get() + (b0 - r0 + k) * kRow;
                    for (std::size_t mi = 0; mi < std::size_t(kBlock); ++mi)
                        for (std::size_t ch = 0; ch < 3; ++ch) // missing (< 0) and padding → 0
                            row[mi * 3 + ch]
                                = mi < mcount ? std::max(0.0f, vals[(mi * 3 + ch) * n + k]) : 0.0f;
                }
            });
            if (failed) {
                error = "render_basis_images: " + gather_error;
                return false;
            }
            st.seconds_gather += timer.lap();
            // Product: tiles in parallel, each walking its pairs of the range in bin order.
            detail::parallel_for_each(ntiles, threads, [&](std::size_t tile, int) {
                tile_product(pairs.tiles[tile], uint32_t(r0), uint32_t(r1), table.get(),
                    tile_slots(tile), sums[tile]);
            });
            st.seconds_product += timer.lap();
        }
        detail::parallel_for_each(ntiles, threads, [&](std::size_t tile, int) {
            TileSums& t = sums[tile];
            t.flush(tile_slots(tile) * kAccWidth);
            const std::size_t p0 = tile * pairs.tile_size;
            for (std::size_t pos = p0; pos < p0 + tile_slots(tile); ++pos) {
                const double* v = t.total.data() + (pos - p0) * kAccWidth;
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
