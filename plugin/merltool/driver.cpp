// Parsing, the static order check, the left-to-right run and the end-of-run
// reports of merltool.

#include "driver.h"
#include "order.h"

#include <merlfit/files.h>
#include <merlfit/merlfit.h>

#include <OpenImageIO/imageio.h>
#include <OpenImageIO/strutil.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sys/resource.h>
#include <unistd.h>

namespace merltool {

using OIIO::Strutil::fmt::format;

void print_error(const ToolError& e)
{
    std::fprintf(stderr, "merltool ERROR: %s : %s\n", e.command.c_str(), e.what());
}

std::vector<Invocation> parse_command_line(int argc, char** argv)
{
    std::vector<Invocation> program;
    for (int i = 1; i < argc; ++i) {
        std::string token = argv[i];
        Invocation inv;
        std::vector<std::string> args;
        if (token.empty() || token[0] != '-' || token == "-") {
            // oiiotool: a bare file name reads that file.
            inv.def = find_command("-i");
            inv.token = "-i";
            args.push_back(token);
        } else {
            std::string name;
            split_command(token, name, inv.mods);
            inv.def = find_command(name);
            inv.token = token;
            if (!inv.def)
                throw ToolError(ExitCode::Usage, name, "unknown command");
            for (int k = 0; k < inv.def->nargs; ++k) {
                if (++i >= argc)
                    throw ToolError(
                        ExitCode::Usage, name, format("missing argument {}", inv.def->args_help));
                args.push_back(argv[i]);
            }
        }
        if (inv.def->peel && !args.empty())
            args[0] = peel_modifiers(args[0], inv.def->modifiers, inv.mods, inv.def->name);
        for (const auto& kv : inv.mods.values()) {
            const auto& allowed = inv.def->modifiers;
            if (std::find(allowed.begin(), allowed.end(), kv.first) == allowed.end())
                unknown_modifier(inv.def->name, kv.first, allowed);
        }
        inv.args = std::move(args);
        program.push_back(std::move(inv));
    }
    return program;
}

namespace {

double peak_rss_mb()
{
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) != 0)
        return 0;
    return double(ru.ru_maxrss) / 1024.0; // KiB on Linux
}

void print_runstats(const Shared& shared, double total)
{
    std::printf("merltool runstats:\n");
    std::printf("  %-20s %6s %10s\n", "stage", "calls", "seconds");
    for (const auto& s : shared.stages())
        std::printf("  %-20s %6d %10.3f\n", s.name.c_str(), s.calls, s.seconds);
    std::printf("  %-20s %6s %10.3f\n", "total (wall)", "", total);
    std::printf("  %-20s %6s %7.1f MB\n", "peak memory", "", peak_rss_mb());
}

} // namespace

bool write_json(const std::string& path, const nlohmann::json& doc, std::string& error)
{
    const std::string text = doc.dump(2) + "\n";
    try {
        make_output_dir(path, "--json"); // missing directories are made, as for -o
    } catch (const ToolError& e) {
        error = e.what();
        return false;
    }
    return merlfit::write_file_atomic(
        path, "cannot write",
        [&](const std::string& tmp, std::string& why) {
            std::ofstream out(tmp, std::ios::binary);
            out << text;
            out.close();
            if (!out)
                why = std::string("write failed: ") + std::strerror(errno);
            return bool(out);
        },
        error);
}

void run_command(State& st, const Invocation& inv)
{
    if (inv.def->provides & kImage)
        realize_image(st);
    inv.def->run(st, inv);
}

namespace {

// The global options, then every check made before any work (command order,
// colour spaces, output paths); the position of --batch (program.size(): none).
std::unique_ptr<Shared> prepare(
    const std::vector<Invocation>& program, State& pre, std::size_t& batch)
{
    pre.settings.cache_dir = merlfit::default_cache_dir();
    batch = program.size();
    for (std::size_t k = 0; k < program.size(); ++k) {
        if (program[k].def->global)
            program[k].def->run(pre, program[k]);
        if ((program[k].def->uses & kBatchList) && batch == program.size())
            batch = k;
    }
    auto shared = std::make_unique<Shared>(pre.settings);
    OrderCheck check(shared->colors().ok() ? &shared->colors() : nullptr);
    check.run(program);
    std::string error;
    if (!pre.settings.json_path.empty()
        && !merlfit::check_output_file(pre.settings.json_path, "cannot write", error))
        throw ToolError(ExitCode::Output, "--json", error);
    return shared;
}

// --json: the run's report (settings, stages, the commands' records, errors);
// the exit code, raised to 4 when the report cannot be written.
ExitCode write_report(const Shared& shared, const Settings& s, const std::string& command_line,
    double total, const std::vector<std::string>& errors, ExitCode code)
{
    nlohmann::json doc = shared.report();
    doc["tool"] = "merltool";
    doc["version"] = merlfit::version();
    doc["command_line"] = command_line;
    doc["settings"]
        = {{"colorconfig", shared.colors().ok() ? shared.colors().config_path() : s.colorconfig},
            {"working_space", shared.colors().ok() ? shared.colors().working_space() : ""},
            {"basis", s.basis_spec}, {"exclude", s.exclude}, {"threads", s.threads},
            {"quality", s.quality}, {"resolution", s.resolution},
            {"cache", s.cache_dir.empty() ? nlohmann::json(nullptr) : nlohmann::json(s.cache_dir)}};
    nlohmann::json stages = nlohmann::json::array();
    for (const auto& sg : shared.stages())
        stages.push_back({{"stage", sg.name}, {"calls", sg.calls}, {"seconds", sg.seconds}});
    doc["stages"] = stages;
    doc["total_seconds"] = total;
    doc["peak_rss_mb"] = peak_rss_mb();
    doc["warnings"] = shared.warnings();
    doc["errors"] = errors;
    for (const char* key : {"estimates", "relights", "renders", "outputs", "batch"})
        if (!doc.contains(key))
            doc[key] = nlohmann::json::array();
    doc["exit_code"] = int(code);
    std::string error;
    if (!write_json(s.json_path, doc, error)) {
        print_error(ToolError(ExitCode::Output, "--json", error));
        if (int(code) < int(ExitCode::Output))
            code = ExitCode::Output;
    }
    return code;
}

} // namespace

int run_program(const std::vector<Invocation>& program, const std::string& command_line)
{
    const double start = now_seconds();
    State pre;
    std::size_t batch = 0;
    std::unique_ptr<Shared> owned;
    try {
        owned = prepare(program, pre, batch);
    } catch (const ToolError& e) {
        print_error(e);
        std::fprintf(stderr, "  command line: %s\n", command_line.c_str());
        return int(e.code);
    }
    if (pre.settings.threads > 0) // OIIO's pool runs the library's stages too
        OIIO::attribute("threads", merlfit::thread_count(pre.settings.threads));

    Shared& shared = *owned;
    shared.set_command_line(command_line);
    State st;
    st.shared = &shared;
    st.settings = pre.settings;
    ExitCode code = ExitCode::Ok;
    std::vector<std::string> errors;
    auto fail = [&](const ToolError& e) {
        print_error(e);
        errors.push_back(e.command + " : " + e.what());
        if (int(e.code) > int(code))
            code = e.code;
    };
    if (!shared.colors().ok()) {
        fail(ToolError(ExitCode::Input, "--colorconfig", shared.colors().error()));
    } else {
        try {
            for (std::size_t k = 0; k < batch; ++k)
                if (!program[k].def->global)
                    run_command(st, program[k]);
            realize_image(st); // a render still pending at the end (or before --batch)
            if (batch < program.size()) {
                ExitCode bc = run_batch(st, program, batch);
                if (int(bc) > int(code))
                    code = bc;
            }
        } catch (const ToolError& e) {
            fail(e);
        } catch (const std::bad_alloc&) {
            fail(ToolError(ExitCode::Input, "merltool", "out of memory (input too large?)"));
        } catch (const std::exception& e) {
            // Last resort: no run ends by an uncaught exception.
            fail(ToolError(ExitCode::Input, "merltool", e.what()));
        }
    }
    shared.end_progress();
    if (code != ExitCode::Ok && batch == program.size())
        std::fprintf(stderr, "  command line: %s\n", command_line.c_str());

    const double total = now_seconds() - start;
    if (st.settings.runstats)
        print_runstats(shared, total);
    if (!st.settings.json_path.empty())
        code = write_report(shared, st.settings, command_line, total, errors, code);
    return int(code);
}

} // namespace merltool
