// (pixel, environment cell) → (MERL bin, light weight) pairs.
//
// The probe becomes a lat-long mip hierarchy (exact box filter: each cell
// holds the summed power Σ L Δω of the finest texels it covers and their
// luminance-weighted mean direction). Per pixel, a traversal from a coarse
// base grid keeps a cell as one light when it is small compared with its
// angular distance to the mirror direction r = 2(n·wo)n − wo (where MERL's
// square-root θh spacing makes bins tiny and specular lobes live), refines
// cells holding a large share of the probe's power (a sun keeps its exact
// texels everywhere) and cells straddling the horizon. A kept cell lights the
// pixel from its mean direction m (|m| ≤ 1) with weight P_c · n·m, which is
// exact for a Lambertian lobe over a cell above the horizon. Leaves at the
// finest grid are plain texels, so with every cell refined the sum is the
// SPEC §2 integral over the (box-filtered) probe.
//
// The error a kept cell adds to a pixel is at most its power times the
// variation of the BRDF over it, so the size bound depends on the cell's
// radiance: cells darker than a fraction of the probe's mean radiance take a
// looser bound (dim_kappa). Against the relative error of every basis image
// the default spends its slack this way (worst image 0.49% → 0.50% under
// the stiff sky, 0.69% → 0.90% indoors) for 39% and 56% fewer pairs; the
// converged levels 3 and 4 keep the plain bound.

#include "render_pairs.h"

#include <merlfit/merl.h>

#include <OpenImageIO/parallel.h>
#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>

namespace merlfit {
namespace detail {

// Measured on the builtin sky/indoor probes and the synthetic basis (see
// render.h for the table of cost and error).
QualityParams quality_params(int quality)
{
    static const QualityParams kLevels[kMaxQuality + 1] = {
        //  finest  base  kappa  energy  horizon°  dim radiance, kappa
        {256, 16, 0.60, 3e-2, 12.0, 0.0, 0.60},
        {512, 16, 0.35, 1e-2, 8.0, 0.0, 0.35},
        {1024, 16, 0.25, 1e-2, 8.0, 0.3, 0.70},
        {2048, 32, 0.15, 3e-3, 4.0, 0.0, 0.15},
        {4096, 32, 0.08, 1e-3, 2.0, 0.0, 0.08},
    };
    return kLevels[std::clamp(quality, 0, kMaxQuality)];
}

void local_frame(const Vec3& n, Vec3& t, Vec3& b)
{
    // Duff et al. 2017, "Building an orthonormal basis, revisited".
    double sign = std::copysign(1.0, n.z);
    double a = -1.0 / (sign + n.z);
    double c = n.x * n.y * a;
    t = {1.0 + sign * n.x * n.x * a, sign * c, -sign * n.x};
    b = {c, sign + n.y * n.y * a, -n.y};
}

namespace {

constexpr double kLumWeights[3] = {0.2126, 0.7152, 0.0722};

Vec3 latlong_dir(double u, double v)
{
    double phi = 2.0 * kPi * (u - 0.5), theta = kPi * v;
    return {std::sin(theta) * std::sin(phi), std::cos(theta), -std::sin(theta) * std::cos(phi)};
}

constexpr int kMinFinestWidth = 64;

double angle_between(const Vec3& a, const Vec3& b)
{
    return std::atan2(length(cross(a, b)), dot(a, b));
}

// Radius of a cone about the midpoint of the lat-long rectangle [0, du] ×
// [v0, v1] (in u, v) that holds it: the largest angle to 16 boundary samples,
// widened slightly (the samples bound the rectangle closely).
double cone_radius(double du, double v0, double v1)
{
    Vec3 centre = latlong_dir(0.5 * du, 0.5 * (v0 + v1));
    double radius = 0;
    for (int sy = 0; sy <= 4; ++sy)
        for (int sx = 0; sx <= 4; ++sx) {
            if (sy != 0 && sy != 4 && sx != 0 && sx != 4)
                continue;
            Vec3 e = latlong_dir(du * sx / 4, v0 + (v1 - v0) * sy / 4);
            radius = std::max(radius, angle_between(centre, e));
        }
    return radius * 1.02 + 1e-6;
}

} // namespace

void build_env_tree(const Probe& probe, const RenderOptions& options, EnvTree& tree)
{
    const QualityParams q = quality_params(options.quality);
    tree = EnvTree();
    tree.uniform = options.env_width > 0;
    int native
        = probe.layout == ProbeLayout::Angular ? ((probe.width * 5 / 4 + 1) / 2) * 2 : probe.width;
    // A probe coarser than 64x32 (a 2x1 constant one) is upsampled: texel
    // centres that coarse miss the cosine lobe (a white Lambertian sphere
    // under a 4x2 grid reads 11% bright).
    int finest = tree.uniform ? options.env_width
                              : std::min(std::max(native, kMinFinestWidth), q.finest_width);
    finest = std::max(4, finest - finest % 2);
    Probe fine = downsample_probe(probe, finest);
    tree.finest_width = fine.width;

    const int w0 = fine.width, h0 = fine.height;
    const int threads = thread_count(options.nthreads);
    const double rot = probe.rotate_deg;
    const double rot_c = std::cos(rot * kPi / 180.0), rot_s = std::sin(rot * kPi / 180.0);
    auto world = [&](const Vec3& d) {
        return rot != 0.0 ? Vec3{rot_c * d.x + rot_s * d.z, d.y, -rot_s * d.x + rot_c * d.z} : d;
    };

    // Level 0: texels. Directions are separable in (φ, θ): one sine and
    // cosine per column and per row rather than per texel.
    tree.levels.emplace_back();
    {
        auto& L = tree.levels.back();
        L.width = w0;
        L.height = h0;
        L.cells.resize(std::size_t(w0) * h0);
        const double half_diag = 0.5 * std::hypot(2 * kPi / w0, kPi / h0);
        const float sin_half_diag = float(std::sin(half_diag));
        std::vector<double> sin_phi(w0), cos_phi(w0), row_lum(h0, 0.0);
        for (int i = 0; i < w0; ++i) {
            const double phi = 2.0 * kPi * ((i + 0.5) / w0 - 0.5);
            sin_phi[i] = std::sin(phi);
            cos_phi[i] = std::cos(phi);
        }
        parallel_for_chunks(std::size_t(h0), 16, threads, [&](std::size_t j0, std::size_t j1) {
            for (int j = int(j0); j < int(j1); ++j) {
                const double sa = latlong_solid_angle(j, w0, h0);
                const double theta = kPi * ((j + 0.5) / h0);
                const double st = std::sin(theta), ct = std::cos(theta);
                double lum_sum = 0;
                for (int i = 0; i < w0; ++i) {
                    EnvCell& c = L.cells[std::size_t(j) * w0 + i];
                    const float* px = &fine.rgb[(std::size_t(j) * w0 + i) * 3];
                    const Vec3 d = world({st * sin_phi[i], ct, -st * cos_phi[i]});
                    double lum = 0;
                    for (int ch = 0; ch < 3; ++ch) {
                        c.power[ch] = float(px[ch] * sa);
                        lum += kLumWeights[ch] * px[ch] * sa;
                    }
                    c.lum = float(lum);
                    store3(c.mean, d);
                    store3(c.centre, d);
                    c.sin_radius = sin_half_diag;
                    c.focus_cos = 2; // leaves are never refined
                    c.reach = 0;
                    lum_sum += lum;
                }
                row_lum[j] = lum_sum;
            }
        });
        for (double v : row_lum) // in row order: the same total on any thread count
            tree.total_lum += v;
    }

    // Coarser levels until the base grid is reached.
    const int base_width = tree.uniform ? std::min(32, w0) : std::min(q.base_width, w0);
    const double kappa = q.kappa;
    const double mean_radiance = tree.total_lum / (4 * kPi);
    for (int level = 1; tree.levels.back().width > base_width; ++level) {
        const auto& F = tree.levels.back();
        EnvTree::Level L;
        L.width = (F.width + 1) / 2;
        L.height = (F.height + 1) / 2;
        L.cells.resize(std::size_t(L.width) * L.height);
        const int span = 1 << level;
        // The centres are separable in (φ, θ), and a row shares its cone
        // radius (but for a narrower last column) and its band of solid
        // angle: their sines and cosines once per column and row, the same
        // values as per cell.
        std::vector<double> sin_phi(std::size_t(L.width)), cos_phi(std::size_t(L.width));
        for (int a = 0; a < L.width; ++a) {
            const double u0 = double(a * span) / w0, u1 = double(std::min((a + 1) * span, w0)) / w0;
            const double phi = 2.0 * kPi * (0.5 * (u0 + u1) - 0.5);
            sin_phi[std::size_t(a)] = std::sin(phi);
            cos_phi[std::size_t(a)] = std::cos(phi);
        }
        parallel_for_chunks(std::size_t(L.height), 4, threads, [&](std::size_t b0, std::size_t b1) {
            for (int b = int(b0); b < int(b1); ++b) {
                const double v0 = double(b * span) / h0,
                             v1 = double(std::min((b + 1) * span, h0)) / h0;
                const double theta = kPi * (0.5 * (v0 + v1));
                const double sin_theta = std::sin(theta), cos_theta = std::cos(theta);
                const double band = std::cos(kPi * v0) - std::cos(kPi * v1);
                // Per cone radius (the row's, the last column's): its sine and
                // the focus cosines of bright and dim cells.
                struct Cone {
                    double radius = -1;
                    float sin_radius = 0, focus_cos[2] = {0, 0};
                };
                Cone row_cone, last_cone;
                for (int a = 0; a < L.width; ++a) {
                    EnvCell& c = L.cells[std::size_t(b) * L.width + a];
                    double power[3] = {0, 0, 0}, lum = 0;
                    Vec3 mean;
                    for (int dy = 0; dy < 2; ++dy)
                        for (int dx = 0; dx < 2; ++dx) {
                            int i = 2 * a + dx, j = 2 * b + dy;
                            if (i >= F.width || j >= F.height)
                                continue;
                            const EnvCell& k = F.cells[std::size_t(j) * F.width + i];
                            for (int ch = 0; ch < 3; ++ch)
                                power[ch] += k.power[ch];
                            lum += k.lum;
                            mean = mean + double(k.lum) * load3(k.mean);
                        }
                    for (int ch = 0; ch < 3; ++ch)
                        c.power[ch] = float(power[ch]);
                    c.lum = float(lum);
                    store3(c.mean, lum > 0 ? (1.0 / lum) * mean : Vec3{});
                    // Geometry of the covered texel rectangle, in (u, v).
                    double u0 = double(a * span) / w0,
                           u1 = double(std::min((a + 1) * span, w0)) / w0;
                    const Vec3 centre = {sin_theta * sin_phi[std::size_t(a)], cos_theta,
                        -sin_theta * cos_phi[std::size_t(a)]};
                    // Cells of a row differ by a turn about the pole: one cone
                    // radius per row (and one for a narrower last column).
                    const bool last = (a + 1) * span > w0;
                    Cone& cone = last ? last_cone : row_cone;
                    if (cone.radius < 0) {
                        const double radius = cone_radius(u1 - u0, v0, v1);
                        cone.radius = radius;
                        cone.sin_radius = radius >= kPi / 2 ? 1.0f : float(std::sin(radius));
                        for (int dim = 0; dim < 2; ++dim) {
                            const double k = dim ? q.dim_kappa : kappa;
                            cone.focus_cos[dim]
                                = float(std::cos(std::min(kPi, radius * (1.0 + 1.0 / k))));
                        }
                    }
                    store3(c.centre, world(centre));
                    c.sin_radius = cone.sin_radius;
                    // Mirror focus: refine while the cell is large compared with its
                    // distance to the mirror direction (see Traversal).
                    // Dim cells (radiance below dim_radiance × the probe's mean)
                    // carry little of any pixel: they take the looser dim_kappa.
                    double omega = 2 * kPi * (u1 - u0) * band;
                    bool dim = lum < q.dim_radiance * mean_radiance * omega;
                    double k = dim ? q.dim_kappa : kappa;
                    c.focus_cos = tree.uniform ? -2.0f : cone.focus_cos[dim ? 1 : 0];
                    c.reach = tree.uniform ? HUGE_VALF : float(cone.radius / k);
                }
            }
        });
        tree.levels.push_back(std::move(L));
    }
    // Energy: cells above ε of the total power are always refined.
    if (!tree.uniform) {
        const double limit = q.energy_eps * tree.total_lum;
        for (std::size_t l = 1; l < tree.levels.size(); ++l)
            for (EnvCell& c : tree.levels[l].cells)
                if (c.lum > limit) {
                    c.focus_cos = -2.0f;
                    c.reach = HUGE_VALF;
                }
    }
    tree.base = int(tree.levels.size()) - 1;
    // Walk nodes: lights of texels from their centre, of coarser cells from
    // their mean direction.
    for (std::size_t l = 0; l < tree.levels.size(); ++l) {
        auto& L = tree.levels[l];
        L.nodes.resize(L.cells.size());
        parallel_for_chunks(L.cells.size(), 4096, threads, [&](std::size_t c0, std::size_t c1) {
            for (std::size_t k = c0; k < c1; ++k) {
                const EnvCell& c = L.cells[k];
                EnvNode& nd = L.nodes[k];
                std::copy_n(c.centre, 3, nd.centre);
                const bool lit = c.lum > 0 || c.power[0] > 0 || c.power[1] > 0 || c.power[2] > 0;
                nd.sin_radius = lit ? c.sin_radius : -2.0f;
                nd.focus_cos = c.focus_cos;
                nd.reach = c.reach;
                const Vec3 m = l == 0 ? load3(c.centre) : load3(c.mean);
                const double len = length(m);
                make_light(len > 0 ? (1.0 / len) * m : Vec3{0, 0, 1}, nd.light);
                if (!(len > 0))
                    nd.light.kd = -1;
                for (int ch = 0; ch < 3; ++ch)
                    nd.weight[ch] = float(c.power[ch] * len);
            }
        });
    }
}

// Σ P_c·max(0, n·m) and Σ lum·m over the parts of cell (level, idx) above
// the horizon of n, descending until cells are small or wholly above.
void PixelLights::clip(int level, uint32_t idx, const Vec3& n, double w[3], Vec3& centroid) const
{
    const EnvTree& tree = m_tree;
    const double sin_horizon = m_sin_horizon;
    const auto& L = tree.levels[level];
    const EnvCell& c = L.cells[idx];
    if (!(c.lum > 0))
        return;
    Vec3 centre = load3(c.centre);
    double cd = dot(n, centre);
    if (cd < -double(c.sin_radius))
        return;
    if (level == 0 || cd >= double(c.sin_radius) || double(c.sin_radius) <= sin_horizon) {
        Vec3 m = level == 0 ? centre : load3(c.mean);
        double cosv = dot(n, m);
        if (!(cosv > 0))
            return;
        for (int ch = 0; ch < 3; ++ch)
            w[ch] += c.power[ch] * cosv;
        centroid = centroid + double(c.lum) * m;
        return;
    }
    const auto& F = tree.levels[level - 1];
    int a = int(idx % L.width), b = int(idx / L.width);
    for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) {
            int i = 2 * a + dx, j = 2 * b + dy;
            if (i < F.width && j < F.height)
                clip(level - 1, uint32_t(j * F.width + i), n, w, centroid);
        }
}

void PixelLights::leaves(const Vec3& n, HugeVector<Leaf>& out, WalkScratch& scratch) const
{
    auto& [stack, pending] = scratch;
    const EnvTree& tree = m_tree;
    const double sin_horizon = m_sin_horizon;
    Vec3 t, b;
    local_frame(n, t, b);
    const Vec3 wo_local = {dot(kViewDirection, t), dot(kViewDirection, b), dot(kViewDirection, n)};
    const Vec3 mirror = (2.0 * dot(n, kViewDirection)) * n - kViewDirection;
    // θd of the mirror light is the angle between n and the view.
    const float flat = m_flat.empty()
        ? 0.0f
        : m_flat[std::clamp(int(std::acos(std::clamp(dot(n, kViewDirection), -1.0, 1.0))
                                * (kMerlThetaD / (kPi / 2))),
            0, kMerlThetaD - 1)];
    const auto& base = tree.levels[tree.base];
    stack.clear();
    pending.clear();
    // Stack entries: level in the top 5 bits, cell index below.
    for (uint32_t k = 0; k < base.cells.size(); ++k)
        stack.push_back((uint32_t(tree.base) << 27) | k);
    while (!stack.empty()) {
        uint32_t e = stack.back();
        stack.pop_back();
        int level = int(e >> 27);
        uint32_t idx = e & ((1u << 27) - 1);
        const auto& L = tree.levels[level];
        const EnvNode& c = L.nodes[idx];
        Vec3 centre = load3(c.centre);
        double cd = dot(n, centre);
        if (cd < -double(c.sin_radius))
            continue; // wholly below the horizon, or no light
        bool straddles = cd < double(c.sin_radius);
        bool refine = level > 0 && dot(mirror, centre) > double(c.focus_cos) && c.reach > flat;
        if (refine) {
            const auto& F = tree.levels[level - 1];
            int a = int(idx % L.width), bb = int(idx / L.width);
            for (int dy = 0; dy < 2; ++dy)
                for (int dx = 0; dx < 2; ++dx) {
                    int i = 2 * a + dx, j = 2 * bb + dy;
                    if (i < F.width && j < F.height)
                        stack.push_back((uint32_t(level - 1) << 27) | uint32_t(j * F.width + i));
                }
            continue;
        }
        if (level > 0 && straddles && double(c.sin_radius) > sin_horizon) {
            // A large cell cut by the horizon stays one light: its weight
            // and direction come from the sub-cells above the horizon.
            double w[3] = {0, 0, 0};
            Vec3 centroid;
            clip(level, idx, n, w, centroid);
            double lc = length(centroid);
            if (!(lc > 0))
                continue;
            Vec3 m = (1.0 / lc) * centroid;
            Vec3 wi = {dot(m, t), dot(m, b), dot(m, n)};
            if (!(wi.z > 0))
                continue;
            Leaf& leaf = out.emplace_back();
            leaf.bin = fast_bin(wi, wo_local);
            for (int ch = 0; ch < 3; ++ch)
                leaf.w[ch] = float(w[ch]);
            continue;
        }
        const CellLight& li = c.light;
        double nd = n.x * li.d[0] + n.y * li.d[1] + n.z * li.d[2];
        if (!(nd > 0) || li.kd < 0)
            continue;
        // Written in place: a Leaf assembled on the stack and copied stalls
        // on store forwarding.
        pending.emplace_back(uint32_t(out.size()), &li);
        Leaf& leaf = out.emplace_back();
        for (int ch = 0; ch < 3; ++ch)
            leaf.w[ch] = float(c.weight[ch] * nd);
    }
    light_bins(pending, n, t, b, wo_local, out.data());
}

bool PixelLights::init(const Probe& probe, const RenderOptions& options, std::string& error)
{
    if (probe.width <= 0 || probe.height <= 0
        || probe.rgb.size() != std::size_t(probe.width) * probe.height * 3) {
        error = OIIO::Strutil::fmt::format(
            "render: probe \"{}\" {}x{} holds {} values, expected {}", probe.name, probe.width,
            probe.height, probe.rgb.size(), std::size_t(probe.width) * probe.height * 3);
        return false;
    }
    if (options.env_width < 0 || options.env_width == 1 || options.env_width > 65536) {
        error = OIIO::Strutil::fmt::format(
            "render: env_width {} outside 2..65536", options.env_width);
        return false;
    }
    build_env_tree(probe, options, m_tree);
    const QualityParams q = quality_params(options.quality);
    m_sin_horizon = m_tree.uniform ? 2.0 : std::sin(q.horizon_deg * kPi / 180.0);
    return true;
}

std::size_t PixelLights::lit_cells() const
{
    std::size_t n = 0;
    for (const EnvCell& c : m_tree.levels[0].cells)
        n += (c.power[0] > 0 || c.power[1] > 0 || c.power[2] > 0);
    return n;
}

bool check_geometry(const ReflectanceMap& geometry, std::string& error)
{
    if (geometry.normals.size() == geometry.pixels.size())
        return true;
    error = OIIO::Strutil::fmt::format("render: map of width {} has {} pixels but {} normals",
        geometry.width, geometry.pixels.size(), geometry.normals.size());
    return false;
}

std::vector<uint32_t> tile_order(const ReflectanceMap& geometry)
{
    const int w = geometry.width;
    std::vector<std::pair<uint64_t, uint32_t>> keyed(geometry.size());
    for (std::size_t p = 0; p < geometry.size(); ++p) {
        uint32_t pix = geometry.pixels[p];
        uint64_t i = pix % w, j = pix / w;
        uint64_t key
            = (((j >> 3) * uint64_t((w + 7) / 8) + (i >> 3)) << 6) | ((j & 7) << 3) | (i & 7);
        keyed[p] = {key, uint32_t(p)};
    }
    std::sort(keyed.begin(), keyed.end());
    std::vector<uint32_t> order(keyed.size());
    for (std::size_t k = 0; k < keyed.size(); ++k)
        order[k] = keyed[k].second;
    return order;
}

namespace {

using Entry = PairSet::Entry;
constexpr int kBits = PairSet::kTileBits;

// Fine grids give a pixel many leaves per bin: merging them keeps the tile's
// pairs near the pixel's bins. Below kMergeLeaves (at the default quality
// 2–6% of the leaves share a bin with another of their pixel, not worth a
// sort) a small hash of recent pairs catches most of them.
constexpr std::size_t kMergeLeaves = 4096;
constexpr int kRecentBits = 8;

// Sorts leaves by bin and sums those of one bin; returns how many remain.
std::size_t merge_leaves(HugeVector<Leaf>& leaves)
{
    std::sort(
        leaves.begin(), leaves.end(), [](const Leaf& x, const Leaf& y) { return x.bin < y.bin; });
    std::size_t m = 0;
    for (std::size_t k = 0; k < leaves.size(); ++k) {
        if (m > 0 && leaves[m - 1].bin == leaves[k].bin) {
            for (int ch = 0; ch < 3; ++ch)
                leaves[m - 1].w[ch] += leaves[k].w[ch];
        } else {
            leaves[m++] = leaves[k];
        }
    }
    leaves.resize(m);
    return m;
}

// Stable counting sort of a tile's entries (in position order) by range of
// MERL bins into `out`: afterwards by (range, position).
void sort_by_range(const HugeVector<Entry>& raw, PairSet::Tile& out)
{
    constexpr int kShift = kBits + PairSet::kRangeBits;
    constexpr std::size_t kRanges = (kMerlBins >> PairSet::kRangeBits) + 1;
    std::size_t start[kRanges + 1] = {};
    for (const Entry& e : raw)
        ++start[(e.key >> kShift) + 1];
    for (std::size_t k = 1; k <= kRanges; ++k)
        start[k] += start[k - 1];
    out.resize(raw.size());
    for (const Entry& e : raw)
        out[start[e.key >> kShift]++] = e;
}

} // namespace

bool build_pairs(const Probe& probe, const ReflectanceMap& geometry, const RenderOptions& options,
    PairSet& pairs, std::string& error)
{
    PixelLights lights;
    if (!check_geometry(geometry, error) || !lights.init(probe, options, error))
        return false;
    pairs = PairSet();
    pairs.pixels = geometry.size();
    pairs.env_width = lights.env_width();
    pairs.cells = lights.lit_cells();
    pairs.order = tile_order(geometry);

    const std::size_t n = geometry.size();
    // Tiles as large as the slot bits allow (neighbouring pixels share few
    // bins: the more positions per tile, the fewer reads of each table row),
    // a multiple of the worker count so the product stays balanced.
    const int threads = thread_count(options.nthreads);
    const std::size_t per_round = std::size_t(threads) * PairSet::kMaxTile;
    const std::size_t ntiles
        = std::max<std::size_t>(1, std::size_t(threads) * ((n + per_round - 1) / per_round));
    const std::size_t tile_size = std::max<std::size_t>(1, (n + ntiles - 1) / ntiles);
    pairs.tile_size = tile_size;
    pairs.tiles.resize(ntiles);
    std::vector<std::size_t> tile_leaves(ntiles, 0);
    std::unique_ptr<std::atomic<uint8_t>[]> used(new std::atomic<uint8_t>[kMerlBins]());
    struct alignas(64) Scratch { // a cache line of its own (see render_mixture.cpp)
        HugeVector<Leaf> leaves;
        WalkScratch walk;
        HugeVector<Entry> raw; ///< the tile's pairs in position order
    };
    std::vector<Scratch> scratch(threads);
    parallel_for_each(ntiles, threads, [&](std::size_t tile, int worker) {
        auto& [leaves, walk, raw] = scratch[worker];
        raw.clear();
        // The last pair of each hash of (bin, position) in this tile.
        struct Recent {
            uint32_t key, at;
        };
        std::array<Recent, std::size_t(1) << kRecentBits> recent;
        recent.fill({~0u, 0});
        const std::size_t p0 = std::min(n, tile * tile_size), p1 = std::min(n, p0 + tile_size);
        for (std::size_t pos = p0; pos < p1; ++pos) {
            const Vec3& nrm = geometry.normals[pairs.order[pos]];
            leaves.clear();
            lights.leaves(nrm, leaves, walk);
            tile_leaves[tile] += leaves.size();
            if (leaves.size() > kMergeLeaves)
                merge_leaves(leaves);
            const uint32_t slot = uint32_t(pos - p0);
            for (const Leaf& l : leaves) {
                // A leaf in a bin its pixel has reached recently joins that pair.
                const uint32_t key = (l.bin << kBits) | slot;
                Recent& r = recent[(l.bin * 2654435761u) >> (32 - kRecentBits)];
                if (r.key == key) {
                    for (int ch = 0; ch < 3; ++ch)
                        raw[r.at].w[ch] += l.w[ch];
                    continue;
                }
                r = {key, uint32_t(raw.size())};
                raw.push_back({key, {l.w[0], l.w[1], l.w[2]}});
                used[l.bin].store(1, std::memory_order_relaxed);
            }
        }
        sort_by_range(raw, pairs.tiles[tile]);
    });
    // The walk's memory goes before the tiles are remapped (the peak of the
    // basis images is here, the pairs and the hierarchy at once).
    std::vector<Scratch>().swap(scratch);
    lights = PixelLights();
    // Compact bins in increasing MERL order, so the tiles stay sorted.
    std::vector<uint32_t> compact(kMerlBins, 0);
    for (uint32_t bin = 0; bin < kMerlBins; ++bin)
        if (used[bin].load(std::memory_order_relaxed)) {
            compact[bin] = uint32_t(pairs.bins.size());
            pairs.bins.push_back(bin);
        }
    used.reset();
    parallel_for_each(ntiles, threads, [&](std::size_t tile, int) {
        for (Entry& e : pairs.tiles[tile])
            e.key = (compact[e.key >> kBits] << kBits) | (e.key & (PairSet::kMaxTile - 1));
    });
    for (uint32_t r = 0; r <= (kMerlBins >> PairSet::kRangeBits) + 1; ++r)
        pairs.range_start.push_back(uint32_t(
            std::lower_bound(pairs.bins.begin(), pairs.bins.end(), r << PairSet::kRangeBits)
            - pairs.bins.begin()));
    for (std::size_t k = 0; k < ntiles; ++k) {
        pairs.pairs += pairs.tiles[k].size();
        pairs.leaves += tile_leaves[k];
    }
    return true;
}

} // namespace detail
} // namespace merlfit
