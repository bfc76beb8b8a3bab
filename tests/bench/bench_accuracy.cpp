// Leave-one-out accuracy of every estimation method on the synthetic basis.
//
// For each held-out material m: its map is rendered under probe 1, the basis
// without m (class model rebuilt from Basis::open with exclude = m, so the
// model never sees m) fits the map, and the estimate is relit under probe 2
// and under a directional light and compared with m's true renders (relative
// RMSE over the sphere). The BRDF-space error is the cosine-weighted relative
// RMSE of the estimated BRDF against m's over a lattice of measured bins; the
// share of negative BRDF values measures plausibility. Medians are also
// printed over the held-out materials without an exact scaled copy in the
// rest of the basis (Lambertian channels are copies of each other). Basis images are
// rendered once for the full basis and the held-out columns dropped (basis
// images are per material, so this equals rendering the reduced basis).
//
//   bench_accuracy [--count N] [--quick] [--map W] [--quality Q]
//                  [--probe1 SPEC] [--probe2 SPEC] [--only NAME,…] [--per-material]
//
// --measured NBRDF_DIR switches to leave-one-out on measured materials
// (accuracy_measured.h); its probes default to $MERLFIT_DATA/probes (else the
// data directory beside the source tree).

#include <merlfit/estimate.h>
#include <merlfit/render.h>

#include "accuracy_measured.h"
#include "accuracy_util.h"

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
#include <vector>

using namespace merlfit;
using namespace merlfit_bench;

int main(int argc, char** argv)
{
    int count = 100, width = 64, quality = kDefaultQuality;
    bool quick = false, per_material = false;
    std::string probe1 = "builtin:sky", probe2 = "builtin:indoor";
    std::vector<std::string> only, only_variants;
    int stride = 1;
    bool probe1_set = false, probe2_set = false, map_set = false;
    MeasuredArgs measured;
    {
        const std::string data = MERLFIT_SOURCE_DIR "/../shared/data";
        const char* env = std::getenv("MERLFIT_DATA");
        const std::string d = env ? env : data;
        measured.probe1 = d + "/probes/ennis_256.hdr";
        measured.probe2 = d + "/probes/pisa_256.hdr";
        measured.sharp = d + "/probes/venice_sunset_1k.hdr";
    }
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "bench_accuracy: %s needs a value\n", a.c_str());
                std::exit(1);
            }
            return argv[++i];
        };
        if (a == "--count")
            count = std::atoi(next().c_str());
        else if (a == "--quick")
            quick = true;
        else if (a == "--map")
            width = std::atoi(next().c_str()), map_set = true;
        else if (a == "--quality")
            quality = std::atoi(next().c_str());
        else if (a == "--probe1")
            probe1 = next(), probe1_set = true;
        else if (a == "--probe2")
            probe2 = next(), probe2_set = true;
        else if (a == "--only")
            only = split_names(next());
        else if (a == "--stride")
            stride = std::max(1, std::atoi(next().c_str()));
        else if (a == "--variants")
            only_variants = split_names(next());
        else if (a == "--per-material")
            per_material = true;
        else if (a == "--measured")
            measured.nbrdf_dir = next();
        else if (a == "--sharp")
            measured.sharp = next();
        else if (a == "--cache")
            measured.cache_dir = next();
        else if (a == "--no-robust")
            measured.robust = false;
        else if (a == "--map-quality")
            measured.map_quality = std::atoi(next().c_str());
        else {
            std::fprintf(stderr,
                "usage: bench_accuracy [--count N] [--quick] [--map W] [--quality Q] "
                "[--probe1 SPEC] [--probe2 SPEC] [--only NAME,...] [--per-material]\n"
                "       bench_accuracy --measured NBRDF_DIR [--sharp PROBE] [--cache DIR] "
                "[--no-robust] [--map-quality Q] [--map W] [--quality Q] [--stride S] "
                "[--variants A,B]\n");
            return 1;
        }
    }
    if (!measured.nbrdf_dir.empty()) {
        measured.probe1 = probe1_set ? probe1 : measured.probe1;
        measured.probe2 = probe2_set ? probe2 : measured.probe2;
        measured.width = map_set ? width : measured.width;
        measured.fit_quality = quality;
        measured.stride = stride;
        measured.only = only;
        measured.only_variants = only_variants;
        return run_measured(measured);
    }
    if (quick) {
        count = std::min(count, 24);
        width = std::min(width, 32);
        quality = std::min(quality, 1);
    }
    std::string err;
    auto basis = Basis::open("builtin:synth:count=" + std::to_string(count), {}, err);
    if (!basis) {
        std::fprintf(stderr, "bench_accuracy: %s\n", err.c_str());
        return 2;
    }
    ColorContext colors;
    Probe p1, p2;
    Error perr;
    if (!load_probe(probe1, ProbeOptions(), colors, p1, perr)
        || !load_probe(probe2, ProbeOptions(), colors, p2, perr)) {
        std::fprintf(stderr, "bench_accuracy: %s\n", perr.message.c_str());
        return 2;
    }
    const ReflectanceMap geo = sphere_geometry(width);
    RenderOptions ro;
    ro.quality = quality;
    auto t0 = std::chrono::steady_clock::now();
    BasisImages img1, img2;
    if (!render_basis_images(*basis, p1, geo, ro, img1, err)
        || !render_basis_images(*basis, p2, geo, ro, img2, err)) {
        std::fprintf(stderr, "bench_accuracy: %s\n", err.c_str());
        return 2;
    }
    const Vec3 light = normalize(Vec3{0.4, 0.7, 0.6});
    const std::size_t n = basis->materials(), n3 = basis->brdfs(), P = geo.size();
    // BRDF values of the full basis on the error lattice.
    BrdfLattice lat = brdf_lattice();
    const std::size_t nb = lat.bins.size();
    std::vector<float> table(n3 * nb);
    for (std::size_t m = 0; m < n; ++m)
        if (!basis->gather(m, lat.bins.data(), nb, table.data() + m * 3 * nb, err)) {
            std::fprintf(stderr, "bench_accuracy: %s\n", err.c_str());
            return 2;
        }
    ClassModel full_model;
    ClassModelOptions co;
    if (!build_class_model(*basis, co, full_model, err)) {
        std::fprintf(stderr, "bench_accuracy: %s\n", err.c_str());
        return 2;
    }
    double setup = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("# bench_accuracy: %zu materials (%zu basis BRDFs), %dx%d map (%zu px), quality %d,"
                " fit %s, relight %s + directional (%.2f %.2f %.2f), setup %.1f s\n",
        n, n3, width, width, P, quality, probe1.c_str(), probe2.c_str(), light.x, light.y, light.z,
        setup);
    std::printf("# full-basis classes:");
    for (const MaterialClass& c : full_model.classes)
        std::printf(" %s(%zu)", c.name.c_str(), c.members.size());
    std::printf("\n");

    std::vector<Variant> variants = make_variants(only_variants);
    const char* kOracle = "classes:oracle";
    const double noises[2] = {0.0, 0.01};
    // results[noise][variant][material]
    std::map<std::string, std::vector<Score>> results[2];
    std::vector<double> warm_ms;
    int chosen_is_oracle[2] = {0, 0}, evaluated = 0;
    std::vector<std::string> held_names;
    std::vector<std::string> held_class;
    std::vector<char> held_copy; // every channel has an exact scaled copy in the rest

    for (std::size_t m = 0; m < n; ++m) {
        const std::string& name = basis->names()[m];
        if (!only.empty() && std::find(only.begin(), only.end(), name) == only.end())
            continue;
        if (m % std::size_t(stride) != 0)
            continue;
        auto reduced = Basis::open(basis->source(), {name}, err);
        if (!reduced) {
            std::fprintf(stderr, "bench_accuracy: %s\n", err.c_str());
            return 2;
        }
        ClassModel model;
        if (!build_class_model(*reduced, co, model, err)) {
            std::fprintf(stderr, "bench_accuracy: %s\n", err.c_str());
            return 2;
        }
        // Basis images of the reduced basis: drop the held-out columns.
        std::vector<int> keep; // full index of each reduced BRDF
        for (std::size_t k = 0; k < n3; ++k)
            if (k / 3 != m)
                keep.push_back(int(k));
        BasisImages r1;
        r1.pixels = P;
        r1.brdfs = keep.size();
        r1.values.resize(3 * r1.brdfs * P);
        r1.digest = "bench-accuracy-" + basis->digest() + "-w" + std::to_string(width) + "-q"
            + std::to_string(quality) + "-" + probe1 + "-minus-" + name;
        for (int c = 0; c < 3; ++c)
            for (std::size_t a = 0; a < keep.size(); ++a)
                std::memcpy(
                    r1.column(c, a), img1.column(c, std::size_t(keep[a])), P * sizeof(float));
        MixtureWeights truth_w = material_weights(*basis, m);
        std::vector<float> truth1 = rerender(img1, truth_w), truth2 = rerender(img2, truth_w),
                           truth_dir;
        if (!render_mixture_directional(*basis, truth_w, light, kPi, geo, truth_dir, err)) {
            std::fprintf(stderr, "bench_accuracy: %s\n", err.c_str());
            return 2;
        }
        auto expand = [&](const MixtureWeights& w) { return expand_weights(w, keep, n3); };
        auto score = [&](const MixtureWeights& wf, Score& s) {
            relit_errors(*basis, wf, img2, truth2, light, geo, truth_dir, s.relit, s.directional);
            double num = 0, den = 0;
            std::size_t neg = 0;
            for (int c = 0; c < 3; ++c) {
                const float* tcol = table.data() + (3 * m + std::size_t(c)) * nb;
                for (std::size_t b = 0; b < nb; ++b) {
                    double e = 0;
                    for (std::size_t k = 0; k < n3; ++k)
                        if (wf[c][k] != 0)
                            e += double(wf[c][k]) * std::max(0.0f, table[k * nb + b]);
                    if (!(tcol[b] >= 0))
                        continue; // missing in the held-out material: not measured
                    double t = tcol[b];
                    num += lat.weight[b] * (e - t) * (e - t);
                    den += lat.weight[b] * t * t;
                    neg += e < 0 ? 1 : 0;
                }
            }
            s.brdf = std::sqrt(num / std::max(den, 1e-300));
            s.negative = double(neg) / double(3 * nb);
        };
        held_names.push_back(name);
        held_copy.push_back(has_scaled_copy(table, lat, n3, m));
        held_class.push_back(
            full_model.classes[std::size_t(full_model.assignment[3 * m + 1])].name);
        for (int ni = 0; ni < 2; ++ni) {
            ReflectanceMap map = geo;
            map.rgb = truth1;
            if (noises[ni] > 0)
                add_noise(map.rgb, noises[ni], 1234 + m);
            for (const Variant& v : variants) {
                Estimate e;
                Error eerr;
                if (!estimate_brdf(r1, map, model, v.options, e, eerr)) {
                    std::fprintf(stderr, "bench_accuracy: %s %s: %s\n", name.c_str(),
                        v.name.c_str(), eerr.message.c_str());
                    return 3;
                }
                // Warm timing: the Gram matrices are cached by digest now.
                Estimate again;
                estimate_brdf(r1, map, model, v.options, again, eerr);
                if (v.name == "classes")
                    warm_ms.push_back(1e3 * again.seconds);
                Score s;
                s.fit = e.rmse;
                s.ms = 1e3 * again.seconds;
                s.cls = e.class_name;
                score(expand(e.weights), s);
                results[ni][v.name].push_back(s);
                if (v.name == "classes") {
                    // Oracle: the candidate with the smallest relit error.
                    Score best;
                    const int arg = oracle_candidate(e.candidates,
                        [&](const MixtureWeights& w, Score& cs) {
                            cs.fit = NAN;
                            score(expand(w), cs);
                        },
                        best);
                    best.ms = s.ms;
                    results[ni][kOracle].push_back(best);
                    chosen_is_oracle[ni] += arg == e.class_index ? 1 : 0;
                }
            }
        }
        ++evaluated;
        std::fprintf(stderr, "\r%d/%zu held out", evaluated, only.empty() ? n : only.size());
    }
    std::fprintf(stderr, "\n");
    std::vector<std::string> order;
    for (const Variant& v : variants)
        order.push_back(v.name);
    order.insert(order.begin() + 1, kOracle);

    for (int ni = 0; ni < 2; ++ni) {
        std::printf(
            "\n## noise %.0f%%: median over %d held-out materials\n", 100 * noises[ni], evaluated);
        std::printf("%-22s %9s %9s %9s %9s %8s %8s\n", "method", "relit", "direct", "brdf", "fit",
            "neg%", "ms");
        for (const std::string& v : order) {
            const auto& r = results[ni][v];
            std::vector<double> a, b, c, d, e, f;
            for (const Score& s : r) {
                a.push_back(s.relit);
                b.push_back(s.directional);
                c.push_back(s.brdf);
                d.push_back(s.fit);
                e.push_back(100 * s.negative);
                f.push_back(s.ms);
            }
            std::printf("%-22s %8.2f%% %8.2f%% %8.2f%% %8.2f%% %8.2f %8.2f\n", v.c_str(),
                100 * median(a), 100 * median(b), 100 * median(c), 100 * median(d), median(e),
                median(f));
        }
        std::printf("class chosen = oracle class: %d of %d\n", chosen_is_oracle[ni], evaluated);
        // Materials whose every channel is a scaled copy of another basis BRDF
        // (Lambertian and same-roughness Oren–Nayar channels) are recovered
        // exactly by any method; the medians over the others are the test.
        std::vector<std::size_t> hard;
        for (std::size_t i = 0; i < held_copy.size(); ++i)
            if (!held_copy[i])
                hard.push_back(i);
        std::printf("without an exact scaled copy in the basis (%zu of %d), median relit / "
                    "direct / brdf:\n",
            hard.size(), evaluated);
        for (const std::string& v : order) {
            std::vector<double> a, b, c;
            for (std::size_t i : hard) {
                a.push_back(results[ni][v][i].relit);
                b.push_back(results[ni][v][i].directional);
                c.push_back(results[ni][v][i].brdf);
            }
            std::printf("%-22s %8.2f%% %8.2f%% %8.2f%%\n", v.c_str(), 100 * median(a),
                100 * median(b), 100 * median(c));
        }
        // Per class of the held-out material (full-basis model).
        std::map<std::string, std::vector<std::size_t>> by_class;
        for (std::size_t i = 0; i < held_class.size(); ++i)
            by_class[held_class[i]].push_back(i);
        std::printf("per class (median relit / brdf):\n%-22s", "method");
        for (const auto& kv : by_class)
            std::printf(" %22s", (kv.first + "(" + std::to_string(kv.second.size()) + ")").c_str());
        std::printf("\n");
        for (const std::string& v : order) {
            std::printf("%-22s", v.c_str());
            for (const auto& kv : by_class) {
                std::vector<double> a, c;
                for (std::size_t i : kv.second) {
                    a.push_back(results[ni][v][i].relit);
                    c.push_back(results[ni][v][i].brdf);
                }
                std::printf("     %7.2f%% / %7.2f%%", 100 * median(a), 100 * median(c));
            }
            std::printf("\n");
        }
        if (per_material || ni == 1) {
            std::printf("per material (relit / brdf), noise %.0f%%:\n%-34s %-16s", 100 * noises[ni],
                "material", "class");
            for (const char* v : {"classes", kOracle, "lsq", "tikhonov", "nnls"})
                if (results[ni].count(v))
                    std::printf(" %20s", v);
            std::printf("  chosen\n");
            for (std::size_t i = 0; i < held_names.size(); ++i) {
                std::printf("%-34s %-16s", held_names[i].c_str(), held_class[i].c_str());
                for (const char* v : {"classes", kOracle, "lsq", "tikhonov", "nnls"}) {
                    if (!results[ni].count(v))
                        continue;
                    const Score& s = results[ni][v][i];
                    std::printf("   %7.2f%% / %7.2f%%", 100 * s.relit, 100 * s.brdf);
                }
                std::printf("  %s\n", results[ni]["classes"][i].cls.c_str());
            }
        }
    }
    std::printf("\nestimation time (classes, warm Gram cache, %zu basis BRDFs, %zu px): median "
                "%.2f ms, max %.2f ms\n",
        n3 - 3, P, median(warm_ms),
        warm_ms.empty() ? NAN : *std::max_element(warm_ms.begin(), warm_ms.end()));
    return 0;
}
