// MERL bins of lights: the bin of a (light direction, pixel normal) pair
// for the walk of render_pairs.cpp, from the light's precomputed half vector
// and θd, with the reference index formulas' edges compared exactly (a
// polynomial or tabulated guess, then comparisons), and a vectorised batch of
// them, four lights at a time, for the lights of one pixel.

#include "render_pairs.h"

#include <merlfit/merl.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#define MERLFIT_LIGHT_BINS_AVX2 1
#endif

namespace merlfit {
namespace detail {

namespace {

// Bin edges of the reference index formulas as comparisons, so a bin needs
// only a close polynomial guess and exact comparisons: θh edge k is (k/90)²·π/2 (compared through
// cos), θd edge k is k° (through tan of the half-vector ratio |wi−wo|/|wi+wo|), φd edge k is k°
// (through the sign of a cross product).
struct BinEdges {
    double cos_h[kMerlThetaH + 1];
    double tan_d[kMerlThetaD + 1];
    double cs_p[kMerlPhiD + 1][2];
    BinEdges()
    {
        for (int k = 0; k <= kMerlThetaH; ++k) {
            double u = double(k) / kMerlThetaH;
            cos_h[k] = std::cos(u * u * kPi / 2);
        }
        for (int k = 0; k <= kMerlThetaD; ++k)
            tan_d[k] = k == kMerlThetaD ? HUGE_VAL : std::tan(k * (kPi / 2) / kMerlThetaD);
        for (int k = 0; k <= kMerlPhiD; ++k) {
            cs_p[k][0] = std::cos(k * kPi / kMerlPhiD);
            cs_p[k][1] = std::sin(k * kPi / kMerlPhiD);
        }
    }
};
const BinEdges kEdges;

// acos on [0, 1], |error| ≤ 2e-8 (Abramowitz & Stegun 4.4.46).
inline double acos01(double x)
{
    double p = -0.0012624911;
    for (double a : {0.0066700901, -0.0170881256, 0.0308918810, -0.0501743046, 0.0889789874,
             -0.2145988016, 1.5707963050})
        p = p * x + a;
    return std::sqrt(1.0 - x) * p;
}

// atan on [0, 1], |error| ≤ 2e-8 (Abramowitz & Stegun 4.4.49).
inline double atan01(double t)
{
    double t2 = t * t, p = 0.0028662257;
    for (double a : {-0.0161657367, 0.0429096138, -0.0752896400, 0.1065626393, -0.1420889944,
             0.1999355085, -0.3333314528, 1.0})
        p = p * t2 + a;
    return t * p;
}

// atan2(y, x) for y ≥ 0 (an angle in [0, π]).
inline double atan_upper(double y, double x)
{
    double ax = std::abs(x);
    double a = y <= ax ? (ax > 0 ? atan01(y / ax) : 0.0) : kPi / 2 - atan01(ax / y);
    return x < 0 ? kPi - a : a;
}

// θd index from |wi + wo| and |wi − wo| (θd = atan(ld / ls)): largest k
// with tan(k°)·ls ≤ ld.
inline int theta_d_bin(double ls, double ld)
{
    double td = ls > 0 ? atan_upper(ld, ls) : kPi / 2;
    int kd = std::clamp(int(td * (kMerlThetaD / (kPi / 2))), 0, kMerlThetaD - 1);
    while (kd + 1 < kMerlThetaD && kEdges.tan_d[kd + 1] * ls <= ld)
        ++kd;
    while (kd > 0 && kEdges.tan_d[kd] * ls > ld)
        --kd;
    return kd;
}

// First guesses of a bin index from a table, for the exact comparisons that
// follow (they end at the same index from any start, so a guess only saves
// steps): cheaper than the polynomial inverse trigonometry they replace.

// φd: the pseudo-angle p = y / (|x| + y) (2 − p for x < 0), monotone in the
// angle of (x, y), y ≥ 0, in [0, 2]; dθ/dp ≤ 2, so a cell of 1/256 spans
// less than 1° and the guess is at most one bin low.
struct PhiGuess {
    static constexpr int kCells = 512;
    int32_t first[kCells + 1];
    PhiGuess()
    {
        for (int c = 0; c <= kCells; ++c) {
            const double p = 2.0 * c / kCells;
            const double angle = p <= 1 ? std::atan2(p, 1 - p) : kPi - std::atan2(2 - p, p - 1);
            // The bin of the cell's lower end, rounded down (never above it).
            first[c] = int32_t(std::clamp(int(angle * (kMerlPhiD / kPi) * (1 - 1e-9)), 0,
                kMerlPhiD - 1));
        }
    }
    int guess(double x, double y) const
    {
        const double ax = std::abs(x), p = y / (ax + y);
        const double q = x < 0 ? 2 - p : p;
        return q >= 0 && q <= 2 ? first[int(q * (kCells / 2))] : 0;
    }
};
const PhiGuess kPhiGuess;

// φd index of the half-frame coordinates (x, y) of wi − wo, folded into [0, π).
inline int phi_d_bin(double x, double y)
{
    if (y < 0 || (y == 0 && x < 0)) {
        x = -x;
        y = -y;
    }
    if (x == 0 && y == 0)
        return 0; // wi = wo: φd = atan2(0, 0) = 0
    // Largest k with angle(x, y) ≥ k°: cross(edge k, (x, y)) ≥ 0.
    int kp = kPhiGuess.guess(x, y);
    auto above = [&](int k) { return kEdges.cs_p[k][0] * y - kEdges.cs_p[k][1] * x >= 0; };
    // The guess is the bin or one below: one step without a branch (a
    // branch here would be mispredicted for a fifth of the lights), and the
    // loops only as a guard.
    kp = std::min(kp + int(above(kp + 1)), kMerlPhiD - 1);
    while (kp + 1 < kMerlPhiD && above(kp + 1))
        ++kp;
    while (kp > 0 && !above(kp))
        --kp;
    return kp;
}

// θh edges as squared chord lengths |n − h|² = 4 sin²(θ/2), increasing.
struct ChordEdges {
    double s2[kMerlThetaH + 1];
    ChordEdges()
    {
        for (int k = 0; k <= kMerlThetaH; ++k) {
            double u = double(k) / kMerlThetaH, s = std::sin(u * u * kPi / 4);
            s2[k] = 4 * s * s;
        }
    }
};
const ChordEdges kChords;

// Below this |n − h|² (θh < 1e-3) the float half frame of a light is too
// coarse for φd: such pairs take fast_bin.
constexpr double kExactChord2 = 1e-6;

// θh from s² = |n − h|² ≥ kExactChord2: cells of 1/32 of a binary order of
// magnitude of s² (read off its float bits). The θh index grows at most as
// (s²)^(1/4), so a cell spans a factor 1.022^(1/4) of it: at most one bin
// above its guess.
struct ChordGuess {
    static constexpr int kMantissaBits = 5;
    static constexpr int kShift = 23 - kMantissaBits;
    uint32_t base; ///< float bits of the smallest s² covered, shifted
    std::vector<int32_t> first; ///< θh index of each cell's lower end
    static uint32_t key(double s2)
    {
        const float f = float(s2);
        uint32_t bits;
        std::memcpy(&bits, &f, sizeof bits);
        return bits >> kShift;
    }
    ChordGuess()
    {
        base = key(kExactChord2 * 0.5);
        const uint32_t top = key(4.5);
        first.resize(top - base + 1);
        for (uint32_t c = base; c <= top; ++c) {
            uint32_t bits = c << kShift;
            float lo;
            std::memcpy(&lo, &bits, sizeof lo);
            int k = 0;
            while (k + 1 < kMerlThetaH && kChords.s2[k + 1] <= double(lo))
                ++k;
            first[c - base] = int32_t(k);
        }
    }
    int guess(double s2) const
    {
        const uint32_t c = key(s2);
        return c < base ? 0 : first[std::min<std::size_t>(c - base, first.size() - 1)];
    }
};

const ChordGuess kChordGuess;

} // namespace

void make_light(const Vec3& dir, CellLight& li)
{
    // Everything from the float direction the walk reads, so the light's
    // bins are those of that direction.
    store3(li.d, dir);
    const Vec3 d = normalize(load3(li.d));
    Vec3 sum = d + kViewDirection, dif = d - kViewDirection;
    double ls = length(sum), ld = length(dif);
    Vec3 h = ls > 0 ? (1.0 / ls) * sum : Vec3{0, 0, 1};
    store3(li.h, h);
    li.kd = theta_d_bin(ls, ld);
}

uint32_t light_bin(
    const CellLight& li, const Vec3& n, const Vec3& t, const Vec3& b, const Vec3& wo_local)
{
    const Vec3 h = load3(li.h), d = load3(li.d);
    const Vec3 dh = n - h;
    const double s2 = dot(dh, dh);
    if (s2 < kExactChord2)
        return fast_bin(normalize(Vec3{dot(d, t), dot(d, b), dot(d, n)}), wo_local);
    // θh: a guess from the table, then exact comparisons of s².
    int kh = kChordGuess.guess(s2);
    kh = std::min(kh + int(kChords.s2[kh + 1] <= s2), kMerlThetaH - 1); // as for φd
    while (kh + 1 < kMerlThetaH && kChords.s2[kh + 1] <= s2)
        ++kh;
    while (kh > 0 && kChords.s2[kh] > s2)
        --kh;
    // n·e and n·c from h and d (fewer bytes per light than storing e and c).
    const double x = dot(h, d) * dot(n, h) - dot(n, d);
    const double y = dot(n, cross(h, d));
    return merl_bin_index(kh, li.kd, phi_d_bin(x, y));
}

// MERL bin of a pair of unit local directions, as merl_bin computes it (the
// half frame is built algebraically; results agree up to rounding at edges).
uint32_t fast_bin(const Vec3& wi, const Vec3& wo)
{
    Vec3 sum = wi + wo, dif = wi - wo;
    double ls = length(sum), ld = length(dif);
    Vec3 h = ls > 0 ? (1.0 / ls) * sum : Vec3{0, 0, 1};
    // θh: largest k with cos(edge k) ≥ h.z, i.e. θh ≥ edge k; a close guess
    // from a polynomial acos, then exact comparisons (rarely more than one).
    double th = h.z >= 0 ? acos01(h.z) : std::acos(std::max(-1.0, h.z));
    int kh = std::clamp(int(std::sqrt(th / (kPi / 2)) * kMerlThetaH), 0, kMerlThetaH - 1);
    while (kh + 1 < kMerlThetaH && kEdges.cos_h[kh + 1] >= h.z)
        ++kh;
    while (kh > 0 && kEdges.cos_h[kh] < h.z)
        --kh;
    int kd = theta_d_bin(ls, ld);
    // φd: angle of (x, y) of wi − wo in the half frame, folded into [0, π].
    double s = std::sqrt(h.x * h.x + h.y * h.y);
    double cp = 1, sp = 0;
    if (s > 0) {
        cp = h.x / s;
        sp = h.y / s;
    }
    double x1 = cp * dif.x + sp * dif.y;
    double y = -sp * dif.x + cp * dif.y;
    double x = h.z * x1 - s * dif.z; // cos θh = h.z, sin θh = s
    return merl_bin_index(kh, kd, phi_d_bin(x, y));
}


#ifdef MERLFIT_LIGHT_BINS_AVX2
namespace {

// light_bin of four lights, lane by lane the same steps: the guesses from
// the tables, then two steps up from one below the guess without branches
// (a guess is within one bin of the answer, see the tables), lanes of
// θh < 1e-3 through fast_bin as light_bin does.
void light_bins4(const CellLight* const li[4], const Vec3& n, const Vec3& t, const Vec3& b,
    const Vec3& wo_local, uint32_t out[4])
{
    auto lanes = [&](auto get) {
        return _mm256_cvtps_pd(_mm_setr_ps(get(li[0]), get(li[1]), get(li[2]), get(li[3])));
    };
    const __m256d hx = lanes([](const CellLight* l) { return l->h[0]; });
    const __m256d hy = lanes([](const CellLight* l) { return l->h[1]; });
    const __m256d hz = lanes([](const CellLight* l) { return l->h[2]; });
    const __m256d dx = lanes([](const CellLight* l) { return l->d[0]; });
    const __m256d dy = lanes([](const CellLight* l) { return l->d[1]; });
    const __m256d dz = lanes([](const CellLight* l) { return l->d[2]; });
    const __m256d nx = _mm256_set1_pd(n.x), ny = _mm256_set1_pd(n.y), nz = _mm256_set1_pd(n.z);
    auto dot3 = [](__m256d ax, __m256d ay, __m256d az, __m256d bx, __m256d by, __m256d bz) {
        return _mm256_fmadd_pd(az, bz, _mm256_fmadd_pd(ay, by, _mm256_mul_pd(ax, bx)));
    };
    const __m256i one = _mm256_set1_epi64x(1);
    // One step up: k + 1 where edge(k + 1) is reached, at most `top`.
    auto step = [&](__m256i k, __m256d reached, __m256i top) {
        k = _mm256_sub_epi64(k, _mm256_castpd_si256(reached)); // a true lane is −1
        return _mm256_blendv_epi8(k, top, _mm256_cmpgt_epi64(k, top));
    };
    // Table reads lane by lane: faster here than the gather instructions
    // (microcoded on CPUs with the gather data-sampling mitigation).
    auto read_pd = [](const double* table, __m256i at) {
        alignas(32) int64_t i[4];
        _mm256_store_si256(reinterpret_cast<__m256i*>(i), at);
        return _mm256_setr_pd(table[i[0]], table[i[1]], table[i[2]], table[i[3]]);
    };
    auto read_epi32 = [](const int32_t* table, __m128i at) {
        alignas(16) int32_t i[4];
        _mm_store_si128(reinterpret_cast<__m128i*>(i), at);
        return _mm_setr_epi32(table[i[0]], table[i[1]], table[i[2]], table[i[3]]);
    };
    auto below_guess = [&](__m128i guess) {
        return _mm256_max_epi32(_mm256_sub_epi64(_mm256_cvtepi32_epi64(guess), one),
            _mm256_setzero_si256()); // lanes are 0..180: max of the halves is the max
    };

    // θh from s² = |n − h|².
    const __m256d ex = _mm256_sub_pd(nx, hx), ey = _mm256_sub_pd(ny, hy), ez = _mm256_sub_pd(nz, hz);
    const __m256d s2 = dot3(ex, ey, ez, ex, ey, ez);
    const int tiny = _mm256_movemask_pd(_mm256_cmp_pd(s2, _mm256_set1_pd(kExactChord2), _CMP_LT_OQ));
    __m128i key = _mm_srli_epi32(_mm_castps_si128(_mm256_cvtpd_ps(s2)), ChordGuess::kShift);
    key = _mm_min_epi32(_mm_max_epi32(_mm_sub_epi32(key, _mm_set1_epi32(int(kChordGuess.base))),
                            _mm_setzero_si128()),
        _mm_set1_epi32(int(kChordGuess.first.size()) - 1));
    __m256i kh = below_guess(read_epi32(kChordGuess.first.data(), key));
    const __m256i top_h = _mm256_set1_epi64x(kMerlThetaH - 1);
    for (int s = 0; s < 2; ++s) {
        const __m256d edge = read_pd(kChords.s2 + 1, kh);
        kh = step(kh, _mm256_cmp_pd(edge, s2, _CMP_LE_OQ), top_h);
    }

    // φd from the half-frame coordinates x = (h·d)(n·h) − n·d, y = n·(h × d),
    // folded into the upper half plane.
    const __m256d hd = dot3(hx, hy, hz, dx, dy, dz), nh = dot3(nx, ny, nz, hx, hy, hz);
    const __m256d nd = dot3(nx, ny, nz, dx, dy, dz);
    __m256d x = _mm256_fmsub_pd(hd, nh, nd);
    const __m256d cx = _mm256_fmsub_pd(hy, dz, _mm256_mul_pd(hz, dy));
    const __m256d cy = _mm256_fmsub_pd(hz, dx, _mm256_mul_pd(hx, dz));
    const __m256d cz = _mm256_fmsub_pd(hx, dy, _mm256_mul_pd(hy, dx));
    __m256d y = dot3(nx, ny, nz, cx, cy, cz);
    const __m256d zero = _mm256_setzero_pd();
    const __m256d flip = _mm256_or_pd(_mm256_cmp_pd(y, zero, _CMP_LT_OQ),
        _mm256_and_pd(_mm256_cmp_pd(y, zero, _CMP_EQ_OQ), _mm256_cmp_pd(x, zero, _CMP_LT_OQ)));
    const __m256d sign = _mm256_set1_pd(-0.0);
    x = _mm256_xor_pd(x, _mm256_and_pd(flip, sign));
    y = _mm256_xor_pd(y, _mm256_and_pd(flip, sign));
    const __m256d origin
        = _mm256_and_pd(_mm256_cmp_pd(x, zero, _CMP_EQ_OQ), _mm256_cmp_pd(y, zero, _CMP_EQ_OQ));
    const __m256d p = _mm256_div_pd(y, _mm256_add_pd(_mm256_andnot_pd(sign, x), y));
    __m256d q = _mm256_blendv_pd(p, _mm256_sub_pd(_mm256_set1_pd(2.0), p), _mm256_cmp_pd(x, zero, _CMP_LT_OQ));
    // NaN (at the origin) and anything outside [0, 2] look up cell 0.
    const __m256d valid = _mm256_and_pd(_mm256_cmp_pd(q, zero, _CMP_GE_OQ),
        _mm256_cmp_pd(q, _mm256_set1_pd(2.0), _CMP_LE_OQ));
    q = _mm256_and_pd(valid, q);
    const __m128i cell = _mm256_cvttpd_epi32(_mm256_mul_pd(q, _mm256_set1_pd(PhiGuess::kCells / 2)));
    __m256i kp = below_guess(read_epi32(kPhiGuess.first, cell));
    const __m256i top_p = _mm256_set1_epi64x(kMerlPhiD - 1);
    const __m256i two = _mm256_set1_epi64x(2);
    for (int s = 0; s < 2; ++s) {
        // Edge k + 1 is reached when cross(edge, (x, y)) ≥ 0.
        const __m256i at = _mm256_mul_epu32(_mm256_add_epi64(kp, one), two);
        const __m256d ec = read_pd(&kEdges.cs_p[0][0], at);
        const __m256d es = read_pd(&kEdges.cs_p[0][1], at);
        const __m256d cross_z = _mm256_fmsub_pd(ec, y, _mm256_mul_pd(es, x));
        kp = step(kp, _mm256_cmp_pd(cross_z, zero, _CMP_GE_OQ), top_p);
    }
    kp = _mm256_andnot_si256(_mm256_castpd_si256(origin), kp);

    alignas(32) int64_t khs[4], kps[4];
    _mm256_store_si256(reinterpret_cast<__m256i*>(khs), kh);
    _mm256_store_si256(reinterpret_cast<__m256i*>(kps), kp);
    for (int j = 0; j < 4; ++j)
        out[j] = (tiny >> j) & 1 ? light_bin(*li[j], n, t, b, wo_local)
                                 : merl_bin_index(int(khs[j]), li[j]->kd, int(kps[j]));
}

} // namespace
#endif

void light_bins(const std::vector<std::pair<uint32_t, const CellLight*>>& pending, const Vec3& n,
    const Vec3& t, const Vec3& b, const Vec3& wo_local, Leaf* out)
{
#ifdef MERLFIT_LIGHT_BINS_AVX2
    const std::size_t count = pending.size();
    for (std::size_t k = 0; k < count; k += 4) {
        // The last group repeats its last light.
        const CellLight* li[4];
        for (int j = 0; j < 4; ++j)
            li[j] = pending[std::min(k + j, count - 1)].second;
        uint32_t bins[4];
        light_bins4(li, n, t, b, wo_local, bins);
        for (std::size_t j = 0; j < 4 && k + j < count; ++j)
            out[pending[k + j].first].bin = bins[j];
    }
#else
    for (const auto& [at, li] : pending)
        out[at].bin = light_bin(*li, n, t, b, wo_local);
#endif
}

} // namespace detail
} // namespace merlfit
