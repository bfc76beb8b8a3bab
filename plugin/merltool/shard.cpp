// Shards of a batch list, skip-done checks and the merge of shard reports.

#include "shard.h"

#include "args.h"
#include "driver.h"

#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sys/stat.h>

namespace merltool {

using OIIO::Strutil::fmt::format;

Shard parse_shard(const std::string& text, const std::string& command)
{
    Shard s;
    const std::size_t slash = text.find('/');
    if (slash == std::string::npos || !parse_int(text.substr(0, slash), s.index)
        || !parse_int(text.substr(slash + 1), s.count))
        throw ToolError(ExitCode::Usage, command,
            format(":shard={} is not I/N (shard I of N, 0 <= I < N, e.g. :shard=0/4)", text));
    if (s.count < 1 || s.index < 0 || s.index >= s.count)
        throw ToolError(ExitCode::Usage, command,
            format(":shard={}: need 0 <= I < N, got I = {}, N = {}", text, s.index, s.count));
    return s;
}

std::vector<std::size_t> shard_items(const std::vector<std::string>& group, const Shard& shard)
{
    // Stable order by group of first appearance.
    std::map<std::string, std::size_t> rank;
    for (const std::string& g : group)
        rank.emplace(g, rank.size());
    std::vector<std::size_t> order(group.size());
    for (std::size_t k = 0; k < order.size(); ++k)
        order[k] = k;
    std::stable_sort(order.begin(), order.end(),
        [&](std::size_t a, std::size_t b) { return rank[group[a]] < rank[group[b]]; });
    const std::size_t m = order.size(), n = std::size_t(shard.count), i = std::size_t(shard.index);
    const std::size_t begin = i * m / n, end = (i + 1) * m / n;
    std::vector<std::size_t> mine(order.begin() + begin, order.begin() + end);
    std::sort(mine.begin(), mine.end());
    return mine;
}

bool outputs_done(const std::vector<std::string>& outputs, const std::vector<std::string>& inputs)
{
    if (outputs.empty())
        return false;
    struct timespec newest_input = {0, 0};
    for (const std::string& in : inputs) {
        struct stat st;
        if (stat(in.c_str(), &st) == 0) {
            const struct timespec t = st.st_mtim;
            if (t.tv_sec > newest_input.tv_sec
                || (t.tv_sec == newest_input.tv_sec && t.tv_nsec > newest_input.tv_nsec))
                newest_input = t;
        }
    }
    for (const std::string& out : outputs) {
        struct stat st;
        if (stat(out.c_str(), &st) != 0 || !S_ISREG(st.st_mode) || st.st_size == 0)
            return false;
        const struct timespec t = st.st_mtim;
        if (t.tv_sec < newest_input.tv_sec
            || (t.tv_sec == newest_input.tv_sec && t.tv_nsec < newest_input.tv_nsec))
            return false;
    }
    return true;
}

namespace {

double median(std::vector<double> v)
{
    if (v.empty())
        return 0;
    std::sort(v.begin(), v.end());
    const std::size_t h = v.size() / 2;
    return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

using nlohmann::json;

// The --json reports of a list's shards, read one by one: each map's latest
// result (a rerun's replaces the earlier one) and what each report held.
struct ShardReports {
    struct Result {
        json entry;
        double finished = -1;
        int shard = -1;
    };
    std::map<std::size_t, Result> results; // by position in the whole list
    json read = json::array(), missing_reports = json::array();
    std::size_t list_size = 0;
    int shard_count = 0;
    std::string list;
    std::vector<std::string> inputs;
    bool any = false;

    void add(const std::string& path);
};

void ShardReports::add(const std::string& path)
{
    const std::string cmd = "--batch-summary";
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) {
        missing_reports.push_back(path); // a shard that never ran (or never finished)
        return;
    }
    json doc;
    std::ifstream in(path);
    try {
        doc = json::parse(in);
    } catch (const std::exception& e) {
        throw ToolError(
            ExitCode::Input, cmd, format("\"{}\" is not a JSON report: {}", path, e.what()));
    }
    if (!doc.is_object() || !doc.contains("shard") || !doc["shard"].is_object()
        || !doc.contains("batch") || !doc["batch"].is_array())
        throw ToolError(ExitCode::Input, cmd,
            format("\"{}\" is not the --json report of a --batch run (no \"shard\" and "
                   "\"batch\")",
                path));
    const json& sh = doc["shard"];
    std::size_t size = 0;
    int count = 0, index = 0;
    try {
        size = sh.at("list_size").get<std::size_t>();
        count = sh.at("count").get<int>();
        index = sh.at("index").get<int>();
    } catch (const std::exception& e) {
        throw ToolError(ExitCode::Input, cmd, format("\"{}\": bad \"shard\": {}", path, e.what()));
    }
    if (!any) {
        list_size = size;
        shard_count = count;
        list = sh.value("list", "");
        if (sh.contains("inputs") && sh["inputs"].is_array())
            for (const json& s : sh["inputs"])
                inputs.push_back(s.is_string() ? s.get<std::string>() : "");
        any = true;
    } else if (size != list_size) {
        // Reruns may split the list differently; the list must be the same.
        throw ToolError(ExitCode::Input, cmd,
            format("\"{}\" is a report of another batch: a list of {} maps, the first "
                   "report read has {}",
                path, size, list_size));
    }
    read.push_back({{"file", path}, {"shard", index}, {"exit_code", doc.value("exit_code", -1)},
        {"seconds", doc.value("total_seconds", 0.0)}, {"maps", doc["batch"].size()}});
    for (const json& e : doc["batch"]) {
        if (!e.is_object() || !e.contains("index") || !e["index"].is_number_unsigned())
            continue;
        const std::size_t k = e["index"].get<std::size_t>();
        if (k >= list_size)
            throw ToolError(ExitCode::Input, cmd,
                format("\"{}\" lists map {} of a list of {} maps", path, k, list_size));
        const double finished = e.value("finished", 0.0);
        Result& r = results[k];
        if (finished >= r.finished) // a rerun's result replaces the earlier one
            r = Result{e, finished, index};
    }
}

} // namespace

int merge_batch_reports(
    const std::string& out, const std::vector<std::string>& reports, std::string& line)
{
    const std::string cmd = "--batch-summary";
    ShardReports rs;
    for (const std::string& path : reports)
        rs.add(path);
    if (!rs.any)
        throw ToolError(ExitCode::Input, cmd,
            format("none of the {} reports exists (no shard ran)", reports.size()));
    const std::size_t list_size = rs.list_size;

    json done = json::array(), failed = json::array(), missing = json::array(),
         per_map = json::array();
    int worst = 0;
    std::size_t skipped = 0;
    std::vector<double> seconds;
    for (std::size_t k = 0; k < list_size; ++k) {
        const std::string input = k < rs.inputs.size() ? rs.inputs[k] : "";
        auto it = rs.results.find(k);
        if (it == rs.results.end()) {
            missing.push_back({{"index", k}, {"input", input}});
            worst = std::max(worst, int(ExitCode::Input));
            continue;
        }
        const json& e = it->second.entry;
        const int code = e.value("exit_code", int(ExitCode::Input));
        const double s = e.value("seconds", 0.0);
        const bool skip = e.value("skipped", false);
        per_map.push_back({{"index", k}, {"input", e.value("input", input)}, {"exit_code", code},
            {"seconds", s}, {"skipped", skip}, {"shard", it->second.shard}});
        if (code == 0) {
            done.push_back(k);
            if (skip)
                skipped++;
            else
                seconds.push_back(s);
        } else {
            failed.push_back({{"index", k}, {"input", e.value("input", input)}, {"exit_code", code},
                {"error", e.value("error", "")}, {"shard", it->second.shard}});
            worst = std::max(worst, code);
        }
    }
    double total = 0, slowest = 0;
    for (double s : seconds)
        total += s, slowest = std::max(slowest, s);
    json doc = {{"tool", "merltool"}, {"list", rs.list}, {"maps", list_size},
        {"shards", rs.shard_count}, {"done", done.size()}, {"skipped", skipped},
        {"failed", failed.size()}, {"missing", missing.size()}, {"failures", failed},
        {"missing_maps", missing}, {"reports", rs.read}, {"missing_reports", rs.missing_reports},
        {"seconds_per_map",
            {{"median", median(seconds)}, {"mean", seconds.empty() ? 0 : total / seconds.size()},
                {"max", slowest}, {"total", total}, {"maps_timed", seconds.size()}}},
        {"per_map", per_map}, {"exit_code", worst}};
    std::string error;
    if (!write_json(out, doc, error))
        throw ToolError(ExitCode::Output, cmd, error);
    line = format("merltool: batch summary: {} maps, {} done ({} skipped as done before), {} "
                  "failed, {} missing; {:.2f} s per map (median); exit {}",
        list_size, done.size(), skipped, failed.size(), missing.size(), median(seconds), worst);
    return worst;
}

} // namespace merltool
