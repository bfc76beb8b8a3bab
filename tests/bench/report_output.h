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

/// What the plots say about the run beyond the rows.
struct PlotContext {
    bool quick = false;
    std::string fit_probe, relight_probe;
};

/// Label placement on a log-log plot: each label takes the first of a few
/// positions around its point that overlaps no label or point placed before
/// (else the least overlapping), in the pixels of the PNG terminal.
struct LabelPlacer {
    double x0, x1, y0, y1; ///< data range (log axes)
    // Plot area of a 1100x760 terminal and the label font, in pixels.
    static constexpr double kLeft = 90, kRight = 1070, kTop = 60, kBottom = 690;
    static constexpr double kCharW = 5.5, kCharH = 11, kOffW = 7, kOffH = 14;
    struct Box {
        double l, r, t, b;
    };
    std::vector<Box> taken;

    double px(double x) const
    {
        return kLeft + (kRight - kLeft) * std::log(x / x0) / std::log(x1 / x0);
    }
    double py(double y) const
    {
        return kBottom - (kBottom - kTop) * std::log(y / y0) / std::log(y1 / y0);
    }
    void add_point(double x, double y)
    {
        taken.push_back({px(x) - 5, px(x) + 5, py(y) - 5, py(y) + 5});
    }
    static double overlap(const Box& a, const Box& b)
    {
        double w = std::min(a.r, b.r) - std::max(a.l, b.l);
        double h = std::min(a.b, b.b) - std::max(a.t, b.t);
        return w > 0 && h > 0 ? w * h : 0.0;
    }
    /// gnuplot "set label" placement (alignment and char offset) for a label.
    std::string place(double x, double y, const std::string& text)
    {
        struct Cand {
            const char* align;
            double dx, dy;
        };
        static const Cand cands[] = {{"center", 0, 0.9}, {"left", 1, 0}, {"center", 0, -0.9},
            {"right", -1, 0}, {"left", 0.7, 0.8}, {"left", 0.7, -0.8}, {"right", -0.7, 0.8},
            {"right", -0.7, -0.8}, {"center", 0, 1.8}, {"center", 0, -1.8}};
        const double w = kCharW * double(text.size()), h = kCharH;
        double best = 1e300;
        Box best_box{};
        const Cand* chosen = &cands[0];
        for (const Cand& c : cands) {
            double ax = px(x) + c.dx * kOffW, ay = py(y) - c.dy * kOffH;
            Box bx{ax, ax + w, ay - h / 2, ay + h / 2};
            if (std::string(c.align) == "center")
                bx = {ax - w / 2, ax + w / 2, bx.t, bx.b};
            else if (std::string(c.align) == "right")
                bx = {ax - w, ax, bx.t, bx.b};
            double score = 0;
            for (const Box& t : taken)
                score += overlap(bx, t);
            // Outside the plot area counts as overlap.
            Box area{kLeft, kRight, kTop, kBottom};
            score += w * h - overlap(bx, area);
            if (score < best) {
                best = score;
                best_box = bx;
                chosen = &c;
            }
            if (score == 0)
                break;
        }
        taken.push_back(best_box);
        return std::string(chosen->align) + " offset char " + fnum("%g", chosen->dx) + ","
            + fnum("%g", chosen->dy);
    }
};

inline std::string gp_quote(const std::string& s)
{
    std::string o = "\"";
    for (char c : s)
        o += c == '"' || c == '\\' ? std::string("\\") + c : std::string(1, c);
    return o + "\"";
}

/// Writes the gnuplot data and script and runs gnuplot; returns a note for
/// report.md (empty when both plots were drawn, else which or why not).
/// Axes are fitted to the points, the legend lists only knobs with points,
/// labels are placed so they do not overlap, and quick mode says so.
inline std::string write_plots(
    const std::string& dir, const std::vector<Row>& rows, const PlotContext& ctx)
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
    auto usable = [](double v) { return std::isfinite(v) && v > 0; };
    // Columns: render_s basis_error total_s loo_error knob
    std::string dat;
    for (const Row& r : rows) {
        char line[512];
        bool basis_point = usable(r.basis_error) && !r.shared;
        std::snprintf(line, sizeof line, "%.6g %.6g %.6g %.6g %d\n", r.render_cold,
            basis_point ? r.basis_error : NAN, r.total_cold, usable(r.loo) ? r.loo : NAN,
            knob_index(r.knob));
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
            if (usable(xy.first) && usable(xy.second))
                s += fnum("%.6g", xy.first) + " " + fnum("%.6g", xy.second) + "\n";
        return s;
    };
    const std::string front_basis = front(true), front_loo = front(false);
    write_text(dir + "/plot_settings.dat", dat);
    write_text(dir + "/plot_front_basis.dat", front_basis);
    write_text(dir + "/plot_front_loo.dat", front_loo);

    std::string term = gnuplot_png_terminal();
    std::string script;
    script += "# Written by report_tradeoffs; redraw with: gnuplot report_plot.gnuplot\n";
    script += "set terminal " + (term.empty() ? std::string("png size 1100,760") : term) + "\n";
    script += "set datafile missing 'nan'\n"
              "set logscale xy\n"
              "set grid xtics ytics mxtics mytics lc rgb '#dddddd'\n"
              "set key top right box opaque\n"
              "set format y '%g%%'\n";
    const std::string mode = ctx.quick
        ? "\\n(quick mode: tiny settings for ctest, not figures to quote)"
        : std::string();
    auto plot = [&](const char* file, const std::string& title, const std::string& xlabel,
                    const std::string& ylabel, bool basis, const std::string& front_data,
                    const char* front_file) {
        auto xof = [&](const Row& r) { return basis ? r.render_cold : r.total_cold; };
        auto yof = [&](const Row& r) {
            return basis ? (r.shared ? NAN : r.basis_error) : r.loo;
        };
        double x0 = INFINITY, x1 = 0, y0 = INFINITY, y1 = 0;
        std::vector<bool> present(knobs.size(), false);
        for (const Row& r : rows) {
            double x = xof(r), y = yof(r);
            if (!usable(x) || !usable(y))
                continue;
            x0 = std::min(x0, x), x1 = std::max(x1, x);
            y0 = std::min(y0, y), y1 = std::max(y1, y);
            int k = knob_index(r.knob);
            if (k < int(knobs.size()))
                present[k] = true;
        }
        std::string s = std::string("set output '") + file + "'\nset title " + gp_quote(title)
            + " . \"" + mode + "\"\nset xlabel " + gp_quote(xlabel) + "\nset ylabel "
            + gp_quote(ylabel) + "\nunset label\n";
        if (!(x1 > 0)) {
            s += "set xrange [0.1:10]\nset yrange [0.1:10]\nset label 1 'no points' at graph "
                 "0.5,0.5 center\nplot 1/0 notitle\n";
            return s;
        }
        // Axes fitted to the points (a margin of a quarter decade in time,
        // half a decade in error, for the labels).
        x0 /= 1.4, x1 *= 1.4, y0 /= 2.0, y1 *= 2.0;
        s += "set xrange [" + fnum("%.6g", x0) + ":" + fnum("%.6g", x1) + "]\nset yrange ["
            + fnum("%.6g", 100 * y0) + ":" + fnum("%.6g", 100 * y1) + "]\n";
        LabelPlacer placer{x0, x1, 100 * y0, 100 * y1, {}};
        for (const Row& r : rows)
            if (usable(xof(r)) && usable(yof(r)))
                placer.add_point(xof(r), 100 * yof(r));
        int n = 0;
        for (const Row& r : rows) {
            double x = xof(r), y = yof(r);
            if (!usable(x) || !usable(y))
                continue;
            s += "set label " + std::to_string(++n) + " " + gp_quote(r.name) + " at "
                + fnum("%.6g", x) + "," + fnum("%.6g", 100 * y) + " "
                + placer.place(x, 100 * y, r.name) + " font ',8'\n";
        }
        s += "plot ";
        bool first = true;
        const std::string xc = basis ? "1" : "3", yc = basis ? "2" : "4";
        for (std::size_t k = 0; k < knobs.size(); ++k) {
            if (!present[k])
                continue;
            s += std::string(first ? "" : ", \\\n     ") + "'plot_settings.dat' using " + xc
                + ":($5==" + std::to_string(k) + "?$" + yc + "*100:1/0) with points pt "
                + (k == 0 ? "7 ps 2" : "7 ps 1.3") + " lc rgb '" + knobs[k].second + "' title '"
                + knobs[k].first + "'";
            first = false;
        }
        if (!front_data.empty())
            s += ", \\\n     '" + std::string(front_file)
                + "' using 1:($2*100) with steps lw 2 lc rgb '#20a040' dt 2 title 'Pareto front'";
        return s + "\n";
    };
    script += plot("basis_error_vs_time.png",
        "Basis-image error against the converged reference vs rendering time",
        "basis-image rendering under " + ctx.fit_probe + ", cold cache (s)",
        "relative RMS error of all basis images under " + ctx.fit_probe, true, front_basis,
        "plot_front_basis.dat");
    script += plot("loo_error_vs_time.png",
        "Leave-one-out relit error (median over held-out materials) vs total time",
        "fit under " + ctx.fit_probe + ": render (cold) + class model + estimate (s)",
        "median relative RMSE relit under " + ctx.relight_probe, false, front_loo,
        "plot_front_loo.dat");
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
