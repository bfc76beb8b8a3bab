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

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <vector>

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

bool ColorContext::convert(OIIO::ImageBuf& img, const std::string& from, const std::string& to,
    std::string& error) const
{
    return m_impl->convert(img, from, to, "convert", error);
}

std::string ColorContext::canonical_space(const std::string& name) const
{
    return m_impl->resolve(name);
}

bool ColorContext::from_working(
    OIIO::ImageBuf& img, const std::string& to, std::string& error) const
{
    return m_impl->convert(img, m_impl->working, to, "from_working", error);
}

bool ColorContext::resolve_display(const std::string& display, const std::string& view,
    std::string& display_out, std::string& view_out, std::string& error) const
{
    const Impl& d = *m_impl;
    if (!d.ok) {
        error = "colour config not usable: " + d.error;
        return false;
    }
    try {
        std::vector<std::string> displays;
        for (int k = 0; k < d.ocio->getNumDisplays(); ++k)
            displays.push_back(d.ocio->getDisplay(k));
        display_out = display.empty() ? std::string(d.ocio->getDefaultDisplay()) : display;
        if (std::find(displays.begin(), displays.end(), display_out) == displays.end()) {
            error = OIIO::Strutil::fmt::format(
                "OCIO config \"{}\" has no display \"{}\" (displays: {})", d.path, display_out,
                OIIO::Strutil::join(displays, ", "));
            return false;
        }
        std::vector<std::string> views;
        for (int k = 0; k < d.ocio->getNumViews(display_out.c_str()); ++k)
            views.push_back(d.ocio->getView(display_out.c_str(), k));
        view_out = view.empty() ? std::string(d.ocio->getDefaultView(display_out.c_str())) : view;
        if (std::find(views.begin(), views.end(), view_out) == views.end()) {
            error = OIIO::Strutil::fmt::format(
                "OCIO config \"{}\": display \"{}\" has no view \"{}\" (views: {})", d.path,
                display_out, view_out, OIIO::Strutil::join(views, ", "));
            return false;
        }
    } catch (const OCIO::Exception& e) {
        error = OIIO::Strutil::fmt::format("OCIO config \"{}\": {}", d.path, e.what());
        return false;
    }
    return true;
}

bool ColorContext::to_display(OIIO::ImageBuf& img, std::string& error, const std::string& display,
    const std::string& view, double exposure_ev) const
{
    const Impl& d = *m_impl;
    std::string disp, vw;
    if (!resolve_display(display, view, disp, vw, error)) {
        error = "to_display: " + error;
        return false;
    }
    if (img.nchannels() < 3) {
        error = OIIO::Strutil::fmt::format(
            "to_display: image has {} channels, a display transform needs RGB", img.nchannels());
        return false;
    }
    if (exposure_ev != 0.0) {
        const float gain = float(std::exp2(exposure_ev));
        if (!std::isfinite(gain) || gain <= 0) {
            error = OIIO::Strutil::fmt::format(
                "to_display: exposure {} EV gives gain {}", exposure_ev, gain);
            return false;
        }
        std::vector<float> g(img.nchannels(), 1.0f);
        for (int c = 0; c < 3; ++c)
            g[c] = gain;
        if (!OIIO::ImageBufAlgo::mul(img, img, g)) {
            error = "to_display: exposure: " + img.geterror();
            return false;
        }
    }
    // Alpha is a validity mask, not coverage: no unpremultiply.
    if (!OIIO::ImageBufAlgo::ociodisplay(
            img, img, disp, vw, d.working, "", false, "", "", d.oiio.get())) {
        error = OIIO::Strutil::fmt::format(
            "to_display: display \"{}\" view \"{}\": {}", disp, vw, img.geterror());
        return false;
    }
    std::string cs;
    if (const char* name = d.oiio->getDisplayViewColorSpaceName(disp.c_str(), vw.c_str()))
        cs = name;
    img.specmod().attribute("oiio:ColorSpace", cs.empty() ? disp : cs);
    img.specmod().attribute("merlfit:display", disp);
    img.specmod().attribute("merlfit:view", vw);
    return true;
}

ColorContext::Info ColorContext::info() const
{
    const Impl& d = *m_impl;
    Info info;
    info.path = d.path;
    info.working_space = d.working;
    if (!d.ok || !d.ocio)
        return info;
    try {
        info.description = d.ocio->getDescription();
        for (int k = 0; k < d.ocio->getNumColorSpaces(); ++k)
            info.spaces.push_back(d.ocio->getColorSpaceNameByIndex(k));
        for (int k = 0; k < d.ocio->getNumRoles(); ++k) {
            const char* role = d.ocio->getRoleName(k);
            auto cs = d.ocio->getColorSpace(role);
            info.roles.emplace_back(role, cs ? cs->getName() : "");
        }
        const std::string def = d.ocio->getDefaultDisplay();
        for (int k = 0; k < d.ocio->getNumDisplays(); ++k) {
            const std::string disp = d.ocio->getDisplay(k);
            std::vector<std::string> views;
            const std::string defview = d.ocio->getDefaultView(disp.c_str());
            views.push_back(defview);
            for (int v = 0; v < d.ocio->getNumViews(disp.c_str()); ++v)
                if (d.ocio->getView(disp.c_str(), v) != defview)
                    views.push_back(d.ocio->getView(disp.c_str(), v));
            if (disp == def)
                info.displays.insert(info.displays.begin(), {disp, views});
            else
                info.displays.emplace_back(disp, views);
        }
        for (int k = 0; k < d.ocio->getNumLooks(); ++k)
            info.looks.push_back(d.ocio->getLookNameByIndex(k));
    } catch (const OCIO::Exception&) {
    }
    return info;
}

const OIIO::ColorConfig& ColorContext::oiio_config() const { return *m_impl->oiio; }

} // namespace merlfit
