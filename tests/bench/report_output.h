#pragma once
/// \file report_output.h
/// report.md (tables), the gnuplot data and script, and the PNG plots.

#include "report_util.h"

#include <cstdlib>
#include <map>

namespace report {

inline std::string fnum(const char* f, double v)
{
    if (!std::isfinite(v))
        return "n/a";
    char b[64];
    std::snprintf(b, sizeof b, f, v);
    return b;
}

inline std::string percent(double v)
{
    if (!std::isfinite(v))
        return "n/a";
    if (v == 0)
        return "0 (ref.)";
    return fnum(v < 0.001 ? "%.4f%%" : v < 0.1 ? "%.2f%%" : "%.1f%%", 100 * v);
}

/// Which terminal the installed gnuplot offers for PNG ("" if no gnuplot).
inline std::string gnuplot_png_terminal()
{
    FILE* p = popen("gnuplot -e 'set terminal' 2>&1 </dev/null", "r");
    if (!p)
        return "";
    std::string text;
    char buf[512];
    while (std::fgets(buf, sizeof buf, p))
        text += buf;
    int status = pclose(p);
    if (status != 0 && text.find("png") == std::string::npos)
        return "";
    if (text.find("pngcairo") != std::string::npos)
        return "pngcairo size 1100,760 font 'sans,10'";
    if (text.find(" png ") != std::string::npos || text.find("png ") != std::string::npos)
        return "png size 1100,760";
    return "";
}

/// Per-setting row of the plots and tables, pulled from the JSON.
struct Row {
    std::string name, knob;
    bool is_default = false, ok = false;
    bool shared = false; ///< shares the basis images of another row (λ rule, method)
    double render_cold = NAN, render_warm = NAN, class_cold = NAN, estimate = NAN;
    double total_cold = NAN, total_warm = NAN, rss = NAN, basis_error = NAN, loo = NAN;
    double loo_dir = NAN, loo_noisy = NAN, basis_max = NAN;
    int env_width = 0;
    bool pareto_loo = false, pareto_basis = false;
};

inline std::vector<Row> collect_rows(const Json& settings)
{
    std::vector<Row> rows;
    for (const Json& s : settings) {
        Row r;
        r.name = s["name"];
        r.knob = s["knob"];
        r.is_default = s["is_default"];
        r.ok = s["ok"];
        if (s.contains("result")) {
            const Json& x = s["result"];
            r.shared = x.contains("render_shared_with");
            r.render_cold = get_num(x["render"], "cold");
            r.render_warm = get_num(x["render"], "warm");
            r.env_width = x["render"].value("env_width", 0);
            r.class_cold = get_num(x["class_model"], "cold");
            r.estimate = get_num(x, "estimate_seconds");
            r.total_cold = get_num(x, "total_cold");
            r.total_warm = get_num(x, "total_warm");
            r.rss = get_num(x, "rss_mb");
            r.basis_error = get_num(x, "basis_error");
            r.basis_max = get_num(x, "basis_error_max");
            r.loo = get_num(x, "loo_median");
            r.loo_dir = get_num(x, "loo_directional_median");
            r.loo_noisy = get_num(x, "loo_noisy_median");
        }
        rows.push_back(r);
    }
    std::vector<double> t, e, rt, be;
    for (const Row& r : rows) {
        t.push_back(r.ok ? r.total_cold : NAN);
        e.push_back(r.ok ? r.loo : NAN);
        rt.push_back(r.render_cold);
        // The reference itself (error 0) and rows sharing another row's basis
        // images are not separate trade-off points of the rendering.
        be.push_back(r.basis_error > 0 && !r.shared ? r.basis_error : NAN);
    }
    std::vector<bool> pl = pareto_front(t, e), pb = pareto_front(rt, be);
    for (std::size_t i = 0; i < rows.size(); ++i) {
        rows[i].pareto_loo = pl[i];
        rows[i].pareto_basis = pb[i];
    }
    return rows;
}

/// Writes the gnuplot data and script and runs gnuplot; returns a note for
/// report.md (empty when both plots were drawn, else which or why not).
inline std::string write_plots(const std::string& dir, const std::vector<Row>& rows)
{
    const std::vector<std::pair<std::string, std::string>> knobs
        = {{"default", "#d02020"}, {"quality", "#3060c0"}, {"map", "#20a0a0"}, {"count", "#a050c0"},
            {"cross", "#808080"}, {"lambda", "#e08000"}, {"method", "#40a040"}};
    auto knob_index = [&](const std::string& k) {
        for (std::size_t i = 0; i < knobs.size(); ++i)
            if (knobs[i].first == k)
                return int(i);
        return int(knobs.size());
    };
    // Columns: render_s basis_error total_s loo_error knob label label_side
    std::string dat;
    for (const Row& r : rows) {
        char line[512];
        bool basis_point = r.basis_error > 0 && std::isfinite(r.basis_error) && !r.shared;
        // Solver rows share the default's time: their labels go to the right.
        std::snprintf(line, sizeof line, "%.6g %.6g %.6g %.6g %d \"%s\" %d\n", r.render_cold,
            basis_point ? r.basis_error : NAN, r.total_cold, r.loo, knob_index(r.knob),
            r.name.c_str(), r.shared ? 1 : 0);
        dat += line;
    }
    auto front = [&](bool basis) {
        std::vector<std::pair<double, double>> p;
        for (const Row& r : rows)
            if (basis ? r.pareto_basis : r.pareto_loo)
                p.push_back(basis ? std::make_pair(r.render_cold, r.basis_error)
                                  : std::make_pair(r.total_cold, r.loo));
        std::sort(p.begin(), p.end());
        std::string s;
        for (auto& xy : p)
            s += fnum("%.6g", xy.first) + " " + fnum("%.6g", xy.second) + "\n";
        return s;
    };
    write_text(dir + "/plot_settings.dat", dat);
    write_text(dir + "/plot_front_basis.dat", front(true));
    write_text(dir + "/plot_front_loo.dat", front(false));

    std::string term = gnuplot_png_terminal();
    std::string script;
    script += "# Written by report_tradeoffs; redraw with: gnuplot report_plot.gnuplot\n";
    script += "set terminal " + (term.empty() ? std::string("png size 1100,760") : term) + "\n";
    script += "set datafile missing 'nan'\n"
              "set logscale xy\n"
              "set grid xtics ytics mxtics mytics lc rgb '#dddddd'\n"
              "set key top right box opaque\n"
              "set format y '%g%%'\n";
    auto plot = [&](const char* file, const char* title, const char* xlabel, const char* ylabel,
                    int xcol, int ycol, const char* front_file) {
        std::string s = std::string("set output '") + file + "'\nset title '" + title
            + "'\nset xlabel '" + xlabel + "'\nset ylabel '" + ylabel + "'\nplot ";
        std::string x = std::to_string(xcol), y = std::to_string(ycol);
        bool first = true;
        for (std::size_t k = 0; k < knobs.size(); ++k) {
            bool present = false;
            for (const Row& r : rows)
                present = present || knob_index(r.knob) == int(k);
            if (!present)
                continue;
            s += std::string(first ? "" : ", \\\n     ") + "'plot_settings.dat' using " + x
                + ":($5==" + std::to_string(k) + "?$" + y + "*100:1/0) with points pt "
                + (k == 0 ? "7 ps 2" : "7 ps 1.3") + " lc rgb '" + knobs[k].second + "' title '"
                + knobs[k].first + "'";
            first = false;
        }
        s += ", \\\n     '" + std::string(front_file)
            + "' using 1:($2*100) with steps lw 2 "
              "lc rgb '#20a040' dt 2 title 'Pareto front', \\\n     'plot_settings.dat' using "
            + x + ":($7==0?$" + y
            + "*100:1/0):6 with labels offset char 0,0.9 font ',8' "
              "notitle, \\\n     'plot_settings.dat' using "
            + x + ":($7==1?$" + y
            + "*100:1/0):6 with labels left offset char 1,0 font ',8' notitle\n";
        return s;
    };
    script += plot("basis_error_vs_time.png",
        "Basis-image error against the converged reference vs rendering time",
        "basis-image rendering, cold cache (s)", "relative RMS error of all basis images", 1, 2,
        "plot_front_basis.dat");
    script += plot("loo_error_vs_time.png",
        "Leave-one-out relit error (median over held-out materials) vs total time",
        "render (cold) + class model + estimate (s)", "median relative RMSE relit under probe 2", 3,
        4, "plot_front_loo.dat");
    write_text(dir + "/report_plot.gnuplot", script);
    if (term.empty())
        return "gnuplot with a PNG terminal is not installed (Debian package gnuplot-nox): no "
               "plots were drawn; report_plot.gnuplot and the .dat files are written so they "
               "can be drawn later.";
    std::string cmd = "cd '" + dir + "' && gnuplot report_plot.gnuplot >gnuplot.log 2>&1";
    if (std::system(cmd.c_str()) != 0)
        return "gnuplot failed (see gnuplot.log): no plots.";
    return "";
}

inline std::string md_escape(std::string s)
{
    std::string o;
    for (char c : s)
        o += c == '|' ? std::string("\\|") : std::string(1, c);
    return o;
}

} // namespace report
