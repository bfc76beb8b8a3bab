#pragma once
// The command table of merltool and the actions it dispatches to. Each action
// parses its arguments and calls the library; failures throw ToolError.

#include "args.h"
#include "state.h"

#include <string>
#include <vector>

namespace merltool {

struct Invocation;
class OrderCheck;
using Action = void (*)(State&, const Invocation&);
/// Validates a command's arguments and modifiers before any work (usage
/// errors, unknown colour spaces, unwritable outputs); throws ToolError.
using Check = void (*)(const Invocation&, const OrderCheck&);

/// What a command needs before it and provides after it (the current image,
/// probe, estimate), so the order of a command line is checked generically.
enum Resource : unsigned {
    kImage = 1u << 0,
    kProbe = 1u << 1,
    kEstimate = 1u << 2,
    kFileEstimate = 1u << 3, ///< an estimate that may come from a file (its basis is --basis)
};

/// The order-dependent settings a command uses (SPEC §7: one that no later
/// command uses is a usage error).
enum Use : unsigned {
    kResolution = 1u << 0, ///< --resolution, size of the image it renders
    kQuality = 1u << 1, ///< --quality, unless the command's own :quality=
    kBasis = 1u << 2, ///< --basis
    kExclude = 1u << 3, ///< --exclude
    kEstimateBasis = 1u << 4, ///< --basis and --exclude for an estimate read from a file
    kGeometry = 1u << 5, ///< the current image's geometry when no --resolution is set
    kLazy = 1u << 6, ///< its image is rendered when a later command first needs it
    kNamedMaterial = 1u << 7, ///< --basis when its argument is not a MERL file
    kOutputArg = 1u << 8, ///< writes the file its argument names (batch tokens allowed)
    kInputArg = 1u << 9, ///< reads the file its argument names (batch tokens allowed)
    kBatchList = 1u << 10, ///< runs the commands after it once per map (one per line)
};

/// The setting a command sets (order-dependent options).
enum class Setting { None, Resolution, Quality, Basis, Exclude };

/// One row of the command table, built as oiiotool's ArgParse rows are:
/// CommandDef("--estimate").help(group, "...").flow(needs, provides, uses).action(run, check).
struct CommandDef {
    const char* name; ///< "--estimate"
    int nargs; ///< positional arguments
    const char* args_help; ///< "FILE[:colorspace=CS]"
    const char* alias = ""; ///< "" or another spelling
    const char* group = ""; ///< topic of --help
    const char* help_text = ""; ///< one line
    std::vector<std::string> modifiers; ///< allowed :name=value keys
    bool global = false; ///< order-independent: applied before the commands
    bool peel = false; ///< modifiers may trail the (first) argument
    Action run = nullptr;
    Check check = nullptr; ///< null: nothing to check before the run
    unsigned needs = 0; ///< Resource bits that must be current
    unsigned provides = 0; ///< Resource bits current afterwards
    unsigned uses = 0; ///< Use bits
    Setting sets_setting = Setting::None;

    explicit CommandDef(const char* n, int args = 0, const char* shown = "")
        : name(n)
        , nargs(args)
        , args_help(shown)
    {
    }
    CommandDef& also(const char* a) { return assign(alias, a); }
    CommandDef& help(const char* topic, const char* text)
    {
        group = topic;
        return assign(help_text, text);
    }
    /// Allowed modifiers; `trailing`: they may also trail the argument.
    CommandDef& mods(std::vector<std::string> m, bool trailing = true)
    {
        peel = trailing;
        return assign(modifiers, std::move(m));
    }
    CommandDef& order_free() { return assign(global, true); }
    CommandDef& sets(Setting s) { return assign(sets_setting, s); }
    CommandDef& flow(unsigned need, unsigned provide = 0, unsigned use = 0)
    {
        needs = need;
        provides = provide;
        return assign(uses, use);
    }
    CommandDef& action(Action a, Check c = nullptr)
    {
        check = c;
        return assign(run, a);
    }

private:
    template <class T, class V> CommandDef& assign(T& field, V&& value)
    {
        field = std::forward<V>(value);
        return *this;
    }
};

/// One command as given on the command line, parsed.
struct Invocation {
    const CommandDef* def = nullptr;
    std::string token; ///< as typed ("--estimate:lambda=0.1")
    std::vector<std::string> args; ///< positional arguments, trailing modifiers peeled
    Modifiers mods;
    std::string name() const { return def ? def->name : token; }
    /// "--resolution 32", "-o out.exr": how a message names this command.
    std::string shown() const;
};

const std::vector<CommandDef>& command_table();

// Actions (one file per group: actions_io.cpp, actions_fit.cpp, …).
void cmd_input(State&, const Invocation&);
void cmd_output(State&, const Invocation&);
void cmd_write_merl(State&, const Invocation&);
void cmd_write_probe(State&, const Invocation&);
void cmd_synth_basis(State&, const Invocation&);
void cmd_probe(State&, const Invocation&);
void cmd_estimate(State&, const Invocation&);
void cmd_relight(State&, const Invocation&);
void cmd_directional(State&, const Invocation&);
void cmd_render(State&, const Invocation&);
void cmd_material(State&, const Invocation&);
void cmd_colorconfiginfo(State&, const Invocation&);
void cmd_basisinfo(State&, const Invocation&);

// Checks of arguments before any work (the rows' Check functions).
void check_input(const Invocation&, const OrderCheck&);
void check_output(const Invocation&, const OrderCheck&);
void check_write_probe(const Invocation&, const OrderCheck&);
void check_write_merl(const Invocation&, const OrderCheck&);
void check_synth_basis(const Invocation&, const OrderCheck&);
void check_probe(const Invocation&, const OrderCheck&);
void check_estimate(const Invocation&, const OrderCheck&);
void check_relight(const Invocation&, const OrderCheck&);
void check_directional(const Invocation&, const OrderCheck&);
void check_render(const Invocation&, const OrderCheck&);
void check_batch(const Invocation&, const OrderCheck&);
/// True when --render's argument names a MERL file (else a material of --basis).
bool render_reads_file(const std::string& what);
/// Runs one command: a --render still pending is rendered first when the
/// command replaces the current image.
void run_command(State& st, const Invocation& inv);
/// Renders a pending --render now (its image is needed), with the
/// --resolution and --quality current at this point.
void realize_image(State& st);

// Helpers shared by actions.
/// Pixel type of -o :type= (TypeUnknown when empty); throws ToolError(Usage).
OIIO::TypeDesc output_type(const std::string& s, const std::string& command);
/// True for formats whose pixels are display-referred 8-bit (PNG, JPEG, …):
/// -o writes them through the display transform.
bool is_display_format(const std::string& path);
/// Software and Exif:ImageHistory (the run's command line appended), as
/// oiiotool records its command lines.
void stamp_history(OIIO::ImageSpec& spec, const Shared& shared);
/// Creates the missing directories of an output path; throws ToolError(Output)
/// naming the directory when it cannot.
void make_output_dir(const std::string& path, const std::string& command);
/// Materials of the full builtin:synth database (the largest :count=).
int synth_database_size();
/// Expands {stem}, {name}, {dir}, {index} of a batch item in an output path.
std::string expand_pattern(const std::string& pattern, const BatchItem& item);
/// True when a pattern holds a batch token.
bool has_pattern_token(const std::string& pattern);
/// The map of the current image (validated as a reflectance map on first use).
const merlfit::ReflectanceMap& current_map(State& st, const std::string& command);
/// Geometry for rendered images: --resolution, else the current image's, else 128.
merlfit::ReflectanceMap render_geometry(State& st, const std::string& command);
/// The basis of the current estimate (checked against the record when read from a file).
std::shared_ptr<const merlfit::Basis> estimate_basis(State& st, const std::string& command);
/// Parses probe modifiers (layout, colorspace, rotate, exposure).
merlfit::ProbeOptions probe_options(const Invocation& inv);
/// RenderOptions of the settings at a quality level, progress wired to the terminal.
merlfit::RenderOptions render_options(State& st, int quality);
/// One map of a fit: its values and the probe it is fitted under.
struct FitInput {
    std::string name;
    merlfit::ReflectanceMap map;
    std::shared_ptr<const merlfit::Probe> probe;
    std::string probe_spec;
};
/// -i keeps the map for --estimate:joint=1 (actions_joint.cpp).
void remember_input(State& st);
/// --probe lights the kept maps read before any probe.
void remember_probe(State& st);
/// The maps of --estimate:joint=1; throws ToolError(Usage) on a probe that
/// lights none of them or a map without a probe.
std::vector<FitInput> joint_inputs(State& st, const std::string& command);
/// `image` with the sigma.R/G/B channels of the current image (-o :uncertainty=1).
OIIO::ImageBuf with_sigma_channels(
    State& st, const OIIO::ImageBuf& image, const std::string& command);
/// Makes the current image from per-pixel rgb on `geometry`, with colour metadata.
void set_rendered_image(State& st, const std::string& name, const merlfit::ReflectanceMap& geometry,
    std::vector<float> rgb, bool carries_estimate);

} // namespace merltool
