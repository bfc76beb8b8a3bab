#pragma once
/// \file report_stability.h
/// The stiff cases of the estimation (issue 4) as a table: each case builds its
/// inputs in memory, runs the class method and reports the condition estimate,
/// the solver path, the fit and relit errors and the time.

#include "report_measure.h"

#include <random>

namespace report {

namespace stability_detail {

using merlfit::Basis;
using merlfit::BasisImages;
using merlfit::MerlTable;
using merlfit::Probe;
using merlfit::ReflectanceMap;

/// A whole table of material m gathered from a basis (values at every bin).
inline MerlTable gather_table(const Basis& basis, std::size_t m)
{
    std::vector<uint32_t> bins(merlfit::kMerlBins);
    for (std::size_t k = 0; k < bins.size(); ++k)
        bins[k] = uint32_t(k);
    std::vector<float> v(3 * bins.size());
    std::string err;
    require(basis.gather(m, bins.data(), bins.size(), v.data(), err), "Basis::gather", err);
    MerlTable t;
    t.name = basis.names()[m];
    t.rgb.assign(v.begin(), v.end());
    for (double x : t.rgb)
        t.missing += x < 0;
    return t;
}

/// A chrome-like table: a grey mirror lobe of peak `peak` (1/sr) around the
/// half vector, width chosen so that its albedo is about 0.9, over a dark
/// diffuse floor of 0.002/π.
inline MerlTable chrome_table(double peak)
{
    MerlTable t;
    t.name = "chrome";
    t.rgb.resize(3 * merlfit::kMerlBins);
    // ∫ peak·exp(-(θh/σ)²) cos dωi ≈ peak·4πσ² for a narrow lobe.
    double sigma = std::sqrt(0.9 / (4 * merlfit::kPi * peak));
    for (uint32_t b = 0; b < merlfit::kMerlBins; ++b) {
        double th, td, pd;
        merlfit::merl_bin_center(b, th, td, pd);
        double v = peak * std::exp(-(th / sigma) * (th / sigma)) + 0.002 / merlfit::kPi;
        for (int c = 0; c < 3; ++c)
            t.rgb[std::size_t(c) * merlfit::kMerlBins + b] = v;
    }
    return t;
}

/// A lat-long probe of `w`×`w/2` from a radiance function of the direction.
template <class F> Probe make_probe(const std::string& name, int w, F&& radiance)
{
    Probe p;
    p.name = name;
    p.layout = merlfit::ProbeLayout::LatLong;
    p.width = w;
    p.height = w / 2;
    p.rgb.resize(std::size_t(p.width) * p.height * 3);
    for (int j = 0; j < p.height; ++j)
        for (int i = 0; i < p.width; ++i) {
            merlfit::Vec3 d = merlfit::latlong_direction(i, j, p.width, p.height);
            float rgb[3];
            radiance(d, i, j, rgb);
            for (int c = 0; c < 3; ++c)
                p.rgb[(std::size_t(j) * p.width + i) * 3 + c] = rgb[c];
        }
    return p;
}

/// Texel of a lat-long probe nearest to direction d.
inline void latlong_texel(const merlfit::Vec3& d, int w, int h, int& i, int& j)
{
    double theta = std::acos(std::max(-1.0, std::min(1.0, d.y)));
    double phi = std::atan2(d.x, -d.z);
    i = std::min(w - 1, std::max(0, int((phi / (2 * merlfit::kPi) + 0.5) * w)));
    j = std::min(h - 1, std::max(0, int(theta / merlfit::kPi * h)));
}

} // namespace stability_detail

/// Runs every stiff case; returns {"cases": [...]}.
inline Json measure_stability(const Config& cfg)
{
    using namespace stability_detail;
    std::string err;
    Lighting light = load_lighting(cfg);
    const std::string spec = synth_spec(cfg.stability_count);
    auto full = open_basis(spec);
    std::vector<std::size_t> held = pick_heldout(full->names(), 1);
    const std::size_t target = held.at(0);
    const std::string target_name = full->names()[target];
    auto loo = open_basis(spec, {target_name});

    // Maps, basis images and relighting all at the default quality, no cache:
    // the rendering is then consistent and the table isolates the solver.
    merlfit::RenderOptions ro;
    ro.nthreads = cfg.nthreads;
    const merlfit::RenderOptions& ref = ro;
    const ReflectanceMap geom = merlfit::sphere_geometry(cfg.stability_map);
    const ReflectanceMap eval = merlfit::sphere_geometry(cfg.eval_res);

    // Tables for the cases that change the basis itself.
    std::vector<MerlTable> tables;
    for (std::size_t m = 0; m < loo->materials(); ++m)
        tables.push_back(gather_table(*loo, m));

    auto truth_map = [&](const Basis& b, std::size_t m, const Probe& p, const ReflectanceMap& g) {
        std::vector<float> rgb;
        require(merlfit::render_mixture(b, merlfit::material_weights(b, m), p, g, ref, rgb, err),
            "render_mixture (truth)", err);
        return rgb;
    };
    const std::vector<float> target_map = truth_map(*full, target, light.probe1, geom);
    const std::vector<float> target_relit = truth_map(*full, target, light.probe2, eval);

    struct Case {
        std::string name;
        std::string expect = "finite"; ///< finite | exact | same-weights | reject
        std::shared_ptr<Basis> basis;
        Probe probe;
        ReflectanceMap map;
        const std::vector<float>* relit_truth = nullptr;
        merlfit::EstimateOptions options;
    };
    merlfit::EstimateOptions base_opt;
    base_opt.nthreads = cfg.nthreads;

    Json cases = Json::array();
    std::map<const Basis*, BasisImages> relight_images;
    merlfit::MixtureWeights baseline_weights;
    bool have_baseline = false;

    auto run = [&](Case& c) {
        Json j = {{"case", c.name}, {"expect", c.expect}};
        double t0 = now_seconds();
        BasisImages images;
        bool ok = merlfit::render_basis_images(*c.basis, c.probe, c.map, ro, images, err);
        double render_s = now_seconds() - t0;
        j["seconds_render"] = render_s;
        merlfit::Estimate est;
        if (ok) {
            merlfit::ClassModel model;
            merlfit::ClassModelOptions co;
            co.nthreads = cfg.nthreads;
            co.cache_dir = cfg.tmp_dir + "/classes";
            ok = merlfit::build_class_model(*c.basis, co, model, err);
            if (ok) {
                double t = now_seconds();
                merlfit::Error eerr;
                ok = merlfit::estimate_brdf(images, c.map, model, c.options, est, eerr);
                err = eerr.message;
                j["seconds"] = now_seconds() - t;
            } else {
                err = "build_class_model: " + err;
            }
        } else {
            err = "render_basis_images: " + err;
        }
        j["ok"] = ok;
        if (!ok) {
            j["message"] = err;
            // A rejected impossible solve is the expected outcome; anything
            // else failing is a failure of the case.
            j["pass"] = c.expect == "reject" && !err.empty();
            std::fprintf(stderr, "  stability: %-28s rejected: %s\n", c.name.c_str(), err.c_str());
            cases.push_back(j);
            return est;
        }
        j["solve"] = solve_summary(est);
        bool finite = weights_finite(est.weights);
        double relit = std::numeric_limits<double>::quiet_NaN();
        if (finite && c.relit_truth) {
            // Converged images under probe 2, once per basis.
            auto it = relight_images.find(c.basis.get());
            if (it == relight_images.end()) {
                BasisImages y2;
                if (merlfit::render_basis_images(*c.basis, light.probe2, eval, ref, y2, err))
                    it = relight_images.emplace(c.basis.get(), std::move(y2)).first;
                else
                    j["message"] = "relight: " + err;
            }
            if (it != relight_images.end())
                relit = relative_rms(merlfit::rerender(it->second, est.weights), *c.relit_truth);
        }
        j["relit_error"] = num(relit);
        // pass: the case produced what it must (finite weights and errors; no
        // result at all for an impossible solve). check: the case's own bound.
        bool pass = finite && std::isfinite(est.rmse) && std::isfinite(relit);
        if (c.expect == "reject")
            pass = false; // an impossible solve must not produce a result
        if (c.expect == "exact")
            j["check"] = relit < 0.02 ? "recovered (< 2%)" : "NOT recovered (>= 2%)";
        if (c.expect == "same-weights" && have_baseline) {
            double dmax = 0, wmax = 0;
            for (int ch = 0; ch < 3; ++ch)
                for (std::size_t k = 0; k < est.weights[ch].size(); ++k) {
                    dmax = std::max(
                        dmax, double(std::fabs(est.weights[ch][k] - baseline_weights[ch][k])));
                    wmax = std::max(wmax, double(std::fabs(baseline_weights[ch][k])));
                }
            j["weight_change"] = num(wmax > 0 ? dmax / wmax : dmax);
            j["check"] = dmax <= 1e-3 * wmax ? "same weights" : "weights DIFFER (> 1e-3)";
        }
        j["pass"] = pass;
        std::fprintf(stderr, "  stability: %-28s cond %.3g, relit %.4f%s\n", c.name.c_str(),
            get_num(j["solve"], "condition"), relit, pass ? "" : "  (FAILED)");
        cases.push_back(j);
        return est;
    };

    auto with_map = [](const ReflectanceMap& g, std::vector<float> rgb) {
        ReflectanceMap m = g;
        m.rgb = std::move(rgb);
        return m;
    };

    // Baseline and the λ sweep (λ → ∞ tends to the class mean).
    {
        Case c{"baseline (default λ)", "finite", loo, light.probe1, with_map(geom, target_map),
            &target_relit, base_opt};
        baseline_weights = run(c).weights;
        have_baseline = true;
    }
    for (double lambda : {0.0, 1e-6, 1.0, 1e6, 1e12}) {
        char name[64];
        std::snprintf(name, sizeof name, "λ = %g", lambda);
        Case c{
            name, "finite", loo, light.probe1, with_map(geom, target_map), &target_relit, base_opt};
        c.options.lambda = lambda;
        run(c);
    }
    // Probe and map scaled together: the same weights.
    for (double s : {1e-6, 1e6}) {
        char name[64];
        std::snprintf(name, sizeof name, "probe+map × %g", s);
        Case c{name, "same-weights", loo, light.probe1, with_map(geom, target_map), &target_relit,
            base_opt};
        for (float& v : c.probe.rgb)
            v = float(v * s);
        for (float& v : c.map.rgb)
            v = float(v * s);
        run(c);
    }
    // A single bright texel (a sun) and a 1e8 dynamic-range sky.
    {
        merlfit::Vec3 sun = merlfit::normalize({0.4, 0.6, 0.7});
        int si, sj;
        latlong_texel(sun, 256, 128, si, sj);
        Probe p = make_probe(
            "single texel sun", 256, [&](const merlfit::Vec3&, int i, int j, float* rgb) {
                float v = (i == si && j == sj) ? 5e4f : 0.0f;
                rgb[0] = rgb[1] = rgb[2] = v;
            });
        Case c{"single-texel sun probe", "finite", loo, p,
            with_map(geom, truth_map(*full, target, p, geom)), &target_relit, base_opt};
        run(c);
        Probe q = make_probe(
            "1e8 dynamic range", 256, [&](const merlfit::Vec3& d, int i, int j, float* rgb) {
                // Ground 1e-4, sky 0.2..1, a sun texel of 1e4: max/min = 1e8,
                // and the sun and the sky carry comparable power.
                float sky = d.y > 0 ? float(0.2 + 0.8 * d.y) : 1e-4f;
                float v = (i == si && j == sj) ? 1e4f : sky;
                rgb[0] = rgb[1] = rgb[2] = v;
            });
        Case c2{"1e8 dynamic-range probe", "finite", loo, q,
            with_map(geom, truth_map(*full, target, q, geom)), &target_relit, base_opt};
        run(c2);
    }
    // Bases with a duplicate and with a black material.
    {
        std::vector<MerlTable> t = tables;
        t.push_back(tables.back());
        t.back().name += "_copy";
        Case c{"duplicate basis material", "finite", Basis::from_tables(std::move(t)), light.probe1,
            with_map(geom, target_map), &target_relit, base_opt};
        run(c);
    }
    {
        std::vector<MerlTable> t = tables;
        MerlTable black;
        black.name = "black";
        black.rgb.assign(3 * merlfit::kMerlBins, 0.0);
        t.push_back(std::move(black));
        Case c{"black basis material", "finite", Basis::from_tables(std::move(t)), light.probe1,
            with_map(geom, target_map), &target_relit, base_opt};
        run(c);
    }
    // Small maps and masks.
    {
        ReflectanceMap g8 = merlfit::sphere_geometry(8);
        Case c{"8×8 map", "finite", loo, light.probe1,
            with_map(g8, truth_map(*full, target, light.probe1, g8)), &target_relit, base_opt};
        run(c);
    }
    {
        // 5% of the disk: the pixels nearest to one point of the upper left.
        ReflectanceMap m = with_map(geom, target_map);
        std::vector<std::pair<double, std::size_t>> by_dist;
        merlfit::Vec3 centre = merlfit::normalize({-0.5, 0.5, 0.7});
        for (std::size_t p = 0; p < m.size(); ++p)
            by_dist.push_back({-merlfit::dot(m.normals[p], centre), p});
        std::sort(by_dist.begin(), by_dist.end());
        std::size_t keep = std::max<std::size_t>(1, m.size() / 20);
        std::vector<std::size_t> idx;
        for (std::size_t k = 0; k < keep; ++k)
            idx.push_back(by_dist[k].second);
        std::sort(idx.begin(), idx.end());
        ReflectanceMap masked;
        masked.width = m.width;
        for (std::size_t p : idx) {
            masked.pixels.push_back(m.pixels[p]);
            masked.normals.push_back(m.normals[p]);
            for (int c = 0; c < 3; ++c)
                masked.rgb.push_back(m.rgb[3 * p + c]);
        }
        Case c{"5% mask", "finite", loo, light.probe1, masked, &target_relit, base_opt};
        run(c);
    }
    // Gaussian noise relative to the map's RMS.
    for (double sigma : {0.01, 0.1}) {
        ReflectanceMap m = with_map(geom, target_map);
        double ss = 0;
        for (float v : m.rgb)
            ss += double(v) * v;
        double rms = std::sqrt(ss / double(m.rgb.size()));
        std::mt19937 rng(1234);
        std::normal_distribution<double> n(0.0, sigma * rms);
        for (float& v : m.rgb)
            v = float(v + n(rng));
        char name[64];
        std::snprintf(name, sizeof name, "%g%% noise", sigma * 100);
        Case c{name, "finite", loo, light.probe1, m, &target_relit, base_opt};
        c.options.noise_sigma = sigma;
        run(c);
    }
    // Chrome-like peaks of 1e4: as the target (outside the basis) and inside it.
    std::vector<float> chrome_relit;
    {
        auto chrome = Basis::from_tables({chrome_table(1e4)});
        std::vector<float> map = truth_map(*chrome, 0, light.probe1, geom);
        chrome_relit = truth_map(*chrome, 0, light.probe2, eval);
        Case c{"chrome 1e4 peak (target)", "finite", loo, light.probe1, with_map(geom, map),
            &chrome_relit, base_opt};
        run(c);
        std::vector<MerlTable> t = tables;
        t.push_back(chrome_table(1e4));
        Case c2{"chrome 1e4 peak in basis", "exact", Basis::from_tables(std::move(t)), light.probe1,
            with_map(geom, map), &chrome_relit, base_opt};
        run(c2);
    }
    // A material inside the basis is recovered almost exactly.
    {
        Case c{"material inside the basis", "exact", full, light.probe1, with_map(geom, target_map),
            &target_relit, base_opt};
        run(c);
    }
    // No signal: exit-3 cases must be rejected with a message.
    {
        Case c{"all-black map", "reject", loo, light.probe1,
            with_map(geom, std::vector<float>(target_map.size(), 0.0f)), &target_relit, base_opt};
        run(c);
        Probe black = light.probe1;
        std::fill(black.rgb.begin(), black.rgb.end(), 0.0f);
        Case c2{"all-black probe", "reject", loo, black, with_map(geom, target_map), &target_relit,
            base_opt};
        run(c2);
    }
    return {{"target", target_name}, {"basis", spec}, {"map", cfg.stability_map},
        {"quality", ro.quality}, {"cases", cases}};
}

} // namespace report
