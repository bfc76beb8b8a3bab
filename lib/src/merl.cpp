/// \file merl.cpp
/// MERL BRDF tables: the reference half/difference lookup, bin centres and the
/// exact .binary layout (3 little-endian int32 dims, then channel-planar doubles).

#include <merlfit/merl.h>

#include "file_util.h"
#include "merl_file.h"

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace merlfit {

namespace {

constexpr double kHalfPi = kPi / 2;

inline int clamp_index(double v, int n)
{
    // `!(v > 0)` also sends NaN to 0.
    if (!(v > 0))
        return 0;
    if (v >= n)
        return n - 1;
    return int(v);
}

} // namespace

namespace {

// Half vector angles, θd, and (x, y) of wi - wo in the half frame, whose
// angle is φd. Every quantity is computed symmetrically in (wi, wo) so that
// swapping them gives the same θh, θd bit for bit and exactly (-x, -y).
void half_frame(
    const Vec3& wi_in, const Vec3& wo_in, double& theta_h, double& theta_d, double& x, double& y)
{
    Vec3 wi = normalize(wi_in), wo = normalize(wo_in);
    Vec3 sum = wi + wo, dif = wi - wo;
    double ls = length(sum), ld = length(dif);
    theta_d = std::atan2(ld, ls);
    Vec3 h = ls > 0 ? (1.0 / ls) * sum : Vec3{0, 0, 1};
    theta_h = std::acos(std::clamp(h.z, -1.0, 1.0));
    double phi_h = std::atan2(h.y, h.x);
    // Rotate wi - wo (= 2 sinθd (cosφd, sinφd, 0) in the half frame) by -φh
    // about the normal, then by -θh about the binormal, as the reference does
    // with wi; only x and y are needed.
    double cp = std::cos(phi_h), sp = std::sin(phi_h);
    double x1 = cp * dif.x + sp * dif.y;
    double y1 = -sp * dif.x + cp * dif.y;
    double ct = std::cos(theta_h), st = std::sin(theta_h);
    x = ct * x1 - st * dif.z;
    y = y1;
}

} // namespace

void half_diff_angles(
    const Vec3& wi, const Vec3& wo, double& theta_h, double& theta_d, double& phi_d)
{
    double x, y;
    half_frame(wi, wo, theta_h, theta_d, x, y);
    phi_d = std::atan2(y, x);
}

int merl_theta_h_index(double theta_h)
{
    if (!(theta_h > 0))
        return 0;
    return clamp_index(std::sqrt(theta_h / kHalfPi) * kMerlThetaH, kMerlThetaH);
}

int merl_theta_d_index(double theta_d)
{
    return clamp_index(theta_d / kHalfPi * kMerlThetaD, kMerlThetaD);
}

int merl_phi_d_index(double phi_d)
{
    // Fold into [0, π): φd and φd ± π are the same pair with wi and wo swapped.
    if (phi_d < 0)
        phi_d += kPi;
    if (phi_d >= kPi)
        phi_d -= kPi;
    return clamp_index(phi_d / kPi * kMerlPhiD, kMerlPhiD);
}

uint32_t merl_bin(const Vec3& wi, const Vec3& wo)
{
    double th, td, x, y;
    half_frame(wi, wo, th, td, x, y);
    // Fold φd into [0, π] by turning (x, y) into the upper half plane; (x, y)
    // and (-x, -y) land on the same vector, so bin(wi, wo) == bin(wo, wi).
    if (y < 0 || (y == 0 && x < 0)) {
        x = -x;
        y = -y;
    }
    return merl_bin_index(
        merl_theta_h_index(th), merl_theta_d_index(td), merl_phi_d_index(std::atan2(y, x)));
}

void merl_bin_center(uint32_t bin, double& theta_h, double& theta_d, double& phi_d)
{
    int k = int(bin % kMerlPhiD);
    int j = int((bin / kMerlPhiD) % kMerlThetaD);
    int i = int(bin / (kMerlPhiD * kMerlThetaD));
    double u = (i + 0.5) / kMerlThetaH;
    theta_h = u * u * kHalfPi;
    theta_d = (j + 0.5) / kMerlThetaD * kHalfPi;
    phi_d = (k + 0.5) / kMerlPhiD * kPi;
}

double eval_merl(const MerlTable& table, int c, const Vec3& wi, const Vec3& wo)
{
    if (wi.z <= 0 || wo.z <= 0 || c < 0 || c > 2 || table.rgb.size() != 3 * kMerlBins)
        return 0.0;
    return table.value(c, merl_bin(wi, wo));
}

// ---------------------------------------------------------------------------
// File layout

double merl_stored_to_physical(int c, double stored)
{
    return stored < 0 ? -1.0 : stored * kMerlScale[c];
}

double merl_physical_to_stored(int c, double physical)
{
    if (!(physical >= 0))
        return -1.0;
    const double k = kMerlScale[c];
    // Prefer a stored value that reads back as exactly `physical`, so that
    // files written here are fixed points of read + write.
    double t = physical / k;
    if (t * k == physical)
        return t;
    double lo = t, hi = t;
    for (int step = 0; step < 3; ++step) {
        lo = std::nextafter(lo, -HUGE_VAL);
        hi = std::nextafter(hi, HUGE_VAL);
        if (lo >= 0 && lo * k == physical)
            return lo;
        if (hi * k == physical)
            return hi;
    }
    return t;
}

bool merl_check_header(const std::string& path, const char* func, const int32_t dims[3],
    uint64_t file_bytes, std::string& error)
{
    if (dims[0] != kMerlThetaH || dims[1] != kMerlThetaD || dims[2] != kMerlPhiD) {
        // Products in unsigned 64 bits with an overflow check: any header,
        // including a file that is not MERL at all, gives a true message.
        std::string bins;
        if (dims[0] <= 0 || dims[1] <= 0 || dims[2] <= 0) {
            bins = "no bins (a dim is not positive)";
        } else {
            uint64_t n = 0;
            bool overflow = __builtin_mul_overflow(uint64_t(dims[0]), uint64_t(dims[1]), &n)
                || __builtin_mul_overflow(n, uint64_t(dims[2]), &n);
            bins = overflow ? "more than 2^64 bins" : std::to_string(n) + " bins";
        }
        char buf[512];
        std::snprintf(buf, sizeof buf,
            "%s \"%s\": dims %dx%dx%d give %s, expected %dx%dx%d = %zu bins "
            "(file has %llu bytes, expected %zu)",
            func, path.c_str(), dims[0], dims[1], dims[2], bins.c_str(), kMerlThetaH,
            kMerlThetaD, kMerlPhiD, kMerlBins, (unsigned long long)file_bytes, kMerlFileBytes);
        error = buf;
        return false;
    }
    if (file_bytes != kMerlFileBytes) {
        char buf[512];
        std::snprintf(buf, sizeof buf,
            "%s \"%s\": %s: header dims %dx%dx%d need %zu bytes (12 + 3 x %zu "
            "doubles), file has %llu bytes",
            func, path.c_str(), file_bytes < kMerlFileBytes ? "truncated" : "size mismatch",
            dims[0], dims[1], dims[2], kMerlFileBytes, kMerlBins, (unsigned long long)file_bytes);
        error = buf;
        return false;
    }
    return true;
}

std::string merl_check_value(int c, std::size_t bin, double stored)
{
    if (std::isfinite(stored) && (stored < 0 || stored * kMerlScale[c] <= FLT_MAX))
        return {};
    char buf[256];
    std::snprintf(buf, sizeof buf, "%s %g at channel %d bin %zu (theta_h %zu, theta_d %zu, phi_d %zu)",
        std::isfinite(stored) ? "value overflowing float" : "NaN/Inf value", stored, c, bin,
        bin / (kMerlThetaD * kMerlPhiD), (bin / kMerlPhiD) % kMerlThetaD, bin % kMerlPhiD);
    return buf;
}

namespace {

inline void to_little_endian(void* data, std::size_t count, std::size_t size)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
    unsigned char* p = static_cast<unsigned char*>(data);
    for (std::size_t i = 0; i < count; ++i, p += size)
        std::reverse(p, p + size);
#else
    (void)data;
    (void)count;
    (void)size;
#endif
}

} // namespace

bool read_merl(const std::string& path, MerlTable& table, std::string& error)
{
    struct stat st;
    int fd = open_regular_file(path, "read_merl", st, error);
    if (fd < 0)
        return false;
    FdCloser closer(fd);
    uint64_t bytes = uint64_t(st.st_size);
    if (bytes < 12) {
        error = "read_merl \"" + path + "\": file has " + std::to_string(bytes)
            + " bytes, shorter than the 12-byte header";
        return false;
    }
    int32_t dims[3];
    if (!pread_exact(fd, dims, sizeof dims, 0, path, "read_merl", error))
        return false;
    to_little_endian(dims, 3, sizeof(int32_t));
    if (!merl_check_header(path, "read_merl", dims, bytes, error))
        return false;

    std::vector<double>& rgb = table.rgb;
    rgb.resize(3 * kMerlBins);
    if (!pread_exact(fd, rgb.data(), rgb.size() * sizeof(double), 12, path, "read_merl", error)) {
        rgb.clear();
        return false;
    }
    to_little_endian(rgb.data(), rgb.size(), sizeof(double));

    std::size_t missing = 0, bad = 0;
    std::string first_bad;
    for (int c = 0; c < 3; ++c) {
        double* p = rgb.data() + std::size_t(c) * kMerlBins;
        const double k = kMerlScale[c];
        for (std::size_t i = 0; i < kMerlBins; ++i) {
            double v = p[i];
            if (!(std::isfinite(v) && (v < 0 || v * k <= FLT_MAX))) {
                if (bad++ == 0)
                    first_bad = merl_check_value(c, i, v);
                continue;
            }
            if (v < 0) {
                ++missing;
                p[i] = -1.0;
            } else {
                p[i] = v * k;
            }
        }
    }
    if (bad) {
        error = "read_merl \"" + path + "\": " + std::to_string(bad)
            + " NaN/Inf or float-overflowing values, first: " + first_bad;
        rgb.clear();
        return false;
    }
    table.missing = missing;
    std::string stem = path;
    std::size_t slash = stem.find_last_of('/');
    if (slash != std::string::npos)
        stem = stem.substr(slash + 1);
    std::size_t dot = stem.rfind('.');
    if (dot != std::string::npos && dot > 0)
        stem = stem.substr(0, dot);
    table.name = stem;
    return true;
}

bool write_merl(const std::string& path, const MerlTable& table, std::string& error)
{
    if (table.rgb.size() != 3 * kMerlBins) {
        error = "write_merl \"" + path + "\": table has " + std::to_string(table.rgb.size())
            + " values, expected " + std::to_string(3 * kMerlBins);
        return false;
    }
    for (std::size_t i = 0; i < table.rgb.size(); ++i) {
        if (!std::isfinite(table.rgb[i])) {
            error = "write_merl \"" + path + "\": value " + std::to_string(i) + " is NaN/Inf";
            return false;
        }
    }
    return write_file_atomic_stdio(
        path, "write_merl",
        [&](std::FILE* f) {
            int32_t dims[3] = {kMerlThetaH, kMerlThetaD, kMerlPhiD};
            to_little_endian(dims, 3, sizeof(int32_t));
            if (std::fwrite(dims, sizeof(int32_t), 3, f) != 3)
                return false;
            std::vector<double> chunk(1 << 16);
            for (int c = 0; c < 3; ++c) {
                const double* p = table.rgb.data() + std::size_t(c) * kMerlBins;
                for (std::size_t i = 0; i < kMerlBins; i += chunk.size()) {
                    std::size_t n = std::min(chunk.size(), kMerlBins - i);
                    for (std::size_t k = 0; k < n; ++k)
                        chunk[k] = merl_physical_to_stored(c, p[i + k]);
                    to_little_endian(chunk.data(), n, sizeof(double));
                    if (std::fwrite(chunk.data(), sizeof(double), n, f) != n)
                        return false;
                }
            }
            return true;
        },
        error);
}

} // namespace merlfit
