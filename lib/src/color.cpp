// Colour management: an OCIO config opened once, the working space of its
// scene_linear role, and RGB conversions of ImageBufs through OIIO (which is
// built on the same OCIO). OCIO is also used directly to resolve names, roles
// and aliases, which OIIO 2.4's ColorConfig does not expose.

#include <merlfit/color.h>
#include <merlfit/files.h>

#include <OpenColorIO/OpenColorIO.h>
#include <OpenImageIO/color.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/strutil.h>

#include <cstdlib>

namespace OCIO = OCIO_NAMESPACE;

namespace merlfit {

struct ColorContext::Impl {
    std::string path;
    std::string working;
    std::string error;
    std::unique_ptr<OIIO::ColorConfig> oiio;
    OCIO::ConstConfigRcPtr ocio;
    bool ok = false;

    // Colour space name of `name` in the config (roles and aliases resolved),
    // with OIIO's generic file tags ("linear", "sRGB") mapped to the config's
    // spaces; empty when unknown.
    std::string resolve(const std::string& name) const
    {
        if (!ocio || name.empty())
            return {};
        try {
            if (auto cs = ocio->getColorSpace(name.c_str()))
                return cs->getName();
        } catch (const OCIO::Exception&) {
            return {};
        }
        // Tags OIIO writes into oiio:ColorSpace when a file says nothing more.
        if (OIIO::Strutil::iequals(name, "linear") || OIIO::Strutil::iequals(name, "scene_linear"))
            return working;
        if (OIIO::Strutil::iequals(name, "srgb")) {
            for (const char* alt : {"sRGB - Texture", "srgb_tx", "srgb_texture"})
                if (auto cs = ocio->getColorSpace(alt))
                    return cs->getName();
        }
        return {};
    }

    bool convert(OIIO::ImageBuf& img, const std::string& from, const std::string& to,
        const char* func, std::string& err) const
    {
        if (!ok) {
            err = std::string(func) + ": colour config not usable: " + error;
            return false;
        }
        if (img.nchannels() < 3) {
            err = OIIO::Strutil::fmt::format(
                "{}: image has {} channels, colour conversion needs RGB", func, img.nchannels());
            return false;
        }
        std::string src = resolve(from), dst = resolve(to);
        for (const auto& pair : {std::make_pair(&src, &from), std::make_pair(&dst, &to)}) {
            if (pair.first->empty()) {
                err = OIIO::Strutil::fmt::format(
                    "{}: unknown colour space \"{}\" in OCIO config \"{}\"", func, *pair.second,
                    path);
                return false;
            }
        }
        if (src == dst)
            return true;
        auto proc = oiio->createColorProcessor(src, dst);
        if (!proc) {
            err = OIIO::Strutil::fmt::format(
                "{}: OCIO config \"{}\" has no transform \"{}\" -> \"{}\"", func, path, src, dst);
            return false;
        }
        // Alpha is a validity mask, not coverage: RGB is converted as stored
        // (unpremult = false) and alpha is copied unchanged.
        if (!OIIO::ImageBufAlgo::colorconvert(img, img, proc.get(), false)) {
            err = OIIO::Strutil::fmt::format(
                "{}: \"{}\" -> \"{}\": {}", func, src, dst, img.geterror());
            return false;
        }
        img.specmod().attribute("oiio:ColorSpace", dst);
        return true;
    }
};

ColorContext::ColorContext(const std::string& config_path)
    : m_impl(new Impl)
{
    Impl& d = *m_impl;
    d.path = config_path;
    if (d.path.empty()) {
        const char* env = std::getenv("OCIO");
        d.path = (env && *env) ? env : bundled_ocio_config();
    }
    // A FIFO or directory given as the config would block or confuse OCIO.
    std::string why;
    if (!check_input_file(d.path, "ColorContext: OCIO config", why)) {
        d.error = why;
        return;
    }
    try {
        d.ocio = OCIO::Config::CreateFromFile(d.path.c_str());
    } catch (const OCIO::Exception& e) {
        d.error = OIIO::Strutil::fmt::format(
            "ColorContext: cannot open OCIO config \"{}\": {}", d.path, e.what());
        return;
    }
    d.oiio.reset(new OIIO::ColorConfig(d.path));
    if (d.oiio->has_error()) {
        d.error = OIIO::Strutil::fmt::format(
            "ColorContext: OIIO cannot use OCIO config \"{}\": {}", d.path, d.oiio->geterror());
        return;
    }
    auto cs = d.ocio->getColorSpace(OCIO::ROLE_SCENE_LINEAR);
    if (!cs) {
        d.error = OIIO::Strutil::fmt::format(
            "ColorContext: OCIO config \"{}\" defines no scene_linear role", d.path);
        return;
    }
    d.working = cs->getName();
    d.ok = true;
}

ColorContext::~ColorContext() = default;

bool ColorContext::ok() const { return m_impl->ok; }
const std::string& ColorContext::error() const { return m_impl->error; }
const std::string& ColorContext::config_path() const { return m_impl->path; }
const std::string& ColorContext::working_space() const { return m_impl->working; }

bool ColorContext::has_space(const std::string& name) const
{
    return !m_impl->resolve(name).empty();
}

bool ColorContext::to_working(
    OIIO::ImageBuf& img, const std::string& from, std::string& error) const
{
    std::string src = from;
    if (src.empty())
        src = img.spec().get_string_attribute("oiio:ColorSpace");
    if (src.empty())
        src = OCIO::ROLE_SCENE_LINEAR;
    return m_impl->convert(img, src, m_impl->working, "to_working", error);
}

bool ColorContext::from_working(
    OIIO::ImageBuf& img, const std::string& to, std::string& error) const
{
    return m_impl->convert(img, m_impl->working, to, "from_working", error);
}

bool ColorContext::to_display(OIIO::ImageBuf& img, std::string& error) const
{
    const Impl& d = *m_impl;
    if (!d.ok) {
        error = "to_display: colour config not usable: " + d.error;
        return false;
    }
    // The config's sRGB texture space, else the colour space of the default
    // display's default view.
    std::string target = d.resolve("sRGB - Texture");
    if (target.empty())
        target = d.resolve("sRGB");
    if (target.empty()) {
        if (const char* display = d.oiio->getDefaultDisplayName()) {
            const char* view = d.oiio->getDefaultViewName(display);
            if (view)
                if (const char* cs = d.oiio->getDisplayViewColorSpaceName(display, view))
                    target = d.resolve(cs);
        }
    }
    if (target.empty()) {
        error = OIIO::Strutil::fmt::format(
            "to_display: OCIO config \"{}\" has no display view and no \"sRGB - Texture\" space",
            d.path);
        return false;
    }
    return d.convert(img, d.working, target, "to_display", error);
}

const OIIO::ColorConfig& ColorContext::oiio_config() const { return *m_impl->oiio; }

} // namespace merlfit
