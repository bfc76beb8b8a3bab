// The static check of a command line (order.h): one walk over the program with
// what each row needs, provides and uses.

#include "order.h"

#include <merlfit/files.h>

#include <OpenImageIO/strutil.h>

namespace merltool {

using OIIO::Strutil::fmt::format;

namespace {

const char* const kNoImage = "no current image (read a map with -i, or use --batch, first)";
const char* const kNoProbe = "no current probe (set one with --probe FILE or --probe builtin:NAME)";
const char* const kNoEstimate = "no current estimate (run --estimate, or -i an image carrying one)";

[[noreturn]] void usage(const Invocation& inv, const std::string& message)
{
    throw ToolError(ExitCode::Usage, inv.name(), message);
}

// Why a setting no later command used can affect nothing.
std::string unused_reason(Setting s)
{
    switch (s) {
    case Setting::Resolution:
        return "no --render, --relight or --directional after it renders an image";
    case Setting::Quality:
        return "no --estimate, --relight or --render after it uses it (or each gives its own "
               ":quality=)";
    case Setting::Basis:
    case Setting::Exclude:
        return "no command after it uses the basis (--estimate, --material, --basisinfo, "
               "--render NAME, or --relight, --directional, --write-merl of an estimate read "
               "from a file)";
    case Setting::None:
        break;
    }
    return "nothing after it uses it";
}

[[noreturn]] void unused(const Invocation& inv, const std::string& why)
{
    usage(inv, format("{} can affect nothing: {}", inv.shown(), why));
}

} // namespace

std::string Invocation::shown() const
{
    std::string s = token.empty() ? name() : token;
    for (const auto& a : args)
        s += " " + a;
    return s;
}

OrderCheck::OrderCheck(const merlfit::ColorContext* colors)
    : m_colors(colors)
{
}

void OrderCheck::check_space(const Invocation& inv, const std::string& cs) const
{
    if (cs.empty() || !m_colors || m_colors->has_space(cs))
        return;
    throw ToolError(ExitCode::Input, inv.name(),
        format("unknown colour space \"{}\" for \"{}\" (config \"{}\")", cs,
            inv.args.empty() ? std::string() : inv.args[0], m_colors->config_path()));
}

void OrderCheck::check_display(
    const Invocation& inv, const std::string& display, const std::string& view) const
{
    std::string d, v, error;
    if (m_colors && !m_colors->resolve_display(display, view, d, v, error))
        usage(inv, format("\"{}\": {}", inv.args.at(0), error));
}

void OrderCheck::check_path(const Invocation& inv) const
{
    const std::string& path = inv.args.at(0);
    bool tokens = false;
    for (std::size_t open = path.find('{'); open != std::string::npos;
         open = path.find('{', open + 1)) {
        std::size_t close = path.find('}', open);
        if (close == std::string::npos)
            break;
        const std::string word = path.substr(open, close - open + 1);
        if (word.find_first_of("{}", 1) != word.size() - 1)
            continue;
        if (!has_pattern_token(word))
            usage(inv,
                format("\"{}\" in \"{}\" is not a batch token ({{stem}}, {{name}}, {{dir}}, "
                       "{{index}})",
                    word, path));
        if (!in_batch())
            usage(inv,
                format("\"{}\" in \"{}\" is a batch token, but no --batch comes before it", word,
                    path));
        tokens = true;
    }
    if (tokens || !(inv.def->uses & kOutputArg))
        return;
    std::string error;
    if (!merlfit::check_output_file(path, "cannot write", error))
        throw ToolError(ExitCode::Output, inv.name(), error);
}

void OrderCheck::set(const Invocation& inv)
{
    const Setting s = inv.def->sets_setting;
    if (s == Setting::Exclude) {
        m_exclude.push_back({&inv, false});
        return;
    }
    Setter& slot = s == Setting::Resolution ? m_resolution
        : s == Setting::Quality             ? m_quality
                                            : m_basis;
    if (slot.inv && !slot.used && slot.inv->args != inv.args)
        unused(*slot.inv, format("{} replaces it before any command uses it", inv.shown()));
    if (!slot.inv || slot.used || slot.inv->args != inv.args)
        slot = {&inv, false}; // the same value again changes nothing
}

void OrderCheck::realize_render()
{
    if (!m_render)
        return;
    m_resolution.used = true;
    if (!m_render->mods.has("quality"))
        m_quality.used = true;
    m_render = nullptr;
}

void OrderCheck::need(const Invocation& inv)
{
    const unsigned needs = inv.def->needs;
    const bool geometry = (inv.def->uses & kGeometry) && !m_resolution.inv;
    if ((needs & kImage) || geometry)
        realize_render();
    if ((needs & kImage) && !(m_have & kImage))
        usage(inv, kNoImage);
    if ((needs & kProbe) && !(m_have & kProbe))
        usage(inv, kNoProbe);
    if ((needs & kEstimate) && !(m_have & kEstimate))
        usage(inv, kNoEstimate);
}

void OrderCheck::use(const Invocation& inv)
{
    const unsigned u = inv.def->uses;
    // A pending render uses --resolution and --quality when realized.
    if ((u & kResolution) && !(u & kLazy))
        m_resolution.used = true;
    if ((u & kQuality) && !(u & kLazy) && !inv.mods.has("quality"))
        m_quality.used = true;
    const bool of_file = (u & kEstimateBasis) && (m_have & kFileEstimate);
    if ((u & kBasis) || of_file || ((u & kNamedMaterial) && !render_reads_file(inv.args.at(0))))
        m_basis.used = true;
    if ((u & kExclude) || of_file)
        for (Setter& e : m_exclude)
            e.used = true;
}

void OrderCheck::provide(const Invocation& inv)
{
    const unsigned p = inv.def->provides;
    const unsigned u = inv.def->uses;
    if (p & kImage)
        realize_render(); // rendered before its image is replaced
    if (u & kLazy)
        m_render = &inv;
    if (u & kBatchList) {
        if (m_batch)
            usage(inv, "only one --batch per command line");
        m_batch = &inv;
    }
    if ((p & kEstimate) && !(p & kFileEstimate))
        m_have &= ~unsigned(kFileEstimate);
    m_have |= p;
}

void OrderCheck::finish()
{
    realize_render(); // a render still pending is done at the end
    if (m_resolution.inv && !m_resolution.used)
        unused(*m_resolution.inv, unused_reason(Setting::Resolution));
    if (m_quality.inv && !m_quality.used)
        unused(*m_quality.inv, unused_reason(Setting::Quality));
    if (m_basis.inv && !m_basis.used)
        unused(*m_basis.inv, unused_reason(Setting::Basis));
    for (const Setter& e : m_exclude)
        if (!e.used)
            unused(*e.inv, unused_reason(Setting::Exclude));
}

void OrderCheck::run(const std::vector<Invocation>& program)
{
    for (const Invocation& inv : program) {
        if (inv.def->global)
            continue;
        if (inv.def->check)
            inv.def->check(inv, *this);
        if (inv.def->uses & (kOutputArg | kInputArg))
            check_path(inv);
        if (inv.def->sets_setting != Setting::None) {
            set(inv);
            continue;
        }
        need(inv);
        use(inv);
        provide(inv);
    }
    finish();
}

} // namespace merltool
