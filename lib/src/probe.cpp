// Light probes: reading (OIIO + OCIO), validation, rotation/exposure, and the
// exact box-filtered lat-long downsampling used by the quality levels.

#include <merlfit/files.h>
#include <merlfit/scene.h>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

namespace merlfit {

using OIIO::Strutil::fmt::format;

bool Probe::direction(int i, int j, Vec3& d) const
{
    if (layout == ProbeLayout::Angular) {
        if (!angular_direction(i, j, width, d))
            return false;
    } else {
        d = latlong_direction(i, j, width, height);
    }
    if (rotate_deg != 0.0)
        d = rotate_about_y(d, rotate_deg);
    return true;
}

double Probe::solid_angle(int i, int j) const
{
    if (layout == ProbeLayout::Angular) {
        Vec3 d;
        double sa = 0;
        return angular_direction(i, j, width, d, &sa) ? sa : 0.0;
    }
    return latlong_solid_angle(j, width, height);
}

static const char* layout_name(ProbeLayout l)
{
    return l == ProbeLayout::Angular ? "angular" : l == ProbeLayout::LatLong ? "latlong" : "auto";
}

// Shared checks of a probe whose rgb is filled: layout from the aspect ratio,
// finite values, negatives, black. `what` names the probe in messages.
static bool validate_layout(
    const std::string& what, int w, int h, ProbeLayout requested, ProbeLayout& layout, Error& error)
{
    if (w <= 0 || h <= 0) {
        error
            = {ErrorKind::InvalidInput, format("read_probe \"{}\": empty image {}x{}", what, w, h)};
        return false;
    }
    layout = requested;
    if (layout == ProbeLayout::Auto) {
        if (w == 2 * h)
            layout = ProbeLayout::LatLong;
        else if (w == h)
            layout = ProbeLayout::Angular;
        else {
            error = {ErrorKind::InvalidInput,
                format("read_probe \"{}\": size {}x{} is neither 2:1 (lat-long) nor 1:1 "
                       "(angular map); force one with :layout=latlong|angular",
                    what, w, h)};
            return false;
        }
    }
    if (layout == ProbeLayout::Angular && w != h) {
        error = {ErrorKind::InvalidInput,
            format("read_probe \"{}\": an angular map must be square, got {}x{}", what, w, h)};
        return false;
    }
    return true;
}

// Applies exposure and checks the radiance of texels that carry light.
static bool finish_probe(const std::string& what, Probe& probe, Error& error)
{
    const double gain = std::exp2(probe.exposure_ev);
    if (!std::isfinite(gain) || gain <= 0) {
        error = {ErrorKind::InvalidInput,
            format(
                "read_probe \"{}\": exposure {} EV gives gain {}", what, probe.exposure_ev, gain)};
        return false;
    }
    double maxv = 0;
    for (int j = 0; j < probe.height; ++j)
        for (int i = 0; i < probe.width; ++i) {
            if (probe.solid_angle(i, j) <= 0)
                continue;
            float* px = &probe.rgb[(std::size_t(j) * probe.width + i) * 3];
            for (int c = 0; c < 3; ++c) {
                double v = double(px[c]) * gain;
                if (!std::isfinite(float(v))) {
                    error = {ErrorKind::InvalidInput,
                        format("read_probe \"{}\": exposure {} EV overflows float at texel "
                               "({}, {})",
                            what, probe.exposure_ev, i, j)};
                    return false;
                }
                px[c] = float(v);
                // In float: an exposure that underflows every texel is black.
                maxv = std::max(maxv, double(px[c]));
            }
        }
    if (!(maxv > 0)) {
        error = {ErrorKind::NoSignal,
            format("no light: probe \"{}\" ({}x{} {}) is black: every texel is 0{}", what,
                probe.width, probe.height, layout_name(probe.layout),
                probe.exposure_ev != 0 ? format(" after exposure {} EV", probe.exposure_ev)
                                       : "")};
        return false;
    }
    return true;
}

bool read_probe(const std::string& path, const ProbeOptions& options, const ColorContext& colors,
    Probe& probe, Error& error)
{
    OIIO::ImageBuf file;
    std::string unreadable;
    if (!read_image_file(path, "read_probe", file, unreadable)) {
        error = {ErrorKind::InvalidInput, unreadable};
        return false;
    }
    const OIIO::ImageSpec& spec = file.spec();
    const int w = spec.width, h = spec.height, nc = spec.nchannels;
    ProbeLayout layout;
    if (!validate_layout(path, w, h, options.layout, layout, error))
        return false;
    if (nc != 1 && nc < 3) {
        error = {ErrorKind::InvalidInput,
            format(
                "read_probe \"{}\": {} channels, expected 1 (grey) or at least 3 (RGB)", path, nc)};
        return false;
    }

    // RGB floats, grey replicated; NaN/Inf and negatives checked on the file's values.
    OIIO::ImageSpec rgb_spec(w, h, 3, OIIO::TypeDesc::FLOAT);
    rgb_spec.attribute("oiio:ColorSpace", spec.get_string_attribute("oiio:ColorSpace"));
    OIIO::ImageBuf rgb(rgb_spec);
    std::vector<float> line(std::size_t(w) * nc);
    std::size_t bad = 0;
    int bad_i = -1, bad_j = -1;
    double maxv = 0, minv = 0;
    int min_i = -1, min_j = -1;
    std::vector<float> px(std::size_t(w) * h * 3);
    for (int j = 0; j < h; ++j) {
        file.get_pixels(OIIO::ROI(0, w, j, j + 1, 0, 1, 0, nc), OIIO::TypeDesc::FLOAT, line.data());
        for (int i = 0; i < w; ++i) {
            float* out = &px[(std::size_t(j) * w + i) * 3];
            for (int c = 0; c < 3; ++c) {
                float v = line[std::size_t(i) * nc + (nc == 1 ? 0 : c)];
                out[c] = v;
                if (!std::isfinite(v)) {
                    if (bad++ == 0) {
                        bad_i = i;
                        bad_j = j;
                    }
                    continue;
                }
                maxv = std::max(maxv, double(v));
                if (v < minv) {
                    minv = v;
                    min_i = i;
                    min_j = j;
                }
            }
        }
    }
    if (bad) {
        error = {ErrorKind::InvalidInput,
            format("read_probe \"{}\": {} NaN/Inf values, first at texel ({}, {})", path, bad,
                bad_i, bad_j)};
        return false;
    }
    if (minv < -1e-6 * maxv) {
        error = {ErrorKind::InvalidInput,
            format("read_probe \"{}\": negative radiance {} at texel ({}, {}) (max {})", path, minv,
                min_i, min_j, maxv)};
        return false;
    }
    rgb.set_pixels(OIIO::ROI(0, w, 0, h, 0, 1, 0, 3), OIIO::TypeDesc::FLOAT, px.data());
    // Without :colorspace=, the space the file carries (merltool's tag of a
    // --write-probe file, EXR chromaticities, oiio:ColorSpace).
    std::string from = options.colorspace, why;
    if (from.empty()) {
        std::string source, warning;
        if (!file_color_space(spec, colors, from, source, warning, why)) {
            error = {ErrorKind::InvalidInput, format("read_probe \"{}\": {}", path, why)};
            return false;
        }
    }
    if (!colors.to_working(rgb, from, why)) {
        error = {ErrorKind::InvalidInput, format("read_probe \"{}\": {}", path, why)};
        return false;
    }

    probe = Probe();
    probe.name = path;
    probe.layout = layout;
    probe.width = w;
    probe.height = h;
    probe.rotate_deg = options.rotate_deg;
    probe.exposure_ev = options.exposure_ev;
    probe.rgb.resize(std::size_t(w) * h * 3);
    rgb.get_pixels(OIIO::ROI(0, w, 0, h, 0, 1, 0, 3), OIIO::TypeDesc::FLOAT, probe.rgb.data());
    for (float& v : probe.rgb) {
        // Tiny file negatives and gamut clipping of the conversion.
        if (v < 0 || !std::isfinite(v)) {
            v = 0;
            ++probe.clamped;
        }
    }
    // Texels outside an angular map's disk carry no light.
    if (layout == ProbeLayout::Angular)
        for (int j = 0; j < h; ++j)
            for (int i = 0; i < w; ++i)
                if (probe.solid_angle(i, j) <= 0)
                    std::fill_n(&probe.rgb[(std::size_t(j) * w + i) * 3], 3, 0.0f);
    return finish_probe(path, probe, error);
}

bool load_probe(const std::string& spec, const ProbeOptions& options, const ColorContext& colors,
    Probe& probe, Error& error)
{
    const std::string prefix = "builtin:";
    if (spec.compare(0, prefix.size(), prefix) == 0)
        return builtin_probe(spec.substr(prefix.size()), options, probe, error);
    return read_probe(spec, options, colors, probe, error);
}

std::string probe_key(const std::string& spec, const ProbeOptions& options)
{
    // A file by its absolute path, so the record names it from anywhere.
    std::string key = spec;
    if (spec.compare(0, 8, "builtin:") != 0) {
        std::error_code ec;
        std::filesystem::path abs = std::filesystem::absolute(spec, ec);
        if (!ec)
            key = abs.lexically_normal().string();
    }
    if (options.layout == ProbeLayout::LatLong)
        key += ":layout=latlong";
    else if (options.layout == ProbeLayout::Angular)
        key += ":layout=angular";
    if (!options.colorspace.empty())
        key += ":colorspace=" + options.colorspace;
    if (options.rotate_deg != 0)
        key += format(":rotate={}", options.rotate_deg);
    if (options.exposure_ev != 0)
        key += format(":exposure={}", options.exposure_ev);
    return key;
}

// Used by builtin_probes.cpp: validates and finishes a procedurally filled probe.
bool finish_builtin_probe(Probe& probe, Error& error)
{
    ProbeLayout layout;
    if (!validate_layout(probe.name, probe.width, probe.height, probe.layout, layout, error))
        return false;
    probe.layout = layout;
    return finish_probe(probe.name, probe, error);
}

namespace {

// Overlap lengths of the target interval [k·n/m, (k+1)·n/m) (in source texel
// units) with source texels: the 1D box filter of an n → m resampling.
struct Footprint {
    int first = 0;
    std::vector<double> weights;
};

std::vector<Footprint> box_footprints(int n, int m)
{
    std::vector<Footprint> out(m);
    const double scale = double(n) / m;
    for (int k = 0; k < m; ++k) {
        double a = k * scale, b = (k + 1) * scale;
        int i0 = int(std::floor(a)), i1 = std::min(n, int(std::ceil(b)));
        out[k].first = i0;
        for (int i = i0; i < i1; ++i)
            out[k].weights.push_back(std::min(b, double(i + 1)) - std::max(a, double(i)));
    }
    return out;
}

// An empty width × width/2 lat-long probe with the name and options of `probe`.
Probe latlong_like(const Probe& probe, int width)
{
    Probe out;
    out.name = probe.name;
    out.layout = ProbeLayout::LatLong;
    out.width = width;
    out.height = width / 2;
    out.rotate_deg = probe.rotate_deg;
    out.exposure_ev = probe.exposure_ev;
    out.clamped = probe.clamped;
    return out;
}

Probe latlong_box(const Probe& probe, int width)
{
    const int height = width / 2;
    Probe out = latlong_like(probe, width);
    out.rgb.assign(std::size_t(width) * height * 3, 0.0f);
    auto fu = box_footprints(probe.width, width);
    auto fv = box_footprints(probe.height, height);
    // Columns first (plain box average within a row), then rows weighted by
    // coverage × sinθ of the source row (the solid-angle weight).
    std::vector<double> cols(std::size_t(width) * probe.height * 3, 0.0);
    for (int j = 0; j < probe.height; ++j)
        for (int k = 0; k < width; ++k) {
            const Footprint& f = fu[k];
            double acc[3] = {0, 0, 0}, wsum = 0;
            for (std::size_t t = 0; t < f.weights.size(); ++t) {
                const float* px = &probe.rgb[(std::size_t(j) * probe.width + f.first + t) * 3];
                for (int c = 0; c < 3; ++c)
                    acc[c] += f.weights[t] * px[c];
                wsum += f.weights[t];
            }
            for (int c = 0; c < 3; ++c)
                cols[(std::size_t(j) * width + k) * 3 + c] = acc[c] / wsum;
        }
    for (int l = 0; l < height; ++l) {
        const Footprint& f = fv[l];
        for (int k = 0; k < width; ++k) {
            double acc[3] = {0, 0, 0}, wsum = 0;
            for (std::size_t t = 0; t < f.weights.size(); ++t) {
                int j = f.first + int(t);
                double w = f.weights[t] * std::sin(kPi * (j + 0.5) / probe.height);
                for (int c = 0; c < 3; ++c)
                    acc[c] += w * cols[(std::size_t(j) * width + k) * 3 + c];
                wsum += w;
            }
            for (int c = 0; c < 3; ++c)
                out.rgb[(std::size_t(l) * width + k) * 3 + c] = float(acc[c] / wsum);
        }
    }
    return out;
}

// Angular map → lat-long: each angular texel's power goes to the lat-long cell
// holding its direction (before rotation, which the copy keeps); cells that
// receive no texel (finer than the map there) take the nearest angular texel.
Probe angular_to_latlong(const Probe& probe, int width)
{
    const int height = width / 2;
    Probe out = latlong_like(probe, width);
    std::vector<double> power(std::size_t(width) * height * 3, 0.0),
        area(std::size_t(width) * height, 0.0);
    for (int j = 0; j < probe.height; ++j)
        for (int i = 0; i < probe.width; ++i) {
            Vec3 d;
            double sa = 0;
            if (!angular_direction(i, j, probe.width, d, &sa))
                continue;
            double theta = std::acos(std::clamp(d.y, -1.0, 1.0));
            double phi = std::atan2(d.x, -d.z);
            int k = std::clamp(int(std::floor((phi / (2 * kPi) + 0.5) * width)), 0, width - 1);
            int l = std::clamp(int(std::floor(theta / kPi * height)), 0, height - 1);
            std::size_t cell = std::size_t(l) * width + k;
            const float* px = &probe.rgb[(std::size_t(j) * probe.width + i) * 3];
            for (int c = 0; c < 3; ++c)
                power[cell * 3 + c] += sa * px[c];
            area[cell] += sa;
        }
    out.rgb.assign(std::size_t(width) * height * 3, 0.0f);
    for (int l = 0; l < height; ++l)
        for (int k = 0; k < width; ++k) {
            std::size_t cell = std::size_t(l) * width + k;
            if (area[cell] > 0) {
                for (int c = 0; c < 3; ++c)
                    out.rgb[cell * 3 + c] = float(power[cell * 3 + c] / area[cell]);
                continue;
            }
            Vec3 d = latlong_direction(k, l, width, height);
            // Inverse of the angular mapping: r = acos(-z)/π along (x, y).
            double r = std::acos(std::clamp(-d.z, -1.0, 1.0)) / kPi;
            double s = std::sqrt(d.x * d.x + d.y * d.y);
            double a = s > 0 ? d.x / s * r : 0, b = s > 0 ? d.y / s * r : 0;
            int i = std::clamp(int(std::floor((a + 1) * 0.5 * probe.width)), 0, probe.width - 1);
            int j = std::clamp(int(std::floor((1 - b) * 0.5 * probe.width)), 0, probe.width - 1);
            for (int c = 0; c < 3; ++c)
                out.rgb[cell * 3 + c] = probe.rgb[(std::size_t(j) * probe.width + i) * 3 + c];
        }
    return out;
}

} // namespace

Probe downsample_probe(const Probe& probe, int width)
{
    width = std::max(2, width - width % 2);
    if (probe.layout == ProbeLayout::Angular)
        return angular_to_latlong(probe, width);
    if (width == probe.width && probe.height * 2 == probe.width)
        return probe;
    return latlong_box(probe, width);
}

} // namespace merlfit
