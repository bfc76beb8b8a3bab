// Basis images: the shared pairs times the basis values at the used bins.
//
// Materials go in blocks of kBlock: the block's values at the used bins are
// gathered (in parallel over its materials) into one bin-major float table of
// 3·kBlock values per bin. The pairs are transposed once to bin-major order
// per range of pixels, so the product reads the table sequentially (each row
// once per range) and scatters into the range's accumulators, which stay in
// cache: per pair, nine 8-wide FMAs (3 light channels × 24 values). Float
// partial sums are flushed into double kFlushes times per pass, so the error
// does not grow with the pair count.

#include "render_pairs.h"

#include <merlfit/cache.h>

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
std::string basis_images_key(const Basis& basis, const Probe& probe, const ReflectanceMap& geometry,
    const RenderOptions& options);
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

// The pairs of one range of pixel positions, bin-major (CSC): for every
// compact bin, the positions (relative to the range) and light weights.
struct BinMajor {
    std::size_t pos0 = 0, pos1 = 0;
    std::vector<uint64_t> offsets; // nbins + 1
    std::vector<uint32_t> pos;
    std::vector<float> weight; // 3 per entry
};

BinMajor transpose(const detail::PairSet& pairs, std::size_t pos0, std::size_t pos1)
{
    BinMajor t;
    t.pos0 = pos0;
    t.pos1 = pos1;
    const std::size_t nbins = pairs.bins.size();
    t.offsets.assign(nbins + 1, 0);
    const uint64_t q0 = pairs.offsets[pos0], q1 = pairs.offsets[pos1];
    for (uint64_t q = q0; q < q1; ++q)
        ++t.offsets[pairs.bin[q] + 1];
    for (std::size_t b = 0; b < nbins; ++b)
        t.offsets[b + 1] += t.offsets[b];
    std::vector<uint64_t> fill(t.offsets.begin(), t.offsets.end() - 1);
    t.pos.resize(q1 - q0);
    t.weight.resize(3 * (q1 - q0));
    for (std::size_t p = pos0; p < pos1; ++p)
        for (uint64_t q = pairs.offsets[p]; q < pairs.offsets[p + 1]; ++q) {
            uint64_t k = fill[pairs.bin[q]]++;
            t.pos[k] = uint32_t(p - pos0);
            for (int c = 0; c < 3; ++c)
                t.weight[3 * k + c] = pairs.weight[3 * q + c];
        }
    return t;
}

// acc[pos][c·kRow + k] += w_c · row[k] over every entry of the range, walking
// the table once in order; float partial sums (in cache) are flushed into
// double `total` every 1/kFlushes of the bins.
constexpr int kFlushes = 8;

void product(const BinMajor& t, const float* table, std::size_t nbins, float* acc, double* total)
{
    const std::size_t npos = t.pos1 - t.pos0, width = 3 * kRow;
    std::fill_n(acc, npos * width, 0.0f);
    std::fill_n(total, npos * width, 0.0);
    for (int f = 0; f < kFlushes; ++f) {
        const std::size_t b0 = nbins * f / kFlushes, b1 = nbins * (f + 1) / kFlushes;
        for (std::size_t b = b0; b < b1; ++b) {
            const float* row = table + b * kRow;
            const v8f v0 = *reinterpret_cast<const v8f*>(row);
            const v8f v1 = *reinterpret_cast<const v8f*>(row + 8);
            const v8f v2 = *reinterpret_cast<const v8f*>(row + 16);
            for (uint64_t e = t.offsets[b]; e < t.offsets[b + 1]; ++e) {
                v8f* a = reinterpret_cast<v8f*>(acc + std::size_t(t.pos[e]) * width);
                const float* w = &t.weight[3 * e];
                for (int c = 0; c < 3; ++c) {
                    const v8f wc = {w[c], w[c], w[c], w[c], w[c], w[c], w[c], w[c]};
                    a[3 * c + 0] += wc * v0;
                    a[3 * c + 1] += wc * v1;
                    a[3 * c + 2] += wc * v2;
                }
            }
        }
        for (std::size_t k = 0; k < npos * width; ++k) {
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
    if (npix == 0) {
        error = "render_basis_images: the map has no used pixel";
        return false;
    }

    OIIO::Timer timer;
    // The key is also the images' digest (the estimator keys its Gram cache
    // by it), so it is computed with or without a cache directory.
    const std::string key = basis_images_key(basis, probe, geometry, options);
    if (!options.cache_dir.empty()) {
        bool hit = basis_images_read(options.cache_dir, key, npix, brdfs, images);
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
    st.pairs = pairs.bin.size();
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
    const int threads = detail::thread_count(options.nthreads);
    AlignedFloats table = aligned_floats(std::max<std::size_t>(nbins, 1) * kRow);
    const int gather_threads = std::min(kBlock, threads);

    // Pixel ranges of balanced pair counts, one per worker (72 float
    // accumulators per pixel: 1.85 MB per range for a 128² map on 2 cores).
    std::vector<BinMajor> ranges;
    {
        const std::size_t max_pos = 4096; // 4096 × 72 floats = 1.2 MB
        std::size_t nranges = std::max<std::size_t>(threads, (npix + max_pos - 1) / max_pos);
        std::vector<std::size_t> cuts{0};
        const uint64_t total = pairs.offsets[npix];
        for (std::size_t r = 1; r < nranges; ++r) {
            uint64_t goal = total * r / nranges;
            std::size_t pos = std::upper_bound(pairs.offsets.begin(), pairs.offsets.end(), goal)
                - pairs.offsets.begin() - 1;
            cuts.push_back(std::max(cuts.back(), std::min(pos, npix)));
        }
        cuts.push_back(npix);
        ranges.resize(nranges);
        detail::run_parallel(nranges, threads,
            [&](std::size_t r, int) { ranges[r] = transpose(pairs, cuts[r], cuts[r + 1]); });
        // The pixel-major copy is no longer needed: free it before the gather.
        std::vector<uint32_t>().swap(pairs.bin);
        std::vector<float>().swap(pairs.weight);
    }
    std::vector<AlignedFloats> acc_f;
    std::vector<std::vector<double>> acc_d(ranges.size());
    for (const BinMajor& t : ranges) {
        acc_f.push_back(aligned_floats((t.pos1 - t.pos0) * 3 * kRow));
        acc_d[acc_f.size() - 1].resize((t.pos1 - t.pos0) * 3 * kRow);
    }
    st.seconds_pairs += timer.lap();
    // One buffer per material of a block (3·nbins floats, channel-planar).
    std::vector<std::vector<float>> scratch(kBlock);
    const std::size_t nblocks = (nmat + kBlock - 1) / kBlock;
    for (std::size_t blk = 0; blk < nblocks; ++blk) {
        const std::size_t m0 = blk * kBlock, mcount = std::min<std::size_t>(kBlock, nmat - m0);
        // Gather the block's materials (in parallel over materials), then
        // interleave them into the bin-major table (in parallel over bins).
        std::string gather_error;
        std::atomic<bool> failed{false};
        detail::run_parallel(mcount, gather_threads, [&](std::size_t mi, int) {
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
            OIIO::paropt(options.nthreads));
        st.seconds_gather += timer.lap();

        // Product: one range of positions per worker, each walking the table
        // in bin order with its accumulators in cache.
        detail::run_parallel(ranges.size(), threads, [&](std::size_t r, int) {
            const BinMajor& t = ranges[r];
            float* acc = acc_f[r].get();
            double* total = acc_d[r].data();
            product(t, table.get(), nbins, acc, total);
            for (std::size_t pos = t.pos0; pos < t.pos1; ++pos) {
                const double* v = total + (pos - t.pos0) * 3 * kRow;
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
