// Basis images: the shared pairs times the basis values at the used bins.
//
// Materials go in blocks of kBlock: the block's values at the used bins are
// gathered (one part of the bins per worker) into one bin-major float table of
// 3·kBlock values per bin, filled and used one range of 2^16 MERL bins at a
// time: the range's rows (≤ 6 MB) stay in cache, and the memory does not grow
// with the bins. The pairs come in tiles of positions, sorted by range and
// position: each pixel's pairs of a range read the range's rows (prefetched
// ahead) and are summed in registers, nine 8-wide FMAs per pair (3 light
// channels × 24 values), then added into double per pixel. Summing per bin
// into accumulators in L2 instead (one row read serving the tile's pixels)
// moves 9 vectors in and out of L2 per pair: measured side by side, about a
// third slower. All of this runs per band of pixels (render_basis_groups),
// the bands small enough that their estimated memory stays within
// kGroupBytes.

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
#include <functional>
#include <memory>

#ifdef __AVX__
#include <immintrin.h>
#endif

namespace merlfit {

// render_cache.cpp
bool basis_images_read(const std::string& dir, const std::string& key, std::size_t pixels,
    std::size_t brdfs, BasisImages& images);
bool basis_images_write(const std::string& dir, const BasisImages& images, std::string& error);

namespace {

// The images of a basis that keeps part of another one's materials
// (Basis::subset_of, at any depth) from that basis's cached images: their
// columns, bit for bit what a render of the part gives (each BRDF's column
// is summed alone). Leave-one-out fits (--exclude) after a fit of the whole
// basis need no render.
bool columns_of_cached_superset(const Basis& basis, const Probe& probe,
    const ReflectanceMap& geometry, const RenderOptions& options, BasisImages& images)
{
    std::vector<std::size_t> kept(basis.materials()), up;
    for (std::size_t m = 0; m < kept.size(); ++m)
        kept[m] = m;
    for (const Basis* whole = basis.subset_of(up); whole; whole = whole->subset_of(up)) {
        for (std::size_t& m : kept)
            m = up.at(m); // index in `whole`
        BasisImages all;
        if (!basis_images_read(options.cache_dir, basis_images_key(*whole, probe, geometry, options),
                geometry.size(), whole->brdfs(), all))
            continue;
        images = BasisImages();
        images.pixels = all.pixels;
        images.brdfs = basis.brdfs();
        detail::reserve_huge(images.values, 3 * images.brdfs * images.pixels);
        images.values.resize(3 * images.brdfs * images.pixels);
        for (int c = 0; c < 3; ++c)
            for (std::size_t m = 0; m < kept.size(); ++m)
                for (std::size_t ch = 0; ch < 3; ++ch)
                    std::copy_n(all.column(c, 3 * kept[m] + ch), all.pixels,
                        images.column(c, 3 * m + ch));
        return true;
    }
    return false;
}

constexpr int kBlock = 8; // materials per block
constexpr int kRow = 3 * kBlock; // floats per bin row (24 = three 8-wide vectors)
constexpr std::size_t kPartBins = 16384; // most bins of one gather task (fill_range)
constexpr uint64_t kGroupBytes = uint64_t(1) << 30; // estimated memory of one band of pixels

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

constexpr std::size_t kAccWidth = 3 * kRow; // light channels × row
// Pairs ahead whose table row is fetched: a range's table (up to 6 MB) does
// not stay in L2. The product took 0.16 s with 96 (64 to 128 alike) and
// 0.21–0.22 s with 24 on both of bench_transport's bases, 0.28 s with 12 on
// the synthetic one.
constexpr std::size_t kPrefetch = 96;
using Entry = detail::PairSet::Entry;

/// One tile's sums over the ranges of a block: total[slot][c·kRow + k].
struct TileSums {
    std::vector<double> total;
    std::size_t next = 0; ///< first entry not added yet (entries are sorted by range)
};

// Adds the tile's pairs of bins below `end` (sorted by range, then slot) to
// its sums; `table` holds the rows of bins from `first` on. Each pixel's pairs
// of the range are summed in registers (nine 8-wide FMAs per pair: 3 light
// channels × 24 values), then added in double, so the error does not grow
// with the pair count.
void tile_product(const detail::PairSet::Tile& entries, uint32_t first, uint32_t end,
    const float* table, TileSums& sums)
{
    const std::size_t stop
        = std::size_t(std::partition_point(entries.begin() + std::ptrdiff_t(sums.next),
                          entries.end(), [end](const Entry& en) { return en.bin() < end; })
            - entries.begin());
    std::size_t e = sums.next;
    while (e < stop) {
        const uint32_t slot = entries[e].slot();
        v8f a[9] = {};
        for (; e < stop && entries[e].slot() == slot; ++e) {
            // The hardware cannot foresee the rows (without this the loop
            // waits on the row loads).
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
            for (int c = 0; c < 3; ++c) {
                const float w = en.w[c];
                const v8f wc = {w, w, w, w, w, w, w, w};
                a[3 * c + 0] += wc * v0;
                a[3 * c + 1] += wc * v1;
                a[3 * c + 2] += wc * v2;
            }
        }
        double* t = sums.total.data() + std::size_t(slot) * kAccWidth;
        const float* af = reinterpret_cast<const float*>(a);
        for (std::size_t k = 0; k < kAccWidth; ++k)
            t[k] += af[k];
    }
    sums.next = e;
}

// Rows [0, n) of the table from one chunk's values of `mcount` materials
// (channel-planar: vals[(mi·3 + ch)·n + k]); missing values (< 0) and the
// padding of a short block become 0.
void interleave_rows(const float* vals, std::size_t n, std::size_t mcount, float* rows)
{
    std::size_t k = 0;
#ifdef __AVX__
    // Eight rows at a time: each group of 8 planes is an 8×8 transpose (the
    // rows are 32-byte aligned: 24 floats each from a 64-byte aligned table).
    // The basis images of a file basis took 0.70–0.91 s instead of 0.76–0.95
    // with one value at a time (five first fits alternating).
    const __m256 zero = _mm256_setzero_ps();
    for (; k + 8 <= n; k += 8)
        for (int g = 0; g < 3; ++g) {
            __m256 r[8];
            for (int i = 0; i < 8; ++i) {
                const std::size_t plane = std::size_t(8 * g + i);
                r[i] = plane < 3 * mcount
                    ? _mm256_max_ps(_mm256_loadu_ps(vals + plane * n + k), zero)
                    : zero;
            }
            __m256 t[8], u[8];
            for (int i = 0; i < 8; i += 2) {
                t[i] = _mm256_unpacklo_ps(r[i], r[i + 1]);
                t[i + 1] = _mm256_unpackhi_ps(r[i], r[i + 1]);
            }
            for (int i = 0; i < 8; i += 4) {
                u[i] = _mm256_shuffle_ps(t[i], t[i + 2], 0x44);
                u[i + 1] = _mm256_shuffle_ps(t[i], t[i + 2], 0xEE);
                u[i + 2] = _mm256_shuffle_ps(t[i + 1], t[i + 3], 0x44);
                u[i + 3] = _mm256_shuffle_ps(t[i + 1], t[i + 3], 0xEE);
            }
            for (int i = 0; i < 4; ++i) {
                _mm256_store_ps(
                    rows + (k + i) * kRow + 8 * g, _mm256_permute2f128_ps(u[i], u[i + 4], 0x20));
                _mm256_store_ps(rows + (k + i + 4) * kRow + 8 * g,
                    _mm256_permute2f128_ps(u[i], u[i + 4], 0x31));
            }
        }
#endif
    for (; k < n; ++k) {
        float* row = rows + k * kRow;
        for (std::size_t mi = 0; mi < std::size_t(kBlock); ++mi)
            for (std::size_t ch = 0; ch < 3; ++ch)
                row[mi * 3 + ch] = mi < mcount ? std::max(0.0f, vals[(mi * 3 + ch) * n + k]) : 0.0f;
    }
}

// Fills the table's rows [0, r1 − r0) with the values of materials
// [m0, m0 + mcount) at the compact bins [r0, r1): the bins are split in
// parts, as few as the workers allow, whose block of materials is gathered
// into the worker's scratch, then interleaved into the rows. Long parts make
// long reads: the gather of a file basis took 0.38–0.39 s in one or two
// parts per worker, against 0.44–0.47 s in parts of 4096 bins (more, shorter
// system calls) and 0.44 s in parts of 16384 without the rounding to the
// workers (three parts on two). Parts of at most kPartBins keep the scratch
// at 1.5 MB per worker.
bool fill_range(const Basis& basis, const std::vector<uint32_t>& bins, std::size_t r0,
    std::size_t r1, std::size_t m0, std::size_t mcount, std::vector<std::vector<float>>& scratch,
    float* table, std::string& error)
{
    std::string gather_error;
    std::atomic<bool> failed{false};
    const std::size_t workers = scratch.size();
    const std::size_t nparts
        = (r1 - r0 + workers * kPartBins - 1) / (workers * kPartBins) * workers;
    const std::size_t part = (r1 - r0 + nparts - 1) / nparts;
    detail::parallel_for_each(nparts, int(workers), [&](std::size_t p, int worker) {
        const std::size_t b0 = std::min(r1, r0 + p * part), n = std::min(part, r1 - b0);
        if (n == 0)
            return;
        std::vector<float>& vals = scratch[std::size_t(worker)];
        for (std::size_t mi = 0; mi < mcount && !failed; ++mi) {
            std::string err;
            if (!basis.gather(m0 + mi, bins.data() + b0, n, vals.data() + mi * 3 * n, err)
                && !failed.exchange(true))
                gather_error = err;
        }
        if (failed)
            return;
        interleave_rows(vals.data(), n, mcount, table + (b0 - r0) * kRow);
    });
    if (failed)
        error = "render_basis_images: " + gather_error;
    return !failed;
}

// The basis images of the used pixels [g0, g0 + part.size()) of a map, `part`
// being those pixels: their pairs, then per block of materials and range of
// bins the table and the product.
bool render_part(const Basis& basis, const Probe& probe, const ReflectanceMap& part, std::size_t g0,
    const RenderOptions& options, const std::function<void(double)>& progress, BasisImages& images,
    RenderStats& st, OIIO::Timer& timer, std::string& error)
{
    const std::size_t nmat = basis.materials(), npix = part.size();
    detail::PairSet pairs;
    if (!detail::build_pairs(probe, part, options, pairs, error))
        return false;
    // The images are allocated once the first band's pairs are built (their
    // build needs scratch memory that is freed by now).
    if (images.values.empty()) {
        detail::reserve_huge(images.values, 3 * images.brdfs * images.pixels);
        images.values.assign(3 * images.brdfs * images.pixels, 0.0f);
    }
    st.seconds_pairs += timer.lap();
    st.texels = pairs.cells;
    st.pairs += pairs.pairs;
    st.bins += pairs.bins.size();
    st.env_width = pairs.env_width;

    const std::size_t ntiles = pairs.tiles.size();
    const int threads = thread_count(options.nthreads);
    std::size_t range_bins = 1;
    for (std::size_t r = 0; r + 1 < pairs.range_start.size(); ++r)
        range_bins
            = std::max<std::size_t>(range_bins, pairs.range_start[r + 1] - pairs.range_start[r]);
    AlignedFloats table = aligned_floats(range_bins * kRow);
    std::vector<TileSums> sums(ntiles);
    auto tile_slots = [&](std::size_t tile) {
        const std::size_t p0 = std::min(npix, tile * pairs.tile_size);
        return std::min(npix, p0 + pairs.tile_size) - p0;
    };
    // Per worker: a part's values of every material of a block (channel-planar).
    std::vector<std::vector<float>> scratch(
        std::size_t(threads), std::vector<float>(kBlock * 3 * kPartBins));
    const std::size_t nblocks = (nmat + kBlock - 1) / kBlock;
    for (std::size_t blk = 0; blk < nblocks; ++blk) {
        const std::size_t m0 = blk * kBlock, mcount = std::min<std::size_t>(kBlock, nmat - m0);
        for (std::size_t tile = 0; tile < ntiles; ++tile) { // the same memory for every block
            sums[tile].total.assign(tile_slots(tile) * kAccWidth, 0.0);
            sums[tile].next = 0;
        }
        for (std::size_t r = 0; r + 1 < pairs.range_start.size(); ++r) {
            const std::size_t r0 = pairs.range_start[r], r1 = pairs.range_start[r + 1];
            if (r0 == r1)
                continue;
            if (!fill_range(basis, pairs.bins, r0, r1, m0, mcount, scratch, table.get(), error))
                return false;
            st.seconds_gather += timer.lap();
            // Product: tiles in parallel, each walking its pairs of the range pixel by pixel.
            detail::parallel_for_each(ntiles, threads, [&](std::size_t tile, int) {
                tile_product(
                    pairs.tiles[tile], uint32_t(r0), uint32_t(r1), table.get(), sums[tile]);
            });
            st.seconds_product += timer.lap();
        }
        detail::parallel_for_each(ntiles, threads, [&](std::size_t tile, int) {
            const TileSums& t = sums[tile];
            const std::size_t p0 = tile * pairs.tile_size;
            for (std::size_t pos = p0; pos < p0 + tile_slots(tile); ++pos) {
                const double* v = t.total.data() + (pos - p0) * kAccWidth;
                const uint32_t p = pairs.order[pos];
                for (int c = 0; c < 3; ++c)
                    for (std::size_t k = 0; k < 3 * mcount; ++k)
                        images.column(c, 3 * m0 + k)[g0 + p] = float(v[c * kRow + k]);
            }
        });
        st.seconds_product += timer.lap();
        if (progress)
            progress(double(blk + 1) / nblocks);
    }

    return true;
}

} // namespace

namespace detail {

bool render_basis_groups(const Basis& basis, const Probe& probe, const ReflectanceMap& geometry,
    const RenderOptions& options, std::size_t group, BasisImages& images, RenderStats& st,
    std::string& error)
{
    OIIO::Timer timer;
    const std::size_t npix = geometry.size(), ngroups = (npix + group - 1) / group;
    for (std::size_t g = 0; g < ngroups; ++g) {
        const std::size_t g0 = g * group, g1 = std::min(npix, g0 + group);
        ReflectanceMap part;
        part.width = geometry.width;
        part.pixels.assign(geometry.pixels.begin() + std::ptrdiff_t(g0),
            geometry.pixels.begin() + std::ptrdiff_t(g1));
        part.normals.assign(geometry.normals.begin() + std::ptrdiff_t(g0),
            geometry.normals.begin() + std::ptrdiff_t(g1));
        std::function<void(double)> progress;
        if (options.progress)
            progress = [&](double f) {
                options.progress("basis images", (double(g) + f) / double(ngroups));
            };
        if (!render_part(basis, probe, part, g0, options, progress, images, st, timer, error))
            return false;
    }
    return true;
}

} // namespace detail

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
    // Pixels go in bands of rows small enough that their pairs stay within
    // kGroupBytes, so memory is bounded at any quality and map size (a band
    // gathers its own bins again: the default 128² map is one band).
    const std::size_t group = std::max<std::size_t>(
        1, kGroupBytes / std::max<uint64_t>(1, render_memory_bytes(1, options.quality, 0)));
    // Refused up front with the figures rather than failing mid-way: one
    // band's pairs and the whole map's images.
    const uint64_t need = render_memory_bytes(std::min(npix, group), options.quality, 0)
        + uint64_t(npix) * 3 * brdfs * sizeof(float);
    if (!check_memory(need,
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
        bool hit = basis_images_read(options.cache_dir, key, npix, brdfs, images)
            || columns_of_cached_superset(basis, probe, geometry, options, images);
        if (!hit && build_lock.acquire(options.cache_dir, "basis-images", key))
            hit = basis_images_read(options.cache_dir, key, npix, brdfs, images);
        if (hit)
            images.digest = key;
        st.seconds_cache += timer.lap();
        if (hit) {
            st.cache_hit = true;
            st.pixels = npix;
            return true;
        }
    }

    images = BasisImages();
    images.pixels = npix;
    images.brdfs = brdfs;
    images.digest = key;
    st.pixels = npix;
    if (options.progress)
        options.progress("basis images", 0.0);
    if (!detail::render_basis_groups(basis, probe, geometry, options, group, images, st, error))
        return false;
    timer.lap();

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
