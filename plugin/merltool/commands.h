#pragma once
// The command table of merltool and the actions it dispatches to. Each action
// parses its arguments and calls the library; failures throw ToolError.

#include "args.h"
#include "state.h"

#include <string>
#include <vector>

namespace merltool {

struct Invocation;
using Action = void (*)(State&, const Invocation&);

/// One row of the command table.
struct CommandDef {
    const char* name; ///< "--estimate"
    const char* alias; ///< "" or another spelling
    int nargs; ///< positional arguments
    const char* args_help; ///< "FILE[:colorspace=CS]"
    const char* group; ///< topic of --help
    const char* help; ///< one line
    std::vector<std::string> modifiers; ///< allowed :name=value keys
    bool global; ///< order-independent: applied before the commands
    bool peel; ///< modifiers may trail the (first) argument
    Action action;
};

/// One command as given on the command line, parsed.
struct Invocation {
    const CommandDef* def = nullptr;
    std::string token; ///< as typed ("--estimate:lambda=0.1")
    std::vector<std::string> args; ///< positional arguments, trailing modifiers peeled
    Modifiers mods;
    std::string name() const { return def ? def->name : token; }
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

/// Validates the arguments and modifiers of a command without running it
/// (usage errors before any work); throws ToolError(Usage).
void check_arguments(const Invocation& inv);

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
/// A stable description of a probe and its options (cache keys, metadata).
std::string probe_key(const std::string& spec, const merlfit::ProbeOptions& options);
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
