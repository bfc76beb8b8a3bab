#pragma once
/// \file render.h
/// Light transport (SPEC §2): basis images of every basis BRDF under a probe at
/// the used pixels of a reflectance map, and relighting of weighted mixtures.

#include <merlfit/basis.h>
#include <merlfit/scene.h>

#include <array>
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace merlfit {

/// Quality levels trade error for time through the environment grid used for
/// the integral (render_pairs.cpp): the probe is box-filtered to a finest grid,
/// then per pixel a lat-long mip hierarchy is refined near the mirror
/// direction (cell radius ≤ κ × its distance to it; a looser κ_dim for cells
/// darker than 0.3 × the probe's mean radiance), in cells holding much of the
/// probe's power (a sun keeps its texels) and at the horizon.
///
///   level  finest  base  κ     κ_dim  pairs/px  max err  median err
///   0      256     16    0.60  —        245     7.8%     0.50%
///   1      512     16    0.35  —        495    20.2%     0.28%
///   2*    1024     16    0.25  0.70     543     0.50%    0.07%
///   3     2048     32    0.15  —       1821     0.25%    0.02%
///   4     4096     32    0.08  —       4455     0.04%    0.009%
///
/// Measured by `bench_transport --no-stages --no-naive` (100-material
/// builtin:synth, 128² map, builtin:sky 1024×512, sun 3e4 × sky): error =
/// relative RMS of each of the 900 basis images against the full-resolution
/// sum over every texel. The pairs and product stages cost in proportion to
/// pairs/px; the dim-cell bound took level 2 from 883 pairs/px (0.49% worst)
/// to 543 (under builtin:indoor from 949 pairs/px, 0.69% worst, to 418 at
/// 0.90%). Levels 0, 1, 3 and 4 are as measured before the bound. Levels whose finest grid is coarser
/// than the probe blur a sun: near-mirror metals pay for it (level 1: 20%
/// worst image), diffuse materials do not.
constexpr int kDefaultQuality = 2;
constexpr int kMaxQuality = 4;

struct RenderOptions {
    int quality = kDefaultQuality; ///< 0 (preview) … kMaxQuality (converged)
    int env_width = 0; ///< > 0 forces this lat-long grid width instead
    int nthreads = 0; ///< 0: all cores
    std::string cache_dir; ///< per-probe precomputation cache; empty = none
    /// render_mixture of MERL files (two materials or more) with a cache_dir:
    /// store the mixture's table at every bin there (17.5 MB), so the next
    /// relight of the same weights reads no file. Entries are read either way.
    bool store_mixture_table = true;
    /// Progress of long stages: (stage name, fraction 0..1). May be empty.
    std::function<void(const char*, double)> progress;
};

/// Timings (seconds) and counts of one basis rendering.
struct RenderStats {
    double seconds_pairs = 0; ///< (pixel, texel) → bin and weights
    double seconds_gather = 0; ///< basis values at the used bins
    double seconds_product = 0; ///< weights × values
    double seconds_cache = 0; ///< cache lookup / store
    bool cache_hit = false; ///< basis images, or a mixture's table, read from the cache
    std::size_t pixels = 0, texels = 0, pairs = 0, bins = 0;
    int env_width = 0;
};

/// Basis images: Y_c[p, k] = Σ_t L_c(t) ρ_k(bin(p, t)) max(0, n_p·d_t) Δω_t for
/// light channel c, basis BRDF k (0..3n-1) and used pixel p.
struct BasisImages {
    std::size_t pixels = 0; ///< used pixels of the map (its order)
    std::size_t brdfs = 0; ///< 3n
    std::vector<float> values; ///< [(c·brdfs + k)·pixels + p]
    std::string digest; ///< key of everything the values depend on (cache key)

    const float* column(int c, std::size_t k) const
    {
        return values.data() + (c * brdfs + k) * pixels;
    }
    float* column(int c, std::size_t k) { return values.data() + (c * brdfs + k) * pixels; }
};

/// Weights of a mixture: weights[c][k] for observed channel c over the 3n basis BRDFs.
using MixtureWeights = std::array<std::vector<float>, 3>;

/// Key of everything the basis images of (basis, probe, geometry, options)
/// depend on (probe pixels and options, map mask, basis digest, quality
/// settings, format version): their cache key, on disk and in memory.
std::string basis_images_key(const Basis& basis, const Probe& probe, const ReflectanceMap& geometry,
    const RenderOptions& options);

/// Renders all 3n basis images (uses and fills the cache of options.cache_dir).
bool render_basis_images(const Basis& basis, const Probe& probe, const ReflectanceMap& geometry,
    const RenderOptions& options, BasisImages& images, std::string& error,
    RenderStats* stats = nullptr);

/// Renders the mixture Σ_k weights[c][k] ρ_k under the probe: rgb gets 3 values
/// per used pixel of `geometry`. Builds no basis images (one combined table).
bool render_mixture(const Basis& basis, const MixtureWeights& weights, const Probe& probe,
    const ReflectanceMap& geometry, const RenderOptions& options, std::vector<float>& rgb,
    std::string& error, RenderStats* stats = nullptr);

/// The mixture under one directional light toward unit `to_light` (world) of
/// `intensity` (π makes a white Lambertian sphere 1 where it faces the light).
bool render_mixture_directional(const Basis& basis, const MixtureWeights& weights,
    const Vec3& to_light, double intensity, const ReflectanceMap& geometry, std::vector<float>& rgb,
    std::string& error, int nthreads = 0);

/// The mixture Σ_k weights[c][k] ρ_k as a whole MERL table (every bin): a bin
/// is missing where a member with non-zero weight is missing; negative sums
/// are stored as 0 and counted in `clamped`.
bool mixture_merl_table(const Basis& basis, const MixtureWeights& weights, MerlTable& table,
    std::size_t& clamped, std::string& error, int nthreads = 0);

/// Weights that select material m of the basis as a whole (R←m.R, G←m.G, B←m.B).
MixtureWeights material_weights(const Basis& basis, std::size_t m);


}  // namespace merlfit
