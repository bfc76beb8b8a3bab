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

namespace {

// Where the body of a joint batch (an --estimate:joint=1 in it) has its
// estimate; body.size() for a plain batch. Only --probe may come before it.
std::size_t joint_lead(const std::vector<const Invocation*>& body)
{
    for (std::size_t k = 0; k < body.size(); ++k) {
        const Invocation& inv = *body[k];
        if (!(inv.def->provides & kEstimate) || std::string(inv.def->name) != "--estimate")
            continue;
        if (inv.mods.get_int("joint", 0, inv.name()) == 0)
            return body.size();
        for (std::size_t j = 0; j < k; ++j)
            if (!(body[j]->def->provides & kProbe))
                throw ToolError(ExitCode::Usage, body[j]->name(),
                    "inside a --batch with --estimate:joint=1 only --probe may come before the "
                    "estimate (it lights each map of a line)");
        return k;
    }
    return body.size();
}

// The maps of one joint item, each read with the batch's -i options and lit
// by `per_map` (the --probe commands, tokens expanded for that map), else by
// the probe given before --batch; the item's tokens are then the first map's.
void read_joint_maps(State& st, const Invocation& input, const std::string& item,
    const std::vector<const Invocation*>& per_map)
{
    const std::shared_ptr<const merlfit::Probe> probe = st.probe;
    const std::string probe_spec = st.probe_spec;
    const std::vector<std::string> maps = joint_item_maps(item);
    for (const std::string& path : maps) {
        st.item.path = path;
        st.probe = per_map.empty() ? probe : nullptr;
        st.probe_spec = per_map.empty() ? probe_spec : std::string();
        Invocation in = input;
        in.args = {path};
        cmd_input(st, in);
        for (const Invocation* inv : per_map)
            run_command(st, *inv);
    }
    st.item.path = maps.at(0);
}

// What --batch runs: its body, the list, and this shard's share of it.
struct BatchPlan {
    std::string command, list;
    std::vector<const Invocation*> body; ///< commands run per item (after the joint lead)
    std::vector<const Invocation*> per_map; ///< joint: the --probe commands of each map
    bool joint = false;
    std::vector<std::string> items;
    Shard shard;
    bool skip_done = false;
    std::vector<std::string> outputs, inputs; ///< file patterns the body writes and reads
    std::vector<std::size_t> mine; ///< items of this shard
    Invocation input; ///< the -i of each item (the batch's modifiers)

    BatchItem item(std::size_t k) const
    {
        BatchItem it;
        it.active = true;
        it.index = int(k);
        it.path = joint_item_maps(items[k]).at(0); // tokens of outputs: the first map
        it.count = int(items.size());
        return it;
    }
};

// The body of `program[batch]` and its checks before any work: outputs named
// per map, :skip-done with something to skip; the shard's items grouped by
// their probe (a --probe after --batch may name a per-map file with {dir}, …).
BatchPlan plan_batch(const State& base, const std::vector<Invocation>& program, std::size_t batch)
{
    const Invocation& binv = program[batch];
    BatchPlan plan;
    plan.command = binv.name();
    plan.list = binv.args.at(0);
    for (std::size_t k = batch + 1; k < program.size(); ++k)
        if (!program[k].def->global)
            plan.body.push_back(&program[k]);
    // A joint fit: each item is the maps of one material ("a.exr;b.exr"), each
    // read under the --probe commands before the estimate (expanded for it).
    const std::size_t lead = joint_lead(plan.body);
    plan.joint = lead < plan.body.size();
    if (plan.joint) {
        plan.per_map.assign(plan.body.begin(), plan.body.begin() + lead);
        plan.body.erase(plan.body.begin(), plan.body.begin() + lead);
    }
    plan.items = read_batch_list(plan.list, plan.command, plan.joint);
    if (plan.items.size() > 1)
        for (const Invocation* inv : plan.body)
            if ((inv->def->uses & kOutputArg) && !has_pattern_token(inv->args.at(0)))
                throw ToolError(ExitCode::Usage, inv->def->name,
                    format("\"{}\" would be written by each of the {} maps of the "
                           "batch; use {{stem}}, {{name}}, {{dir}} or {{index}} in "
                           "the name",
                        inv->args[0], plan.items.size()));
    if (binv.mods.has("shard"))
        plan.shard = parse_shard(binv.mods.get("shard"), plan.command);
    plan.skip_done = binv.mods.get_int("skip-done", 0, plan.command) != 0;
    const Invocation* probe_inv = nullptr;
    for (const Invocation* inv : plan.body) {
        const unsigned u = inv->def->uses;
        if (u & kOutputArg)
            plan.outputs.push_back(inv->args.at(0));
        else if (u & kInputArg)
            plan.inputs.push_back(inv->args.at(0));
        if ((inv->def->provides & kProbe) && !probe_inv)
            probe_inv = inv;
    }
    if (plan.skip_done && plan.outputs.empty())
        throw ToolError(ExitCode::Usage, plan.command,
            ":skip-done=1 can affect nothing: no -o or --write-merl follows --batch");
    for (std::size_t k = 0; k < batch; ++k) // the probe given before --batch
        if (program[k].def->provides & kProbe)
            plan.inputs.push_back(program[k].args.at(0));
    if (!probe_inv && !plan.per_map.empty())
        probe_inv = plan.per_map.front();
    std::vector<std::string> groups(plan.items.size(), base.probe_spec);
    if (probe_inv)
        for (std::size_t k = 0; k < plan.items.size(); ++k)
            groups[k] = expand_pattern(probe_inv->args.at(0), plan.item(k));
    plan.mine = shard_items(groups, plan.shard);
    plan.input.def = find_command("-i");
    plan.input.token = "-i";
    plan.input.mods = binv.mods;
    return plan;
}

// :skip-done=1: every output of item k is newer than its inputs.
bool item_done(const BatchPlan& plan, std::size_t k)
{
    std::vector<std::string> outs, ins = joint_item_maps(plan.items[k]);
    for (const std::string& o : plan.outputs)
        outs.push_back(expand_pattern(o, plan.item(k)));
    for (const std::string& i : plan.inputs)
        ins.push_back(expand_pattern(i, plan.item(k)));
    return outputs_done(outs, ins);
}

// Runs the body on item k in a state of its own; the exit code (0: done) and
// the error's message. One bad map never ends the batch.
int run_item(const BatchPlan& plan, const State& base, const Settings& settings, std::size_t k,
    std::string& message)
{
    State st;
    st.shared = base.shared;
    st.settings = settings;
    st.probe = base.probe;
    st.probe_spec = base.probe_spec;
    st.estimate = base.estimate;
    st.item.active = true;
    st.item.index = int(k);
    st.item.path = plan.items[k];
    st.item.count = int(plan.items.size());
    Invocation in = plan.input;
    in.args = {plan.items[k]};
    try {
        if (plan.joint)
            read_joint_maps(st, in, plan.items[k], plan.per_map);
        else
            cmd_input(st, in);
        for (const Invocation* inv : plan.body)
            run_command(st, *inv);
        realize_image(st);
        return 0;
    } catch (const std::exception& ex) {
        // A ToolError, or anything else.
        const ToolError* te = dynamic_cast<const ToolError*>(&ex);
        ToolError e = te ? *te : ToolError(ExitCode::Input, in.name(), ex.what());
        message = e.what();
        base.shared->end_progress();
        print_error(ToolError(
            e.code, e.command, format("batch map {} \"{}\": {}", k, plan.items[k], message)));
        return int(e.code);
    }
}

} // namespace

ExitCode run_batch(State& base, const std::vector<Invocation>& program, std::size_t batch)
{
    const BatchPlan plan = plan_batch(base, program, batch);
    const std::vector<std::size_t>& mine = plan.mine;
    Shared& shared = *base.shared;
    shared.report_set("shard",
        {{"index", plan.shard.index}, {"count", plan.shard.count}, {"list", plan.list},
            {"list_size", plan.items.size()}, {"maps", mine}, {"inputs", plan.items}});

    const int nworkers = std::max(
        1, std::min<int>(int(mine.size()), merlfit::thread_count(base.settings.threads)));
    Settings settings = base.settings;
    if (nworkers > 1)
        settings.render_progress = false; // one line per batch, not per worker

    const double start = now_seconds();
    std::atomic<std::size_t> next{0}, done{0};
    std::atomic<int> worst{0}, failed{0}, skipped{0};
    auto worker = [&]() {
        for (std::size_t j; (j = next++) < mine.size();) {
            const std::size_t k = mine[j];
            const std::string& item = plan.items[k];
            if (plan.skip_done && item_done(plan, k)) {
                skipped++;
                shared.report_append("batch",
                    {{"index", k}, {"input", item}, {"exit_code", 0}, {"skipped", true},
                        {"seconds", 0.0}, {"finished", double(std::time(nullptr))}});
                ++done;
                continue;
            }
            const double t0 = now_seconds();
            std::string message;
            const int code = run_item(plan, base, settings, k, message);
            if (code) {
                failed++;
                int w = worst.load();
                while (code > w && !worst.compare_exchange_weak(w, code)) { }
            }
            nlohmann::json entry = {{"index", k}, {"input", item}, {"exit_code", code},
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
                format("merltool: batch map {} \"{}\" {} ({}/{} done, {})", k, item,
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
        std::string share = plan.shard.count > 1 ? format(" (shard {}/{} of a list of {})",
                                plan.shard.index, plan.shard.count, plan.items.size())
                                                 : "";
        std::string skips = skipped ? format(", {} done before", skipped.load()) : "";
        std::fprintf(failed ? stderr : stdout, "merltool: batch: %zu maps%s, %d failed%s\n",
            mine.size(), share.c_str(), failed.load(), skips.c_str());
    }
    return ExitCode(worst.load());
}

} // namespace merltool
