#pragma once
/// \file color.h
/// Colour management through OCIO (via OIIO's ColorConfig): every image enters
/// the working space (the config's scene_linear role) before any arithmetic.

#include <OpenImageIO/color.h>
#include <OpenImageIO/imagebuf.h>

#include <memory>
#include <string>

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
    /// Converts RGB of `img` in place from the working space to `to`.
    bool from_working(OIIO::ImageBuf& img, const std::string& to, std::string& error) const;
    /// Display-referred 8-bit-ready copy for PNG/JPEG quick looks (sRGB display).
    bool to_display(OIIO::ImageBuf& img, std::string& error) const;

    /// The OIIO ColorConfig, for callers that need OIIO's colour functions.
    const OIIO::ColorConfig& oiio_config() const;

private:
    struct Impl;
    std::unique_ptr<Impl> m_impl;
};

/// Path of the bundled config, used when $OCIO is unset:
/// share/merlfit/ocio_configs/merlfit.ocio beside the library's own lib/
/// folder, in the build tree and in an installed (or moved) prefix alike.
std::string bundled_ocio_config();

}  // namespace merlfit
