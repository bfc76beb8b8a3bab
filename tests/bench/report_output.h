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
    double render_cold = NAN, render_warm = NAN, class_cold = NAN, estimate = NAN;
    double total_cold = NAN, total_warm = NAN, rss = NAN, basis_error = NAN, loo = NAN;
    double loo_dir = NAN;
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
        if (r.ok) {
            const Json& x = s["result"];
            r.render_cold = get_num(x["render"], "cold");
            r.render_warm = get_num(x["render"], "warm");
            r.env_width = x["render"].value("env_width", 0);
            r.class_cold = get_num(x["class_model"], "cold");
            r.estimate = get_num(x, "estimate_seconds");
            r.total_cold = get_num(x, "total_cold");
            r.total_warm = get_num(x, "total_warm");
            r.rss = get_num(x, "rss_mb");
            r.basis_error = get_num(x, "basis_error");
            r.loo = get_num(x, "loo_median");
            r.loo_dir = get_num(x, "loo_directional_median");
        }
        rows.push_back(r);
    }
    std::vector<double> t, e, rt, be;
    for (const Row& r : rows) {
        t.push_back(r.total_cold);
        e.push_back(r.loo);
        rt.push_back(r.render_cold);
        // The reference itself (error 0) is not a trade-off point.
        be.push_back(r.basis_error > 0 ? r.basis_error : NAN);
    }
    std::vector<bool> pl = pareto_front(t, e), pb = pareto_front(rt, be);
    for (std::size_t i = 0; i < rows.size(); ++i) {
        rows[i].pareto_loo = pl[i];
        rows[i].pareto_basis = pb[i];
    }
    return rows;
}

/// Writes the gnuplot data and script and runs gnuplot; returns a note for
/// report.md (which plots exist, or why there are none).
inline std::string write_plots(const std::string& dir, const std::vector<Row>& rows)
{
    std::string term = gnuplot_png_terminal();
    std::string dat, front_b, front_l;
    // Columns: time_render error_basis time_total error_loo default label
    for (const Row& r : rows) {
        char line[512];
        std::snprintf(line, sizeof line, "%.6g %.6g %.6g %.6g %d \"%s\"\n", r.render_cold,
            r.basis_error > 0 && std::isfinite(r.basis_error) ? r.basis_error : NAN, r.total_cold,
            r.loo, r.is_default ? 1 : 0, r.name.c_str());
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

    std::string script;
    script += "# Written by report_tradeoffs; rerun with: gnuplot report_plot.gnuplot\n";
    script += "set terminal " + (term.empty() ? std::string("png") : term) + "\n";
    script += "set datafile missing 'nan'\n"
              "set logscale xy\n"
              "set grid xtics ytics mxtics mytics lc rgb '#dddddd'\n"
              "set key top right box opaque\n"
              "set format y '%g%%'\n";
    script += "set output 'basis_error_vs_time.png'\n"
              "set title 'Basis-image error against the converged reference vs rendering time "
              "(cold)'\n"
              "set xlabel 'basis-image rendering, cold cache (s)'\n"
              "set ylabel 'relative RMS error of all basis images'\n"
              "plot 'plot_settings.dat' using 1:($2*100) with points pt 7 ps 1.2 lc rgb "
              "'#3060c0' title 'setting', \\\n"
              "     '' using 1:($5==1?$2*100:1/0) with points pt 6 ps 3 lw 2 lc rgb '#d02020' "
              "title 'default', \\\n"
              "     'plot_front_basis.dat' using 1:($2*100) with lines lw 2 lc rgb '#20a040' "
              "title 'Pareto front', \\\n"
              "     'plot_settings.dat' using 1:($2*100):6 with labels offset char 0,0.9 font "
              "',8' notitle\n";
    script += "set output 'loo_error_vs_time.png'\n"
              "set title 'Leave-one-out relit error (median over held-out materials) vs total "
              "time (cold)'\n"
              "set xlabel 'render (cold) + class model + estimate (s)'\n"
              "set ylabel 'median relative RMSE relit under probe 2'\n"
              "plot 'plot_settings.dat' using 3:($4*100) with points pt 7 ps 1.2 lc rgb "
              "'#3060c0' title 'setting', \\\n"
              "     '' using 3:($5==1?$4*100:1/0) with points pt 6 ps 3 lw 2 lc rgb '#d02020' "
              "title 'default', \\\n"
              "     'plot_front_loo.dat' using 1:($2*100) with lines lw 2 lc rgb '#20a040' "
              "title 'Pareto front', \\\n"
              "     'plot_settings.dat' using 3:($4*100):6 with labels offset char 0,0.9 font "
              "',8' notitle\n";
    write_text(dir + "/report_plot.gnuplot", script);
    if (term.empty())
        return "gnuplot is not installed (Debian package gnuplot-nox): no plots were drawn; "
               "report_plot.gnuplot and the .dat files are written so they can be drawn later.";
    std::string cmd = "cd '" + dir + "' && gnuplot report_plot.gnuplot >gnuplot.log 2>&1";
    int rc = std::system(cmd.c_str());
    if (rc != 0)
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
