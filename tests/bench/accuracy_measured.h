#pragma once
// bench_accuracy --measured DIR: leave-one-out on measured materials.
//
// Basis: the neural-BRDF fits of DIR (nbrdf:DIR) plus the synthetic
// conductors (there are no bare metals among the measured ones), one mixed
// list file. A measured material is held out of the other measured ones
// (conductors not in its basis); a conductor is held out of all the rest
// (measured + the other conductors). Its map is rendered at quality 4 under
// probe 1 with 1% Gaussian noise, the fit uses basis images at the default
// quality under the same probe, and the estimate is relit (quality 4) under
// probe 2 and under a directional light, compared with the held-out
// material's own renders (relative RMSE over the sphere). BRDF error: RMS of
// log(ε + cosθi cosθo ρ) differences over the held-out material's measured
// bins (ε = 1e-3 /sr), all channels. Fit: relative RMSE under probe 1.
// Robustness: the map lit by a sharp probe (--sharp, e.g. 1024×512) fitted
// with its box-filtered 256×128 copy given as the probe, and the reverse.
// Basis images are cached on disk (--cache) so a second run only solves.

#include "accuracy_util.h"

#include <merlfit/scene.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <unistd.h>

namespace merlfit_bench {

struct MeasuredArgs {
    std::string nbrdf_dir;
    std::string probe1, probe2, sharp; ///< files (or builtin:NAME)
    int width = 64;
    int fit_quality = kDefaultQuality, map_quality = kMaxQuality;
    int stride = 1;
    bool robust = true;
    double noise = 0.01;
    std::string cache_dir;
    std::vector<std::string> only_variants, only;
};

struct MeasuredScore {
    double relit = NAN, directional = NAN, brdf_log = NAN, fit = NAN, sharp_soft = NAN,
           soft_sharp = NAN;
    std::string cls;
};

/// Group of a held-out material by its name (the families of the RGL set).
inline std::string material_group(const std::string& n)
{
    auto starts = [&](const char* p) { return n.compare(0, std::strlen(p), p) == 0; };
    if (starts("synth-"))
        return "metal";
    if (starts("acrylic_felt"))
        return "felt";
    if (starts("ilm_") || starts("irid_"))
        return "flake-paint";
    if (starts("paper_") || starts("cardboard"))
        return "paper";
    if (starts("satin_"))
        return "satin";
    if (starts("leaf") || starts("spectralon"))
        return "other";
    return "paint";
}

inline bool is_conductor(const std::string& n)
{
    for (const char* p :
        {"synth-gold-", "synth-silver-", "synth-copper-", "synth-aluminium-", "synth-chrome-"})
        if (n.compare(0, std::strlen(p), p) == 0)
            return true;
    return false;
}

/// Basis images restricted to the materials `keep` (in order).
inline BasisImages columns_of(
    const BasisImages& full, const std::vector<std::size_t>& keep, const std::string& tag)
{
    BasisImages r;
    r.pixels = full.pixels;
    r.brdfs = 3 * keep.size();
    r.values.resize(3 * r.brdfs * r.pixels);
    r.digest = full.digest.empty() ? std::string() : full.digest + "-" + tag;
    for (int c = 0; c < 3; ++c)
        for (std::size_t a = 0; a < keep.size(); ++a)
            for (int q = 0; q < 3; ++q)
                std::memcpy(r.column(c, 3 * a + std::size_t(q)),
                    full.column(c, 3 * keep[a] + std::size_t(q)), r.pixels * sizeof(float));
    return r;
}

inline int run_measured(const MeasuredArgs& args)
{
    namespace fs = std::filesystem;
    std::string err;
    auto fail = [&](const std::string& what) {
        std::fprintf(stderr, "bench_accuracy: %s\n", what.c_str());
        return 2;
    };
    // 1. The mixed basis: measured + synthetic conductors.
    fs::path tmp = fs::temp_directory_path() / ("bench_accuracy_" + std::to_string(getpid()));
    fs::create_directories(tmp);
    const std::string list = (tmp / "measured_plus_conductors.txt").string();
    {
        std::ofstream out(list);
        out << "nbrdf:" << fs::absolute(args.nbrdf_dir).string() << "\n";
        for (const char* metal : {"gold", "silver", "copper", "aluminium", "chrome"})
            for (const char* finish : {"mirror", "polished", "glossy", "rough", "matte"})
                out << "builtin:synth:synth-" << metal << "-" << finish << "\n";
    }
    auto basis = Basis::open(list, {}, err);
    if (!basis)
        return fail(err);
    const std::vector<std::string>& names = basis->names();
    const std::size_t n = basis->materials(), n3 = basis->brdfs();
    std::vector<std::size_t> measured, conductors;
    for (std::size_t m = 0; m < n; ++m)
        (is_conductor(names[m]) ? conductors : measured).push_back(m);

    // 2. Probes and basis images.
    ColorContext colors;
    Probe p1, p2, sharp, soft;
    Error perr;
    if (!load_probe(args.probe1, ProbeOptions(), colors, p1, perr)
        || !load_probe(args.probe2, ProbeOptions(), colors, p2, perr))
        return fail(perr.message);
    if (args.robust) {
        if (!load_probe(args.sharp, ProbeOptions(), colors, sharp, perr))
            return fail(perr.message);
        soft = downsample_probe(sharp, 256);
    }
    const ReflectanceMap geo = sphere_geometry(args.width);
    const std::size_t P = geo.size();
    auto t0 = std::chrono::steady_clock::now();
    auto render = [&](const Probe& p, int q, BasisImages& img) {
        RenderOptions ro;
        ro.quality = q;
        ro.cache_dir = args.cache_dir;
        return render_basis_images(*basis, p, geo, ro, img, err);
    };
    BasisImages fit1, map1, rel2, fit_soft, fit_sharp, map_soft, map_sharp;
    if (!render(p1, args.fit_quality, fit1) || !render(p1, args.map_quality, map1)
        || !render(p2, args.map_quality, rel2))
        return fail(err);
    if (args.robust
        && (!render(soft, args.fit_quality, fit_soft) || !render(sharp, args.fit_quality, fit_sharp)
            || !render(soft, args.map_quality, map_soft)
            || !render(sharp, args.map_quality, map_sharp)))
        return fail(err);
    const double t_render
        = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const Vec3 light = normalize(Vec3{0.4, 0.7, 0.6});
    BrdfLattice lat = brdf_lattice();
    const std::size_t nb = lat.bins.size();
    std::vector<float> table(n3 * nb);
    for (std::size_t m = 0; m < n; ++m)
        if (!basis->gather(m, lat.bins.data(), nb, table.data() + m * 3 * nb, err))
            return fail(err);
    std::printf("# bench_accuracy --measured: %zu measured (%s) + %zu synthetic conductors, "
                "%dx%d map (%zu px) at quality %d with %.0f%% noise, fit at quality %d under %s, "
                "relit (quality %d) under %s + directional (%.2f %.2f %.2f); basis images %.1f s\n",
        measured.size(), args.nbrdf_dir.c_str(), conductors.size(), args.width, args.width, P,
        args.map_quality, 100 * args.noise, args.fit_quality, args.probe1.c_str(), args.map_quality,
        args.probe2.c_str(), light.x, light.y, light.z, t_render);
    if (args.robust)
        std::printf("# robustness: %s (%dx%d) and its 256x128 box-filtered copy\n",
            args.sharp.c_str(), sharp.width, sharp.height);

    std::vector<Variant> variants = make_variants(args.only_variants);
    const char* kOracle = "classes:oracle";
    std::map<std::string, std::vector<MeasuredScore>> results;
    std::vector<std::string> held;
    int agree = 0;
    ClassModelOptions co;
    for (std::size_t m = 0; m < n; ++m) {
        if (!args.only.empty()
            && std::find(args.only.begin(), args.only.end(), names[m]) == args.only.end())
            continue;
        if (args.only.empty() && m % std::size_t(args.stride) != 0)
            continue;
        const bool metal = is_conductor(names[m]);
        std::vector<std::size_t> keep;
        std::vector<std::string> exclude;
        for (std::size_t k = 0; k < n; ++k) {
            if (k != m && (metal || !is_conductor(names[k])))
                keep.push_back(k);
            else
                exclude.push_back(names[k]);
        }
        auto reduced = Basis::open(list, exclude, err);
        ClassModel model;
        if (!reduced || !build_class_model(*reduced, co, model, err))
            return fail(names[m] + ": " + err);
        const std::string tag = "minus-" + names[m] + (metal ? "" : "-measured-only");
        BasisImages fit = columns_of(fit1, keep, tag);
        MixtureWeights truth_w = material_weights(*basis, m);
        std::vector<float> truth_rel = rerender(rel2, truth_w), truth_dir;
        if (!render_mixture_directional(*basis, truth_w, light, kPi, geo, truth_dir, err))
            return fail(err);
        std::vector<std::size_t> columns; // full BRDF of each reduced one
        for (std::size_t a : keep)
            for (std::size_t q = 0; q < 3; ++q)
                columns.push_back(3 * a + q);
        auto expand = [&](const MixtureWeights& w) { return expand_weights(w, columns, n3); };
        auto score = [&](const MixtureWeights& wf, MeasuredScore& s) {
            relit_errors(
                *basis, wf, rel2, truth_rel, light, geo, truth_dir, s.relit, s.directional);
            double sum = 0;
            std::size_t cnt = 0;
            for (int c = 0; c < 3; ++c) {
                const float* t = table.data() + (3 * m + std::size_t(c)) * nb;
                for (std::size_t b = 0; b < nb; ++b) {
                    if (!(t[b] >= 0))
                        continue;
                    double e = 0;
                    bool missing = false;
                    for (std::size_t k = 0; k < n3; ++k)
                        if (wf[c][k] != 0) {
                            float v = table[k * nb + b];
                            missing = missing || v < 0;
                            e += double(wf[c][k]) * std::max(0.0f, v);
                        }
                    if (missing)
                        continue;
                    const double eps = 1e-3, cw = lat.cosines[b];
                    double d = std::log(eps + cw * std::max(e, 0.0)) - std::log(eps + cw * t[b]);
                    sum += d * d;
                    ++cnt;
                }
            }
            s.brdf_log = cnt ? std::sqrt(sum / double(cnt)) : NAN;
        };
        ReflectanceMap map = geo;
        map.rgb = rerender(map1, truth_w);
        add_noise(map.rgb, args.noise, 1234 + m);
        BasisImages fs_soft, fs_sharp;
        ReflectanceMap map_a = geo, map_b = geo;
        if (args.robust) {
            fs_soft = columns_of(fit_soft, keep, tag);
            fs_sharp = columns_of(fit_sharp, keep, tag);
            map_a.rgb = rerender(map_sharp, truth_w);
            map_b.rgb = rerender(map_soft, truth_w);
            add_noise(map_a.rgb, args.noise, 99 + m);
            add_noise(map_b.rgb, args.noise, 77 + m);
        }
        for (const Variant& v : variants) {
            Estimate e;
            Error eerr;
            if (!estimate_brdf(fit, map, model, v.options, e, eerr))
                return fail(names[m] + " " + v.name + ": " + eerr.message);
            MeasuredScore s;
            s.fit = e.rmse;
            s.cls = e.class_name;
            score(expand(e.weights), s);
            if (args.robust) {
                // The map lit by the sharp probe, the soft copy given; and the reverse.
                Estimate ea, eb;
                MeasuredScore sa, sb;
                if (!estimate_brdf(fs_soft, map_a, model, v.options, ea, eerr)
                    || !estimate_brdf(fs_sharp, map_b, model, v.options, eb, eerr))
                    return fail(names[m] + " " + v.name + " (robustness): " + eerr.message);
                score(expand(ea.weights), sa);
                score(expand(eb.weights), sb);
                s.sharp_soft = sa.relit;
                s.soft_sharp = sb.relit;
            }
            results[v.name].push_back(s);
            if (v.name == "classes") {
                MeasuredScore best;
                const int arg = oracle_candidate(e.candidates,
                    [&](const MixtureWeights& w, MeasuredScore& cs) { score(expand(w), cs); }, best);
                results[kOracle].push_back(best);
                agree += arg == e.class_index ? 1 : 0;
            }
        }
        held.push_back(names[m]);
        std::fprintf(stderr, "\r%zu held out (%s)          ", held.size(), names[m].c_str());
    }
    std::fprintf(stderr, "\n");
    std::vector<std::string> order;
    for (const Variant& v : variants)
        order.push_back(v.name);
    order.insert(order.begin() + 1, kOracle);

    auto group_median = [&](const std::string& v, const std::set<std::string>& groups,
                            double MeasuredScore::*field) {
        std::vector<double> a;
        for (std::size_t i = 0; i < held.size(); ++i)
            if (groups.count(material_group(held[i])))
                a.push_back(results[v][i].*field);
        return median(a);
    };
    std::set<std::string> all_groups;
    for (const std::string& h : held)
        all_groups.insert(material_group(h));
    std::set<std::string> measured_groups = all_groups;
    measured_groups.erase("metal");
    std::printf("\n## medians over %zu held-out measured materials (metals: %zu conductors)\n",
        std::size_t(std::count_if(
            held.begin(), held.end(), [](const std::string& h) { return !is_conductor(h); })),
        std::size_t(std::count_if(held.begin(), held.end(), is_conductor)));
    std::printf(
        "%-22s %8s %8s %8s %8s %9s", "method", "relit", "direct", "brdflog", "fit", "metal-rel");
    if (args.robust)
        std::printf(" %10s %10s", "sharp>soft", "soft>sharp");
    std::printf("\n");
    for (const std::string& v : order) {
        std::printf("%-22s %7.2f%% %7.2f%% %8.3f %7.2f%% %8.2f%%", v.c_str(),
            100 * group_median(v, measured_groups, &MeasuredScore::relit),
            100 * group_median(v, measured_groups, &MeasuredScore::directional),
            group_median(v, measured_groups, &MeasuredScore::brdf_log),
            100 * group_median(v, measured_groups, &MeasuredScore::fit),
            100 * group_median(v, {"metal"}, &MeasuredScore::relit));
        if (args.robust)
            std::printf(" %9.2f%% %9.2f%%",
                100 * group_median(v, all_groups, &MeasuredScore::sharp_soft),
                100 * group_median(v, all_groups, &MeasuredScore::soft_sharp));
        std::printf("\n");
    }
    std::printf("class chosen = oracle class: %d of %zu\n", agree, held.size());
    std::printf("\nper group (median relit / directional / brdf log-RMS):\n%-22s", "method");
    for (const std::string& g : all_groups) {
        int cnt = 0;
        for (const std::string& h : held)
            cnt += material_group(h) == g ? 1 : 0;
        std::printf(" %24s", (g + "(" + std::to_string(cnt) + ")").c_str());
    }
    std::printf("\n");
    for (const std::string& v : order) {
        std::printf("%-22s", v.c_str());
        for (const std::string& g : all_groups)
            std::printf("   %6.2f%% %6.2f%% %6.3f",
                100 * group_median(v, {g}, &MeasuredScore::relit),
                100 * group_median(v, {g}, &MeasuredScore::directional),
                group_median(v, {g}, &MeasuredScore::brdf_log));
        std::printf("\n");
    }
    std::printf("\nper material (relit / brdf log-RMS) and chosen class, in the order:");
    for (const std::string& v : order)
        std::printf(" %s", v.c_str());
    std::printf("\n");
    for (std::size_t i = 0; i < held.size(); ++i) {
        std::printf("%-26s", held[i].c_str());
        for (const std::string& v : order)
            std::printf(" %6.2f%%/%5.2f %-8.8s", 100 * results[v][i].relit, results[v][i].brdf_log,
                results[v][i].cls.c_str());
        std::printf("\n");
    }
    fs::remove_all(tmp);
    return 0;
}

} // namespace merlfit_bench
