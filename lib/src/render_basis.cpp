// Basis images: the shared pairs times the basis values at the used bins.
//
// Materials go in blocks of kBlock: the block's values at the used bins are
// gathered (in parallel over its materials) into one bin-major float table of
// 3·kBlock values per bin, then every pixel accumulates Σ_pairs w_c · row over
// its pairs. The inner loop is 3 light channels × 24 floats: nine 8-wide
// FMAs per pair that stay in registers. Float partial sums are flushed into
// double every kFlush pairs, so the error does not grow with the pair count.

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
constexpr int kFlush = 256; // pairs between float → double flushes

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

// Σ over the pairs [q0, q1) of weight · row, into acc[3][kRow] (double).
inline void accumulate(const detail::PairSet& pairs, const float* table, std::size_t q0,
    std::size_t q1, double acc[3][kRow])
{
    for (std::size_t q = q0; q < q1;) {
        std::size_t end = std::min(q1, q + kFlush);
        v8f a[3][3] = {};
        for (; q < end; ++q) {
            const float* row = table + std::size_t(pairs.bin[q]) * kRow;
            const v8f v0 = *reinterpret_cast<const v8f*>(row);
            const v8f v1 = *reinterpret_cast<const v8f*>(row + 8);
            const v8f v2 = *reinterpret_cast<const v8f*>(row + 16);
            const float* w = &pairs.weight[q * 3];
            for (int c = 0; c < 3; ++c) {
                const v8f wc = {w[c], w[c], w[c], w[c], w[c], w[c], w[c], w[c]};
                a[c][0] += wc * v0;
                a[c][1] += wc * v1;
                a[c][2] += wc * v2;
            }
        }
        for (int c = 0; c < 3; ++c)
            for (int k = 0; k < 3; ++k)
                for (int l = 0; l < 8; ++l)
                    acc[c][k * 8 + l] += a[c][k][l];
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
    std::string key;
    if (!options.cache_dir.empty()) {
        key = basis_images_key(basis, probe, geometry, options);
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
    std::vector<std::vector<float>> scratch(gather_threads);
    const std::size_t nblocks = (nmat + kBlock - 1) / kBlock;
    for (std::size_t blk = 0; blk < nblocks; ++blk) {
        const std::size_t m0 = blk * kBlock, mcount = std::min<std::size_t>(kBlock, nmat - m0);
        // Gather the block's materials into the bin-major table.
        std::string gather_error;
        std::atomic<bool> failed{false};
        detail::run_parallel(kBlock, gather_threads, [&](std::size_t mi, int worker) {
            float* tbl = table.get();
            if (mi >= mcount) {
                for (std::size_t b = 0; b < nbins; ++b)
                    std::memset(tbl + b * kRow + mi * 3, 0, 3 * sizeof(float));
                return;
            }
            std::vector<float>& vals = scratch[worker];
            vals.resize(3 * nbins);
            std::string err;
            if (!basis.gather(m0 + mi, pairs.bins.data(), nbins, vals.data(), err)) {
                if (!failed.exchange(true))
                    gather_error = err;
                return;
            }
            for (int ch = 0; ch < 3; ++ch) {
                const float* src = vals.data() + ch * nbins;
                for (std::size_t b = 0; b < nbins; ++b)
                    tbl[b * kRow + mi * 3 + ch] = std::max(0.0f, src[b]); // missing → 0
            }
        });
        if (failed) {
            error = "render_basis_images: " + gather_error;
            return false;
        }
        st.seconds_gather += timer.lap();

        // Product, in parallel over pixel positions (tiles are contiguous).
        OIIO::parallel_for_chunked(
            0, int64_t(npix), 64,
            [&](int64_t p0, int64_t p1) {
                for (int64_t pos = p0; pos < p1; ++pos) {
                    double acc[3][kRow] = {};
                    accumulate(pairs, table.get(), pairs.offsets[pos], pairs.offsets[pos + 1], acc);
                    const uint32_t p = pairs.order[pos];
                    for (int c = 0; c < 3; ++c)
                        for (std::size_t k = 0; k < 3 * mcount; ++k)
                            images.column(c, 3 * m0 + k)[p] = float(acc[c][k]);
                }
            },
            OIIO::paropt(options.nthreads));
        st.seconds_product += timer.lap();
        if (options.progress)
            options.progress("basis images", double(blk + 1) / nblocks);
    }

    if (!key.empty()) {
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
