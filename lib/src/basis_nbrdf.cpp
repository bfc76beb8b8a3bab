/// \file basis_nbrdf.cpp
/// Neural-BRDF basis (basis_nbrdf.h): compact measured materials (2.7 KB each)
/// evaluated at just the bins a scene touches.
///
/// Per bin (θh, θd, φd at the centre of its MERL cell): x = [h, d] with
/// h = (sin θh, 0, cos θh), d = (sin θd cos φd, sin θd sin φd, cos θd);
/// a1 = relu(x·W1 + b1), a2 = relu(a1·W2 + b2), o = a2·W3 + b3,
/// ρ = max(exp(o) − 1, 0). A bin whose incoming or outgoing direction is below
/// the horizon is missing (-1), as in measured MERL files.
/// Digest: every file's name and all its bytes, in basis order.

#include "basis_nbrdf.h"
#include "bin_trig.h"
#include "cache.h"
#include "file_util.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <dirent.h>
#include <fcntl.h>
#include <set>
#include <sys/stat.h>
#include <unistd.h>

namespace merlfit {

namespace {

constexpr int kIn = 6, kHidden = 21, kOut = 3;
// Offsets of the blocks in the file.
constexpr std::size_t kW1 = 0, kB1 = kW1 + kIn * kHidden, kW2 = kB1 + kHidden,
                      kB2 = kW2 + kHidden * kHidden, kW3 = kB2 + kHidden,
                      kB3 = kW3 + kHidden * kOut;
static_assert(kB3 + kOut == kNbrdfFloats, "6-21-21-3 perceptron");

std::string stem(const std::string& path)
{
    std::size_t slash = path.find_last_of('/');
    std::string s = slash == std::string::npos ? path : path.substr(slash + 1);
    std::size_t dot = s.rfind('.');
    return dot != std::string::npos && dot > 0 ? s.substr(0, dot) : s;
}

/// Forward pass in float (the weights are float32) for one input x.
inline void forward(const float* w, const float x[kIn], float o[kOut])
{
    float a1[kHidden], a2[kHidden];
    for (int n = 0; n < kHidden; ++n)
        a1[n] = w[kB1 + n];
    for (int i = 0; i < kIn; ++i)
        for (int n = 0; n < kHidden; ++n)
            a1[n] += x[i] * w[kW1 + i * kHidden + n];
    for (int n = 0; n < kHidden; ++n) {
        a1[n] = std::max(a1[n], 0.0f);
        a2[n] = w[kB2 + n];
    }
    for (int m = 0; m < kHidden; ++m)
        for (int n = 0; n < kHidden; ++n)
            a2[n] += a1[m] * w[kW2 + m * kHidden + n];
    for (int c = 0; c < kOut; ++c)
        o[c] = w[kB3 + c];
    for (int m = 0; m < kHidden; ++m) {
        float a = std::max(a2[m], 0.0f);
        for (int c = 0; c < kOut; ++c)
            o[c] += a * w[kW3 + m * kOut + c];
    }
}

class NbrdfBasis final : public Basis {
public:
    NbrdfBasis(std::vector<NbrdfWeights> materials, const std::string& source)
        : m_materials(std::move(materials))
    {
        Digest d;
        d.update(std::string("merlfit-nbrdf-1"));
        for (const NbrdfWeights& m : m_materials) {
            m_names.push_back(m.name);
            d.update(m.name);
            d.update(m.w.data(), m.w.size() * sizeof(float));
        }
        m_digest = d.hex();
        m_source = source;
    }

    bool gather(std::size_t m, const uint32_t* bins, std::size_t nbins, float* out,
        std::string& error) const override
    {
        if (!check_material(m, error))
            return false;
        const float* w = m_materials[m].w.data();
        const detail::BinTrig<float>& t = detail::bin_trig<float>();
        for (std::size_t q = 0; q < nbins; ++q) {
            const uint32_t b = bins[q];
            if (b >= kMerlBins) {
                error = "Basis::gather: bin " + std::to_string(b) + " out of range";
                return false;
            }
            const int k = int(b % kMerlPhiD), j = int((b / kMerlPhiD) % kMerlThetaD),
                      i = int(b / (kMerlPhiD * kMerlThetaD));
            const float dx = t.std_[j] * t.cpd[k], dy = t.std_[j] * t.spd[k], dz = t.ctd[j];
            // z of wi and wo = R_y(±θh) applied to d and its mirror (φh = 0).
            const float wiz = -t.sth[i] * dx + t.cth[i] * dz, woz = t.sth[i] * dx + t.cth[i] * dz;
            if (wiz <= 0 || woz <= 0) {
                out[q] = out[nbins + q] = out[2 * nbins + q] = -1.0f;
                continue;
            }
            const float x[kIn] = {t.sth[i], 0.0f, t.cth[i], dx, dy, dz};
            float o[kOut];
            forward(w, x, o);
            for (int c = 0; c < kOut; ++c)
                out[std::size_t(c) * nbins + q] = std::max(std::expm1(o[c]), 0.0f);
        }
        return true;
    }

private:
    std::vector<NbrdfWeights> m_materials;
};

} // namespace

bool read_nbrdf(const std::string& path, NbrdfWeights& out, std::string& error)
{
    struct stat st;
    int fd = open_regular_file(path, "Basis::open", st, error); // names a FIFO, a loop, ...
    if (fd < 0)
        return false;
    const std::size_t want = kNbrdfFloats * sizeof(float);
    bool ok = true;
    if (std::size_t(st.st_size) != want) {
        error = "Basis::open \"" + path + "\": neural-BRDF weight file has "
            + std::to_string(st.st_size) + " bytes, expected " + std::to_string(want) + " ("
            + std::to_string(kNbrdfFloats) + " float32 of a 6-21-21-3 perceptron)";
        ok = false;
    } else if (pread(fd, out.w.data(), want, 0) != ssize_t(want)) {
        error = "Basis::open \"" + path + "\": cannot read " + std::to_string(want) + " bytes";
        ok = false;
    }
    ::close(fd);
    if (!ok)
        return false;
    for (std::size_t i = 0; i < kNbrdfFloats; ++i) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
        uint32_t u;
        std::memcpy(&u, &out.w[i], 4);
        u = __builtin_bswap32(u);
        std::memcpy(&out.w[i], &u, 4);
#endif
        if (!std::isfinite(out.w[i])) {
            error = "Basis::open \"" + path + "\": NaN/Inf at weight " + std::to_string(i) + " of "
                + std::to_string(kNbrdfFloats);
            return false;
        }
    }
    out.name = stem(path);
    return true;
}

void eval_nbrdf(const NbrdfWeights& m, const double h[3], const double d[3], double rgb[3])
{
    const float* w = m.w.data();
    double a1[kHidden], a2[kHidden];
    const double x[kIn] = {h[0], h[1], h[2], d[0], d[1], d[2]};
    for (int n = 0; n < kHidden; ++n) {
        double s = w[kB1 + n];
        for (int i = 0; i < kIn; ++i)
            s += x[i] * w[kW1 + i * kHidden + n];
        a1[n] = std::max(s, 0.0);
    }
    for (int n = 0; n < kHidden; ++n) {
        double s = w[kB2 + n];
        for (int i = 0; i < kHidden; ++i)
            s += a1[i] * w[kW2 + i * kHidden + n];
        a2[n] = std::max(s, 0.0);
    }
    for (int c = 0; c < kOut; ++c) {
        double s = w[kB3 + c];
        for (int i = 0; i < kHidden; ++i)
            s += a2[i] * w[kW3 + i * kOut + c];
        rgb[c] = std::max(std::expm1(s), 0.0);
    }
}

std::shared_ptr<Basis> nbrdf_basis(std::vector<NbrdfWeights> materials, const std::string& source)
{
    return std::make_shared<NbrdfBasis>(std::move(materials), source);
}

std::shared_ptr<Basis> open_nbrdf_basis(const std::string& spec, std::string& error)
{
    const std::string dir = spec.substr(6); // after "nbrdf:"
    DIR* d = dir.empty() ? nullptr : opendir(dir.c_str());
    if (!d) {
        error = "Basis::open \"" + spec + "\": cannot read directory: "
            + (dir.empty() ? std::string("empty path") : std::strerror(errno));
        return nullptr;
    }
    std::vector<std::string> files;
    while (dirent* e = readdir(d)) {
        std::string n = e->d_name;
        if (n.size() > 4 && n[0] != '.' && n.compare(n.size() - 4, 4, ".f32") == 0)
            files.push_back(n);
    }
    closedir(d);
    std::sort(files.begin(), files.end());
    if (files.empty()) {
        error = "Basis::open \"" + spec + "\": empty basis (no *.f32 files in the directory)";
        return nullptr;
    }
    std::vector<NbrdfWeights> materials(files.size());
    const std::string prefix = dir.back() == '/' ? dir : dir + "/";
    for (std::size_t i = 0; i < files.size(); ++i)
        if (!read_nbrdf(prefix + files[i], materials[i], error))
            return nullptr;
    return nbrdf_basis(std::move(materials), spec);
}

} // namespace merlfit
