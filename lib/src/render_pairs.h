#pragma once
// Private to the render*.cpp files: the environment hierarchy and the
// (pixel, environment cell) → (MERL bin, light weight) pairs that every basis
// BRDF shares.

#include <merlfit/render.h>

#include "huge_pages.h"
#include "parallel.h"

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <string>
#include <utility>
#include <vector>

namespace merlfit {
namespace detail {

/// Refinement settings of one quality level (see render_pairs.cpp).
struct QualityParams {
    int finest_width; ///< cap on the finest lat-long grid (box-filtered copy of the probe)
    int base_width; ///< the coarsest grid the traversal starts from
    double kappa; ///< a cell is kept when radius ≤ κ · distance to the mirror direction
    double energy_eps; ///< cells holding > ε of the probe's power are refined to the finest grid
    double horizon_deg; ///< cells straddling the horizon are refined down to this radius
    double dim_radiance; ///< cells below this × the probe's mean radiance are dim…
    double dim_kappa; ///< …and are kept when radius ≤ dim_kappa · distance
};
QualityParams quality_params(int quality);

/// A Vec3 into and out of three floats.
inline void store3(float* dst, const Vec3& v)
{
    dst[0] = float(v.x);
    dst[1] = float(v.y);
    dst[2] = float(v.z);
}
inline Vec3 load3(const float* s) { return {s[0], s[1], s[2]}; }

/// One node of the lat-long hierarchy: a rectangle of finest-grid texels.
struct EnvCell {
    float power[3]; ///< Σ L_c Δω over the covered texels (radiance × sr)
    float mean[3]; ///< luminance-power-weighted mean direction (length ≤ 1)
    float centre[3]; ///< unit direction of the cell's (φ, θ) midpoint
    float sin_radius; ///< sin of the bounding cone's radius (1 when ≥ 90°)
    float focus_cos; ///< refine when dot(centre, mirror) > focus_cos…
    float reach; ///< …and radius / κ > the BRDF's flat distance (+inf: always)
    float lum; ///< luminance power
};

/// A cell seen as one light, for the bins of its pairs. With the view fixed
/// at +Z the half vector h and θd depend on the light direction d only; per
/// pixel normal n, θh follows from |n − h| and φd from n·e and n·c with
/// e = (h·d)h − d and c = h × d (the half frame's axes are n×h and (n×h)×h).
struct CellLight {
    float d[3]; ///< unit light direction (world)
    float h[3]; ///< unit half vector of d and the view
    int kd; ///< θd index
};

/// What the per-pixel walk reads of a cell, in one 64-byte line (the walk is
/// bound by memory: one line per visited cell).
struct alignas(64) EnvNode {
    float centre[3]; ///< as EnvCell
    float sin_radius; ///< as EnvCell; −2 for a cell without light, so the walk culls it
    float focus_cos; ///< as EnvCell
    float weight[3]; ///< power × |mean direction|: the light's weight is weight · n·d
    CellLight light; ///< from the mean direction; kd < 0 when it has none
    float reach; ///< as EnvCell
};
static_assert(sizeof(EnvNode) == 64, "one cache line per node");

/// Mip hierarchy of a probe: level 0 is the finest grid, each coarser level
/// halves both axes (the last cell of a row or column may cover fewer texels).
struct EnvTree {
    struct Level {
        int width = 0, height = 0;
        HugeVector<EnvCell> cells;
        HugeVector<EnvNode> nodes; ///< per cell, what the walk reads
    };
    std::vector<Level> levels;
    int base = 0; ///< level the traversal starts from
    double total_lum = 0; ///< Σ luminance power over the probe
    bool uniform = false; ///< every leaf at level 0 (forced env_width: no adaptivity)
    int finest_width = 0;
};

/// Builds the hierarchy for `options` (quality level or forced env_width).
void build_env_tree(const Probe& probe, const RenderOptions& options, EnvTree& tree);

/// One light of one pixel: a kept cell's MERL bin and Σ L_c Δω max(0, n·d).
struct Leaf {
    uint32_t bin;
    float w[3];
};

/// Scratch of one walk (PixelLights::leaves), reused from pixel to pixel.
struct WalkScratch {
    std::vector<uint32_t> stack; ///< cells still to visit
    /// Leaves whose bin is still to be found, with their light: the walk
    /// only collects them, and one tight loop afterwards finds the bins, so
    /// the long chains of arithmetic of several lights overlap.
    std::vector<std::pair<uint32_t, const CellLight*>> pending;
};

/// The lights of any pixel under one probe: the environment hierarchy and
/// the per-pixel walk that keeps a cell as one light when it is small against
/// its distance to the mirror direction, refining bright and horizon cells.
class PixelLights {
public:
    /// Checks the probe and options, then builds the hierarchy. False (with
    /// `error`) on a probe whose pixels do not match its size or a bad env_width.
    bool init(const Probe& probe, const RenderOptions& options, std::string& error);
    /// Cells nearer the mirror direction than flat[k] (radians; k the θd
    /// index of the pixel's mirror light) are refined no further than at that
    /// distance: a BRDF that varies little over a cone of half that angle
    /// about the mirror needs no finer cells there (empty: the scale-free
    /// bound alone, as the basis images use).
    void set_flat_distances(std::vector<float> flat) { m_flat = std::move(flat); }
    /// Appends the leaves of the pixel of unit normal n to `out` (several may
    /// share a bin); `scratch` is the caller's.
    void leaves(const Vec3& n, HugeVector<Leaf>& out, WalkScratch& scratch) const;
    /// Width of the finest grid.
    int env_width() const { return m_tree.finest_width; }
    /// Cells of the finest grid holding light.
    std::size_t lit_cells() const;

private:
    void clip(int level, uint32_t idx, const Vec3& n, double w[3], Vec3& centroid) const;
    EnvTree m_tree;
    double m_sin_horizon = 2; ///< straddling cells with sin(radius) above this are refined
    std::vector<float> m_flat; ///< see set_flat_distances
};

/// False (with `error`) when the map's pixels and normals disagree.
bool check_geometry(const ReflectanceMap& geometry, std::string& error);

/// Visiting order of the used pixels: 8×8 tiles of the map, row-major inside
/// each, so that neighbouring positions share bins.
std::vector<uint32_t> tile_order(const ReflectanceMap& geometry);

/// HugePageAllocator whose resize leaves new elements of trivial types
/// uninitialised: the sort writes every pair of a tile once, and zeroing
/// them first was as costly as the walk that makes them.
template <class T> struct UninitialisedAllocator : HugePageAllocator<T> {
    template <class U> struct rebind {
        using other = UninitialisedAllocator<U>;
    };
    UninitialisedAllocator() = default;
    template <class U> UninitialisedAllocator(const UninitialisedAllocator<U>&) { }
    template <class U> void construct(U* p) { ::new (static_cast<void*>(p)) U; }
    template <class U, class... Args> void construct(U* p, Args&&... args)
    {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
};

/// Pairs of every used pixel in tiles of up to kMaxTile consecutive positions (as many per
/// worker, balanced); positions visit the map in 8×8 tiles of the map. Inside a tile the pairs
/// are sorted by range of 2^kRangeBits MERL bins, then position (a pixel's pairs of one range in
/// the order of its walk; pixels with very many leaves have theirs merged per bin): a product
/// holds one range of the value table in cache and sums each pixel's pairs of it in registers.
struct PairSet {
    static constexpr int kTileBits = 11; ///< 21 bits are left for a MERL bin
    static constexpr std::size_t kMaxTile = std::size_t(1) << kTileBits;
    static constexpr int kRangeBits = 16; ///< MERL bins per range: 2^16
    struct Entry {
        uint32_t key; ///< compact bin << kTileBits | position within the tile
        float w[3]; ///< Σ L_c Δω max(0, n·d) of the pair
        uint32_t bin() const { return key >> kTileBits; }
        uint32_t slot() const { return key & (kMaxTile - 1); }
    };
    std::size_t pixels = 0;
    std::vector<uint32_t> order; ///< pixel (index into the map's arrays) of each position
    std::size_t tile_size = 0; ///< positions per tile (≤ kMaxTile)
    using Tile = std::vector<Entry, UninitialisedAllocator<Entry>>;
    std::vector<Tile> tiles; ///< tile k: positions [k·tile_size, (k+1)·tile_size)
    std::vector<uint32_t> bins; ///< MERL bin of each compact index, increasing
    /// Compact index of the first bin of each range (and bins.size() at the end)
    std::vector<uint32_t> range_start;
    std::size_t pairs = 0; ///< entries over all tiles
    std::size_t leaves = 0; ///< (pixel, cell) leaves before merging
    std::size_t cells = 0; ///< cells of the finest grid holding light
    int env_width = 0;
};

/// render_basis_images past its checks and cache: the used pixels in bands
/// of `group` (consecutive in the map's order), each band's pairs, table and
/// product end to end, into `images` (its pixels and brdfs set for the whole
/// map; values allocated here when empty); the stages' times and counts are
/// added to `st`.
bool render_basis_groups(const Basis& basis, const Probe& probe, const ReflectanceMap& geometry,
    const RenderOptions& options, std::size_t group, BasisImages& images, RenderStats& st,
    std::string& error);

/// Computes the pairs of `geometry` under `probe`. Fails only on bad input.
bool build_pairs(const Probe& probe, const ReflectanceMap& geometry, const RenderOptions& options,
    PairSet& pairs, std::string& error);

/// merl_bin of unit local directions with polynomial guesses and bin edges as
/// comparisons (no libm inverse trigonometry); equal to merl_bin except for rounding exactly at
/// edges.
uint32_t fast_bin(const Vec3& wi, const Vec3& wo);

/// MERL bin of light `li` at a pixel of normal n (frame t, b; view wo_local
/// in that frame) with n·d = nd > 0: fast_bin of the local directions up to
/// rounding at edges (near-mirror pairs take fast_bin itself).
uint32_t light_bin(
    const CellLight& li, const Vec3& n, const Vec3& t, const Vec3& b, const Vec3& wo_local);

/// out[at].bin = light_bin(*light, n, t, b, wo_local) for every (at, light)
/// of `pending`, four at a time where the CPU has AVX2 (up to rounding
/// exactly at bin edges, the same bins).
void light_bins(const std::vector<std::pair<uint32_t, const CellLight*>>& pending, const Vec3& n,
    const Vec3& t, const Vec3& b, const Vec3& wo_local, Leaf* out);

/// Fills li for unit light direction d (world).
void make_light(const Vec3& d, CellLight& li);

/// Orthonormal frame whose z axis is n (any tangent; BRDFs are isotropic).
void local_frame(const Vec3& n, Vec3& t, Vec3& b);

/// Σ weights[c][3m+ch] · value_{m,ch}(bin) over materials: one 3-channel
/// table (bin-major, 3 per compact bin) of the mixture. Missing bins are 0.
bool mixture_table(const Basis& basis, const MixtureWeights& weights,
    const std::vector<uint32_t>& bins, int nthreads, std::vector<float>& table, std::string& error);

/// Per θd index k of the mirror light, the angle (radians) from the mirror
/// direction within which the mixture varies by less than 30% of its mirror
/// value along θh, for every φd and channel sampled at θd within 10° of k:
/// PixelLights::set_flat_distances of a render of that mixture. False (with
/// `error`) when its values cannot be read; `scratch` holds them. `whole`
/// (when not null): the mixture's table at every MERL bin (3 per bin), read
/// from there instead of the basis.
bool flat_distances(const Basis& basis, const MixtureWeights& weights, int nthreads,
    std::vector<float>& scratch, std::vector<float>& out, std::string& error,
    const float* whole = nullptr);

} // namespace detail
} // namespace merlfit
