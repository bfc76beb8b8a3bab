// report_tradeoffs: error against run time for merlfit's knobs.
//
//   report_tradeoffs [--quick] [--out DIR] [--probe P1] [--relight-probe P2]
//                    [--threads N] [--no-fork] [--keep-temp]
//
// Sweeps one knob at a time around the default setting (quality level, map
// size, number of basis materials, λ rule, estimation method, plus a small
// cross of quality × map size) and measures per setting: wall time per stage
// (basis images cold and warm cache, class model, estimate), peak RSS (each
// setting runs in its own forked process), the basis-image error against the
// converged reference, and the leave-one-out error of fixed held-out synthetic
// materials relit under a second probe. Also the stiff cases of the estimation
// as a stability table and the cost of a large probe. Writes DIR/report.md,
// DIR/report.json and PNG plots (gnuplot). Exits non-zero when a stage fails
// or a measured error is not finite.

#include "report_output.h"
#include "report_stability.h"

#include <OpenImageIO/sysutil.h>

#include <cstdlib>
#include <ctime>
#include <fstream>
#include <iostream>

using namespace report;

namespace {

const char* kUsage
    = "usage: report_tradeoffs [--quick] [--out DIR] [--probe P1] [--relight-probe P2]\n"
      "                        [--threads N] [--no-fork] [--keep-temp]\n"
      "  --quick           tiny settings (12 materials, 16-32 px maps) for ctest, < 60 s\n"
      "  --out DIR         where report.md, report.json and the plots go (default ./report)\n"
      "  --probe P1        probe of the fits (default builtin:sky)\n"
      "  --relight-probe P2  probe of the relit comparison (default builtin:indoor)\n"
      "  --threads N       worker threads of the library (default: all cores)\n"
      "  --no-fork         run every setting in this process (RSS is then cumulative)\n"
      "  --keep-temp       keep the temporary directory (truths, caches)\n";

std::string lambda_name(const std::string& rule)
{
    return rule == "default" || rule == "auto" ? rule : "λ=" + rule;
}

Setting make_setting(const Setting& base, const std::string& knob, const std::string& name)
{
    Setting s = base;
    s.knob = knob;
    s.name = name;
    s.is_default = false;
    return s;
}

void configure(Config& cfg)
{
    Setting& b = cfg.base;
    b.name = "default";
    b.knob = "default";
    b.is_default = true;
    b.quality = merlfit::kDefaultQuality;
    if (cfg.quick) {
        b.map_res = 32;
        b.count = 12;
        cfg.qualities = {0, 1, 2};
        cfg.maps = {16, 32};
        cfg.counts = {12};
        cfg.lambdas = {"default", "1", "auto"};
        cfg.cross = {{0, 16}};
        cfg.heldouts = 2;
        cfg.eval_res = 32;
        cfg.probe_width = 256;
        cfg.scaling_widths = {64, 128, 256};
        cfg.scaling_map = 16;
        cfg.big_probe_width = 512;
        cfg.stability_count = 12;
        cfg.stability_map = 16;
    } else {
        b.map_res = 128;
        b.count = 100;
        for (int q = 0; q <= merlfit::kMaxQuality; ++q)
            cfg.qualities.push_back(q);
        cfg.maps = {32, 64, 128};
        cfg.counts = {12, 25, 50, 100};
        cfg.lambdas = {"default", "1e-6", "1e-4", "1e-2", "1", "auto"};
        cfg.cross = {{0, 32}, {0, 64}, {merlfit::kMaxQuality, 32}, {merlfit::kMaxQuality, 64}};
        cfg.heldouts = 6;
        cfg.eval_res = 64;
        cfg.probe_width = 1024;
        cfg.scaling_widths = {256, 512, 1024, 2048};
        cfg.scaling_map = 32;
        cfg.big_probe_width = 4096;
        cfg.stability_count = 25;
        cfg.stability_map = 32;
    }
    cfg.methods = {merlfit::EstimateMethod::Classes, merlfit::EstimateMethod::Lsq,
        merlfit::EstimateMethod::Tikhonov, merlfit::EstimateMethod::Nnls};
}

std::vector<Setting> build_settings(const Config& cfg)
{
    const Setting& b = cfg.base;
    std::vector<Setting> v = {b};
    for (int q : cfg.qualities)
        if (q != b.quality) {
            Setting s = make_setting(b, "quality", "quality=" + std::to_string(q));
            s.quality = q;
            v.push_back(s);
        }
    for (int m : cfg.maps)
        if (m != b.map_res) {
            Setting s = make_setting(b, "map", "map=" + std::to_string(m));
            s.map_res = m;
            v.push_back(s);
        }
    for (int n : cfg.counts)
        if (n != b.count) {
            Setting s = make_setting(b, "count", "n=" + std::to_string(n));
            s.count = n;
            v.push_back(s);
        }
    for (const std::string& l : cfg.lambdas)
        if (l != b.lambda_rule) {
            Setting s = make_setting(b, "lambda", lambda_name(l));
            s.lambda_rule = l;
            if (l == "auto")
                s.lambda_auto = true;
            else
                s.lambda = std::atof(l.c_str());
            v.push_back(s);
        }
    for (merlfit::EstimateMethod m : cfg.methods)
        if (m != b.method) {
            Setting s = make_setting(b, "method", merlfit::estimate_method_name(m));
            s.method = m;
            v.push_back(s);
        }
    {
        // The class method without its non-negativity constraint.
        Setting s = make_setting(b, "method", "classes-signed");
        s.nonnegative = false;
        v.push_back(s);
    }
    for (auto [q, m] : cfg.cross) {
        Setting s = make_setting(
            b, "cross", "quality=" + std::to_string(q) + " map=" + std::to_string(m));
        s.quality = q;
        s.map_res = m;
        v.push_back(s);
    }
    return v;
}

Json setting_json(const Setting& s)
{
    return {{"name", s.name}, {"knob", s.knob}, {"is_default", s.is_default},
        {"quality", s.quality}, {"map", s.map_res}, {"count", s.count},
        {"lambda_rule", s.lambda_rule},
        {"method",
            std::string(merlfit::estimate_method_name(s.method))
                + (s.method == merlfit::EstimateMethod::Classes && !s.nonnegative ? "-signed"
                                                                                  : "")}};
}

std::string cpu_model()
{
    std::ifstream f("/proc/cpuinfo");
    std::string line;
    while (std::getline(f, line))
        if (line.compare(0, 10, "model name") == 0) {
            auto p = line.find(':');
            return p == std::string::npos ? line : line.substr(p + 2);
        }
    return "unknown";
}

/// The 1-minute load average (other processes share the cores).
double load_average()
{
    std::ifstream f("/proc/loadavg");
    double l = NAN;
    f >> l;
    return l;
}

std::string today()
{
    std::time_t t = std::time(nullptr);
    char b[64];
    std::strftime(b, sizeof b, "%Y-%m-%d %H:%M", std::localtime(&t));
    return b;
}

/// The rules of the suggested settings, applied to the measured rows.
struct Suggestions {
    int preview = -1, production = -1;
};

Suggestions suggest(const std::vector<Row>& rows)
{
    // Only settings of the rendering knobs (the λ rule and the method are the
    // solver's business and are judged on their own rows).
    double best = INFINITY;
    for (const Row& r : rows)
        if (std::isfinite(r.loo) && r.knob != "lambda" && r.knob != "method")
            best = std::min(best, r.loo);
    Suggestions s;
    for (std::size_t i = 0; i < rows.size(); ++i) {
        const Row& r = rows[i];
        if (!std::isfinite(r.loo) || !std::isfinite(r.total_cold) || r.knob == "lambda"
            || r.knob == "method")
            continue;
        // Preview: the cheapest setting within 2× of the best error or 1%.
        if (r.loo <= std::max(2 * best, 0.01)
            && (s.preview < 0 || r.total_cold < rows[s.preview].total_cold))
            s.preview = int(i);
        // Production: the cheapest setting within 10% of the best error.
        if (r.loo <= 1.1 * best
            && (s.production < 0 || r.total_cold < rows[s.production].total_cold))
            s.production = int(i);
    }
    return s;
}

std::string write_markdown(const Config& cfg, const Json& report, const std::vector<Row>& rows,
    const std::string& plot_note)
{
    std::string md;
    auto add = [&](const std::string& s) { md += s; };
    const Json& truth = report["truth"];
    add("# merlfit: error against run time\n\n");
    add("Produced by `" + cfg.command_line + "` on " + report["date"].get<std::string>() + ", "
        + report["machine"]["cpu"].get<std::string>() + ", "
        + std::to_string(report["machine"]["cores"].get<int>()) + " cores"
        + (cfg.quick ? " (quick mode: tiny settings for ctest, not figures to quote)" : "")
        + ". Total run " + fnum("%.0f", report["seconds_total"].get<double>())
        + " s; 1-minute load average " + fnum("%.1f", get_num(report, "load_start"))
        + " at the "
          "start, "
        + fnum("%.1f", get_num(report, "load_end")) + " at the end"
        + (std::max(get_num(report, "load_start"), get_num(report, "load_end"))
                    > report["machine"]["cores"].get<int>() + 0.5
                ? std::string(" (above the core count: other processes shared the machine and "
                              "the times are inflated)")
                : std::string())
        + ".\n\n");
    if (truth.is_object() && truth.contains("probe1")) {
        add("- Fit probe (1): `" + truth["probe1"]["name"].get<std::string>() + "` "
            + std::to_string(truth["probe1"]["width"].get<int>()) + "×"
            + std::to_string(truth["probe1"]["height"].get<int>()) + "; relighting probe (2): `"
            + truth["probe2"]["name"].get<std::string>() + "` "
            + std::to_string(truth["probe2"]["width"].get<int>()) + "×"
            + std::to_string(truth["probe2"]["height"].get<int>()) + ".\n");
        std::string held;
        for (const Json& h : truth["heldout"])
            held += (held.empty() ? "" : ", ") + h["name"].get<std::string>();
        add("- Held-out materials (from `" + truth["basis"].get<std::string>() + "`): " + held
            + ". Each is dropped from the basis (and so from its class model); its map is its "
              "own column of the converged basis images (quality "
            + std::to_string(cfg.ref_quality)
            + ", i.e. rendered with its own table) under probe 1; the estimate and the truth "
              "are relit under probe 2 at "
            + std::to_string(cfg.eval_res) + "×" + std::to_string(cfg.eval_res) + " (quality "
            + std::to_string(cfg.ref_quality)
            + ") and under a directional light; the error is the relative RMSE over the sphere, "
              "median over the materials. For a smaller database every material equal to a "
              "held-out one is dropped. *LOO 1% noise*: the same with Gaussian noise of 1% of "
              "the map's RMS added (fixed seed) and noise_sigma = 0.01. Settings that share "
              "the basis images (λ rule, method) "
              "share their rendering, class-model and RSS figures.\n");
    }
    add("- Default setting: quality " + std::to_string(cfg.base.quality) + ", map "
        + std::to_string(cfg.base.map_res) + "², " + synth_spec(cfg.base.count)
        + ", default λ, method classes.\n");
    add("- Times are wall seconds on this machine. *render cold*: basis images with an empty "
        "cache (includes storing the cache entry); *warm*: the same from the cache. *class*: "
        "class model without cache. *estimate*: `estimate_brdf`, median over the held-out "
        "maps. *total* = render cold + class + estimate (a first fit under a new probe).\n");
    add("- RSS: peak resident set (ru_maxrss) of the stages a user runs (basis images cold and "
        "warm, class model, one estimate with the full basis), taken before any evaluation data "
        "is loaded, in a forked process per group of settings, so it is that group's own "
        "high-water mark; it includes the parent's "
        + fnum("%.0f", report["parent_rss_mb"].get<double>())
        + " MB (libraries) inherited at fork.\n");
    add("- Basis error: relative RMS over all 3n basis images of all channels against the "
        "converged reference (quality "
        + std::to_string(cfg.ref_quality)
        + "; render.h quotes its own distance to the exact sum over every texel); *worst "
          "image*: the largest relative RMS of a single basis image (one light channel, one "
          "basis BRDF).\n");
    add("- Marks: **D** default; **P** Pareto-optimal in (LOO error, total time); **b** "
        "Pareto-optimal in (basis error, render time).\n\n");

    add("## Settings\n\n");
    add("| setting | q | env | map | n | λ | method | render cold s | warm s | class s | "
        "estimate ms | total s | RSS MB | basis err | worst image | LOO relit | LOO directional | "
        "LOO 1% noise | marks |\n");
    add("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    const Json& settings = report["settings"];
    for (std::size_t i = 0; i < rows.size(); ++i) {
        const Row& r = rows[i];
        const Json& s = settings[i];
        std::string marks;
        if (r.is_default)
            marks += "**D** ";
        if (r.pareto_loo)
            marks += "**P** ";
        if (r.pareto_basis)
            marks += "b ";
        if (!r.ok)
            marks += "FAILED: " + md_escape(s.value("failure", std::string("?")));
        std::string name = r.is_default ? "**" + r.name + "**" : r.name;
        add("| " + name + " | " + std::to_string(s["quality"].get<int>()) + " | "
            + (r.env_width ? std::to_string(r.env_width) : std::string("?")) + " | "
            + std::to_string(s["map"].get<int>()) + " | " + std::to_string(s["count"].get<int>())
            + " | " + s["lambda_rule"].get<std::string>() + " | " + s["method"].get<std::string>()
            + " | " + fnum("%.3f", r.render_cold) + " | " + fnum("%.3f", r.render_warm) + " | "
            + fnum("%.3f", r.class_cold) + " | " + fnum("%.1f", 1000 * r.estimate) + " | "
            + fnum("%.2f", r.total_cold) + " | " + fnum("%.0f", r.rss) + " | "
            + percent(r.basis_error) + " | " + percent(r.basis_max) + " | " + percent(r.loo) + " | "
            + percent(r.loo_dir) + " | " + percent(r.loo_noisy) + " | " + marks + " |\n");
    }
    add("\n");
    Suggestions sg = suggest(rows);
    if (sg.preview >= 0 && sg.production >= 0)
        add("Suggested rendering settings by the measured figures (rules, over the rows of the "
            "rendering knobs: *preview* = the cheapest whose LOO error is below 1% or within 2× "
            "of the best measured, *production* = the cheapest within 10% of the best): preview **"
            + rows[sg.preview].name + "** (" + fnum("%.2f", rows[sg.preview].total_cold) + " s, "
            + percent(rows[sg.preview].loo) + "), production **" + rows[sg.production].name + "** ("
            + fnum("%.2f", rows[sg.production].total_cold) + " s, "
            + percent(rows[sg.production].loo) + ").\n\n");

    {
        int best = -1;
        for (std::size_t i = 0; i < rows.size(); ++i) {
            const Row& r = rows[i];
            if ((r.knob == "lambda" || r.knob == "method") && std::isfinite(r.loo)
                && (best < 0 || r.loo < rows[best].loo))
                best = int(i);
        }
        const Row* def = nullptr;
        for (const Row& r : rows)
            if (r.is_default)
                def = &r;
        if (best >= 0 && def)
            add("Solver rows (same basis images as the default): the lowest LOO error is **"
                + rows[best].name + "** (" + percent(rows[best].loo) + ", directional "
                + percent(rows[best].loo_dir) + ") against the default's " + percent(def->loo)
                + " (directional " + percent(def->loo_dir) + ").\n\n");
    }

    // Per-material detail of the default setting.
    for (std::size_t i = 0; i < rows.size(); ++i) {
        if (!rows[i].is_default || !rows[i].ok)
            continue;
        const Json& x = settings[i]["result"];
        add("Default setting per held-out material:\n\n| material | relit error | directional "
            "| fit rmse | class | λ | condition | path |\n|---|---|---|---|---|---|---|---|\n");
        for (const Json& l : x["loo"]) {
            if (!l["ok"].get<bool>()) {
                add("| " + l["material"].get<std::string>()
                    + " | failed: " + md_escape(l.value("error", std::string())) + " ||||||\n");
                continue;
            }
            const Json& sv = l["solve"];
            add("| " + l["material"].get<std::string>() + " | " + percent(get_num(l, "relit_error"))
                + " | " + percent(get_num(l, "directional_relit_error")) + " | "
                + percent(get_num(sv, "rmse")) + " | " + sv["class"].get<std::string>() + " | "
                + fnum("%.3g", get_num(sv, "lambda")) + " | "
                + fnum("%.3g", get_num(sv, "condition")) + " | " + sv["path"].get<std::string>()
                + " |\n");
        }
        add("\n");
    }

    add("## Plots\n\n");
    if (plot_note.empty())
        add("![basis-image error vs render time](basis_error_vs_time.png)\n\n"
            "![leave-one-out error vs total time](loo_error_vs_time.png)\n\n"
            "The green line is the Pareto front, the red circle the default setting. Redraw "
            "with `gnuplot report_plot.gnuplot` in this directory.\n\n");
    else
        add(plot_note + "\n\n");

    const Json& sc = report["scaling"];
    if (sc.is_object() && sc.contains("runs")) {
        add("## Cost against environment resolution\n\n");
        add("Cold basis rendering (no cache; the faster of two runs) of the default basis at a "
            + std::to_string(cfg.scaling_map)
            + "² map with probe 1 at "
              "several widths, per quality level (the level caps the finest grid of the adaptive "
              "environment tree; *env* is that grid):\n\n| probe width | quality | env | pairs | "
              "bins | pairs s | gather s | product s | total s |\n|---|---|---|---|---|---|---|---|"
              "---|\n");
        for (const Json& w : sc["runs"]) {
            if (w.value("skipped", false)) {
                add("| " + std::to_string(w["probe_width"].get<int>()) + " | "
                    + std::to_string(w["quality"].get<int>())
                    + " | | | | | | | skipped (over budget) |\n");
                continue;
            }
            add("| " + std::to_string(w["probe_width"].get<int>()) + " | "
                + std::to_string(w["quality"].get<int>()) + " | "
                + std::to_string(w["env_width"].get<int>()) + " | "
                + std::to_string(w["pair_count"].get<long>()) + " | "
                + std::to_string(w["bins"].get<long>()) + " | " + fnum("%.3f", get_num(w, "pairs"))
                + " | " + fnum("%.3f", get_num(w, "gather")) + " | "
                + fnum("%.3f", get_num(w, "product")) + " | " + fnum("%.3f", get_num(w, "seconds"))
                + " |\n");
        }
        add("\n");
        if (sc.contains("big_probe")) {
            const Json& bp = sc["big_probe"];
            add("A " + std::to_string(bp["width"].get<int>()) + "×"
                + std::to_string(bp["height"].get<int>()) + " lat-long EXR probe ("
                + bp["source"].get<std::string>() + ") read through `load_probe` (OIIO + OCIO): "
                + fnum("%.2f", get_num(bp, "seconds_load"))
                + " s (measured). Basis images with it, default basis, "
                + std::to_string(cfg.scaling_map)
                + "² map; the last column scales to the "
                  "default "
                + std::to_string(cfg.base.map_res)
                + "² map by the ratio measured "
                  "at probe 1's width for the same level (the quality rows above / this sweep):"
                  "\n\n| quality | env | predicted s | measured s | at "
                + std::to_string(cfg.base.map_res) + "² (scaled) s |\n|---|---|---|---|---|\n");
            // Ratio of the default map's cost to the sweep map's, per level.
            auto ratio = [&](int q) {
                double big = NAN, small = NAN;
                for (std::size_t i = 0; i < rows.size(); ++i) {
                    const Json& st = settings[i];
                    if (st["quality"] == q && st["map"] == cfg.base.map_res
                        && st["count"] == cfg.base.count && !rows[i].shared)
                        big = rows[i].render_cold;
                }
                for (const Json& w : sc["runs"])
                    if (!w.value("skipped", false) && w["quality"] == q
                        && w["probe_width"] == report["truth"]["probe1"]["width"])
                        small = get_num(w, "seconds");
                return big / small;
            };
            for (const Json& lv : sc["big_probe_levels"]) {
                double secs = lv["measured"].get<bool>() ? get_num(lv, "seconds")
                                                         : get_num(lv, "predicted");
                double scaled = secs * ratio(lv["quality"].get<int>());
                add("| " + std::to_string(lv["quality"].get<int>()) + " | "
                    + std::to_string(lv["env_width"].get<int>()) + " | "
                    + fnum("%.2f", get_num(lv, "predicted"))
                    + (lv["from_same_grid"].get<bool>() ? " (same grid as above)"
                                                        : " (power law, exponent "
                                + fnum("%.2f", get_num(lv, "exponent")) + ")")
                    + " | "
                    + (lv["measured"].get<bool>() ? fnum("%.3f", get_num(lv, "seconds"))
                                                  : std::string("not run: extrapolated"))
                    + " | " + fnum("%.2f", scaled)
                    + (lv["measured"].get<bool>() ? "" : " (extrapolated)") + " |\n");
            }
            add("\n");
        }
    }

    const Json& st = report["stability"];
    if (st.is_object() && st.contains("cases")) {
        add("## Stability (stiff cases of the estimation)\n\n");
        add("Class method, `" + st["basis"].get<std::string>() + "` without `"
            + st["target"].get<std::string>() + "` (the target), "
            + std::to_string(st["map"].get<int>()) + "² map, quality "
            + std::to_string(st["quality"].get<int>())
            + " (maps, basis images and relighting all at that quality, so the table isolates "
              "the solver); relit error under probe 2 against the target's truth. Condition: the "
              "largest condition estimate of the chosen candidate's three channel solves; path: "
              "the solver paths it took. *result*: ok = finite weights and errors (or, for an "
              "impossible solve, a rejection with a message); *recovered* = a material inside "
              "the basis relit within 2%; *same weights* = max |Δw| ≤ 1e-3 max |w| against the "
              "baseline after scaling probe and map together.\n\n");
        add("| case | condition | path | λ | fit rmse | relit error | time ms | result |\n"
            "|---|---|---|---|---|---|---|---|\n");
        for (const Json& c : st["cases"]) {
            std::string result = c["pass"].get<bool>() ? "ok" : "**FAILED**";
            if (c.contains("check"))
                result += std::string(", ") + c["check"].get<std::string>();
            if (c.contains("weight_change"))
                result += ", weights change " + fnum("%.2g", get_num(c, "weight_change"));
            if (!c["ok"].get<bool>()) {
                add("| " + c["case"].get<std::string>() + " | | | | | | | " + result
                    + ": rejected: " + md_escape(c.value("message", std::string())) + " |\n");
                continue;
            }
            const Json& sv = c["solve"];
            add("| " + c["case"].get<std::string>() + " | " + fnum("%.3g", get_num(sv, "condition"))
                + " | " + sv["path"].get<std::string>() + " | "
                + fnum("%.3g", get_num(sv, "lambda")) + " | " + percent(get_num(sv, "rmse")) + " | "
                + percent(get_num(c, "relit_error")) + " | "
                + fnum("%.1f", 1000 * get_num(c, "seconds")) + " | " + result + " |\n");
        }
        add("\n");
    }

    add("## Consistency checks\n\n");
    if (truth.is_object())
        add("- render_mixture of " + truth["heldout"][0]["name"].get<std::string>()
            + " with its own table against its column of the converged basis images (two code "
              "paths), probe 2, "
            + std::to_string(truth["mixture_check_map"].get<int>()) + "² map: relative difference "
            + fnum("%.2g", get_num(truth, "mixture_vs_images")) + ".\n");
    for (std::size_t i = 0; i < rows.size(); ++i) {
        if (!settings[i].contains("result") || rows[i].shared)
            continue;
        const Json& x = settings[i]["result"];
        if (x.contains("subset_check_error"))
            add("- " + rows[i].name
                + ": leave-one-out basis images taken as a subset of the "
                  "full basis images against rendering the smaller basis: relative difference "
                + fnum("%.2g", get_num(x, "subset_check_error")) + " (the run "
                + (x["loo_images"] == "subset" ? "used the subsets" : "rendered each basis")
                + ").\n");
        if (!x.value("cache_hit", false))
            add("- " + rows[i].name + ": the warm render did not hit the cache.\n");
    }
    const Json& fails = report["failures"];
    if (!fails.empty()) {
        add("\n## Failures\n\n");
        for (const Json& f : fails)
            add("- " + md_escape(f.get<std::string>()) + "\n");
    }
    return md;
}

} // namespace

int main(int argc, char** argv)
{
    Config cfg;
    for (int i = 0; i < argc; ++i)
        cfg.command_line += (i ? " " : "") + std::string(i ? argv[i] : "report_tradeoffs");
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto value = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "report_tradeoffs: %s needs a value\n%s", a.c_str(), kUsage);
                std::exit(1);
            }
            return argv[++i];
        };
        if (a == "--quick")
            cfg.quick = true;
        else if (a == "--out")
            cfg.out_dir = value();
        else if (a == "--probe")
            cfg.probe1 = value();
        else if (a == "--relight-probe")
            cfg.probe2 = value();
        else if (a == "--threads")
            cfg.nthreads = std::atoi(value().c_str());
        else if (a == "--no-fork")
            cfg.fork = false;
        else if (a == "--keep-temp")
            cfg.keep_temp = true;
        else if (a == "-h" || a == "--help") {
            std::fputs(kUsage, stdout);
            return 0;
        } else {
            std::fprintf(
                stderr, "report_tradeoffs: unknown argument \"%s\"\n%s", a.c_str(), kUsage);
            return 1;
        }
    }
    configure(cfg);
    for (const std::string& f : self_check()) {
        std::fprintf(stderr, "report_tradeoffs: self-check failed: %s\n", f.c_str());
        return 1;
    }
    double t_start = now_seconds();

    std::error_code ec;
    fs::create_directories(cfg.out_dir, ec);
    if (ec) {
        std::fprintf(stderr, "report_tradeoffs: cannot create \"%s\": %s\n", cfg.out_dir.c_str(),
            ec.message().c_str());
        return 4;
    }
    std::string tmpl = (fs::temp_directory_path() / "report_tradeoffs-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) {
        std::fprintf(stderr, "report_tradeoffs: cannot create a temporary directory\n");
        return 4;
    }
    cfg.tmp_dir = tmpl;

    Json report;
    report["command"] = cfg.command_line;
    report["date"] = today();
    report["machine"] = {{"cpu", cpu_model()}, {"cores", int(std::thread::hardware_concurrency())},
        {"memory_gb", OIIO::Sysutil::physical_memory() / 1073741824.0}};
    report["mode"] = cfg.quick ? "quick" : "full";
    report["load_start"] = num(load_average());
    report["parent_rss_mb"] = self_current_rss_mb();
    Json failures = Json::array();
    auto result_path = [&](const std::string& what) { return cfg.tmp_dir + "/" + what + ".json"; };

    // 1. Truths of the held-out materials (and the two-paths check).
    std::fprintf(stderr, "report_tradeoffs: %s mode, temporary files in %s\n",
        cfg.quick ? "quick" : "full", cfg.tmp_dir.c_str());
    std::fprintf(stderr, "[truth] rendering the held-out materials with their own tables...\n");
    ChildResult truth
        = run_measurement(cfg.fork, result_path("truth"), [&] { return measure_truth(cfg); });
    if (!truth.ok) {
        std::fprintf(stderr, "report_tradeoffs: ground truth failed: %s\n", truth.failure.c_str());
        failures.push_back("ground truth: " + truth.failure);
        report["truth"] = nullptr;
    } else {
        report["truth"] = truth.result;
        std::fprintf(stderr, "[truth] %zu held-out materials in %.1f s\n",
            truth.result["heldout"].size(), truth.seconds);
    }

    // 2. The sweep: one child per group of settings that share the basis
    // images (quality, map, count); converged groups first, as they leave the
    // reference images for the others.
    std::vector<Setting> settings = build_settings(cfg);
    std::vector<std::vector<std::size_t>> groups;
    for (std::size_t i = 0; i < settings.size(); ++i) {
        const Setting& s = settings[i];
        auto same = [&](const std::vector<std::size_t>& g) {
            const Setting& o = settings[g.front()];
            return o.quality == s.quality && o.map_res == s.map_res && o.count == s.count;
        };
        auto it = std::find_if(groups.begin(), groups.end(), same);
        if (it == groups.end())
            groups.push_back({i});
        else
            it->push_back(i);
    }
    std::stable_partition(groups.begin(), groups.end(), [&](const std::vector<std::size_t>& g) {
        return settings[g.front()].quality == cfg.ref_quality;
    });
    std::vector<Json> srow_of(settings.size());
    for (std::size_t gi = 0; gi < groups.size() && truth.ok; ++gi) {
        std::vector<Setting> group;
        bool check = cfg.quick;
        for (std::size_t i : groups[gi]) {
            group.push_back(settings[i]);
            check = check || settings[i].is_default;
        }
        std::string names;
        for (const Setting& s : group)
            names += (names.empty() ? "" : ", ") + s.name;
        std::fprintf(stderr, "[%zu/%zu] %s\n", gi + 1, groups.size(), names.c_str());
        ChildResult r = run_measurement(cfg.fork, result_path("group_" + std::to_string(gi)),
            [&] { return measure_group(cfg, group, truth.result, int(gi), check); });
        for (std::size_t k = 0; k < group.size(); ++k) {
            const Setting& s = group[k];
            Json row = setting_json(s);
            row["ok"] = r.ok;
            row["child_peak_rss_mb"] = r.child_peak_rss_mb;
            row["seconds_measurement"] = r.seconds;
            if (r.ok && r.result.is_array() && k < r.result.size()) {
                const Json& res = r.result[k];
                row["result"] = res;
                bool finite = std::isfinite(get_num(res, "basis_error"))
                    && std::isfinite(get_num(res, "loo_median")) && res.value("loo_ok", false)
                    && res["user_estimate"].value("ok", false);
                if (!finite) {
                    row["ok"] = false;
                    std::string why = "an estimate failed or an error is not finite";
                    for (const Json& l : res["loo"])
                        if (l.contains("error"))
                            why += "; " + l["material"].get<std::string>() + ": "
                                + l["error"].get<std::string>();
                    row["failure"] = why;
                    failures.push_back(s.name + ": " + why);
                }
                std::fprintf(stderr,
                    "  %-22s render %.3f s cold / %.3f s warm, class %.3f s, estimate %.1f ms, "
                    "basis err %s, LOO %s\n",
                    s.name.c_str(), get_num(res["render"], "cold"), get_num(res["render"], "warm"),
                    get_num(res["class_model"], "cold"), 1000 * get_num(res, "estimate_seconds"),
                    percent(get_num(res, "basis_error")).c_str(),
                    percent(get_num(res, "loo_median")).c_str());
            } else {
                std::string why = r.ok ? std::string("no result") : r.failure;
                row["ok"] = false;
                row["failure"] = why;
                failures.push_back(s.name + ": " + why);
                std::fprintf(stderr, "  %-22s FAILED: %s\n", s.name.c_str(), why.c_str());
            }
            srow_of[groups[gi][k]] = row;
        }
        std::fprintf(stderr, "  (%.1f s)\n", r.seconds);
    }
    Json srows = Json::array();
    for (std::size_t i = 0; i < settings.size(); ++i)
        if (!srow_of[i].is_null())
            srows.push_back(srow_of[i]);
    report["settings"] = srows;

    // 3. Scaling with env resolution and the large probe.
    if (truth.ok) {
        std::fprintf(
            stderr, "[scaling] env resolution and a %d-wide probe...\n", cfg.big_probe_width);
        ChildResult r = run_measurement(
            cfg.fork, result_path("scaling"), [&] { return measure_scaling(cfg); });
        if (r.ok)
            report["scaling"] = r.result;
        else {
            failures.push_back("scaling: " + r.failure);
            std::fprintf(stderr, "[scaling] FAILED: %s\n", r.failure.c_str());
        }
    }

    // 4. Stability table.
    {
        std::fprintf(stderr, "[stability] stiff cases...\n");
        ChildResult r = run_measurement(
            cfg.fork, result_path("stability"), [&] { return measure_stability(cfg); });
        if (r.ok) {
            report["stability"] = r.result;
            for (const Json& c : r.result["cases"])
                if (!c["pass"].get<bool>())
                    failures.push_back("stability case \"" + c["case"].get<std::string>()
                        + "\" failed"
                        + (c.contains("message") ? ": " + c["message"].get<std::string>()
                                                 : std::string()));
        } else {
            failures.push_back("stability: " + r.failure);
            std::fprintf(stderr, "[stability] FAILED: %s\n", r.failure.c_str());
        }
    }

    // 5. Outputs.
    report["failures"] = failures;
    report["load_end"] = num(load_average());
    report["seconds_total"] = now_seconds() - t_start;
    std::vector<Row> rows = collect_rows(report["settings"]);
    for (std::size_t i = 0; i < rows.size(); ++i) {
        report["settings"][i]["pareto_loo"] = rows[i].pareto_loo;
        report["settings"][i]["pareto_basis"] = rows[i].pareto_basis;
    }
    int rc = failures.empty() ? 0 : 1;
    try {
        PlotContext plot_ctx;
        plot_ctx.quick = cfg.quick;
        plot_ctx.fit_probe = cfg.probe1;
        plot_ctx.relight_probe = cfg.probe2;
        std::string note = write_plots(cfg.out_dir, rows, plot_ctx);
        report["plots"] = note.empty()
            ? Json::array({"basis_error_vs_time.png", "loo_error_vs_time.png"})
            : Json::array();
        write_text(cfg.out_dir + "/report.json", report.dump(2));
        write_text(cfg.out_dir + "/report.md", write_markdown(cfg, report, rows, note));
    } catch (const std::exception& e) {
        std::fprintf(stderr, "report_tradeoffs: %s\n", e.what());
        rc = 4;
    }
    if (!cfg.keep_temp)
        fs::remove_all(cfg.tmp_dir, ec);
    std::fprintf(stderr, "report_tradeoffs: wrote %s/report.md (%.1f s)%s\n", cfg.out_dir.c_str(),
        now_seconds() - t_start, failures.empty() ? "" : ", with failures (see the report)");
    for (const Json& f : failures)
        std::fprintf(stderr, "  failure: %s\n", f.get<std::string>().c_str());
    return rc;
}
