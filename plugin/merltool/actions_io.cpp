// merltool image and file commands: -i, -o, --write-merl, --synth-basis, and
// the helpers that turn the current image into a reflectance map.

#include "commands.h"
#include "order.h"
#include "shard.h"

#include <merlfit/files.h>
#include <merlfit/merl.h>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <unistd.h>

namespace merltool {

using OIIO::Strutil::fmt::format;
namespace fs = std::filesystem;

namespace {

std::string lower_extension(const std::string& path)
{
    std::string ext = fs::path(path).extension().string();
    if (!ext.empty() && ext[0] == '.')
        ext.erase(0, 1);
    return OIIO::Strutil::lower(ext);
}

// Formats whose pixels are display-referred 8-bit: quick looks through the
// config's sRGB display transform.
bool is_eight_bit_format(const std::string& ext)
{
    static const char* const kExts[]
        = {"png", "jpg", "jpeg", "jpe", "jfif", "bmp", "gif", "webp", "tga"};
    for (const char* e : kExts)
        if (ext == e)
            return true;
    return false;
}

} // namespace

bool is_display_format(const std::string& path)
{
    return is_eight_bit_format(lower_extension(path));
}

bool has_pattern_token(const std::string& pattern)
{
    for (const char* t : {"{stem}", "{name}", "{dir}", "{index}"})
        if (pattern.find(t) != std::string::npos)
            return true;
    return false;
}

std::string expand_pattern(const std::string& pattern, const BatchItem& item)
{
    if (!item.active)
        return pattern;
    fs::path p(item.path);
    std::string dir = p.parent_path().string();
    if (dir.empty())
        dir = ".";
    std::string out = pattern;
    out = OIIO::Strutil::replace(out, "{stem}", p.stem().string(), true);
    out = OIIO::Strutil::replace(out, "{name}", p.filename().string(), true);
    out = OIIO::Strutil::replace(out, "{dir}", dir, true);
    out = OIIO::Strutil::replace(out, "{index}", std::to_string(item.index), true);
    return out;
}

const merlfit::ReflectanceMap& current_map(State& st, const std::string& command)
{
    if (!st.image.valid)
        throw ToolError(ExitCode::Usage, command, "no current image (read a map with -i first)");
    realize_image(st);
    if (!st.image.has_map) {
        merlfit::ReflectanceMap map;
        merlfit::Error error;
        if (!merlfit::map_from_image(st.image.buf, st.image.name, map, error))
            throw ToolError(command, error.kind, error.message);
        st.image.map = std::move(map);
        st.image.has_map = true;
    }
    return st.image.map;
}

merlfit::ReflectanceMap render_geometry(State& st, const std::string& command)
{
    if (st.settings.resolution > 0)
        return merlfit::sphere_geometry(st.settings.resolution);
    if (!st.image.valid)
        return merlfit::sphere_geometry(128);
    realize_image(st);
    merlfit::ReflectanceMap g;
    if (st.image.has_map) {
        g.width = st.image.map.width;
        g.pixels = st.image.map.pixels;
        g.normals = st.image.map.normals;
        return g;
    }
    merlfit::Error error;
    if (!merlfit::map_geometry(st.image.buf, st.image.name, g, error))
        throw ToolError(command, error.kind, error.message + " (or give --resolution W)");
    return g;
}

void set_rendered_image(State& st, const std::string& name, const merlfit::ReflectanceMap& geometry,
    std::vector<float> rgb, bool carries_estimate)
{
    CurrentImage img;
    img.valid = true;
    img.name = name;
    img.buf = merlfit::map_to_image(geometry, rgb);
    OIIO::ImageSpec& spec = img.buf.specmod();
    const std::string& ws = st.shared->colors().working_space();
    spec.attribute("oiio:ColorSpace", ws);
    spec.attribute("merlfit:working_space", ws);
    // The history of what the image was made from goes on.
    if (st.image.valid) {
        std::string history = st.image.buf.spec().get_string_attribute("Exif:ImageHistory");
        if (!history.empty())
            spec.attribute("Exif:ImageHistory", history);
    }
    if (carries_estimate && st.estimate.valid)
        merlfit::write_estimate_metadata(spec, st.estimate.record);
    img.has_map = true;
    img.map.width = geometry.width;
    img.map.pixels = geometry.pixels;
    img.map.normals = geometry.normals;
    img.map.rgb = std::move(rgb);
    st.image = std::move(img);
}

void cmd_input(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    const std::string& path = inv.args.at(0);
    StageTimer timer(*st.shared, "read image");
    OIIO::ImageBuf buf;
    merlfit::MapImageInfo info;
    merlfit::Error error;
    if (!merlfit::read_map_image(
            path, inv.mods.get("colorspace"), st.shared->colors(), buf, info, error))
        throw ToolError(cmd, error.kind, error.message);
    if (!info.warning.empty())
        st.shared->warn(st.settings, cmd, format("\"{}\": {}", path, info.warning));
    if (st.settings.verbose && !info.source.empty())
        std::printf("merltool: -i \"%s\": pixels in \"%s\" (from %s)\n", path.c_str(),
            info.colorspace.c_str(), info.source.c_str());
    const bool carries = merlfit::has_estimate_metadata(buf.spec());
    if (carries) {
        merlfit::EstimateRecord record;
        std::string why;
        if (!merlfit::read_estimate_metadata(buf.spec(), record, why))
            throw ToolError(ExitCode::Input, cmd, format("\"{}\": {}", path, why));
        st.estimate = {true, std::move(record), nullptr, nullptr};
    }
    st.image = CurrentImage();
    st.image.valid = true;
    st.image.name = path;
    st.image.buf = std::move(buf);
    remember_input(st);
    if (st.settings.verbose)
        std::printf("merltool: -i \"%s\": %dx%d, %d channels%s\n", path.c_str(),
            st.image.buf.spec().width, st.image.buf.spec().height, st.image.buf.nchannels(),
            carries ? ", carries an estimate" : "");
}

void stamp_history(OIIO::ImageSpec& spec, const Shared& shared)
{
    const std::string line = shared.command_line();
    spec.attribute("Software", format("merltool {} : {}", merlfit::version(), line));
    std::string history = spec.get_string_attribute("Exif:ImageHistory");
    std::vector<std::string> lines = OIIO::Strutil::splits(history, "\n");
    if (lines.empty() || lines.back() != line)
        history += (history.empty() ? "" : "\n") + line;
    spec.attribute("Exif:ImageHistory", history);
}

void make_output_dir(const std::string& path, const std::string& command)
{
    fs::path dir = fs::path(path).parent_path();
    if (dir.empty())
        return;
    std::error_code ec;
    if (fs::is_directory(dir, ec))
        return;
    fs::create_directories(dir, ec);
    if (ec || !fs::is_directory(dir))
        throw ToolError(ExitCode::Output, command,
            format("cannot write \"{}\": cannot create directory \"{}\": {}", path, dir.string(),
                ec ? ec.message() : std::string("not a directory")));
}

namespace {

// `out` converted from the working space to colour space `cs` of -o or
// --write-probe, and tagged with it; throws ToolError(Input) naming `path`.
// (An unknown `cs` was refused by the order check before any work.)
void convert_output(const merlfit::ColorContext& colors, OIIO::ImageBuf& out,
    const std::string& cs, const std::string& path, const std::string& cmd)
{
    std::string error;
    if (!colors.from_working(out, cs, error))
        throw ToolError(ExitCode::Input, cmd, format("\"{}\": {}", path, error));
    out.specmod().attribute("oiio:ColorSpace", cs);
}

// The image format of an output path's extension; throws ToolError(Output)
// when there is none.
std::string output_format(const std::string& path, const std::string& command)
{
    std::string ext = lower_extension(path);
    if (ext.empty())
        throw ToolError(ExitCode::Output, command,
            format("cannot write \"{}\": no file extension to choose a format", path));
    if (!OIIO::ImageOutput::create(ext))
        throw ToolError(ExitCode::Output, command,
            format("cannot write \"{}\": no image format writes the extension \".{}\"", path, ext));
    return ext;
}

// Writes `buf` to `path` whole or not at all: a temporary file in the same
// directory, renamed over the target only once complete.
void write_atomic(const OIIO::ImageBuf& buf, const std::string& path, OIIO::TypeDesc dtype,
    const std::string& command)
{
    const std::string ext = output_format(path, command);
    make_output_dir(path, command);
    std::string error;
    bool ok = merlfit::write_file_atomic(
        path, "cannot write",
        [&](const std::string& tmp, std::string& why) {
            if (buf.write(tmp, dtype, ext))
                return true;
            why = buf.geterror();
            if (why.empty())
                why = "the " + ext + " writer failed without a reason";
            return false;
        },
        error);
    if (!ok)
        throw ToolError(ExitCode::Output, command, error);
}

} // namespace

OIIO::TypeDesc output_type(const std::string& s, const std::string& command)
{
    if (s.empty())
        return OIIO::TypeUnknown;
    if (s == "half")
        return OIIO::TypeHalf;
    if (s == "float")
        return OIIO::TypeFloat;
    if (s == "uint8")
        return OIIO::TypeUInt8;
    if (s == "uint16")
        return OIIO::TypeUInt16;
    throw ToolError(
        ExitCode::Usage, command, ":type=" + s + " is not one of half, float, uint8, uint16");
}

namespace {

// The pixels -o writes: scene-referred in the working space or in
// :colorspace=, or display-referred through the config's display/view (8-bit
// formats by default, any format with :display= or :view=).
void output_pixels(State& st, const Invocation& inv, const std::string& path, OIIO::ImageBuf& out)
{
    const std::string cmd = inv.name();
    const std::string cs = inv.mods.get("colorspace");
    const merlfit::ColorContext& colors = st.shared->colors();
    const bool eight_bit = is_eight_bit_format(lower_extension(path));
    std::string error;
    const bool display_referred
        = cs.empty() && (eight_bit || inv.mods.has("display") || inv.mods.has("view"));
    if (!cs.empty()) {
        convert_output(colors, out, cs, path, cmd);
    } else if (display_referred) {
        const double ev = inv.mods.get_double("exposure", 0.0, cmd);
        if (!colors.to_display(out, error, inv.mods.get("display"), inv.mods.get("view"), ev))
            throw ToolError(ExitCode::Usage, cmd, format("\"{}\": {}", path, error));
    } else {
        out.specmod().attribute("oiio:ColorSpace", colors.working_space());
    }
}

// The pixels' colour space in keys that survive OpenEXR (which drops
// oiio:ColorSpace): merlfit:colorspace, which -i reads back, and the standard
// chromaticities. An estimate keeps the working space of its solve.
void tag_colour(OIIO::ImageSpec& spec, const merlfit::ColorContext& colors)
{
    if (!merlfit::has_estimate_metadata(spec))
        spec.attribute("merlfit:working_space", colors.working_space());
    const std::string pixels = spec.get_string_attribute("oiio:ColorSpace", colors.working_space());
    spec.attribute("merlfit:colorspace", pixels);
    float xy[8];
    if (colors.chromaticities(pixels, xy))
        spec.attribute("chromaticities", OIIO::TypeDesc(OIIO::TypeDesc::FLOAT, 8), xy);
    else
        spec.erase_attribute("chromaticities");
}

} // namespace

void cmd_output(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    if (!st.image.valid)
        throw ToolError(ExitCode::Usage, cmd, "no current image to write");
    realize_image(st);
    const std::string path = expand_pattern(inv.args.at(0), st.item);
    OIIO::TypeDesc dtype = output_type(inv.mods.get("type"), cmd);
    const merlfit::ColorContext& colors = st.shared->colors();
    StageTimer timer(*st.shared, "write image");

    OIIO::ImageBuf out;
    if (!out.copy(st.image.buf)) // e.g. out of memory for a huge image
        throw ToolError(ExitCode::Output, cmd,
            format("cannot write \"{}\": copying the image failed: {}", path, out.geterror()));
    output_pixels(st, inv, path, out);
    if (inv.mods.get_int("uncertainty", 0, cmd) != 0) // scene-referred: check_output
        out = with_sigma_channels(st, out, cmd);
    tag_colour(out.specmod(), colors);
    stamp_history(out.specmod(), *st.shared);
    if (dtype == OIIO::TypeUnknown && is_eight_bit_format(lower_extension(path)))
        dtype = OIIO::TypeUInt8;
    write_atomic(out, path, dtype, cmd);
    st.shared->report_append("outputs", {{"file", path}, {"image", st.image.name}});
    if (st.settings.verbose)
        std::printf("merltool: -o \"%s\" (%s)\n", path.c_str(),
            out.spec().get_string_attribute("oiio:ColorSpace").c_str());
}

void cmd_write_probe(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    if (!st.probe)
        throw ToolError(ExitCode::Usage, cmd,
            "no current probe (set one with --probe FILE or --probe builtin:NAME)");
    const std::string path = expand_pattern(inv.args.at(0), st.item);
    OIIO::TypeDesc dtype = output_type(inv.mods.get("type"), cmd);
    const merlfit::ColorContext& colors = st.shared->colors();
    StageTimer timer(*st.shared, "write probe");
    OIIO::ImageBuf out;
    std::string error;
    if (!merlfit::probe_to_image(*st.probe, out, error))
        throw ToolError(ExitCode::Usage, cmd, error);
    std::string cs = inv.mods.get("colorspace");
    if (cs.empty())
        out.specmod().attribute("oiio:ColorSpace", colors.working_space());
    else
        convert_output(colors, out, cs, path, cmd);
    out.specmod().attribute(
        "merlfit:colorspace", out.spec().get_string_attribute("oiio:ColorSpace"));
    out.specmod().attribute("merlfit:working_space", colors.working_space());
    out.specmod().attribute("merlfit:probe", st.probe_spec);
    out.specmod().attribute("merlfit:probe_digest", merlfit::probe_digest(*st.probe));
    float xy[8];
    if (colors.chromaticities(out.spec().get_string_attribute("oiio:ColorSpace"), xy))
        out.specmod().attribute("chromaticities", OIIO::TypeDesc(OIIO::TypeDesc::FLOAT, 8), xy);
    stamp_history(out.specmod(), *st.shared);
    write_atomic(out, path, dtype, cmd);
    st.shared->report_append("outputs", {{"file", path}, {"probe", st.probe_spec}});
    if (st.settings.verbose)
        std::printf("merltool: --write-probe \"%s\": %s %dx%d\n", path.c_str(),
            st.probe_spec.c_str(), st.probe->width, st.probe->height);
}

void cmd_write_merl(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    if (!st.estimate.valid)
        throw ToolError(ExitCode::Usage, cmd,
            "no current estimate (run --estimate, or -i an image carrying one)");
    const std::string path = expand_pattern(inv.args.at(0), st.item);
    auto basis = estimate_basis(st, cmd);
    StageTimer timer(*st.shared, "write merl");
    merlfit::MerlTable table;
    table.name = fs::path(path).stem().string();
    std::size_t clamped = 0;
    std::string error;
    if (!merlfit::mixture_merl_table(
            *basis, st.estimate.record.weights, table, clamped, error, st.settings.threads))
        throw ToolError(ExitCode::Input, cmd, error);
    if (clamped)
        st.shared->warn(st.settings, cmd,
            format("\"{}\": {} negative mixture values (of {}) stored as 0", path, clamped,
                3 * merlfit::kMerlBins));
    make_output_dir(path, cmd);
    if (!merlfit::write_merl(path, table, error))
        throw ToolError(ExitCode::Output, cmd, error);
    st.shared->report_append("outputs",
        {{"file", path}, {"merl", true}, {"missing", table.missing}, {"clamped", clamped}});
    if (st.settings.verbose)
        std::printf("merltool: --write-merl \"%s\": %zu missing entries, %zu clamped\n",
            path.c_str(), table.missing, clamped);
}

namespace {

void synth_progress(int done, int total, void* user)
{
    State* st = static_cast<State*>(user);
    st->shared->progress(st->settings, "synth-basis", total > 0 ? double(done) / total : 1.0);
}

} // namespace

int synth_database_size()
{
    std::string error;
    auto basis = merlfit::Basis::open("builtin:synth", {}, error);
    return basis ? int(basis->materials()) : 0;
}

namespace {

// :only=NAME[,NAME…] writes just those materials of the count-N database,
// from the same procedural values as builtin:synth.
void write_synth_only(State& st, const std::string& cmd, const std::string& dir, int count,
    const std::vector<std::string>& only)
{
    std::string error;
    auto basis = merlfit::Basis::open(format("builtin:synth:count={}", count), {}, error);
    if (!basis)
        throw ToolError(ExitCode::Input, cmd, error);
    const auto& names = basis->names();
    for (const auto& name : only) {
        auto it = std::find(names.begin(), names.end(), name);
        if (it == names.end())
            throw ToolError(ExitCode::Input, cmd,
                format("no material \"{}\" in the count={} synthetic database (names: {})", name,
                    count, merlfit::join_names(names)));
        merlfit::MixtureWeights w
            = merlfit::material_weights(*basis, std::size_t(it - names.begin()));
        merlfit::MerlTable table;
        table.name = name;
        std::size_t clamped = 0;
        if (!merlfit::mixture_merl_table(*basis, w, table, clamped, error, st.settings.threads))
            throw ToolError(ExitCode::Input, cmd, error);
        std::string path = (fs::path(dir) / (name + ".binary")).string();
        if (!merlfit::write_merl(path, table, error))
            throw ToolError(ExitCode::Output, cmd, error);
        if (st.settings.verbose)
            std::printf("merltool: --synth-basis wrote \"%s\"\n", path.c_str());
    }
}

} // namespace

void cmd_synth_basis(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    const std::string dir = expand_pattern(inv.args.at(0), st.item);
    const int count = inv.mods.get_int("count", 100, cmd); // in range: check_synth_basis
    StageTimer timer(*st.shared, "synth basis");
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec)
        throw ToolError(
            ExitCode::Output, cmd, format("cannot create directory \"{}\": {}", dir, ec.message()));
    if (inv.mods.has("only"))
        return write_synth_only(st, cmd, dir, count, merlfit::split_names(inv.mods.get("only")));
    std::string error;
    bool ok = merlfit::write_synth_basis(dir, count, error, synth_progress, &st);
    st.shared->end_progress();
    if (!ok)
        throw ToolError(ExitCode::Output, cmd, error);
    if (st.settings.verbose)
        std::printf("merltool: --synth-basis \"%s\": %d materials\n", dir.c_str(), count);
}

void check_input(const Invocation& inv, const OrderCheck& order)
{
    order.check_space(inv, inv.mods.get("colorspace"));
}

void check_output(const Invocation& inv, const OrderCheck& order)
{
    const std::string n = inv.name();
    const auto& m = inv.mods;
    const std::string& path = inv.args.at(0);
    output_type(m.get("type"), n);
    int u = m.get_int("uncertainty", 0, n);
    if (u != 0 && u != 1)
        throw ToolError(ExitCode::Usage, n, format(":uncertainty={} is not 0 or 1", u));
    if (m.has("colorspace") && (m.has("display") || m.has("view") || m.has("exposure")))
        throw ToolError(ExitCode::Usage, n,
            ":colorspace= writes scene-referred pixels; it cannot go with :display=, :view= "
            "or :exposure= (a display transform)");
    const bool quick = m.has("display") || m.has("view") || is_display_format(path);
    if (m.has("exposure") && !quick)
        throw ToolError(ExitCode::Usage, n,
            ":exposure= sets the exposure of a display transform; \"" + path
                + "\" gets none (give :display= or :view=, or write .png/.jpg)");
    m.get_double("exposure", 0.0, n);
    order.check_space(inv, m.get("colorspace"));
    if (quick && !m.has("colorspace"))
        order.check_display(inv, m.get("display"), m.get("view"));
    // σ is in the units of the working-space pixels; a display look or
    // another colour space would need its own propagation.
    const std::string working = order.colors() ? order.colors()->working_space() : "";
    const std::string cs = m.get("colorspace");
    if (u && ((quick && cs.empty()) || (!cs.empty() && order.colors() && cs != working)))
        throw ToolError(ExitCode::Usage, n + ":uncertainty=1",
            format("\"{}\": the sigma channels are in the working space \"{}\"; write linear "
                   "EXR or TIFF without :colorspace= or a display transform",
                path, working));
    output_format(path, n);
}

void check_write_probe(const Invocation& inv, const OrderCheck& order)
{
    output_type(inv.mods.get("type"), inv.name());
    order.check_space(inv, inv.mods.get("colorspace"));
    output_format(inv.args.at(0), inv.name());
}

void check_write_merl(const Invocation& inv, const OrderCheck&)
{
    const std::string& path = inv.args.at(0);
    std::string error;
    if (!has_pattern_token(path) && !merlfit::check_output_file(path, "write_merl", error))
        throw ToolError(ExitCode::Output, inv.name(), error);
}

void check_synth_basis(const Invocation& inv, const OrderCheck&)
{
    const int count = inv.mods.get_int("count", 100, inv.name());
    const int most = synth_database_size();
    if (count < 1 || count > most)
        throw ToolError(
            ExitCode::Usage, inv.name(), format(":count={} must be in 1..{}", count, most));
}

void check_batch(const Invocation& inv, const OrderCheck& order)
{
    order.check_space(inv, inv.mods.get("colorspace"));
    if (inv.mods.has("shard"))
        parse_shard(inv.mods.get("shard"), inv.name());
    const int skip = inv.mods.get_int("skip-done", 0, inv.name());
    if (skip != 0 && skip != 1)
        throw ToolError(ExitCode::Usage, inv.name(), format(":skip-done={} is not 0 or 1", skip));
}

} // namespace merltool
