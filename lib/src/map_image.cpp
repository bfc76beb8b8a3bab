// Reading a reflectance map image as every front end does (merltool -i, the
// Python module): R, G, B (and A) found by name, the data window at the
// origin, the pixels in the working space from the colour space the file
// carries; and the geometry (used pixels) of an image without judging values.

#include <merlfit/files.h>
#include <merlfit/scene.h>

#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/strutil.h>

namespace merlfit {

using OIIO::Strutil::fmt::format;

namespace {

// The channels that make R, G, B (and A) of `in`: grey maps (Y, YA) are
// expanded, extra channels (depth, AOVs) dropped, named channels found by name.
std::vector<int> rgba_order(const OIIO::ImageSpec& in)
{
    if (in.nchannels <= 2)
        return in.nchannels == 2 ? std::vector<int>{0, 0, 0, 1} : std::vector<int>{0, 0, 0};
    std::vector<int> order;
    for (const char* want : {"R", "G", "B"}) {
        int c = in.channelindex(want);
        order.push_back(c >= 0 ? c : int(order.size()));
    }
    int a = in.alpha_channel >= 0 ? in.alpha_channel : in.channelindex("A");
    if (a < 0 && in.nchannels == 4)
        a = 3;
    if (a >= 0)
        order.push_back(a);
    return order;
}

bool to_rgba(OIIO::ImageBuf& buf, const std::string& path, Error& error)
{
    const OIIO::ImageSpec& in = buf.spec();
    const std::vector<int> order = rgba_order(in);
    bool identity = int(order.size()) == in.nchannels;
    for (std::size_t k = 0; k < order.size(); ++k)
        identity = identity && order[k] == int(k);
    if (identity)
        return true;
    std::vector<std::string> names = {"R", "G", "B", "A"};
    names.resize(order.size());
    OIIO::ImageBuf rgba;
    if (!OIIO::ImageBufAlgo::channels(rgba, buf, int(order.size()), order, {}, names)) {
        error = {ErrorKind::InvalidInput,
            format("\"{}\": cannot take R, G, B, A of its {} channels: {}", path, in.nchannels,
                rgba.geterror())};
        return false;
    }
    rgba.specmod().alpha_channel = order.size() == 4 ? 3 : -1;
    buf = std::move(rgba);
    return true;
}

} // namespace

bool read_map_image(const std::string& path, const std::string& colorspace,
    const ColorContext& colors, OIIO::ImageBuf& image, MapImageInfo& info, Error& error)
{
    if (!colorspace.empty() && !colors.has_space(colorspace)) {
        error = {ErrorKind::InvalidInput,
            format("unknown colour space \"{}\" for \"{}\" (config \"{}\")", colorspace, path,
                colors.config_path())};
        return false;
    }
    std::string why;
    OIIO::ImageBuf buf;
    if (!read_image_file(path, "cannot read", buf, why)) {
        error = {ErrorKind::InvalidInput, why};
        return false;
    }
    // The data window is the map: a crop that kept its offset (oiiotool --crop)
    // is moved to the origin.
    if (buf.spec().x != 0 || buf.spec().y != 0) {
        buf.set_origin(0, 0);
        buf.set_full(0, buf.spec().width, 0, buf.spec().height, 0, 1);
    }
    if (!to_rgba(buf, path, error))
        return false;
    // Without `colorspace`, what the file carries (merltool's tag, EXR
    // chromaticities, oiio:ColorSpace), refused when those disagree.
    info = MapImageInfo();
    info.colorspace = colorspace;
    if (colorspace.empty()
        && !file_color_space(buf.spec(), colors, info.colorspace, info.source, info.warning, why)) {
        error = {ErrorKind::InvalidInput, format("\"{}\": {}", path, why)};
        return false;
    }
    if (!colors.to_working(buf, info.colorspace, why)) {
        error = {ErrorKind::InvalidInput, format("\"{}\": {}", path, why)};
        return false;
    }
    image = std::move(buf);
    return true;
}

bool map_geometry(
    const OIIO::ImageBuf& image, const std::string& name, ReflectanceMap& geometry, Error& error)
{
    const OIIO::ImageSpec& spec = image.spec();
    if (spec.width <= 0 || spec.width != spec.height) {
        error = {ErrorKind::InvalidInput,
            format("\"{}\" is {}x{}, a reflectance map must be square", name, spec.width,
                spec.height)};
        return false;
    }
    const int alpha = map_alpha_channel(spec);
    ReflectanceMap map;
    map.width = spec.width;
    for (int j = 0; j < spec.height; ++j)
        for (int i = 0; i < spec.width; ++i) {
            Vec3 n;
            if (!sphere_normal(i, j, spec.width, n))
                continue;
            if (alpha >= 0 && !(image.getchannel(spec.x + i, spec.y + j, 0, alpha) > 0.5f))
                continue;
            map.pixels.push_back(uint32_t(j * spec.width + i));
            map.normals.push_back(n);
        }
    geometry = std::move(map);
    return true;
}

} // namespace merlfit
