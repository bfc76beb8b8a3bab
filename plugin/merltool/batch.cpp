// --batch LIST: the commands after it run once per map, in parallel over maps.
// Workers share the process caches (Shared), so the basis images of one probe
// and map geometry are rendered once; a bad map is reported on one line and
// the run goes on; the exit code is the worst of all maps. :shard=I/N runs one
// share of the list (shard.h), :skip-done=1 skips maps whose outputs are done.

#include "batch_list.h"
#include "driver.h"
#include "shard.h"

#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <ctime>
#include <thread>

namespace merltool {

using OIIO::Strutil::fmt::format;

ExitCode run_batch(State& base, const std::vector<Invocation>& program, std::size_t batch)
{
    const Invocation& binv = program[batch];
    const std::string bcmd = binv.name();
    std::vector<std::string> items = read_batch_list(binv.args.at(0), bcmd);
    std::vector<const Invocation*> body;
    for (std::size_t k = batch + 1; k < program.size(); ++k)
        if (!program[k].def->global)
            body.push_back(&program[k]);
    if (items.size() > 1)
        for (const Invocation* inv : body) {
            const std::string n = inv->def->name;
            if ((inv->def->uses & kOutputArg) && !has_pattern_token(inv->args.at(0)))
                throw ToolError(ExitCode::Usage, n,
                    format("\"{}\" would be written by each of the {} maps of the "
                           "batch; use {{stem}}, {{name}}, {{dir}} or {{index}} in "
                           "the name",
                        inv->args[0], items.size()));
        }

    // The share of this shard: maps grouped by their probe (a --probe after
    // --batch may name a per-map file with {dir}, {stem}, …).
    Shard shard;
    if (binv.mods.has("shard"))
        shard = parse_shard(binv.mods.get("shard"), bcmd);
    const bool skip_done = binv.mods.get_int("skip-done", 0, bcmd) != 0;
    std::vector<std::string> outputs, inputs; // patterns of the body
    const Invocation* probe_inv = nullptr;
    for (const Invocation* inv : body) {
        const unsigned u = inv->def->uses;
        if (u & kOutputArg)
            outputs.push_back(inv->args.at(0));
        else if (u & kInputArg)
            inputs.push_back(inv->args.at(0));
        if ((inv->def->provides & kProbe) && !probe_inv)
            probe_inv = inv;
    }
    if (skip_done && outputs.empty())
        throw ToolError(ExitCode::Usage, bcmd,
            ":skip-done=1 can affect nothing: no -o or --write-merl follows --batch");
    for (std::size_t k = 0; k < batch; ++k) // the probe given before --batch
        if (program[k].def->provides & kProbe)
            inputs.push_back(program[k].args.at(0));
    auto item_of = [&](std::size_t k) {
        BatchItem it;
        it.active = true;
        it.index = int(k);
        it.path = items[k];
        return it;
    };
    std::vector<std::string> groups(items.size(), base.probe_spec);
    if (probe_inv)
        for (std::size_t k = 0; k < items.size(); ++k)
            groups[k] = expand_pattern(probe_inv->args.at(0), item_of(k));
    const std::vector<std::size_t> mine = shard_items(groups, shard);
    base.shared->report_set("shard",
        {{"index", shard.index}, {"count", shard.count}, {"list", binv.args.at(0)},
            {"list_size", items.size()}, {"maps", mine}, {"inputs", items}});

    const int nworkers = std::max(
        1, std::min<int>(int(mine.size()), merlfit::thread_count(base.settings.threads)));
    Shared& shared = *base.shared;
    Settings settings = base.settings;
    if (nworkers > 1)
        settings.render_progress = false; // one line per batch, not per worker

    Invocation input;
    input.def = find_command("-i");
    input.token = "-i";
    input.mods = binv.mods;

    const double start = now_seconds();
    std::atomic<std::size_t> next{0}, done{0};
    std::atomic<int> worst{0};
    std::atomic<int> failed{0}, skipped{0};
    auto worker = [&]() {
        for (;;) {
            std::size_t j = next++;
            if (j >= mine.size())
                return;
            const std::size_t k = mine[j];
            if (skip_done) {
                std::vector<std::string> outs, ins = {items[k]};
                for (const std::string& o : outputs)
                    outs.push_back(expand_pattern(o, item_of(k)));
                for (const std::string& i : inputs)
                    ins.push_back(expand_pattern(i, item_of(k)));
                if (outputs_done(outs, ins)) {
                    skipped++;
                    shared.report_append("batch",
                        {{"index", k}, {"input", items[k]}, {"exit_code", 0}, {"skipped", true},
                            {"seconds", 0.0}, {"finished", double(std::time(nullptr))}});
                    ++done;
                    continue;
                }
            }
            const double t0 = now_seconds();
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
                    run_command(st, *inv);
                realize_image(st);
            } catch (const std::exception& ex) {
                // A ToolError, or anything else (one bad map never ends the batch).
                const ToolError* te = dynamic_cast<const ToolError*>(&ex);
                ToolError e = te ? *te : ToolError(ExitCode::Input, in.name(), ex.what());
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
            nlohmann::json entry = {{"index", k}, {"input", items[k]}, {"exit_code", code},
                {"seconds", now_seconds() - t0}, {"finished", double(std::time(nullptr))}};
            if (code)
                entry["error"] = message;
            shared.report_append("batch", std::move(entry));
            std::size_t d = ++done;
            const double f = double(d) / double(mine.size());
            if (nworkers > 1)
                shared.progress(settings, "batch", f);
            // Farm logs (stderr not a terminal): one line per map.
            shared.log_line(settings,
                format("merltool: batch map {} \"{}\" {} ({}/{} done, {})", k, items[k],
                    code ? format("failed, exit {}", code) : std::string("done"), d, mine.size(),
                    eta_text(now_seconds() - start, f)));
        }
    };
    std::vector<std::thread> threads;
    for (int t = 1; t < nworkers; ++t)
        threads.emplace_back(worker);
    worker();
    for (auto& th : threads)
        th.join();
    shared.end_progress();
    if (failed || settings.verbose) {
        std::string share = shard.count > 1
            ? format(" (shard {}/{} of a list of {})", shard.index, shard.count, items.size())
            : "";
        std::string skips = skipped ? format(", {} done before", skipped.load()) : "";
        std::fprintf(failed ? stderr : stdout, "merltool: batch: %zu maps%s, %d failed%s\n",
            mine.size(), share.c_str(), failed.load(), skips.c_str());
    }
    return ExitCode(worst.load());
}

} // namespace merltool
