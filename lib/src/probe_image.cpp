// A loaded probe back as an image (a built-in probe written to a file, a probe
// after rotation and exposure) and the digest of its pixels (provenance).

#include "cache.h"

#include <merlfit/scene.h>

#include <OpenImageIO/strutil.h>

#include <cmath>

namespace merlfit {

using OIIO::Strutil::fmt::format;

bool probe_to_image(const Probe& probe, OIIO::ImageBuf& image, std::string& error)
{
    const int w = probe.width, h = probe.height;
    if (w <= 0 || h <= 0 || probe.rgb.size() != std::size_t(w) * h * 3) {
        error = format(
            "probe_to_image \"{}\": {}x{} with {} values", probe.name, w, h, probe.rgb.size());
        return false;
    }
    double turns = probe.rotate_deg / 360.0;
    turns -= std::floor(turns);
    if (probe.layout == ProbeLayout::Angular && turns != 0.0) {
        error = format("probe_to_image \"{}\": rotation {} degrees of an angular map is not baked "
                       "into an image; write it unrotated and give :rotate= when reading it",
            probe.name, probe.rotate_deg);
        return false;
    }
    OIIO::ImageSpec spec(w, h, 3, OIIO::TypeDesc::FLOAT);
    image.reset(spec);
    std::vector<float> out(probe.rgb.size());
    // Rotating by +DEG takes the light seen at u + DEG/360 to u: shift the
    // columns by turns·W texels, interpolating between the two nearest.
    const double shift = turns * w;
    const int whole = int(std::floor(shift));
    const float frac = float(shift - whole);
    for (int j = 0; j < h; ++j)
        for (int i = 0; i < w; ++i) {
            const float* a = &probe.rgb[(std::size_t(j) * w + (i + whole) % w) * 3];
            const float* b = &probe.rgb[(std::size_t(j) * w + (i + whole + 1) % w) * 3];
            float* o = &out[(std::size_t(j) * w + i) * 3];
            for (int c = 0; c < 3; ++c)
                o[c] = frac == 0.0f ? a[c] : (1.0f - frac) * a[c] + frac * b[c];
        }
    image.set_pixels(OIIO::ROI(0, w, 0, h, 0, 1, 0, 3), OIIO::TypeDesc::FLOAT, out.data());
    OIIO::ImageSpec& s = image.specmod();
    s.channelnames = {"R", "G", "B"};
    s.attribute("merlfit:probe_layout",
        probe.layout == ProbeLayout::Angular ? std::string("angular") : std::string("latlong"));
    return true;
}

std::string probe_digest(const Probe& probe)
{
    Digest d;
    d.update(std::string("probe-v1"));
    d.update_int(probe.width);
    d.update_int(probe.height);
    d.update_int(int(probe.layout));
    d.update_double(probe.rotate_deg);
    d.update_double(probe.exposure_ev);
    d.update(probe.rgb.data(), probe.rgb.size() * sizeof(float));
    return d.hex();
}

} // namespace merlfit
