/// \file synth.cpp
/// The synthetic MERL-format database: 100 analytic isotropic materials in six
/// families (Lambertian, rough diffuse, plastic, metal, paint/phenolic,
/// fabric), evaluated at Rusinkiewicz angles, at direction pairs, or in bulk at
/// MERL bin centres for the procedural basis "builtin:synth".
///
/// Every term is reciprocal (a function of θh, θd and symmetric combinations
/// of θi, θo, φi - φo) and the weights keep the directional albedo ≤ 1:
///  - Lambertian ρ/π and Oren–Nayar (qualitative model) with ρ ≤ 0.8;
///  - microfacet lobes F(θd) D(θh) G2(θi, θo) / (4 cosθi cosθo), GGX D and the
///    height-correlated Smith G2 = 1 / (1 + Λ(θi) + Λ(θo)); single scattering
///    with F ≤ 1 gives albedo ≤ 1 per lobe, and lobe weights sum to ≤ 1;
///  - diffuse and flake terms under a dielectric coat are multiplied by
///    (1 - Fc(θi)) (1 - Fc(θo)), which leaves room for the coat's reflection;
///  - sheen s (p+1)(p+2)/(8π) (1 - cosθd)^p and retro-reflection
///    r (q+2)/(8π) cos^q θd: integrated over the whole sphere of ωo (with
///    cos θo ≤ 1) these give at most s and r, so ρ + s + r ≤ 1 bounds a fabric.
/// tests/unit/test_synth.cpp measures the albedo by quadrature.
///
/// Fresnel: exact unpolarised dielectric formula (η = 1.5 unless stated) and the
/// exact conductor formula with a complex index per RGB channel (approximate
/// optical constants at about 650, 550 and 450 nm from published measurements).

#include <merlfit/basis.h>

#include "bin_trig.h"
#include "cache.h"
#include "merl_file.h"
#include "parallel.h"
#include "simd4.h"
#include "synth.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <mutex>
#include <sys/stat.h>
#include <thread>

namespace merlfit {

namespace {

constexpr const char* kSynthVersion = "merlfit-synth-1";
constexpr double kInvPi = 1.0 / kPi;

enum class LobeKind { None, Dielectric, Conductor };

struct Lobe {
    LobeKind kind = LobeKind::None;
    double alpha = 0.1; ///< GGX roughness (α = r²)
    double weight[3] = {1, 1, 1}; ///< per-channel scale (≤ 1)
    double eta = 1.5; ///< dielectric index
    double n[3] = {0, 0, 0}; ///< conductor index, real part
    double k[3] = {0, 0, 0}; ///< conductor index, imaginary part
    bool coated = false; ///< under the material's dielectric coat
};

struct SynthMaterial {
    std::string name;
    double diffuse[3] = {0, 0, 0}; ///< diffuse albedo ρ
    double sigma = 0; ///< Oren–Nayar roughness (radians); 0 = Lambertian
    double on_a = 1, on_b = 0; ///< Oren–Nayar A and B of sigma
    bool coated = false; ///< diffuse under a dielectric coat of index coat_eta
    double coat_eta = 1.5;
    Lobe lobe[2];
    double sheen[3] = {0, 0, 0};
    double sheen_power = 5;
    double retro[3] = {0, 0, 0};
    double retro_power = 8;
};

// ---------------------------------------------------------------------------
// Lanes
//
// The per-bin arithmetic below is written once, as templates over T = double
// (one bin) or T = Double4 (four bins, one AVX2 register), so that both paths
// execute the same operations in the same order and round alike (GCC contracts
// a*b + c into one FMA in both). A comparison gives a bool or a lane mask and
// `c ? a : b` selects per lane in both (GCC vector extension); per-material
// choices stay ordinary branches, the same for every lane.
// Synth.GatherLanesEqualScalarEvaluation checks the lanes against synth_value.

using detail::Double4;
using detail::Int4;

/// v in every lane.
template <class T> T splat(double v);
template <> inline double splat<double>(double v) { return v; }
template <> inline Double4 splat<Double4>(double v) { return Double4{v, v, v, v}; }

inline double lane_sqrt(double x) { return std::sqrt(x); }
inline Double4 lane_sqrt(Double4 x) { return detail::sqrt4(x); }

/// std::max(a, b) and std::clamp(v, 0, 1) as selects, with the same results
/// (NaN included) as the std functions.
template <class T> inline T lane_max(T a, T b) { return a < b ? b : a; }
template <class T> inline T lane_clamp01(T v)
{
    return v < 0.0 ? splat<T>(0.0) : (1.0 < v ? splat<T>(1.0) : v);
}

/// Table entries for one bin (an int index) or four: one index per lane
/// (Int4), one index for all lanes (Same4: a broadcast) or four consecutive
/// indices (Run4: one load).
struct Same4 {
    int i;
};
struct Run4 {
    int first;
};
inline double lane_at(const double* a, int i) { return a[i]; }
inline Double4 lane_at(const double* a, Int4 i)
{
    return Double4{a[i[0]], a[i[1]], a[i[2]], a[i[3]]};
}
inline Double4 lane_at(const double* a, Same4 i) { return splat<Double4>(a[i.i]); }
inline Double4 lane_at(const double* a, Run4 i)
{
    Double4 v;
    std::memcpy(&v, a + i.first, sizeof v);
    return v;
}

// ---------------------------------------------------------------------------
// Physics

template <class T> T fresnel_dielectric(T cos_i, double eta)
{
    T c = lane_clamp01(cos_i);
    T g2 = eta * eta - 1.0 + c * c;
    // F = ½ a² (1 + b²) with a = (g-c)/(g+c), b = (c(g+c)-1)/(c(g-c)+1),
    // over one common denominator (one division instead of two).
    T g = lane_sqrt(g2);
    T gm = g - c, gp = g + c;
    T bn = c * gp - 1.0, bd = c * gm + 1.0;
    T f = 0.5 * gm * gm * (bd * bd + bn * bn) / (gp * gp * bd * bd);
    return g2 <= 0 ? splat<T>(1.0) : f; // total internal reflection
}

/// Unpolarised reflectance of a conductor with complex index n + ik.
double fresnel_conductor(double cos_i, double n, double k)
{
    double c = std::clamp(cos_i, 0.0, 1.0);
    double c2 = c * c, s2 = 1.0 - c2;
    double t0 = n * n - k * k - s2;
    double a2b2 = std::sqrt(t0 * t0 + 4.0 * n * n * k * k);
    double a = std::sqrt(std::max(0.0, 0.5 * (a2b2 + t0)));
    double rs = (a2b2 - 2.0 * a * c + c2) / (a2b2 + 2.0 * a * c + c2);
    double t1 = c2 * a2b2 + s2 * s2, t2 = 2.0 * a * c * s2;
    double rp = rs * (t1 - t2) / (t1 + t2);
    return std::clamp(0.5 * (rs + rp), 0.0, 1.0);
}

double ggx_d(double alpha, double cos_h)
{
    double a2 = alpha * alpha, c2 = cos_h * cos_h;
    double t = c2 * (a2 - 1.0) + 1.0;
    return a2 * kInvPi / (t * t);
}

/// Smith Λ of GGX for a direction with tan²θ = tan2.
template <class T> T smith_lambda(double alpha, T tan2)
{
    return 0.5 * (lane_sqrt(1.0 + alpha * alpha * tan2) - 1.0);
}

/// Fresnel of a lobe at cosθd, for each channel.
void lobe_fresnel(const Lobe& l, double cos_d, double f[3])
{
    if (l.kind == LobeKind::Conductor) {
        for (int c = 0; c < 3; ++c)
            f[c] = fresnel_conductor(cos_d, l.n[c], l.k[c]);
    } else {
        double v = fresnel_dielectric(cos_d, l.eta);
        f[0] = f[1] = f[2] = v;
    }
}

/// A direction in the local frame (z = normal), per lane.
template <class T> struct Dir {
    T x, y, z;
};

/// Angle-derived quantities of a direction pair in the local frame.
template <class T> struct Geometry {
    T cos_i, cos_o; ///< cosθi, cosθo (> 0 above the horizon)
    T on; ///< max(0, cos(φi - φo)) sin(max θ) tan(min θ), for Oren–Nayar
    T tan2_i, tan2_o; ///< tan²θi, tan²θo
};

/// The geometry of material m: the Oren–Nayar factor only for a rough diffuse
/// term (with on_b = 0 it adds an exact 0 above the horizon) and tan² only
/// for a material with a microfacet lobe (they stay 0 otherwise).
template <class T>
inline Geometry<T> make_geometry(const SynthMaterial& m, const Dir<T>& wi, const Dir<T>& wo)
{
    Geometry<T> g;
    g.cos_i = wi.z;
    g.cos_o = wo.z;
    g.on = g.tan2_i = g.tan2_o = splat<T>(0.0);
    if (m.on_b != 0) {
        // cos(φi - φo) sin(max θ) tan(min θ) = (wi.xy · wo.xy) / (sinθi sinθo) ·
        // sinθo sinθi / cosθi when θi ≤ θo: the sines cancel and the larger
        // cosine remains, so no square root is needed.
        T dxy = wi.x * wo.x + wi.y * wo.y;
        g.on = dxy > 0 ? dxy / lane_max(wi.z, wo.z) : splat<T>(0.0);
    }
    if (m.lobe[0].kind != LobeKind::None || m.lobe[1].kind != LobeKind::None) {
        T ci2 = wi.z * wi.z, co2 = wo.z * wo.z;
        T inv = 1.0 / (ci2 * co2);
        g.tan2_i = lane_max(splat<T>(0.0), 1.0 - ci2) * co2 * inv;
        g.tan2_o = lane_max(splat<T>(0.0), 1.0 - co2) * ci2 * inv;
    }
    return g;
}

/// wi and wo of Rusinkiewicz angles (φh = 0): wi = Ry(θh) d, wo = Ry(θh) d', with
/// d = (sinθd cosφd, sinθd sinφd, cosθd) and d' = (-dx, -dy, dz).
template <class T>
inline void dirs_from_trig(T sth, T cth, T std_, T ctd, T spd, T cpd, Dir<T>& wi, Dir<T>& wo)
{
    T dx = std_ * cpd, dy = std_ * spd, dz = ctd;
    wi = {cth * dx + sth * dz, dy, -sth * dx + cth * dz};
    wo = {-cth * dx + sth * dz, -dy, sth * dx + cth * dz};
}

/// Oren–Nayar A and B of roughness sigma (radians); (1, 0) is Lambertian.
inline void oren_nayar_ab(double sigma, double& a, double& b)
{
    double s2 = sigma * sigma;
    a = 1.0 - 0.5 * s2 / (s2 + 0.33);
    b = 0.45 * s2 / (s2 + 0.09);
}

/// Sheen and retro-reflection terms (1/sr) at cosθd, per channel.
inline void extra_terms(const SynthMaterial& m, double cos_d, double out[3])
{
    double p = m.sheen_power, q = m.retro_power;
    double vs = (p + 1) * (p + 2) / (8 * kPi) * std::pow(std::max(0.0, 1.0 - cos_d), p);
    double vr = (q + 2) / (8 * kPi) * std::pow(std::max(0.0, cos_d), q);
    for (int c = 0; c < 3; ++c)
        out[c] = m.sheen[c] * vs + m.retro[c] * vr;
}

/// The BRDF of `m` (1/sr) given the geometry, per lobe F (per channel) and D,
/// and the sheen + retro terms; entries of absent lobes are not read.
template <class T>
inline void eval_material(const SynthMaterial& m, const Geometry<T>& g, const T fres[2][3],
    const T dist[2], const T extra[3], T rgb[3])
{
    T t_coat = splat<T>(1.0);
    if (m.coated)
        t_coat = (1.0 - fresnel_dielectric(g.cos_i, m.coat_eta))
            * (1.0 - fresnel_dielectric(g.cos_o, m.coat_eta));
    T diff = kInvPi * (m.on_a + m.on_b * g.on) * t_coat;
    for (int c = 0; c < 3; ++c)
        rgb[c] = m.diffuse[c] * diff;
    for (int l = 0; l < 2; ++l) {
        const Lobe& lobe = m.lobe[l];
        if (lobe.kind == LobeKind::None)
            continue;
        // D G2 / (4 cosθi cosθo), G2 = 1 / (1 + Λi + Λo) height-correlated.
        T lam = smith_lambda(lobe.alpha, g.tan2_i) + smith_lambda(lobe.alpha, g.tan2_o);
        T s = dist[l] / ((1.0 + lam) * 4.0 * g.cos_i * g.cos_o);
        if (lobe.coated)
            s *= t_coat;
        for (int c = 0; c < 3; ++c)
            rgb[c] += lobe.weight[c] * fres[l][c] * s;
    }
    for (int c = 0; c < 3; ++c)
        rgb[c] += extra[c];
}

/// Full evaluation at a direction pair with F and D computed in place.
inline void eval_direct(const SynthMaterial& m, const Dir<double>& wi, const Dir<double>& wo,
    double cos_h, double cos_d, double rgb[3])
{
    double fres[2][3] = {{0, 0, 0}, {0, 0, 0}}, dist[2] = {0, 0};
    for (int l = 0; l < 2; ++l) {
        if (m.lobe[l].kind == LobeKind::None)
            continue;
        lobe_fresnel(m.lobe[l], cos_d, fres[l]);
        dist[l] = ggx_d(m.lobe[l].alpha, cos_h);
    }
    double extra[3];
    extra_terms(m, cos_d, extra);
    eval_material(m, make_geometry(m, wi, wo), fres, dist, extra, rgb);
}

// ---------------------------------------------------------------------------
// The catalogue

struct Colour {
    const char* name;
    double rgb[3];
};

// Linear Rec.709 albedos.
const Colour kColours[] = {
    {"white", {0.80, 0.80, 0.80}},
    {"red", {0.65, 0.06, 0.05}},
    {"blue", {0.05, 0.10, 0.60}},
    {"grey", {0.18, 0.18, 0.18}},
    {"green", {0.08, 0.45, 0.10}},
    {"yellow", {0.75, 0.60, 0.05}},
    {"black", {0.03, 0.03, 0.03}},
    {"orange", {0.80, 0.30, 0.04}},
    {"purple", {0.35, 0.08, 0.45}},
    {"teal", {0.04, 0.40, 0.38}},
    {"brown", {0.30, 0.15, 0.06}},
    {"pink", {0.80, 0.35, 0.40}},
};
constexpr int kNumColours = int(sizeof(kColours) / sizeof(kColours[0]));

struct Metal {
    const char* name;
    double n[3], k[3];
};

// Complex refractive indices at roughly 650 / 550 / 450 nm.
const Metal kMetals[] = {
    {"gold", {0.183, 0.421, 1.373}, {3.424, 2.346, 1.770}},
    {"silver", {0.159, 0.145, 0.135}, {3.929, 3.190, 2.381}},
    {"copper", {0.271, 0.677, 1.316}, {3.609, 2.625, 2.292}},
    {"aluminium", {1.657, 0.881, 0.521}, {9.224, 6.924, 4.706}},
    {"chrome", {3.107, 3.181, 2.323}, {3.331, 3.329, 3.135}},
};

struct Roughness {
    const char* name;
    double alpha;
};

const Roughness kMetalRoughness[] = {
    {"glossy", 0.12},
    {"rough", 0.30},
    {"mirror", 0.02},
    {"matte", 0.50},
    {"polished", 0.05},
};
const Roughness kPlasticRoughness[] = {
    {"glossy", 0.08},
    {"rough", 0.35},
    {"polished", 0.03},
    {"satin", 0.18},
};

void set_rgb(double dst[3], const double src[3], double scale = 1.0)
{
    for (int c = 0; c < 3; ++c)
        dst[c] = src[c] * scale;
}

Lobe dielectric_lobe(double alpha, double eta = 1.5, double weight = 1.0)
{
    Lobe l;
    l.kind = LobeKind::Dielectric;
    l.alpha = alpha;
    l.eta = eta;
    l.weight[0] = l.weight[1] = l.weight[2] = weight;
    return l;
}

Lobe conductor_lobe(const Metal& metal, double alpha, double weight = 1.0)
{
    Lobe l;
    l.kind = LobeKind::Conductor;
    l.alpha = alpha;
    set_rgb(l.n, metal.n);
    set_rgb(l.k, metal.k);
    l.weight[0] = l.weight[1] = l.weight[2] = weight;
    return l;
}

std::vector<SynthMaterial> family_metal()
{
    std::vector<SynthMaterial> v;
    for (int i = 0; i < 25; ++i) {
        const Metal& metal = kMetals[i % 5];
        const Roughness& r = kMetalRoughness[(i % 5 + i / 5) % 5];
        SynthMaterial m;
        m.name = std::string("synth-") + metal.name + "-" + r.name;
        m.lobe[0] = conductor_lobe(metal, r.alpha);
        v.push_back(m);
    }
    return v;
}

std::vector<SynthMaterial> family_plastic()
{
    std::vector<SynthMaterial> v;
    for (int i = 0; i < 24; ++i) {
        const Colour& col = kColours[i % 6 + (i / 12) * 6];
        const Roughness& r = kPlasticRoughness[(i + i / 6) % 4];
        SynthMaterial m;
        m.name = std::string("synth-plastic-") + col.name + "-" + r.name;
        set_rgb(m.diffuse, col.rgb);
        m.coated = true;
        m.lobe[0] = dielectric_lobe(r.alpha);
        v.push_back(m);
    }
    return v;
}

std::vector<SynthMaterial> family_diffuse()
{
    std::vector<SynthMaterial> v;
    for (int i = 0; i < kNumColours; ++i) {
        SynthMaterial m;
        m.name = std::string("synth-diffuse-") + kColours[i].name;
        set_rgb(m.diffuse, kColours[i].rgb);
        v.push_back(m);
    }
    return v;
}

std::vector<SynthMaterial> family_rough_diffuse()
{
    std::vector<SynthMaterial> v;
    const struct {
        const char* name;
        double sigma;
    } rough[] = {{"20deg", 20 * kPi / 180}, {"40deg", 40 * kPi / 180}};
    for (int i = 0; i < 12; ++i) {
        const Colour& col = kColours[(i * 5 + 3) % kNumColours];
        SynthMaterial m;
        m.name = std::string("synth-rough-diffuse-") + col.name + "-" + rough[i % 2].name;
        set_rgb(m.diffuse, col.rgb);
        m.sigma = rough[i % 2].sigma;
        oren_nayar_ab(m.sigma, m.on_a, m.on_b);
        v.push_back(m);
    }
    return v;
}

std::vector<SynthMaterial> family_paint()
{
    std::vector<SynthMaterial> v;
    for (int i = 0; i < 15; ++i) {
        const Colour& col = kColours[(i * 7 + 1 + i / 12) % kNumColours];
        SynthMaterial m;
        set_rgb(m.diffuse, col.rgb);
        m.coated = true;
        switch (i % 3) {
        case 0: // gloss paint: sharp coat reflection plus a haze lobe
            m.name = std::string("synth-paint-") + col.name;
            m.lobe[0] = dielectric_lobe(0.04, 1.5, 0.7);
            m.lobe[1] = dielectric_lobe(0.20, 1.5, 0.3);
            break;
        case 1: // phenolic: two broader lobes of a harder resin
            m.name = std::string("synth-phenolic-") + col.name;
            set_rgb(m.diffuse, col.rgb, 0.6);
            m.coat_eta = 1.6;
            m.lobe[0] = dielectric_lobe(0.07, 1.6, 0.5);
            m.lobe[1] = dielectric_lobe(0.30, 1.6, 0.5);
            break;
        default: { // metallic paint: aluminium flakes and pigment under a clear coat
            m.name = std::string("synth-metallic-paint-") + col.name;
            set_rgb(m.diffuse, col.rgb, 0.5);
            m.lobe[0] = dielectric_lobe(0.03);
            m.lobe[1] = conductor_lobe(kMetals[3], 0.25, 0.4);
            for (int c = 0; c < 3; ++c)
                m.lobe[1].weight[c] = 0.4 * (0.3 + 0.7 * col.rgb[c] / 0.8);
            m.lobe[1].coated = true;
            break;
        }
        }
        v.push_back(m);
    }
    return v;
}

std::vector<SynthMaterial> family_fabric()
{
    std::vector<SynthMaterial> v;
    for (int i = 0; i < 12; ++i) {
        const Colour& col = kColours[(i * 5 + 2) % kNumColours];
        SynthMaterial m;
        if (i % 2 == 0) { // velvet: strong grazing sheen and some retro-reflection
            m.name = std::string("synth-velvet-") + col.name;
            set_rgb(m.diffuse, col.rgb, 0.6);
            for (int c = 0; c < 3; ++c)
                m.sheen[c] = 0.25 * (0.5 + 0.5 * col.rgb[c] / 0.8);
            m.sheen_power = 4;
            m.retro[0] = m.retro[1] = m.retro[2] = 0.1;
            m.retro_power = 6;
        } else { // woven cloth: weak whitish sheen, broad retro-reflection
            m.name = std::string("synth-cloth-") + col.name;
            set_rgb(m.diffuse, col.rgb, 0.8);
            m.sheen[0] = m.sheen[1] = m.sheen[2] = 0.12;
            m.sheen_power = 6;
            m.retro[0] = m.retro[1] = m.retro[2] = 0.08;
            m.retro_power = 3;
        }
        v.push_back(m);
    }
    return v;
}

/// The 100 materials, families interleaved round-robin so that the first N of
/// the list cover every family for N ≥ 6 (and most for smaller N).
const std::vector<SynthMaterial>& catalogue()
{
    static const std::vector<SynthMaterial> all = [] {
        std::vector<std::vector<SynthMaterial>> fam = {family_metal(), family_plastic(),
            family_diffuse(), family_paint(), family_rough_diffuse(), family_fabric()};
        std::vector<SynthMaterial> out;
        for (std::size_t round = 0; out.size() < kSynthMaterials; ++round)
            for (auto& f : fam)
                if (round < f.size())
                    out.push_back(f[round]);
        out.resize(kSynthMaterials);
        return out;
    }();
    return all;
}

// ---------------------------------------------------------------------------
// Bulk evaluation at bin centres

/// Per-material tables at the bin centres: F(θd) and D(θh) of each lobe, and
/// the sheen + retro-reflection terms, which depend on θd only.
struct MaterialTables {
    double fres[2][3][kMerlThetaD]; ///< lobe, channel, θd
    double dist[2][kMerlThetaH]; ///< lobe, θh
    double extra[3][kMerlThetaD]; ///< channel, θd
};

void build_tables(const SynthMaterial& m, MaterialTables& t)
{
    const detail::BinTrig<double>& trig = detail::bin_trig<double>();
    std::memset(&t, 0, sizeof t);
    for (int l = 0; l < 2; ++l) {
        if (m.lobe[l].kind == LobeKind::None)
            continue;
        for (int j = 0; j < kMerlThetaD; ++j) {
            double f[3];
            lobe_fresnel(m.lobe[l], trig.ctd[j], f);
            for (int c = 0; c < 3; ++c)
                t.fres[l][c][j] = f[c];
        }
        for (int i = 0; i < kMerlThetaH; ++i)
            t.dist[l][i] = ggx_d(m.lobe[l].alpha, trig.cth[i]);
    }
    for (int j = 0; j < kMerlThetaD; ++j) {
        double e[3];
        extra_terms(m, trig.ctd[j], e);
        for (int c = 0; c < 3; ++c)
            t.extra[c][j] = e[c];
    }
}

/// Values of material m (1/sr) at the bins whose indices (θh, θd, φd) are
/// i, j, k: one bin (T = double, int indices) or four (T = Double4, indices as
/// lane_at takes them); -1 below the horizon. The same arithmetic as
/// synth_value, with the angle functions and the θh- and θd-only factors
/// looked up instead of recomputed.
template <class T, class I, class K>
inline void bin_values(const SynthMaterial& m, const MaterialTables& t,
    const detail::BinTrig<double>& trig, I i, I j, K k, T rgb[3])
{
    Dir<T> wi, wo;
    dirs_from_trig(lane_at(trig.sth, i), lane_at(trig.cth, i), lane_at(trig.std_, j),
        lane_at(trig.ctd, j), lane_at(trig.spd, k), lane_at(trig.cpd, k), wi, wo);
    T fres[2][3], dist[2];
    for (int l = 0; l < 2; ++l) {
        if (m.lobe[l].kind == LobeKind::None)
            continue;
        dist[l] = lane_at(t.dist[l], i);
        for (int c = 0; c < 3; ++c)
            fres[l][c] = lane_at(t.fres[l][c], j);
    }
    T extra[3];
    for (int c = 0; c < 3; ++c)
        extra[c] = lane_at(t.extra[c], j);
    eval_material(m, make_geometry(m, wi, wo), fres, dist, extra, rgb);
    // Below the horizon the arithmetic above may divide by zero; the lanes
    // are replaced here.
    auto below = (wi.z <= 0) | (wo.z <= 0);
    for (int c = 0; c < 3; ++c)
        rgb[c] = below ? splat<T>(-1.0) : rgb[c];
}

/// Values of material m at bins[0..n): out[c·n + k], -1 below the horizon.
/// Four bins at a time in AVX2 lanes, the last n % 4 one by one; both give
/// the same values (tests/unit/test_synth.cpp compares them bit for bit).
void gather_bins(const SynthMaterial& m, const MaterialTables& t, const uint32_t* bins,
    std::size_t n, float* out)
{
    constexpr uint32_t kThetaDPhiD = kMerlThetaD * kMerlPhiD;
    const detail::BinTrig<double>& trig = detail::bin_trig<double>();
    std::size_t q = 0;
    for (; q + 4 <= n; q += 4) {
        detail::Uint4 b = detail::load4(bins + q);
        Double4 rgb[3];
        uint32_t b0 = b[0], k0 = b0 % kMerlPhiD;
        const detail::Uint4 step = {0, 1, 2, 3};
        if (detail::all4(b == b0 + step) && k0 + 3 < kMerlPhiD) {
            // Four neighbours along φd (the common case of sorted bin lists):
            // θh and θd are the same in every lane.
            uint32_t row = b0 / kMerlPhiD;
            Same4 i{int(row / kMerlThetaD)}, j{int(row % kMerlThetaD)};
            bin_values(m, t, trig, i, j, Run4{int(k0)}, rgb);
        } else {
            Int4 k = Int4(b % kMerlPhiD), j = Int4(b / kMerlPhiD % kMerlThetaD);
            Int4 i = Int4(b / kThetaDPhiD);
            bin_values(m, t, trig, i, j, k, rgb);
        }
        for (int c = 0; c < 3; ++c)
            detail::store4(out + std::size_t(c) * n + q, rgb[c]);
    }
    for (; q < n; ++q) {
        uint32_t b = bins[q];
        int k = int(b % kMerlPhiD), j = int(b / kMerlPhiD % kMerlThetaD);
        int i = int(b / kThetaDPhiD);
        double rgb[3];
        bin_values(m, t, trig, i, j, k, rgb);
        for (int c = 0; c < 3; ++c)
            out[std::size_t(c) * n + q] = float(rgb[c]);
    }
}

class SynthBasis final : public Basis {
public:
    explicit SynthBasis(int count)
    {
        const auto& all = catalogue();
        m_tables.resize(std::size_t(count));
        Digest d;
        d.update(std::string(kSynthVersion));
        d.update_int(count);
        for (int i = 0; i < count; ++i) {
            m_names.push_back(all[std::size_t(i)].name);
            d.update(m_names.back());
            build_tables(all[std::size_t(i)], m_tables[std::size_t(i)]);
        }
        m_digest = d.hex();
        m_source = "builtin:synth:count=" + std::to_string(count);
    }

    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        if (!check_material(m, error))
            return false;
        for (std::size_t q = 0; q < nbins; ++q) {
            if (bins[q] >= kMerlBins) {
                error = "Basis::gather: bin " + std::to_string(bins[q]) + " out of range";
                return false;
            }
        }
        gather_bins(catalogue()[m], m_tables[m], bins, nbins, out);
        return true;
    }

private:
    std::vector<MaterialTables> m_tables;
};

bool valid_index(int index, int count)
{
    return count >= 1 && count <= kSynthMaterials && index >= 0 && index < count;
}

} // namespace

std::shared_ptr<Basis> open_builtin_basis(const std::string& spec, std::string& error)
{
    int count = kSynthMaterials;
    if (spec == "builtin:synth") {
        // default count
    } else if (spec.compare(0, 20, "builtin:synth:count=") == 0) {
        const std::string num = spec.substr(20);
        char* end = nullptr;
        errno = 0;
        long v = std::strtol(num.c_str(), &end, 10);
        if (num.empty() || *end || errno || v < 1 || v > kSynthMaterials) {
            error = "Basis::open \"" + spec + "\": count must be an integer in 1.."
                + std::to_string(kSynthMaterials) + ", got \"" + num + "\"";
            return nullptr;
        }
        count = int(v);
    } else {
        error = "Basis::open \"" + spec
            + "\": unknown builtin basis (known: builtin:synth, "
              "builtin:synth:count=N)";
        return nullptr;
    }
    return std::make_shared<SynthBasis>(count);
}

std::vector<std::string> synth_material_names(int count)
{
    std::vector<std::string> names;
    count = std::clamp(count, 0, kSynthMaterials);
    for (int i = 0; i < count; ++i)
        names.push_back(catalogue()[std::size_t(i)].name);
    return names;
}

double synth_value(int index, int count, int c, double theta_h, double theta_d, double phi_d)
{
    if (!valid_index(index, count) || c < 0 || c > 2)
        return -1.0;
    Dir<double> wi, wo;
    dirs_from_trig(std::sin(theta_h), std::cos(theta_h), std::sin(theta_d), std::cos(theta_d),
        std::sin(phi_d), std::cos(phi_d), wi, wo);
    if (wi.z <= 0 || wo.z <= 0)
        return -1.0;
    double rgb[3];
    eval_direct(catalogue()[std::size_t(index)], wi, wo, std::cos(theta_h), std::cos(theta_d), rgb);
    return rgb[c];
}

bool synth_eval(int index, int count, const Vec3& wi_in, const Vec3& wo_in, double rgb[3])
{
    rgb[0] = rgb[1] = rgb[2] = -1.0;
    if (!valid_index(index, count))
        return false;
    Vec3 wi = normalize(wi_in), wo = normalize(wo_in);
    if (wi.z <= 0 || wo.z <= 0)
        return false;
    Vec3 h = normalize(wi + wo);
    eval_direct(catalogue()[std::size_t(index)], {wi.x, wi.y, wi.z}, {wo.x, wo.y, wo.z}, h.z,
        std::clamp(dot(wi, h), 0.0, 1.0), rgb);
    return true;
}

bool write_synth_basis(const std::string& dir, int count, std::string& error,
    void (*progress)(int done, int total, void* user), void* user)
{
    if (count < 1 || count > kSynthMaterials) {
        error = "write_synth_basis \"" + dir + "\": count must be in 1.."
            + std::to_string(kSynthMaterials) + ", got " + std::to_string(count);
        return false;
    }
    if (dir.empty()) {
        error = "write_synth_basis: empty directory name";
        return false;
    }
    if (mkdir(dir.c_str(), 0777) != 0 && errno != EEXIST) {
        error
            = "write_synth_basis \"" + dir + "\": cannot create directory: " + std::strerror(errno);
        return false;
    }
    struct stat st;
    if (stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
        error = "write_synth_basis \"" + dir + "\": not a directory";
        return false;
    }

    // Each worker holds one double table (35 MB) and one float block.
    std::atomic<bool> failed{false};
    std::mutex mutex;
    int done = 0;
    std::string first_error;
    struct Scratch {
        MerlTable table;
        std::vector<uint32_t> bins;
        std::vector<float> vals;
        MaterialTables tabs;
    };
    constexpr std::size_t kBlock = 4096;
    std::vector<Scratch> scratch(std::size_t(detail::worker_count(std::size_t(count), 0)));
    detail::parallel_for_each(std::size_t(count), 0, [&](std::size_t m, int worker) {
        if (failed)
            return;
        auto& [table, bins, vals, tabs] = scratch[std::size_t(worker)];
        table.rgb.resize(3 * kMerlBins);
        bins.resize(kBlock);
        vals.resize(3 * kBlock);
        const SynthMaterial& mat = catalogue()[m];
        build_tables(mat, tabs);
        std::size_t missing = 0;
        for (std::size_t b0 = 0; b0 < kMerlBins; b0 += kBlock) {
            std::size_t n = std::min(kBlock, kMerlBins - b0);
            for (std::size_t q = 0; q < n; ++q)
                bins[q] = uint32_t(b0 + q);
            gather_bins(mat, tabs, bins.data(), n, vals.data());
            // The file holds the float values the procedural basis
            // gathers, so both agree bin for bin.
            for (int c = 0; c < 3; ++c)
                for (std::size_t q = 0; q < n; ++q) {
                    double v = vals[std::size_t(c) * n + q];
                    table.rgb[std::size_t(c) * kMerlBins + b0 + q] = v < 0 ? -1.0 : v;
                    missing += v < 0;
                }
        }
        table.name = mat.name;
        table.missing = missing;
        std::string err;
        bool ok = write_merl(dir + "/" + mat.name + ".binary", table, err);
        std::lock_guard<std::mutex> lock(mutex);
        if (!ok) {
            if (!failed.exchange(true))
                first_error = "write_synth_basis: " + err;
            return;
        }
        ++done;
        if (progress)
            progress(done, count, user);
    });
    if (failed) {
        error = first_error;
        return false;
    }
    return true;
}

} // namespace merlfit
