// Reflectance maps: the used pixels (disk ∩ alpha > 0.5) of a square sphere
// image, their normals and working-space values.

#include <merlfit/files.h>
#include <merlfit/scene.h>

#include <OpenImageIO/strutil.h>

#include <cmath>

namespace merlfit {

namespace {
constexpr double kMaxMapValue = 1e18;
} // namespace

using OIIO::Strutil::fmt::format;

ReflectanceMap sphere_geometry(int width)
{
    ReflectanceMap map;
    map.width = width;
    for (int j = 0; j < width; ++j)
        for (int i = 0; i < width; ++i) {
            Vec3 n;
            if (sphere_normal(i, j, width, n)) {
                map.pixels.push_back(uint32_t(j) * width + i);
                map.normals.push_back(n);
            }
        }
    return map;
}

bool map_from_image(
    const OIIO::ImageBuf& img, const std::string& name, ReflectanceMap& map, Error& error)
{
    const OIIO::ImageSpec& spec = img.spec();
    const int w = spec.width, h = spec.height, nc = spec.nchannels;
    if (w <= 0 || w != h) {
        error = {ErrorKind::InvalidInput,
            format(
                "map_from_image \"{}\": a reflectance map must be square, got {}x{}", name, w, h)};
        return false;
    }
    if (nc != 1 && nc < 3) {
        error = {ErrorKind::InvalidInput,
            format("map_from_image \"{}\": {} channels, expected 1 (grey) or at least 3 (RGB)",
                name, nc)};
        return false;
    }
    int alpha = spec.alpha_channel;
    if (alpha < 0 && nc == 4)
        alpha = 3;
    if (alpha >= 0 && alpha < 3 && nc != 1)
        alpha = -1; // an "alpha" among R, G, B is not a mask
    ReflectanceMap out;
    out.width = w;
    std::vector<float> line(std::size_t(w) * nc);
    std::size_t bad = 0;
    int bad_i = -1, bad_j = -1;
    double maxv = 0;
    bool any_disk = false;
    for (int j = 0; j < h; ++j) {
        img.get_pixels(OIIO::ROI(0 + spec.x, w + spec.x, j + spec.y, j + spec.y + 1, 0, 1, 0, nc),
            OIIO::TypeDesc::FLOAT, line.data());
        for (int i = 0; i < w; ++i) {
            Vec3 n;
            if (!sphere_normal(i, j, w, n))
                continue;
            any_disk = true;
            const float* px = &line[std::size_t(i) * nc];
            if (alpha >= 0 && !(px[alpha] > 0.5f))
                continue;
            float rgb[3];
            bool finite = true;
            for (int c = 0; c < 3; ++c) {
                rgb[c] = px[nc == 1 ? 0 : c];
                // Beyond 1e18 a square overflows float: as invalid as Inf.
                finite = finite && std::fabs(rgb[c]) <= kMaxMapValue;
            }
            if (!finite) {
                if (bad++ == 0) {
                    bad_i = i;
                    bad_j = j;
                }
                continue;
            }
            out.pixels.push_back(uint32_t(j) * w + i);
            out.normals.push_back(n);
            for (int c = 0; c < 3; ++c) {
                out.rgb.push_back(rgb[c]);
                maxv = std::max(maxv, double(rgb[c])); // light is positive
            }
        }
    }
    if (bad) {
        error = {ErrorKind::InvalidInput,
            format("map_from_image \"{}\": {} used pixels with NaN/Inf or a magnitude above "
                   "{:g}, first at ({}, {})",
                name, bad, kMaxMapValue, bad_i, bad_j)};
        return false;
    }
    if (out.pixels.empty()) {
        error = {ErrorKind::NoSignal,
            format("no signal: map \"{}\" ({}x{}) has no used pixel: {}", name, w, h,
                any_disk ? "the alpha mask is empty on the sphere" : "no pixel on the disk")};
        return false;
    }
    if (!(maxv > 0)) {
        error = {ErrorKind::NoSignal,
            format("no signal: map \"{}\" ({}x{}) is black (no positive value) on all {} used "
                   "pixels",
                name, w, h, out.pixels.size())};
        return false;
    }
    map = std::move(out);
    return true;
}

bool read_reflectance_map(const std::string& path, const std::string& colorspace,
    const ColorContext& colors, ReflectanceMap& map, Error& error)
{
    OIIO::ImageBuf img;
    std::string why;
    if (!read_image_file(path, "read_reflectance_map", img, why)) {
        error = {ErrorKind::InvalidInput, why};
        return false;
    }
    const OIIO::ImageSpec& spec = img.spec();
    if (spec.width != spec.height) {
        error = {ErrorKind::InvalidInput,
            format("read_reflectance_map \"{}\": a reflectance map must be square, got {}x{}", path,
                spec.width, spec.height)};
        return false;
    }
    if (spec.nchannels >= 3) {
        std::string why;
        if (!colors.to_working(img, colorspace, why)) {
            error = {ErrorKind::InvalidInput, format("read_reflectance_map \"{}\": {}", path, why)};
            return false;
        }
    } else if (!colorspace.empty() && !colors.has_space(colorspace)) {
        error = {ErrorKind::InvalidInput,
            format("read_reflectance_map \"{}\": unknown colour space \"{}\" in OCIO config "
                   "\"{}\"",
                path, colorspace, colors.config_path())};
        return false;
    }
    return map_from_image(img, path, map, error);
}

OIIO::ImageBuf map_to_image(const ReflectanceMap& geometry, const std::vector<float>& rgb)
{
    const int w = geometry.width;
    OIIO::ImageSpec spec(w, w, 4, OIIO::TypeDesc::FLOAT);
    spec.alpha_channel = 3;
    std::vector<float> px(std::size_t(w) * w * 4, 0.0f);
    const bool has_rgb = rgb.size() >= geometry.size() * 3;
    for (std::size_t p = 0; p < geometry.size(); ++p) {
        float* out = &px[std::size_t(geometry.pixels[p]) * 4];
        for (int c = 0; c < 3; ++c)
            out[c] = has_rgb ? rgb[p * 3 + c] : 0.0f;
        out[3] = 1.0f;
    }
    OIIO::ImageBuf img(spec);
    img.set_pixels(OIIO::ROI(0, w, 0, w, 0, 1, 0, 4), OIIO::TypeDesc::FLOAT, px.data());
    return img;
}

} // namespace merlfit
