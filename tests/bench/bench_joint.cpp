// Joint fit and calibration of the predicted σ, leave-one-out.
//
// For each held-out material m (the basis without m fits, its class model
// rebuilt without m): maps of m under the fitting probes (1%, 5% noise),
// fitted from the first one, the first two, the first three
// (estimate_brdf_joint), relit under a probe no fit used and compared with
// m's true render there (relative RMSE over the sphere). Calibration: for the
// fit from one probe, the share of pixel values whose true relit error lies
// within the predicted 1σ and 2σ (estimate.h, Uncertainty; a calibrated Gaussian gives
// 68% and 95%). Medians per class of m (full-basis class model). Basis images
// are rendered once for the full basis and m's columns dropped.
//
//   bench_joint [--basis SPEC] [--count N] [--map W] [--quality Q] [--stride S]
//               [--offset O] [--fit P1,P2,P3] [--relight P] [--relight-rotate DEG] [--quick]
//               [--sigma-only] [--dump FILE]
//
// Materials held out: O, O + S, O + 2S, … (--offset O, default 0; --stride S).
// --sigma-only: the calibration alone (no fits from two and three probes).
// --dump FILE: one line per relit value of the one-probe fits (held out and
// in basis): truth, estimate and each σ term at scale 1, to choose the
// scales on one half of the materials and check them on the other.

#include <merlfit/estimate.h>
#include <merlfit/render.h>

#include "stats.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

using namespace merlfit;
using merlfit_test::add_noise;
using merlfit_test::median;
using merlfit_test::rel_rmse;

namespace {

constexpr int kViews = 3;
const double kNoises[2] = {0.01, 0.05};
// Scales of the basis-misfit and basis-jackknife terms tried (estimate.h
// kMisfitScale, kJackknifeScale): the weights' spread alone, the misfit
// term alone (the earlier model), the jackknife alone, and around the default.
constexpr int kScales = 8;
const double kScaleSweep[kScales][2]
    = {{0, 0}, {3, 0}, {0, 1}, {2, 1}, {3, 0.7}, {3, 1}, {3, 1.5}, {4, 1}};

/// Basis images without material m's three columns.
BasisImages drop_material(const BasisImages& img, std::size_t m, const std::string& tag)
{
    BasisImages r;
    r.pixels = img.pixels;
    r.brdfs = img.brdfs - 3;
    r.values.resize(3 * r.brdfs * r.pixels);
    r.digest = img.digest.empty() ? std::string() : img.digest + "-minus-" + tag;
    for (int c = 0; c < 3; ++c) {
        std::size_t a = 0;
        for (std::size_t k = 0; k < img.brdfs; ++k)
            if (k / 3 != m)
                std::memcpy(r.column(c, a++), img.column(c, k), img.pixels * sizeof(float));
    }
    return r;
}

/// Per class and overall: the values of one measure.
struct Table {
    std::map<std::string, std::vector<double>> by_class;
    void add(const std::string& cls, double v)
    {
        by_class[cls].push_back(v);
        by_class["all"].push_back(v);
    }
    double med(const std::string& cls) const
    {
        auto it = by_class.find(cls);
        return it == by_class.end() ? NAN : median(it->second);
    }
    double mean(const std::string& cls) const
    {
        auto it = by_class.find(cls);
        if (it == by_class.end() || it->second.empty())
            return NAN;
        double s = 0;
        for (double v : it->second)
            s += v;
        return s / double(it->second.size());
    }
};

/// "12%", or "–" for no value (NaN: a table of runs not made).
std::string pct(double v)
{
    char b[32];
    std::snprintf(b, sizeof b, "%.0f%%", 100 * v);
    return std::isnan(v) ? std::string("–") : std::string(b);
}

/// Shares of values whose error |est − truth| is within σ and within 2σ.
std::pair<double, double> coverage(
    const std::vector<float>& est, const std::vector<float>& truth, const std::vector<float>& sigma)
{
    double in1 = 0, in2 = 0;
    for (std::size_t i = 0; i < est.size(); ++i) {
        const double d = std::fabs(double(est[i]) - truth[i]);
        in1 += d <= sigma[i] ? 1 : 0;
        in2 += d <= 2 * sigma[i] ? 1 : 0;
    }
    return {in1 / double(est.size()), in2 / double(est.size())};
}

/// Squared σ of each term alone: total² − weights-only².
std::vector<double> term2(const BasisImages& img, const WeightPosterior& post, double misfit,
    double jackknife, const std::vector<float>& base)
{
    std::vector<float> s = pixel_sigma(img, post, misfit, jackknife);
    std::vector<double> out(s.size());
    for (std::size_t i = 0; i < s.size(); ++i)
        out[i] = std::max(0.0, double(s[i]) * s[i] - double(base[i]) * base[i]);
    return out;
}

/// One row per relit value of a held-out fit (and of the same map fitted
/// with the material in the basis): the truth, the estimate and every σ
/// term at scale 1, for fitting the scales offline (--dump).
void dump_rows(FILE* f, std::size_t m, const std::string& cls, int ni, const BasisImages& rimg,
    const BasisImages& fimg, const std::vector<float>& truth, const Estimate& e,
    const WeightPosterior& post, const Estimate& fe, const WeightPosterior& fpost)
{
    const std::vector<float> est = rerender(rimg, e.weights), fest = rerender(fimg, fe.weights);
    const std::vector<float> sw = pixel_sigma(rimg, post, 0, 0),
                             fsw = pixel_sigma(fimg, fpost, 0, 0);
    const std::vector<double> mis = term2(rimg, post, 1, 0, sw), jk = term2(rimg, post, 0, 1, sw);
    const std::vector<double> fmis = term2(fimg, fpost, 1, 0, fsw),
                              fjk = term2(fimg, fpost, 0, 1, fsw);
    for (std::size_t i = 0; i < est.size(); ++i) {
        const int c = int(i % 3);
        std::fprintf(f, "%zu %s %d %d %g %g %g %g %g %g %d %g %g %g %g %g\n", m, cls.c_str(), ni, c,
            truth[i], est[i], sw[i], std::sqrt(mis[i]), std::sqrt(jk[i]), post.misfit[c],
            e.channel[c].path.compare(0, 4, "nnls") == 0 ? 1 : 0, fest[i], fsw[i],
            std::sqrt(fmis[i]), std::sqrt(fjk[i]), fpost.misfit[c]);
    }
}

[[noreturn]] void fail(const std::string& e)
{
    std::fprintf(stderr, "bench_joint: %s\n", e.c_str());
    std::exit(2);
}

} // namespace

int main(int argc, char** argv)
{
    std::string basis_spec;
    int count = 100, width = 64, quality = 1, stride = 1, offset = 0;
    double relight_rotate = 0;
    std::vector<std::string> fit_probes = {"builtin:sky", "builtin:indoor", "builtin:studio"};
    std::string relight = "builtin:sky";
    bool rotate_given = false;
    bool sigma_only = false;
    std::string dump_path;
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc)
                fail(a + " needs a value");
            return argv[++i];
        };
        if (a == "--basis")
            basis_spec = next();
        else if (a == "--count")
            count = std::atoi(next().c_str());
        else if (a == "--map")
            width = std::atoi(next().c_str());
        else if (a == "--quality")
            quality = std::atoi(next().c_str());
        else if (a == "--stride")
            stride = std::max(1, std::atoi(next().c_str()));
        else if (a == "--offset")
            offset = std::max(0, std::atoi(next().c_str()));
        else if (a == "--fit")
            fit_probes = split_names(next());
        else if (a == "--relight")
            relight = next();
        else if (a == "--relight-rotate") {
            relight_rotate = std::atof(next().c_str());
            rotate_given = true;
        } else if (a == "--sigma-only")
            sigma_only = true;
        else if (a == "--dump")
            dump_path = next();
        else if (a == "--quick") {
            count = 16;
            width = 32;
            quality = 0;
        } else {
            std::fprintf(stderr,
                "usage: bench_joint [--basis SPEC] [--count N] [--map W] [--quality Q] "
                "[--stride S] [--offset O] [--fit P1,P2,P3] [--relight P] [--relight-rotate DEG] "
                "[--quick]"
                " [--sigma-only] [--dump FILE]\n");
            return 1;
        }
    }
    // Default unused probe: the sky turned by 120° (its sun where no fit had it).
    if (!rotate_given && relight == "builtin:sky")
        relight_rotate = 120;
    if (fit_probes.size() != std::size_t(kViews))
        fail("--fit needs 3 probes");
    if (basis_spec.empty())
        basis_spec = "builtin:synth:count=" + std::to_string(count);
    std::string err;
    auto basis = Basis::open(basis_spec, {}, err);
    if (!basis)
        fail(err);
    ColorContext colors;
    std::vector<Probe> probes(kViews);
    Error why;
    for (int v = 0; v < kViews; ++v)
        if (!load_probe(
                fit_probes[std::size_t(v)], ProbeOptions(), colors, probes[std::size_t(v)], why))
            fail(why.message);
    ProbeOptions ro_opts;
    ro_opts.rotate_deg = relight_rotate;
    Probe unused;
    if (!load_probe(relight, ro_opts, colors, unused, why))
        fail(why.message);
    const ReflectanceMap geo = sphere_geometry(width);
    RenderOptions ro;
    ro.quality = quality;
    auto t0 = std::chrono::steady_clock::now();
    std::vector<BasisImages> img(kViews);
    BasisImages img_unused;
    for (int v = 0; v < kViews; ++v)
        if (!render_basis_images(*basis, probes[std::size_t(v)], geo, ro, img[std::size_t(v)], err))
            fail(err);
    if (!render_basis_images(*basis, unused, geo, ro, img_unused, err))
        fail(err);
    ClassModel full_model;
    ClassModelOptions co;
    if (!build_class_model(*basis, co, full_model, err))
        fail(err);
    const std::size_t n = basis->materials(), P = geo.size();
    std::printf("# bench_joint: %s, %zu materials, %dx%d map (%zu px), quality %d, fit %s, %s, %s;"
                " relit under %s rotated %g deg; setup %.1f s\n",
        basis->source().c_str(), n, width, width, P, quality, fit_probes[0].c_str(),
        fit_probes[1].c_str(), fit_probes[2].c_str(), relight.c_str(), relight_rotate,
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());

    FILE* dump = dump_path.empty() ? nullptr : std::fopen(dump_path.c_str(), "w");
    if (!dump_path.empty() && !dump)
        fail("cannot write " + dump_path);
    if (dump)
        std::fprintf(dump,
            "m class noise c truth est sw mis jk eps nonneg fest fsw fmis fjk"
            " feps\n");
    // relit[noise][views-1], within1/2[noise], ms of the fit and of σ.
    Table relit[2][kViews], within1[2], within2[2], rel_sigma[2];
    Table in_within1[2], in_within2[2]; // the material kept in the basis: noise only
    Table joint1[2], joint2[2]; // held out, the fit from every probe
    Table sweep1[2][kScales], sweep2[2][kScales]; // held out, scales kScaleSweep[s]
    std::vector<double> ms_fit, ms_post, ms_sigma;
    int held = 0;
    for (std::size_t m = std::size_t(offset); m < n; m += std::size_t(stride)) {
        const std::string& name = basis->names()[m];
        auto reduced = Basis::open(basis->source(), {name}, err);
        if (!reduced)
            fail(err);
        ClassModel model;
        if (!build_class_model(*reduced, co, model, err))
            fail(err);
        const std::string cls
            = full_model.classes[std::size_t(full_model.assignment[3 * m + 1])].name;
        std::vector<BasisImages> rimg;
        for (int v = 0; v < kViews; ++v)
            rimg.push_back(drop_material(img[std::size_t(v)], m, name));
        BasisImages runused = drop_material(img_unused, m, name);
        const MixtureWeights truth_w = material_weights(*basis, m);
        const std::vector<float> truth_unused = rerender(img_unused, truth_w);
        for (int ni = 0; ni < 2; ++ni) {
            std::vector<ReflectanceMap> maps(kViews, geo);
            for (int v = 0; v < kViews; ++v) {
                maps[std::size_t(v)].rgb = rerender(img[std::size_t(v)], truth_w);
                add_noise(maps[std::size_t(v)].rgb, kNoises[ni], 977 * m + 31 * v + ni);
            }
            std::vector<JointView> views;
            for (int v = 0; v < (sigma_only ? 1 : kViews); ++v) {
                views.push_back(
                    {&rimg[std::size_t(v)], &maps[std::size_t(v)], fit_probes[std::size_t(v)]});
                std::vector<JointView> used(views.begin(), views.end());
                Estimate e;
                EstimateOptions eo;
                auto f0 = std::chrono::steady_clock::now();
                if (!estimate_brdf_joint(used, model, eo, e, why))
                    fail(name + ": " + why.message);
                auto f1 = std::chrono::steady_clock::now();
                relit[ni][v].add(cls, rel_rmse(rerender(runused, e.weights), truth_unused));
                if (v == kViews - 1) {
                    // Calibration of the joint fit from every probe.
                    WeightPosterior jp;
                    if (!weight_posterior(used, e, model, eo, jp, err))
                        fail(name + " (joint): " + err);
                    auto cj = coverage(
                        rerender(runused, e.weights), truth_unused, pixel_sigma(runused, jp));
                    joint1[ni].add(cls, cj.first);
                    joint2[ni].add(cls, cj.second);
                }
                if (v != 0)
                    continue;
                ms_fit.push_back(std::chrono::duration<double, std::milli>(f1 - f0).count());
                // Calibration of σ for the fit from one probe.
                WeightPosterior post;
                if (!weight_posterior(used, e, model, eo, post, err))
                    fail(name + ": " + err);
                auto f2 = std::chrono::steady_clock::now();
                std::vector<float> sigma = pixel_sigma(runused, post);
                auto f3 = std::chrono::steady_clock::now();
                ms_post.push_back(std::chrono::duration<double, std::milli>(f2 - f1).count());
                ms_sigma.push_back(std::chrono::duration<double, std::milli>(f3 - f2).count());
                std::vector<float> est = rerender(runused, e.weights);
                auto c1 = coverage(est, truth_unused, sigma);
                within1[ni].add(cls, c1.first);
                within2[ni].add(cls, c1.second);
                for (int s = 0; s < kScales; ++s) {
                    std::vector<float> sk
                        = pixel_sigma(runused, post, kScaleSweep[s][0], kScaleSweep[s][1]);
                    auto ck = coverage(est, truth_unused, sk);
                    sweep1[ni][s].add(cls, ck.first);
                    sweep2[ni][s].add(cls, ck.second);
                }
                rel_sigma[ni].add(cls, post.relative_sigma);
                // The same map fitted with m in the basis: the spread of
                // the noise alone, which the Laplace posterior models.
                std::vector<JointView> full_view = {{&img[0], &maps[0], fit_probes[0]}};
                Estimate fe;
                WeightPosterior fp;
                if (!estimate_brdf_joint(full_view, full_model, eo, fe, why))
                    fail(name + " (in basis): " + why.message);
                if (!weight_posterior(full_view, fe, full_model, eo, fp, err))
                    fail(name + " (in basis): " + err);
                std::vector<float> fs = pixel_sigma(img_unused, fp);
                std::vector<float> fest = rerender(img_unused, fe.weights);
                auto cf = coverage(fest, truth_unused, fs);
                in_within1[ni].add(cls, cf.first);
                in_within2[ni].add(cls, cf.second);
                if (dump)
                    dump_rows(dump, m, cls, ni, runused, img_unused, truth_unused, e, post, fe, fp);
            }
        }
        ++held;
    }
    if (dump)
        std::fclose(dump);
    std::printf("# %d held-out materials\n\n", held);
    std::vector<std::string> classes;
    for (const auto& kv : relit[0][0].by_class)
        if (kv.first != "all")
            classes.push_back(kv.first);
    classes.push_back("all");
    for (int ni = 0; ni < (sigma_only ? 0 : 2); ++ni) {
        std::printf("## relit error under the unused probe, noise %g%% (median relative RMSE)\n\n",
            100 * kNoises[ni]);
        std::printf("| class | materials | 1 probe | 2 probes | 3 probes | 1 → 3 |\n");
        std::printf("|---|---|---|---|---|---|\n");
        for (const std::string& c : classes) {
            double a = relit[ni][0].med(c), b = relit[ni][1].med(c), d = relit[ni][2].med(c);
            std::printf("| %s | %zu | %.2f%% | %.2f%% | %.2f%% | %+.0f%% |\n", c.c_str(),
                relit[ni][0].by_class[c].size(), 100 * a, 100 * b, 100 * d, 100 * (d / a - 1));
        }
        std::printf("\n");
    }
    std::printf("## calibration of the predicted sigma, fit from 1 probe, relit under the unused"
                " probe\n\n");
    std::printf("(held out: the material is not in the basis; in basis: the same map fitted with"
                " it, noise only)\n\n");
    std::printf("| class | noise | held out: within 1σ | within 2σ | in basis: within 1σ | within"
                " 2σ | median σ/RMS (fit) | %d probes, held out: within 1σ | within 2σ |\n",
        kViews);
    std::printf("|---|---|---|---|---|---|---|---|---|\n");
    for (const std::string& c : classes)
        for (int ni = 0; ni < 2; ++ni)
            std::printf("| %s | %g%% | %.0f%% | %.0f%% | %.0f%% | %.0f%% | %.3f%% | %s | %s |\n",
                c.c_str(), 100 * kNoises[ni], 100 * within1[ni].mean(c), 100 * within2[ni].mean(c),
                100 * in_within1[ni].mean(c), 100 * in_within2[ni].mean(c),
                100 * rel_sigma[ni].med(c), pct(joint1[ni].mean(c)).c_str(),
                pct(joint2[ni].mean(c)).c_str());
    std::printf("\n## held out: share within 1σ / 2σ against the misfit / jackknife scales"
                " (kMisfitScale = %g, kJackknifeScale = %g)\n\n",
        kMisfitScale, kJackknifeScale);
    std::printf("| class | noise |");
    for (const auto& k : kScaleSweep)
        std::printf(" %g / %g |", k[0], k[1]);
    std::printf("\n|---|---|");
    for (int k = 0; k < kScales; ++k)
        std::printf("---|");
    std::printf("\n");
    for (const std::string& c : classes)
        for (int ni = 0; ni < 2; ++ni) {
            std::printf("| %s | %g%% |", c.c_str(), 100 * kNoises[ni]);
            for (int k = 0; k < kScales; ++k)
                std::printf(
                    " %.0f%% / %.0f%% |", 100 * sweep1[ni][k].mean(c), 100 * sweep2[ni][k].mean(c));
            std::printf("\n");
        }
    std::printf("\n# cost per map (median ms): fit %.1f, weight posterior %.2f, sigma image %.2f\n",
        median(ms_fit), median(ms_post), median(ms_sigma));
    return 0;
}
