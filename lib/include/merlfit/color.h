#pragma once
/// \file color.h
/// Colour management through OCIO (via OIIO's ColorConfig): every image enters
/// the working space (the config's scene_linear role) before any arithmetic.

#include <OpenImageIO/color.h>
#include <OpenImageIO/imagebuf.h>

#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace merlfit {

/// An OCIO config and the working space it defines.
class ColorContext {
public:
    /// Opens `config_path`; empty means $OCIO, else the bundled merlfit.ocio.
    /// On failure ok() is false and error() says why.
    explicit ColorContext(const std::string& config_path = "");
    ~ColorContext();

    bool ok() const;
    const std::string& error() const;
    /// Path of the config in use.
    const std::string& config_path() const;
    /// Name of the working space (the colour space of role scene_linear).
    const std::string& working_space() const;
    /// True when `name` is a colour space or role of the config.
    bool has_space(const std::string& name) const;

    /// Converts RGB of `img` in place from `from` (empty: the image's
    /// oiio:ColorSpace, else scene_linear) to the working space; alpha untouched.
    bool to_working(OIIO::ImageBuf& img, const std::string& from, std::string& error) const;
    /// Converts RGB of `img` in place between two colour spaces of the config.
    bool convert(OIIO::ImageBuf& img, const std::string& from, const std::string& to,
        std::string& error) const;
    /// Name of the colour space a name, role or alias stands for in the config
    /// (OIIO's file tags "linear" and "sRGB" mapped to the config's spaces);
    /// empty when unknown.
    std::string canonical_space(const std::string& name) const;
    /// CIE xy chromaticities (R, G, B, white) of a colour space of the config,
    /// for the spaces merlfit knows the primaries of (Rec.709/sRGB, ACEScg,
    /// ACES2065-1, P3-D65, Rec.2020, CIE XYZ D65); false for others.
    bool chromaticities(const std::string& space, float xy[8]) const;
    /// The colour space of the config whose known chromaticities match `xy`
    /// within 0.002 (a linear one when several share them); empty when none.
    std::string space_of_chromaticities(const float xy[8]) const;

    /// Converts RGB of `img` in place from the working space to `to`.
    bool from_working(OIIO::ImageBuf& img, const std::string& to, std::string& error) const;
    /// Display-referred copy for PNG/JPEG quick looks, in place: RGB in the
    /// working space times 2^exposure_ev, through the OCIO display transform of
    /// `display` and `view` (as oiiotool --ociodisplay). Empty display: the
    /// config's default display; empty view: that display's default view.
    /// Alpha untouched; oiio:ColorSpace becomes the view's colour space.
    bool to_display(OIIO::ImageBuf& img, std::string& error, const std::string& display = "",
        const std::string& view = "", double exposure_ev = 0.0) const;
    /// The display and view `to_display` would use for these arguments (defaults
    /// resolved); false with error set when the config has no such display or
    /// view (the message lists the ones it has).
    bool resolve_display(const std::string& display, const std::string& view,
        std::string& display_out, std::string& view_out, std::string& error) const;

    /// What the active config defines, for --colorconfiginfo.
    struct Info {
        std::string path, working_space, description;
        std::vector<std::string> spaces; ///< colour space names, config order
        std::vector<std::pair<std::string, std::string>> roles; ///< role, colour space
        /// display, its views (the default display first, default view first)
        std::vector<std::pair<std::string, std::vector<std::string>>> displays;
        std::vector<std::string> looks;
    };
    Info info() const;

    /// The OIIO ColorConfig, for callers that need OIIO's colour functions.
    const OIIO::ColorConfig& oiio_config() const;

private:
    struct Impl;
    std::unique_ptr<Impl> m_impl;
};

/// The colour space of the pixels of an image file, from what the file carries:
/// merltool's own tag "merlfit:colorspace", the EXR "chromaticities" and
/// "oiio:ColorSpace", checked against one another. `space` is empty when the
/// file says nothing (the caller's default applies). Returns false with `error`
/// set when they disagree (e.g. another program converted the pixels after
/// merltool tagged them, which its Exif:ImageHistory shows). `source` names the
/// tag the space came from; `warning` is set when a tag was not understood.
bool file_color_space(const OIIO::ImageSpec& spec, const ColorContext& colors,
    std::string& space, std::string& source, std::string& warning, std::string& error);

/// Path of the bundled config, used when $OCIO is unset:
/// share/merlfit/ocio_configs/merlfit.ocio beside the library's own lib/
/// folder, in the build tree and in an installed (or moved) prefix alike.
std::string bundled_ocio_config();

} // namespace merlfit
