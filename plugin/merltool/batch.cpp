// --batch LIST: the commands after it run once per map, in parallel over maps.
// Workers share the process caches (Shared), so the basis images of one probe
// and map geometry are rendered once; a bad map is reported on one line and
// the run goes on; the exit code is the worst of all maps.

#include "driver.h"

#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

namespace merltool {

using OIIO::Strutil::fmt::format;
namespace fs = std::filesystem;

namespace {

// A list file (one path per line, '#' comments; relative paths are relative
// to the list's directory) or a comma-separated list.
std::vector<std::string> read_list(const std::string& list, const std::string& command)
{
    std::vector<std::string> items;
    std::error_code ec;
    if (fs::is_regular_file(list, ec)) {
        std::ifstream in(list);
        if (!in)
            throw ToolError(ExitCode::Input, command, format("cannot read list \"{}\"", list));
        fs::path base = fs::path(list).parent_path();
        std::string line;
        while (std::getline(in, line)) {
            std::string s = OIIO::Strutil::strip(line);
            if (s.empty() || s[0] == '#')
                continue;
            fs::path p(s);
            items.push_back(p.is_absolute() || base.empty() ? s : (base / p).string());
        }
        if (items.empty())
            throw ToolError(ExitCode::Input, command, format("list \"{}\" names no map", list));
        return items;
    }
    if (list.find(',') == std::string::npos && !fs::exists(list, ec))
        throw ToolError(ExitCode::Input, command,
            format("cannot read list \"{}\": no such file (give a file of paths, "
                   "one per line, or a comma list)",
                list));
    for (auto& s : OIIO::Strutil::splits(list, ","))
        if (!OIIO::Strutil::strip(s).empty())
            items.push_back(OIIO::Strutil::strip(s));
    if (items.empty())
        throw ToolError(ExitCode::Input, command, "the batch list names no map");
    return items;
}

} // namespace

ExitCode run_batch(State& base, const std::vector<Invocation>& program, std::size_t batch)
{
    const Invocation& binv = program[batch];
    const std::string bcmd = binv.name();
    std::vector<std::string> items = read_list(binv.args.at(0), bcmd);
    std::vector<const Invocation*> body;
    for (std::size_t k = batch + 1; k < program.size(); ++k)
        if (!program[k].def->global)
            body.push_back(&program[k]);
    if (items.size() > 1)
        for (const Invocation* inv : body) {
            std::string n = inv->def->name;
            if ((n == "-o" || n == "--write-merl") && !has_pattern_token(inv->args.at(0)))
                throw ToolError(ExitCode::Usage, n,
                    format("\"{}\" would be written by each of the {} maps of the "
                           "batch; use {{stem}}, {{name}}, {{dir}} or {{index}} in "
                           "the name",
                        inv->args[0], items.size()));
        }

    const int hw = std::max(1u, std::thread::hardware_concurrency());
    const int nworkers = std::max(1,
        std::min<int>(int(items.size()), base.settings.threads > 0 ? base.settings.threads : hw));
    Shared& shared = *base.shared;
    Settings settings = base.settings;
    if (nworkers > 1)
        settings.render_progress = false; // one line per batch, not per worker

    Invocation input;
    input.def = find_command("-i");
    input.token = "-i";
    input.mods = binv.mods;

    std::atomic<std::size_t> next{0}, done{0};
    std::atomic<int> worst{0};
    std::atomic<int> failed{0};
    auto worker = [&]() {
        for (;;) {
            std::size_t k = next++;
            if (k >= items.size())
                return;
            State st;
            st.shared = &shared;
            st.settings = settings;
            st.probe = base.probe;
            st.probe_spec = base.probe_spec;
            st.estimate = base.estimate;
            st.item.active = true;
            st.item.index = int(k);
            st.item.path = items[k];
            Invocation in = input;
            in.args = {items[k]};
            int code = 0;
            std::string message;
            try {
                cmd_input(st, in);
                for (const Invocation* inv : body)
                    inv->def->action(st, *inv);
            } catch (const ToolError& e) {
                code = int(e.code);
                message = e.what();
                shared.end_progress();
                ToolError shown(
                    e.code, e.command, format("batch map {} \"{}\": {}", k, items[k], message));
                print_error(shown);
                failed++;
                int w = worst.load();
                while (code > w && !worst.compare_exchange_weak(w, code)) { }
            }
            nlohmann::json entry = {{"index", k}, {"input", items[k]}, {"exit_code", code}};
            if (code)
                entry["error"] = message;
            shared.report_append("batch", std::move(entry));
            std::size_t d = ++done;
            if (nworkers > 1) {
                Settings s = settings;
                shared.progress(s, "batch", double(d) / double(items.size()));
            }
        }
    };
    std::vector<std::thread> threads;
    for (int t = 1; t < nworkers; ++t)
        threads.emplace_back(worker);
    worker();
    for (auto& th : threads)
        th.join();
    shared.end_progress();
    if (failed || settings.verbose)
        std::fprintf(failed ? stderr : stdout, "merltool: batch: %zu maps, %d failed\n",
            items.size(), failed.load());
    return ExitCode(worst.load());
}

} // namespace merltool
