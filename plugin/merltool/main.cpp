// merltool: oiiotool-style front end of merlfit. This file holds the command
// table (each row: arguments, modifiers, help, what it needs, provides and
// uses, its check and its action), the global options' actions and main();
// parsing and the left-to-right run are in driver.cpp, the generic order
// check in order.cpp, the actions in actions_*.cpp, batches in batch.cpp.

#include "commands.h"
#include "driver.h"
#include "order.h"
#include "shard.h"

#include <merlfit/merlfit.h>

#include <OpenImageIO/imageio.h>
#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <thread>

namespace merltool {

using OIIO::Strutil::fmt::format;

namespace {

void set_threads(State& st, const Invocation& inv)
{
    int n = 0;
    if (!parse_int(inv.args[0], n) || n < 0)
        throw ToolError(ExitCode::Usage, inv.name(),
            "\"" + inv.args[0] + "\" is not a thread count (0 = all cores)");
    // More workers than 4 per core never help, and 100000 would fail to start.
    const int most = 4 * int(std::max(1u, std::thread::hardware_concurrency()));
    st.settings.threads = std::min(n, most);
}

int parse_quality(const Invocation& inv)
{
    int q = 0;
    if (!parse_int(inv.args[0], q) || q < 0 || q > merlfit::kMaxQuality)
        throw ToolError(ExitCode::Usage, inv.name(),
            format("\"{}\" is not a quality level 0..{}", inv.args[0], merlfit::kMaxQuality));
    return q;
}

int parse_resolution(const Invocation& inv)
{
    int w = 0;
    if (!parse_int(inv.args[0], w) || w < 1 || w > 16384)
        throw ToolError(
            ExitCode::Usage, inv.name(), "\"" + inv.args[0] + "\" is not a resolution 1..16384");
    return w;
}

void check_quality(const Invocation& inv, const OrderCheck&) { parse_quality(inv); }
void check_resolution(const Invocation& inv, const OrderCheck&) { parse_resolution(inv); }
void set_quality(State& st, const Invocation& inv) { st.settings.quality = parse_quality(inv); }
void set_resolution(State& st, const Invocation& inv)
{
    st.settings.resolution = parse_resolution(inv);
}

void set_exclude(State& st, const Invocation& inv)
{
    for (auto& n : merlfit::split_names(inv.args[0]))
        st.settings.exclude.push_back(n);
}

void no_action(State&, const Invocation&) { }

void summary_alone(State&, const Invocation&)
{
    throw ToolError(ExitCode::Usage, "--batch-summary",
        "stands alone: merltool --batch-summary OUT.json REPORT.json...");
}

// merltool --batch-summary OUT.json REPORT.json...
int run_batch_summary(int argc, char** argv)
{
    try {
        if (argc < 4)
            throw ToolError(
                ExitCode::Usage, "--batch-summary", "needs OUT.json and at least one REPORT.json");
        std::vector<std::string> reports(argv + 3, argv + argc);
        std::string line;
        int code = merge_batch_reports(argv[2], reports, line);
        std::printf("%s\n", line.c_str());
        return code;
    } catch (const ToolError& e) {
        print_error(e);
        return int(e.code);
    }
}

} // namespace

const std::vector<CommandDef>& command_table()
{
    static const char* const G = "Global options";
    static const char* const I = "Input and lighting";
    static const char* const E = "Estimation";
    static const char* const R = "Rendering and relighting";
    static const char* const O = "Output";
    static const char* const B = "Batch";
    static const char* const D = "Databases";
    static const std::vector<std::string> probe_mods
        = {"layout", "colorspace", "rotate", "exposure"};
    using C = CommandDef;
    static const std::vector<CommandDef> table = {
        C("--help").also("-h").help(G, "Print this help and exit").order_free().action(no_action),
        C("--version").help(G, "Print the version and exit").order_free().action(no_action),
        C("-v")
            .help(G, "Verbose: one line per step (stdout)")
            .order_free()
            .action([](State& st, const Invocation&) { st.settings.verbose++; }),
        C("-q")
            .help(G, "Quiet: no progress line, no warnings")
            .order_free()
            .action([](State& st, const Invocation&) { st.settings.quiet = true; }),
        C("--runstats")
            .help(G, "Print stage timings and peak memory at the end")
            .order_free()
            .action([](State& st, const Invocation&) { st.settings.runstats = true; }),
        C("--json", 1, "FILE")
            .help(G,
                "Write a machine-readable report (settings, timings, counts, candidates, "
                "warnings)")
            .order_free()
            .action([](State& st, const Invocation& inv) { st.settings.json_path = inv.args[0]; }),
        C("--threads", 1, "N")
            .help(G, "Worker threads (0 = all cores)")
            .order_free()
            .action(set_threads),
        C("--colorconfig", 1, "FILE")
            .help(G, "OCIO config (default $OCIO, else the bundled merlfit.ocio)")
            .order_free()
            .action(
                [](State& st, const Invocation& inv) { st.settings.colorconfig = inv.args[0]; }),
        C("--cache", 1, "DIR")
            .help(
                G, "Precomputation cache directory (default $MERLFIT_CACHE, else ~/.cache/merlfit)")
            .order_free()
            .action([](State& st, const Invocation& inv) { st.settings.cache_dir = inv.args[0]; }),
        C("--no-cache")
            .help(G, "Neither read nor write the precomputation cache")
            .order_free()
            .action([](State& st, const Invocation&) { st.settings.cache_dir.clear(); }),
        C("--basis", 1, "DIR|LIST|builtin:synth[:count=N]|nbrdf:DIR")
            .help(G, "Basis database for the commands that follow (default builtin:synth)")
            .sets(Setting::Basis)
            .action([](State& st, const Invocation& inv) { st.settings.basis_spec = inv.args[0]; }),
        C("--exclude", 1, "NAME[,NAME...]")
            .help(G, "Drop materials from the basis (accumulates; e.g. leave-one-out)")
            .sets(Setting::Exclude)
            .action(set_exclude),
        C("--quality", 1, "Q")
            .help(G,
                "Environment grid quality 0 (preview) .. 4 (converged) for the commands that "
                "follow (and a --render still pending)")
            .sets(Setting::Quality)
            .action(set_quality, check_quality),
        C("--resolution", 1, "W")
            .help(G, "Size of rendered images (default: the current map's, else 128)")
            .sets(Setting::Resolution)
            .action(set_resolution, check_resolution),
        C("-i", 1, "FILE[:colorspace=CS]")
            .help(I, "Read a map (or an image carrying an estimate) into the working space")
            .mods({"colorspace"})
            .flow(0, kImage | kEstimate | kFileEstimate, kInputArg)
            .action(cmd_input, check_input),
        C("--probe", 1,
            "FILE|builtin:NAME[:layout=latlong|angular][:colorspace=CS][:rotate=DEG]"
            "[:exposure=EV]")
            .help(I, "Set the current light probe")
            .mods(probe_mods)
            .flow(0, kProbe, kInputArg)
            .action(cmd_probe, check_probe),
        C("--estimate", 0,
            "[:lambda=L|auto][:method=classes|lsq|tikhonov|nnls][:quality=Q][:noise=SIGMA]"
            "[:joint=1]")
            .help(E,
                "Fit the current map under the current probe (joint=1: every map read with -i "
                "since the last --estimate, each under its probe); the current image becomes "
                "the re-rendering, carrying the estimate")
            .mods({"lambda", "method", "quality", "noise", "joint"}, false)
            .flow(kImage | kProbe, kImage | kEstimate, kQuality | kBasis | kExclude)
            .action(cmd_estimate, check_estimate),
        C("--relight", 1,
            "FILE|builtin:NAME[:layout=][:colorspace=][:rotate=][:exposure=][:quality=Q]")
            .help(R, "The current estimate under another probe")
            .mods({"layout", "colorspace", "rotate", "exposure", "quality"})
            .flow(
                kEstimate, kImage, kResolution | kQuality | kEstimateBasis | kGeometry | kInputArg)
            .action(cmd_relight, check_relight),
        C("--directional", 1, "X,Y,Z[:intensity=I]")
            .help(R, "The current estimate under a directional light toward X,Y,Z (I = pi)")
            .mods({"intensity"})
            .flow(kEstimate, kImage, kResolution | kEstimateBasis | kGeometry)
            .action(cmd_directional, check_directional),
        C("--material", 1, "NAME")
            .help(R, "Make one material of --basis the current estimate (to relight or export it)")
            .flow(0, kEstimate, kBasis | kExclude)
            .action(cmd_material),
        C("--render", 1, "FILE.binary|MATERIAL[:quality=Q]")
            .help(R,
                "Render a MERL file (or a material of --basis) under the current probe, at the "
                "--resolution and --quality current when its image is first used")
            .mods({"quality"})
            .flow(kProbe, kImage,
                kResolution | kQuality | kGeometry | kLazy | kNamedMaterial | kInputArg)
            .action(cmd_render, check_render),
        C("-o", 1,
            "FILE[:colorspace=CS][:display=D][:view=V][:exposure=EV]"
            "[:type=half|float|uint8|uint16][:uncertainty=1]")
            .help(O,
                "Write the current image atomically (EXR keeps all metadata; PNG/JPEG quick "
                "looks through the config's default display and view, or :display=/:view=, "
                "after :exposure=EV; :uncertainty=1 adds sigma.R/G/B channels)")
            .mods({"colorspace", "display", "view", "exposure", "type", "uncertainty"})
            .flow(kImage, 0, kOutputArg)
            .action(cmd_output, check_output),
        C("--write-probe", 1, "FILE[:colorspace=CS][:type=half|float]")
            .help(O,
                "Write the current probe (built-in or read, rotation and exposure applied) as "
                "an image")
            .mods({"colorspace", "type"})
            .flow(kProbe, 0, kOutputArg)
            .action(cmd_write_probe, check_write_probe),
        C("--write-merl", 1, "FILE.binary")
            .help(O, "Write the current estimate as a MERL file")
            .mods({})
            .flow(kEstimate, 0, kEstimateBasis | kOutputArg)
            .action(cmd_write_merl, check_write_merl),
        C("--batch", 1, "LIST[:colorspace=CS][:shard=I/N][:skip-done=1]")
            .help(B,
                "Run the commands that follow once per map of LIST (a file of paths, one per "
                "line, or a comma list); outputs and --probe/--relight files take {stem} "
                "{name} {dir} {index}; shard=I/N runs share I of N, skip-done=1 skips maps "
                "whose outputs are newer than their inputs; with --estimate:joint=1 a line "
                "names the maps of one material, separated by ;")
            .mods({"colorspace", "shard", "skip-done"})
            .flow(0, kImage | kEstimate | kFileEstimate, kBatchList)
            .action(no_action, check_batch),
        C("--batch-summary", 1, "OUT.json REPORT.json...")
            .help(B,
                "Merge the --json reports of a batch's shards into OUT.json (done, failed, "
                "missing maps, time per map); exits 0 when every map is done, else the worst "
                "code (a map no report lists counts as 2). Stands alone")
            .action(summary_alone),
        C("--colorconfiginfo")
            .help(D, "Print the colour spaces, roles, displays and views of the active OCIO config")
            .action(cmd_colorconfiginfo),
        C("--basisinfo")
            .help(D, "Print the materials of --basis (after --exclude) and their classes")
            .flow(0, 0, kBasis | kExclude)
            .action(cmd_basisinfo),
        C("--synth-basis", 1, "DIR[:count=N][:only=NAME,...]")
            .help(D, "Write the synthetic MERL-format database (default 100 materials)")
            .mods({"count", "only"})
            .action(cmd_synth_basis, check_synth_basis),
    };
    return table;
}

const CommandDef* find_command(const std::string& name)
{
    for (const auto& c : command_table())
        if (name == c.name || (c.alias[0] && name == c.alias))
            return &c;
    return nullptr;
}

void print_help(std::FILE* f)
{
    std::fprintf(f,
        "merltool %s -- estimate a data-driven (MERL-basis) BRDF from a reflectance "
        "map of a sphere under a known HDR light probe.\n\n"
        "Usage: merltool [options] commands...\n"
        "Commands run left to right on a current image, probe and estimate, as in "
        "oiiotool.\nOptions attach as :name=value to the command or to its argument "
        "(-o:colorspace=ACEScg x.exr, or -o x.exr:colorspace=ACEScg).\n"
        "Settings (--basis, --exclude, --quality, --resolution) apply to the commands that "
        "follow them; --resolution\nand --quality also to a --render still pending. A setting, "
        "modifier or render that can affect\nnothing is a usage error, found before any work.\n",
        merlfit::version());
    const char* group = "";
    for (const auto& c : command_table()) {
        if (std::string(group) != c.group) {
            group = c.group;
            std::fprintf(f, "\n%s:\n", group);
        }
        std::string head = std::string(c.name) + (c.alias[0] ? std::string(", ") + c.alias : "");
        if (c.args_help[0])
            head += std::string(c.nargs ? " " : "") + c.args_help;
        if (head.size() > 30)
            std::fprintf(f, "  %s\n  %-30s %s\n", head.c_str(), "", c.help_text);
        else
            std::fprintf(f, "  %-30s %s\n", head.c_str(), c.help_text);
    }
    std::fprintf(f,
        "\nBuilt-in probes (no file): builtin:%s. Built-in basis: builtin:synth[:count=N] "
        "(procedural, 100 materials by default); nbrdf:DIR reads neural-BRDF weight files "
        "DIR/*.f32.\n"
        "Exit codes: 0 ok, 1 usage, 2 unreadable or invalid input, 3 estimation impossible "
        "(no signal), 4 output not written.\n"
        "\nExamples:\n"
        "  # render a MERL material into a 128x128 reflectance map under the built-in sky\n"
        "  merltool --probe builtin:sky --resolution 128 --render gold.binary -o gold_sky.exr\n"
        "  # estimate it (leaving it out of the basis), relight, export the BRDF\n"
        "  merltool --basis merl/ --exclude gold -i gold_sky.exr --probe builtin:sky --estimate "
        "\\\n"
        "           -o est.exr --relight builtin:indoor -o indoor.exr --directional 1,1,1 "
        "-o sun.png \\\n"
        "           --write-merl gold_est.binary\n"
        "  # relight a stored estimate later, without solving again\n"
        "  merltool --basis merl/ --exclude gold -i est.exr --relight studio.exr:rotate=90 "
        "-o relit.exr\n"
        "  # many maps, one probe: basis images rendered once, maps in parallel\n"
        "  merltool --probe hdr/studio.exr --batch maps.txt --estimate -o out/{stem}_est.exr "
        "--write-merl out/{stem}.binary\n"
        "  # a small synthetic database on disk\n"
        "  merltool --synth-basis synth/:count=24\n",
        OIIO::Strutil::join(merlfit::builtin_probe_names(), ", builtin:").c_str());
}

std::string joined_command_line(int argc, char** argv)
{
    std::string s = "merltool";
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        bool quote = a.empty() || a.find_first_of(" \t'\"\\$") != std::string::npos;
        s += " " + (quote ? "'" + a + "'" : a);
    }
    return s;
}

} // namespace merltool

int main(int argc, char** argv)
{
    using namespace merltool;
    merlfit::register_merl_imageio();

    if (argc >= 2 && std::string(argv[1]) == "--batch-summary")
        return run_batch_summary(argc, argv);
    std::vector<Invocation> program;
    try {
        program = parse_command_line(argc, argv);
    } catch (const ToolError& e) {
        std::fprintf(stderr, "merltool ERROR: %s : %s\n", e.command.c_str(), e.what());
        std::fprintf(
            stderr, "usage: merltool [options] commands... (merltool --help lists them)\n");
        return int(ExitCode::Usage);
    }
    for (const auto& inv : program) {
        if (std::string(inv.def->name) == "--help") {
            print_help(stdout);
            return 0;
        }
        if (std::string(inv.def->name) == "--version") {
            std::printf("merltool %s (OpenImageIO %s)\n", merlfit::version(), OIIO_VERSION_STRING);
            return 0;
        }
    }
    if (program.empty()) {
        print_help(stderr);
        return int(ExitCode::Usage);
    }
    return run_program(program, joined_command_line(argc, argv));
}
