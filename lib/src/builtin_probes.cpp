// Built-in analytic probes (no files): a sky with a sun, a dim room with
// coloured area lights, a studio with soft boxes. Each is a radiance function
// of the world direction; texels hold its box average over the texel
// (3×3 sub-samples), so small bright sources keep their power at any width.
// Values are working-space (linear Rec.709) radiance.

#include <merlfit/scene.h>

#include <OpenImageIO/parallel.h>
#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

namespace merlfit {

bool finish_builtin_probe(Probe& probe, Error& error); // probe.cpp

namespace {

using Radiance = void (*)(const Vec3& d, double rgb[3]);

double smoothstep(double a, double b, double x)
{
    double t = std::clamp((x - a) / (b - a), 0.0, 1.0);
    return t * t * (3 - 2 * t);
}

// Sun toward elevation 35°, in front of the sphere and to the right, so that
// the camera sees its highlight; angular radius 0.75° (a few texels at 512
// wide), radiance 3e4 against a sky of about 1: a stiff probe.
const Vec3 kSunDir = normalize(Vec3{0.45, 0.5736, 0.6840});
constexpr double kSunCos = 0.99991433; // cos 0.75°
constexpr double kSunRadiance = 3.0e4;

void sky_radiance(const Vec3& d, double rgb[3])
{
    if (d.y < 0) {
        // Ground: warm grey, darker toward the nadir.
        double g = 0.12 + 0.06 * (1 + d.y);
        rgb[0] = g * 1.0;
        rgb[1] = g * 0.9;
        rgb[2] = g * 0.75;
        return;
    }
    // Sky: white-ish at the horizon to blue at the zenith, brighter near the sun.
    double t = std::sqrt(std::max(0.0, d.y));
    const double toward = dot(d, kSunDir);
    double glow = toward > 0 ? std::pow(toward, 8.0) : 0.0; // pow(0, 8) is 0: not worth its call
    rgb[0] = (1 - t) * 1.0 + t * 0.25 + 0.6 * glow;
    rgb[1] = (1 - t) * 1.0 + t * 0.45 + 0.5 * glow;
    rgb[2] = (1 - t) * 1.1 + t * 1.0 + 0.3 * glow;
    if (dot(d, kSunDir) >= kSunCos) {
        rgb[0] += kSunRadiance * 1.0;
        rgb[1] += kSunRadiance * 0.92;
        rgb[2] += kSunRadiance * 0.80;
    }
}

// A rectangle seen from the centre of the room: centre direction c, axes t, b,
// half extents (tangent units) a × h; planar, as a real panel would be.
struct Panel {
    Vec3 c, t, b;
    double a, h;
    double rgb[3];
    bool contains(const Vec3& d) const
    {
        double z = dot(d, c);
        if (z <= 0)
            return false;
        return std::abs(dot(d, t) / z) <= a && std::abs(dot(d, b) / z) <= h;
    }
};

const Panel kIndoorPanels[] = {
    // Ceiling panel, warm white, slightly toward the camera side.
    {normalize(Vec3{0.0, 1.0, 0.3}), {1, 0, 0}, normalize(Vec3{0, -0.3, 1.0}), 0.35, 0.2,
        {22, 20, 16}},
    // Window on the left wall, cool daylight, large.
    {{-1, 0, 0}, {0, 0, 1}, {0, 1, 0}, 0.45, 0.3, {6, 8, 11}},
    // Small orange lamp to the front right, low.
    {normalize(Vec3{0.7, -0.1, 0.7}), normalize(Vec3{0.7, 0, -0.7}), {0, 1, 0}, 0.06, 0.08,
        {60, 30, 8}},
};

void indoor_radiance(const Vec3& d, double rgb[3])
{
    // Dim walls, darker floor, slightly brighter ceiling.
    double base = d.y < -0.3 ? 0.03 : d.y > 0.6 ? 0.07 : 0.05;
    rgb[0] = base * 1.05;
    rgb[1] = base * 1.0;
    rgb[2] = base * 0.9;
    for (const Panel& p : kIndoorPanels)
        if (p.contains(d))
            for (int c = 0; c < 3; ++c)
                rgb[c] = p.rgb[c];
}

const Panel kStudioPanels[] = {
    // Key soft box upper left front, fill right, rim behind.
    {normalize(Vec3{-0.6, 0.5, 0.6}), normalize(Vec3{0.7, 0, 0.7}),
        normalize(Vec3{0.3, 0.85, -0.3}), 0.4, 0.3, {8, 8, 8}},
    {normalize(Vec3{0.8, 0.1, 0.6}), normalize(Vec3{0.6, 0, -0.8}), {0, 1, 0}, 0.3, 0.4,
        {3, 3, 3.2}},
    {normalize(Vec3{0.3, 0.6, -0.75}), normalize(Vec3{0.93, 0, 0.37}),
        normalize(Vec3{-0.2, 0.8, -0.55}), 0.2, 0.15, {12, 12, 12}},
};

void studio_radiance(const Vec3& d, double rgb[3])
{
    // Grey cyclorama: lighter toward the top.
    double g = 0.08 + 0.06 * smoothstep(-1, 1, d.y);
    rgb[0] = rgb[1] = rgb[2] = g;
    for (const Panel& p : kStudioPanels)
        if (p.contains(d))
            for (int c = 0; c < 3; ++c)
                rgb[c] = p.rgb[c];
}

struct Builtin {
    const char* name;
    Radiance radiance;
};
const Builtin kBuiltins[]
    = {{"sky", sky_radiance}, {"indoor", indoor_radiance}, {"studio", studio_radiance}};

} // namespace

std::vector<std::string> builtin_probe_names()
{
    std::vector<std::string> names;
    for (const Builtin& b : kBuiltins)
        names.push_back(b.name);
    return names;
}

bool builtin_probe(const std::string& spec, const ProbeOptions& options, Probe& probe, Error& error)
{
    // NAME[:width=W]
    auto parts = OIIO::Strutil::splits(spec, ":");
    std::string name = parts.empty() ? std::string() : parts[0];
    int width = 512;
    for (std::size_t k = 1; k < parts.size(); ++k) {
        auto kv = OIIO::Strutil::splits(parts[k], "=");
        if (kv.size() == 2 && kv[0] == "width" && OIIO::Strutil::string_is_int(kv[1])) {
            width = OIIO::Strutil::stoi(kv[1]);
            continue;
        }
        error = {ErrorKind::InvalidInput,
            OIIO::Strutil::fmt::format("builtin_probe \"builtin:{}\": unknown option \"{}\" "
                                       "(expected width=N)",
                spec, parts[k])};
        return false;
    }
    const Builtin* found = nullptr;
    for (const Builtin& b : kBuiltins)
        if (name == b.name)
            found = &b;
    if (!found) {
        error = {ErrorKind::InvalidInput,
            OIIO::Strutil::fmt::format("builtin_probe: unknown built-in probe \"builtin:{}\" "
                                       "(known: {})",
                name, OIIO::Strutil::join(builtin_probe_names(), ", "))};
        return false;
    }
    const bool angular = options.layout == ProbeLayout::Angular;
    if (width < 8 || width > 16384 || (!angular && width % 2)) {
        error = {ErrorKind::InvalidInput,
            OIIO::Strutil::fmt::format("builtin_probe \"builtin:{}\": width {} must be even "
                                       "and within 8..16384",
                spec, width)};
        return false;
    }
    probe = Probe();
    probe.name = "builtin:" + name;
    probe.layout = angular ? ProbeLayout::Angular : ProbeLayout::LatLong;
    probe.width = width;
    probe.height = angular ? width : width / 2;
    probe.rotate_deg = options.rotate_deg;
    probe.exposure_ev = options.exposure_ev;
    probe.rgb.assign(std::size_t(probe.width) * probe.height * 3, 0.0f);
    const int h = probe.height;
    constexpr int kSub = 3;
    // Lat-long directions are separable: the sine and cosine of every
    // sub-sample's φ once, of its θ once per row (they were half of
    // the time). The same expressions, so the same texels: 512 wide in 14 ms
    // instead of 43, 2048 wide in 0.22 s instead of 0.68.
    std::vector<double> sin_phi, cos_phi;
    if (!angular)
        for (int i = 0; i < width; ++i)
            for (int si = 0; si < kSub; ++si) {
                double x = i + (si + 0.5) / kSub;
                double phi = 2.0 * kPi * (x / width - 0.5);
                sin_phi.push_back(std::sin(phi));
                cos_phi.push_back(std::cos(phi));
            }
    OIIO::parallel_for(0, h, [&](int j) {
        double sin_theta[kSub], cos_theta[kSub];
        for (int sj = 0; sj < kSub && !angular; ++sj) {
            double y = j + (sj + 0.5) / kSub, theta = kPi * y / h;
            sin_theta[sj] = std::sin(theta);
            cos_theta[sj] = std::cos(theta);
        }
        for (int i = 0; i < width; ++i) {
            double acc[3] = {0, 0, 0}, wsum = 0;
            for (int sj = 0; sj < kSub; ++sj)
                for (int si = 0; si < kSub; ++si) {
                    double x = i + (si + 0.5) / kSub, y = j + (sj + 0.5) / kSub;
                    Vec3 d;
                    double w = 1;
                    if (angular) {
                        double a = 2.0 * x / width - 1.0, b = 1.0 - 2.0 * y / width;
                        double r = std::sqrt(a * a + b * b);
                        if (r > 1.0 || r < 1e-12)
                            continue;
                        double s = std::sin(kPi * r);
                        d = {a / r * s, b / r * s, -std::cos(kPi * r)};
                        w = s / r; // solid-angle density of the angular map
                    } else {
                        const double st = sin_theta[sj], sp = sin_phi[i * kSub + si];
                        d = {st * sp, cos_theta[sj], -st * cos_phi[i * kSub + si]};
                        w = st;
                    }
                    double rgb[3];
                    found->radiance(d, rgb);
                    for (int c = 0; c < 3; ++c)
                        acc[c] += w * rgb[c];
                    wsum += w;
                }
            if (wsum > 0)
                for (int c = 0; c < 3; ++c)
                    probe.rgb[(std::size_t(j) * width + i) * 3 + c] = float(acc[c] / wsum);
        }
    });
    // Texels whose centre is outside the angular disk carry no light.
    if (angular)
        for (int j = 0; j < h; ++j)
            for (int i = 0; i < width; ++i)
                if (probe.solid_angle(i, j) <= 0)
                    std::fill_n(&probe.rgb[(std::size_t(j) * width + i) * 3], 3, 0.0f);
    return finish_builtin_probe(probe, error);
}

} // namespace merlfit
