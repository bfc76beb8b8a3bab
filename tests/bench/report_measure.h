#pragma once
/// \file report_measure.h
/// The measurements of report_tradeoffs, each run in its own child process:
/// the ground truth of the held-out materials, one setting of the sweep, and
/// the cost of a large probe.

#include "report_pipeline.h"

#include <OpenImageIO/imagebuf.h>

#include <filesystem>
#include <map>

namespace report {

namespace fs = std::filesystem;

/// Picks `count` held-out materials spanning the families of the synthetic
/// database by name (plastic, metal, diffuse, rough metal, paint, fabric; in
/// this order so that a quick run gets the two most informative), the middle
/// member of each family; families a database lacks are filled with evenly
/// spaced materials not chosen yet.
inline std::vector<std::size_t> pick_heldout(const std::vector<std::string>& names, int count)
{
    auto has = [](const std::string& n, const char* s) { return n.find(s) != std::string::npos; };
    auto metal = [&](const std::string& n) {
        for (const char* m : {"-gold-", "-silver-", "-copper-", "-aluminium-", "-chrome-"})
            if (has(n, m) && !has(n, "paint"))
                return true;
        return false;
    };
    auto rough = [&](const std::string& n) { return has(n, "-rough") || has(n, "-matte"); };
    const std::vector<std::function<bool(const std::string&)>> families = {
        [&](const std::string& n) { return has(n, "plastic"); },
        [&](const std::string& n) { return metal(n) && !rough(n); },
        [&](const std::string& n) { return has(n, "-diffuse-") && !has(n, "rough"); },
        [&](const std::string& n) { return metal(n) && rough(n); },
        [&](const std::string& n) { return has(n, "paint"); },
        [&](const std::string& n) {
            return has(n, "velvet") || has(n, "cloth") || has(n, "fabric");
        },
    };
    std::vector<std::size_t> chosen;
    auto taken
        = [&](std::size_t k) { return std::find(chosen.begin(), chosen.end(), k) != chosen.end(); };
    for (const auto& in_family : families) {
        if (int(chosen.size()) >= count)
            break;
        std::vector<std::size_t> members;
        for (std::size_t k = 0; k < names.size(); ++k)
            if (in_family(names[k]) && !taken(k))
                members.push_back(k);
        if (!members.empty())
            chosen.push_back(members[members.size() / 2]);
    }
    for (std::size_t step = 0; int(chosen.size()) < count && step < names.size(); ++step) {
        std::size_t k = (step * 7919 + names.size() / 2) % names.size();
        if (!taken(k))
            chosen.push_back(k);
    }
    return chosen;
}

inline std::string truth_path(const Config& cfg, const std::string& what, int res, std::size_t m)
{
    return cfg.tmp_dir + "/truth_" + what + "_r" + std::to_string(res) + "_m" + std::to_string(m)
        + ".f32";
}

inline merlfit::RenderOptions reference_options(const Config& cfg)
{
    merlfit::RenderOptions o;
    o.quality = cfg.ref_quality;
    o.nthreads = cfg.nthreads;
    o.cache_dir = cfg.tmp_dir + "/refcache";
    return o;
}

/// Map sizes the sweep needs truths for.
inline std::vector<int> all_map_sizes(const Config& cfg)
{
    std::set<int> s(cfg.maps.begin(), cfg.maps.end());
    s.insert(cfg.base.map_res);
    for (auto& qm : cfg.cross)
        s.insert(qm.second);
    return {s.begin(), s.end()};
}

/// Ground truth: each held-out material rendered with its own table (as a
/// mixture selecting it) under probe 1 at every map size, and relit under
/// probe 2 and the directional light at the evaluation size, all at the
/// reference quality. Also checks that render_mixture agrees with the basis
/// images of the same material (two code paths).
inline Json measure_truth(const Config& cfg)
{
    Lighting light = load_lighting(cfg);
    auto basis = open_basis(synth_spec(cfg.base.count));
    std::vector<std::size_t> held = pick_heldout(basis->names(), cfg.heldouts);
    merlfit::RenderOptions ro = reference_options(cfg);
    ro.cache_dir.clear();
    std::string err;
    Json out;
    out["probe1"] = probe_info(light.probe1);
    out["probe2"] = probe_info(light.probe2);
    out["basis"] = basis->source();
    out["basis_digest"] = basis->digest();
    out["materials"] = basis->names();
    double t0 = now_seconds();
    for (int res : all_map_sizes(cfg)) {
        merlfit::ReflectanceMap geom = merlfit::sphere_geometry(res);
        for (std::size_t m : held) {
            std::vector<float> rgb;
            require(merlfit::render_mixture(*basis, merlfit::material_weights(*basis, m),
                        light.probe1, geom, ro, rgb, err),
                "render_mixture (truth, probe 1)", err);
            write_floats(truth_path(cfg, "p1", res, m), rgb);
        }
    }
    merlfit::ReflectanceMap eval = merlfit::sphere_geometry(cfg.eval_res);
    for (std::size_t m : held) {
        std::vector<float> rgb;
        require(merlfit::render_mixture(
                    *basis, merlfit::material_weights(*basis, m), light.probe2, eval, ro, rgb, err),
            "render_mixture (truth, probe 2)", err);
        write_floats(truth_path(cfg, "p2", cfg.eval_res, m), rgb);
        require(merlfit::render_mixture_directional(*basis, merlfit::material_weights(*basis, m),
                    cfg.light_dir, merlfit::kPi, eval, rgb, err, cfg.nthreads),
            "render_mixture_directional (truth)", err);
        write_floats(truth_path(cfg, "dir", cfg.eval_res, m), rgb);
    }
    out["seconds_truth"] = now_seconds() - t0;

    // Two code paths: the columns of the reference basis images under probe 2
    // against render_mixture of the same materials (the reference images are
    // cached for the sweep's relighting).
    merlfit::BasisImages y2;
    require(
        merlfit::render_basis_images(*basis, light.probe2, eval, reference_options(cfg), y2, err),
        "render_basis_images (reference, probe 2)", err);
    double worst = 0;
    Json held_json = Json::array();
    for (std::size_t m : held) {
        std::vector<float> truth = read_floats(truth_path(cfg, "p2", cfg.eval_res, m));
        std::vector<float> cols = merlfit::rerender(y2, merlfit::material_weights(*basis, m));
        double d = relative_rms(cols, truth);
        worst = std::max(worst, std::isfinite(d) ? d : 1e300);
        held_json.push_back(
            {{"index", m}, {"name", basis->names()[m]}, {"mixture_vs_images", num(d)}});
    }
    out["heldout"] = held_json;
    out["mixture_vs_images_max"] = num(worst);
    return out;
}

/// One setting: cold and warm basis rendering, class model, then leave-one-out
/// estimation of every held-out material, its relit error, and the error of the
/// basis images against the converged reference.
inline Json measure_setting(
    const Config& cfg, const Setting& s, const Json& truth, int index, bool check_subset)
{
    std::string err;
    Json out;
    out["name"] = s.name;
    double rss_start = self_current_rss_mb();
    Lighting light = load_lighting(cfg);
    std::string spec = synth_spec(s.count);

    double t = now_seconds();
    auto basis = open_basis(spec);
    out["seconds_open"] = now_seconds() - t;
    auto truth_basis = s.count == cfg.base.count ? basis : open_basis(synth_spec(cfg.base.count));

    merlfit::ReflectanceMap geom = merlfit::sphere_geometry(s.map_res);
    merlfit::RenderOptions ro;
    ro.quality = s.quality;
    ro.nthreads = cfg.nthreads;
    ro.cache_dir = cfg.tmp_dir + "/cache_" + std::to_string(index);
    fs::remove_all(ro.cache_dir);

    merlfit::BasisImages images;
    merlfit::RenderStats cold;
    t = now_seconds();
    require(merlfit::render_basis_images(*basis, light.probe1, geom, ro, images, err, &cold),
        "render_basis_images (cold)", err);
    double render_cold = now_seconds() - t;
    merlfit::RenderStats warm;
    double render_warm = 0;
    {
        merlfit::BasisImages again;
        t = now_seconds();
        require(merlfit::render_basis_images(*basis, light.probe1, geom, ro, again, err, &warm),
            "render_basis_images (warm)", err);
        render_warm = now_seconds() - t;
        out["cache_hit"] = warm.cache_hit;
        out["cache_roundtrip_error"] = num(relative_rms(again.values, images.values));
    }
    fs::remove_all(ro.cache_dir);
    out["render"] = {{"cold", render_cold}, {"warm", render_warm}, {"pairs", cold.seconds_pairs},
        {"gather", cold.seconds_gather}, {"product", cold.seconds_product},
        {"cache_store", cold.seconds_cache}, {"cache_load", warm.seconds_cache},
        {"env_width", cold.env_width}, {"pixels", cold.pixels}, {"texels", cold.texels},
        {"pair_count", cold.pairs}, {"bins", cold.bins},
        {"image_mb", images.values.size() * sizeof(float) / 1048576.0}};

    merlfit::ClassModelOptions co;
    co.nthreads = cfg.nthreads;
    co.cache_dir = cfg.tmp_dir + "/classes_" + std::to_string(index);
    fs::remove_all(co.cache_dir);
    merlfit::ClassModel model;
    t = now_seconds();
    require(merlfit::build_class_model(*basis, co, model, err), "build_class_model (cold)", err);
    double class_cold = now_seconds() - t;
    t = now_seconds();
    require(merlfit::build_class_model(*basis, co, model, err), "build_class_model (warm)", err);
    double class_warm = now_seconds() - t;
    fs::remove_all(co.cache_dir);
    out["class_model"]
        = {{"cold", class_cold}, {"warm", class_warm}, {"classes", model.classes.size()}};

    // Leave-one-out: the held-out material is dropped from the basis (and so
    // from its class model); its map was rendered from its own table.
    struct Loo {
        std::size_t m;
        std::string name;
        std::shared_ptr<merlfit::Basis> basis;
        std::vector<std::size_t> keep;
        merlfit::Estimate est;
        double seconds = 0;
        bool ok = false;
        std::string error;
    };
    std::vector<Loo> loo;
    bool direct = false;
    for (const Json& h : truth["heldout"]) {
        Loo l;
        l.m = h["index"].get<std::size_t>();
        l.name = h["name"].get<std::string>();
        std::vector<std::string> drop = matching_materials(*basis, *truth_basis, l.m);
        l.basis = drop.empty() ? basis : open_basis(spec, drop);
        l.keep = kept_materials(*basis, *l.basis);
        merlfit::BasisImages li = subset_images(images, l.keep, "without:" + l.name);
        if (check_subset && loo.empty() && !drop.empty()) {
            // The subset must equal rendering the smaller basis (else render each).
            merlfit::RenderOptions plain = ro;
            plain.cache_dir.clear();
            merlfit::BasisImages rendered;
            require(
                merlfit::render_basis_images(*l.basis, light.probe1, geom, plain, rendered, err),
                "render_basis_images (leave-one-out check)", err);
            double d = relative_rms(li.values, rendered.values);
            out["subset_check_error"] = num(d);
            direct = !(d <= 1e-5);
        }
        if (direct) {
            merlfit::RenderOptions plain = ro;
            plain.cache_dir.clear();
            require(merlfit::render_basis_images(*l.basis, light.probe1, geom, plain, li, err),
                "render_basis_images (leave-one-out)", err);
        }
        merlfit::ClassModelOptions lco;
        lco.nthreads = cfg.nthreads;
        lco.cache_dir = cfg.tmp_dir + "/classes";
        merlfit::ClassModel lmodel;
        require(merlfit::build_class_model(*l.basis, lco, lmodel, err),
            "build_class_model (without " + l.name + ")", err);
        merlfit::ReflectanceMap map = geom;
        map.rgb = read_floats(truth_path(cfg, "p1", s.map_res, l.m));
        merlfit::EstimateOptions eo = estimate_options(s, cfg.nthreads);
        t = now_seconds();
        l.ok = merlfit::estimate_brdf(li, map, lmodel, eo, l.est, l.error);
        l.seconds = now_seconds() - t;
        loo.push_back(std::move(l));
    }
    out["loo_images"] = direct ? "rendered" : "subset";
    // Peak RSS of the stages a user runs (render, classes, estimate), before the
    // evaluation loads references. ru_maxrss is a high-water mark of this
    // process, which starts as a copy of the small parent.
    out["rss_mb"] = self_peak_rss_mb();
    out["rss_start_mb"] = num(rss_start);

    // Relit error under probe 2: basis images of the reference quality (cached
    // across settings) times the estimated weights, against the truth rendered
    // with the held-out material's own table.
    merlfit::ReflectanceMap eval = merlfit::sphere_geometry(cfg.eval_res);
    merlfit::BasisImages y2;
    require(
        merlfit::render_basis_images(*basis, light.probe2, eval, reference_options(cfg), y2, err),
        "render_basis_images (reference, probe 2)", err);
    Json per = Json::array();
    std::vector<double> relit, directional, est_seconds, fit;
    bool all_ok = true;
    for (Loo& l : loo) {
        Json j = {{"material", l.name}, {"ok", l.ok}, {"seconds", l.seconds}};
        if (!l.ok) {
            j["error"] = l.error;
            all_ok = false;
            relit.push_back(std::numeric_limits<double>::quiet_NaN());
            per.push_back(j);
            continue;
        }
        merlfit::BasisImages y2l = subset_images(y2, l.keep, "without:" + l.name);
        double e2 = relative_rms(merlfit::rerender(y2l, l.est.weights),
            read_floats(truth_path(cfg, "p2", cfg.eval_res, l.m)));
        std::vector<float> rgb;
        double ed = std::numeric_limits<double>::quiet_NaN();
        if (merlfit::render_mixture_directional(
                *l.basis, l.est.weights, cfg.light_dir, merlfit::kPi, eval, rgb, err, cfg.nthreads))
            ed = relative_rms(rgb, read_floats(truth_path(cfg, "dir", cfg.eval_res, l.m)));
        else
            j["directional_error"] = err;
        j["relit_error"] = num(e2);
        j["directional_relit_error"] = num(ed);
        j["solve"] = solve_summary(l.est);
        relit.push_back(e2);
        directional.push_back(ed);
        est_seconds.push_back(l.seconds);
        fit.push_back(l.est.rmse);
        per.push_back(j);
    }
    out["loo"] = per;
    out["loo_ok"] = all_ok;
    out["loo_median"] = num(median(relit));
    out["loo_directional_median"] = num(median(directional));
    out["fit_rmse_median"] = num(median(fit));
    out["estimate_seconds"] = num(median(est_seconds));
    y2 = {};

    // Error of the basis images against the converged reference (cached).
    merlfit::BasisImages ref;
    require(
        merlfit::render_basis_images(*basis, light.probe1, geom, reference_options(cfg), ref, err),
        "render_basis_images (reference, probe 1)", err);
    out["basis_error"] = num(relative_rms(images.values, ref.values));
    out["is_reference"] = s.quality == cfg.ref_quality;

    double est_s = get_num(out, "estimate_seconds");
    out["total_cold"] = num(render_cold + class_cold + est_s);
    out["total_warm"] = num(render_warm + class_warm + est_s);
    return out;
}

/// Probe 1 at lat-long width `w`: a built-in probe generated at that width, a
/// file probe box-filtered down, or (only above a file's own width) repeated
/// nearest-texel; `how` says which.
inline merlfit::Probe probe_at_width(
    const Config& cfg, const merlfit::Probe& p1, int w, std::string& how)
{
    std::string err;
    if (cfg.probe1.rfind("builtin:", 0) == 0 && cfg.probe1.find(":width=") == std::string::npos) {
        merlfit::ColorContext colors;
        merlfit::Probe p;
        std::string spec = probe_spec(cfg.probe1, w);
        require(merlfit::load_probe(spec, {}, colors, p, err), "load_probe \"" + spec + "\"", err);
        how = "generated";
        return p;
    }
    merlfit::Probe src = p1.layout == merlfit::ProbeLayout::LatLong
        ? p1
        : merlfit::downsample_probe(p1, 2 * p1.height);
    if (w <= src.width) {
        how = w == src.width ? "native" : "box-filtered";
        return w == src.width ? src : merlfit::downsample_probe(src, w);
    }
    merlfit::Probe p = src;
    p.width = w;
    p.height = w / 2;
    p.rgb.assign(std::size_t(w) * p.height * 3, 0.0f);
    for (int j = 0; j < p.height; ++j) {
        int sj = std::min(src.height - 1, int((j + 0.5) * src.height / p.height));
        for (int i = 0; i < w; ++i) {
            int si = std::min(src.width - 1, int((i + 0.5) * src.width / w));
            for (int c = 0; c < 3; ++c)
                p.rgb[(std::size_t(j) * w + i) * 3 + c]
                    = src.rgb[(std::size_t(sj) * src.width + si) * 3 + c];
        }
    }
    how = "upsampled";
    return p;
}

/// Cost against environment resolution: cold basis rendering (no cache) of the
/// default basis and map for probe 1 at several widths and every quality level;
/// then a large probe (`big_probe_width`) written as an EXR, read back through
/// load_probe (OIIO + OCIO) and rendered at each level whose predicted cost is
/// within the budget; the other levels are extrapolated from the fit.
inline Json measure_scaling(const Config& cfg)
{
    std::string err;
    Lighting light = load_lighting(cfg);
    auto basis = open_basis(synth_spec(cfg.base.count));
    merlfit::ReflectanceMap geom = merlfit::sphere_geometry(cfg.base.map_res);
    const double budget = cfg.quick ? 5.0 : 60.0;
    Json out;
    Json recs = Json::array();
    struct Rec {
        int width, quality, env;
        double seconds;
    };
    std::vector<Rec> done;
    auto render = [&](const merlfit::Probe& p, int q, const merlfit::ReflectanceMap& g,
                      merlfit::RenderStats& st) {
        merlfit::RenderOptions ro;
        ro.quality = q;
        ro.nthreads = cfg.nthreads;
        merlfit::BasisImages img;
        double t = now_seconds();
        require(merlfit::render_basis_images(*basis, p, g, ro, img, err, &st),
            "render_basis_images (probe " + std::to_string(p.width) + ", quality "
                + std::to_string(q) + ")",
            err);
        return now_seconds() - t;
    };
    for (int w : cfg.scaling_widths) {
        std::string how;
        merlfit::Probe p = probe_at_width(cfg, light.probe1, w, how);
        for (int q : cfg.qualities) {
            // Skip what would blow the budget: a level not capped at the last
            // width grows at most with the texel count.
            const Rec* prev = nullptr;
            for (const Rec& r : done)
                if (r.quality == q)
                    prev = &r;
            if (prev && prev->env == prev->width
                && prev->seconds * double(w) * w / (double(prev->width) * prev->width) > budget) {
                recs.push_back({{"probe_width", w}, {"quality", q}, {"skipped", true}});
                continue;
            }
            merlfit::RenderStats st;
            double s = render(p, q, geom, st);
            done.push_back({w, q, st.env_width, s});
            recs.push_back({{"probe_width", w}, {"probe", how}, {"quality", q},
                {"env_width", st.env_width}, {"seconds", s}, {"pairs", st.seconds_pairs},
                {"gather", st.seconds_gather}, {"product", st.seconds_product},
                {"texels", st.texels}, {"pair_count", st.pairs}, {"bins", st.bins}});
            std::fprintf(stderr, "  scaling: probe %d, quality %d: env %d, %.3f s (%zu pairs)\n", w,
                q, st.env_width, s, st.pairs);
        }
    }
    out["runs"] = recs;

    // The large probe, written and read back as a user's file would be.
    int bw = cfg.big_probe_width;
    std::string how;
    merlfit::Probe src = probe_at_width(cfg, light.probe1, bw, how);
    std::string path = cfg.tmp_dir + "/big_probe.exr";
    {
        OIIO::ImageBuf big(
            OIIO::ImageSpec(src.width, src.height, 3, OIIO::TypeDesc::FLOAT), src.rgb.data());
        if (!big.write(path))
            throw std::runtime_error("write \"" + path + "\": " + big.geterror());
    }
    src = merlfit::Probe();
    merlfit::ColorContext colors;
    merlfit::Probe probe;
    double t = now_seconds();
    require(merlfit::load_probe(path, {}, colors, probe, err), "load_probe \"" + path + "\"", err);
    double load_s = now_seconds() - t;
    fs::remove(path);
    out["big_probe"] = {{"width", probe.width}, {"height", probe.height}, {"source", how},
        {"seconds_load", load_s}};

    Json levels = Json::array();
    merlfit::ReflectanceMap tiny = merlfit::sphere_geometry(8);
    for (int q : cfg.qualities) {
        // The grid this level uses for the large probe, from a tiny render.
        merlfit::RenderStats probe_st;
        render(probe, q, tiny, probe_st);
        int env = probe_st.env_width;
        std::vector<double> xs, ys;
        double same = NAN;
        for (const Rec& r : done)
            if (r.quality == q) {
                xs.push_back(r.env);
                ys.push_back(r.seconds);
                if (r.env == env)
                    same = r.seconds;
            }
        double a = NAN, b = fit_power_law(xs, ys, a);
        double predicted = std::isfinite(same) ? same : std::exp(a) * std::pow(double(env), b);
        Json lv = {{"quality", q}, {"env_width", env}, {"predicted", num(predicted)},
            {"exponent", num(b)}, {"from_same_grid", std::isfinite(same)}};
        if (std::isfinite(predicted) && predicted <= budget) {
            merlfit::RenderStats st;
            lv["seconds"] = render(probe, q, geom, st);
            lv["measured"] = true;
            std::fprintf(stderr, "  large probe %d: quality %d: env %d, %.3f s (predicted %.3f)\n",
                bw, q, env, lv["seconds"].get<double>(), predicted);
        } else {
            lv["measured"] = false;
            std::fprintf(stderr, "  large probe %d: quality %d: env %d, extrapolated %.1f s\n", bw,
                q, env, predicted);
        }
        levels.push_back(lv);
    }
    out["big_probe_levels"] = levels;
    return out;
}

} // namespace report
