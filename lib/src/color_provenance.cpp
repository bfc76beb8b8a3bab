// Where the colour space of a file's pixels comes from: the chromaticities of
// the colour spaces merlfit knows, and the checks of a file's own tags
// (merlfit:colorspace, chromaticities, oiio:ColorSpace, Exif:ImageHistory)
// against one another.

#include <merlfit/color.h>

#include <OpenImageIO/strutil.h>

#include <cmath>

namespace merlfit {

using OIIO::Strutil::fmt::format;

namespace {

struct KnownPrimaries {
    const char* label;
    float xy[8]; ///< R, G, B, white
    /// Names and aliases in the ASWF cg-config and merlfit.ocio; linear first.
    std::vector<const char*> names;
};

const std::vector<KnownPrimaries>& known_primaries()
{
    static const std::vector<KnownPrimaries> table = {
        {"Rec.709", {0.64f, 0.33f, 0.30f, 0.60f, 0.15f, 0.06f, 0.3127f, 0.3290f},
            {"Linear Rec.709 (sRGB)", "lin_rec709", "Utility - Linear - sRGB", "sRGB - Texture",
                "srgb_tx", "Utility - sRGB - Texture", "Gamma 2.2 Rec.709 - Texture",
                "Gamma 1.8 Rec.709 - Texture"}},
        {"ACES AP1", {0.713f, 0.293f, 0.165f, 0.830f, 0.128f, 0.044f, 0.32168f, 0.33767f},
            {"ACEScg", "lin_ap1", "ACES - ACEScg", "ACEScct", "ACES - ACEScct", "ACEScc"}},
        {"ACES AP0", {0.7347f, 0.2653f, 0.0f, 1.0f, 0.0001f, -0.0770f, 0.32168f, 0.33767f},
            {"ACES2065-1", "aces2065_1", "ACES - ACES2065-1"}},
        {"P3-D65", {0.680f, 0.320f, 0.265f, 0.690f, 0.150f, 0.060f, 0.3127f, 0.3290f},
            {"Linear P3-D65", "lin_p3d65", "Display P3 - Display", "P3-D65 - Display"}},
        {"Rec.2020", {0.708f, 0.292f, 0.170f, 0.797f, 0.131f, 0.046f, 0.3127f, 0.3290f},
            {"Linear Rec.2020", "lin_rec2020", "Rec.2100-PQ - Display"}},
    };
    return table;
}

const KnownPrimaries* primaries_of(const ColorContext& colors, const std::string& space)
{
    const std::string cs = colors.canonical_space(space);
    if (cs.empty())
        return nullptr;
    for (const auto& k : known_primaries())
        for (const char* n : k.names)
            if (colors.canonical_space(n) == cs)
                return &k;
    return nullptr;
}

bool same_xy(const float a[8], const float b[8])
{
    for (int k = 0; k < 8; ++k)
        if (!(std::fabs(a[k] - b[k]) <= 0.002f))
            return false;
    return true;
}

std::string xy_text(const float xy[8])
{
    return format("R {:.4f},{:.4f} G {:.4f},{:.4f} B {:.4f},{:.4f} W {:.4f},{:.4f}", xy[0], xy[1],
        xy[2], xy[3], xy[4], xy[5], xy[6], xy[7]);
}

// OIIO's defaults for formats that cannot say more: no information.
bool generic_tag(const std::string& s)
{
    return s.empty() || OIIO::Strutil::iequals(s, "linear") || OIIO::Strutil::iequals(s, "sRGB");
}

// The oiiotool (or other) commands that ran on the file after merltool last
// wrote it and changed what its pixels mean; empty when none did.
std::string colour_commands_after_merltool(const OIIO::ImageSpec& spec)
{
    const std::string software = spec.get_string_attribute("Software");
    if (OIIO::Strutil::starts_with(software, "merltool"))
        return {};
    std::vector<std::string> lines
        = OIIO::Strutil::splits(spec.get_string_attribute("Exif:ImageHistory"), "\n");
    std::size_t first = 0;
    for (std::size_t k = 0; k < lines.size(); ++k)
        if (OIIO::Strutil::starts_with(OIIO::Strutil::strip(lines[k]), "merltool"))
            first = k + 1;
    static const char* const kColourOps[] = {"--colorconvert", "--tocolorspace", "--ociodisplay",
        "--ociolook", "--ociofiletransform", "--ccmatrix", "--iscolorspace"};
    for (std::size_t k = first; k < lines.size(); ++k)
        for (const char* op : kColourOps)
            if (lines[k].find(op + 1) != std::string::npos) // oiiotool takes -op and --op
                return OIIO::Strutil::strip(lines[k]);
    return {};
}

} // namespace

bool ColorContext::chromaticities(const std::string& space, float xy[8]) const
{
    const KnownPrimaries* k = primaries_of(*this, space);
    if (!k)
        return false;
    std::copy(k->xy, k->xy + 8, xy);
    return true;
}

std::string ColorContext::space_of_chromaticities(const float xy[8]) const
{
    for (const auto& k : known_primaries())
        if (same_xy(k.xy, xy))
            for (const char* n : k.names) {
                std::string cs = canonical_space(n);
                if (!cs.empty())
                    return cs;
            }
    return {};
}

bool file_color_space(const OIIO::ImageSpec& spec, const ColorContext& colors, std::string& space,
    std::string& source, std::string& warning, std::string& error)
{
    space.clear();
    source.clear();
    warning.clear();
    std::string& note = source;
    const std::string recorded = spec.get_string_attribute("merlfit:colorspace");
    const std::string tagged = spec.get_string_attribute("oiio:ColorSpace");
    float xy[8];
    bool has_xy = false;
    if (const OIIO::ParamValue* p = spec.find_attribute("chromaticities")) {
        if (p->type().basetype == OIIO::TypeDesc::FLOAT
            && p->type().numelements() * p->type().aggregate == 8) {
            std::copy((const float*)p->data(), (const float*)p->data() + 8, xy);
            has_xy = true;
        }
    }
    if (!recorded.empty()) {
        if (colors.canonical_space(recorded).empty()) {
            error = format("merlfit:colorspace \"{}\" is not a colour space of config \"{}\"",
                recorded, colors.config_path());
            return false;
        }
        const std::string later = colour_commands_after_merltool(spec);
        if (!later.empty()) {
            error = format("merlfit:colorspace says \"{}\", but another program changed the "
                           "pixels after merltool wrote them (Exif:ImageHistory: \"{}\"); say "
                           "their colour space with :colorspace=CS",
                recorded, later);
            return false;
        }
        float want[8];
        if (has_xy && colors.chromaticities(recorded, want) && !same_xy(want, xy)) {
            std::string other = colors.space_of_chromaticities(xy);
            error = format("merlfit:colorspace says \"{}\" ({}), but the file's chromaticities "
                           "are {}{}; say the pixels' colour space with :colorspace=CS",
                recorded, xy_text(want), xy_text(xy),
                other.empty() ? std::string() : " (\"" + other + "\")");
            return false;
        }
        if (!generic_tag(tagged) && !colors.canonical_space(tagged).empty()
            && colors.canonical_space(tagged) != colors.canonical_space(recorded)) {
            error = format("merlfit:colorspace says \"{}\" but oiio:ColorSpace says \"{}\"; say "
                           "the pixels' colour space with :colorspace=CS",
                recorded, tagged);
            return false;
        }
        space = recorded;
        note = "merlfit:colorspace";
        return true;
    }
    if (!generic_tag(tagged) && !colors.canonical_space(tagged).empty()) {
        space = tagged;
        note = "oiio:ColorSpace";
        float want[8];
        if (has_xy && colors.chromaticities(tagged, want) && !same_xy(want, xy)) {
            error = format("oiio:ColorSpace says \"{}\" ({}), but the file's chromaticities are "
                           "{}; say the pixels' colour space with :colorspace=CS",
                tagged, xy_text(want), xy_text(xy));
            return false;
        }
        return true;
    }
    if (has_xy) {
        space = colors.space_of_chromaticities(xy);
        if (space.empty()) {
            warning = format("chromaticities {} match no colour space of config \"{}\" merlfit "
                             "knows; the pixels are read as {}",
                xy_text(xy), colors.config_path(),
                tagged.empty() ? std::string("scene_linear") : tagged);
            space = tagged;
        } else {
            note = "chromaticities";
        }
    } else {
        space = tagged;
    }
    return true;
}

} // namespace merlfit
