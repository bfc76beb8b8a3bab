#pragma once
/// \file report_measure.h
/// The measurements of report_tradeoffs, each run in its own child process:
/// the ground truth of the held-out materials, one setting of the sweep, and
/// the cost of a large probe.

#include "report_pipeline.h"

#include <OpenImageIO/imagebuf.h>

#include <filesystem>
#include <map>
#include <random>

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

inline merlfit::RenderOptions reference_options(const Config& cfg)
{
    merlfit::RenderOptions o;
    o.quality = cfg.ref_quality;
    o.nthreads = cfg.nthreads;
    return o;
}

/// Temporary file of converged basis images: probe 1 ("p1") at map size
/// `res`, or probe 2 ("p2") at the evaluation size, for a count-N basis.
inline std::string reference_path(const Config& cfg, const std::string& probe, int res, int count)
{
    return cfg.tmp_dir + "/ref_" + probe + "_r" + std::to_string(res) + "_n" + std::to_string(count)
        + ".f32";
}

/// Converged basis images (reference quality) of `basis` under `probe` at
/// `geom`, rendered once per run and kept in a temporary file shared by the
/// children (they run one after the other). `seconds` gets the render time (0
/// when read back).
inline merlfit::BasisImages reference_images(const Config& cfg, const merlfit::Basis& basis,
    const merlfit::Probe& probe, const merlfit::ReflectanceMap& geom, const std::string& path,
    double* seconds = nullptr)
{
    merlfit::BasisImages img;
    if (seconds)
        *seconds = 0;
    if (fs::exists(path)) {
        img.values = read_floats(path);
        img.pixels = geom.size();
        img.brdfs = basis.brdfs();
        if (img.values.size() != 3 * img.pixels * img.brdfs)
            throw std::runtime_error("reference file \"" + path + "\" has the wrong size");
        img.digest = path;
        return img;
    }
    std::string err;
    double t = now_seconds();
    require(merlfit::render_basis_images(basis, probe, geom, reference_options(cfg), img, err),
        "render_basis_images (reference, " + path + ")", err);
    if (seconds)
        *seconds = now_seconds() - t;
    write_floats(path, img.values);
    return img;
}

/// The held-out materials and the checks of the ground truth: picks them, and
/// compares, for the first one, render_mixture with its own table against its
/// column of the converged basis images (two code paths) at a small size.
inline Json measure_truth(const Config& cfg)
{
    Lighting light = load_lighting(cfg);
    auto basis = open_basis(synth_spec(cfg.base.count));
    std::vector<std::size_t> held = pick_heldout(basis->names(), cfg.heldouts);
    std::string err;
    Json out;
    out["probe1"] = probe_info(light.probe1);
    out["probe2"] = probe_info(light.probe2);
    out["basis"] = basis->source();
    out["basis_digest"] = basis->digest();
    Json held_json = Json::array();
    for (std::size_t m : held)
        held_json.push_back({{"index", m}, {"name", basis->names()[m]}});
    out["heldout"] = held_json;

    // Two code paths at a small size (render_mixture costs about as much as
    // the whole basis).
    const int res = 24;
    merlfit::ReflectanceMap g = merlfit::sphere_geometry(res);
    std::vector<float> mix;
    double t = now_seconds();
    require(merlfit::render_mixture(*basis, merlfit::material_weights(*basis, held[0]),
                light.probe2, g, reference_options(cfg), mix, err),
        "render_mixture (truth check)", err);
    out["seconds_mixture"] = now_seconds() - t;
    merlfit::BasisImages img;
    require(merlfit::render_basis_images(*basis, light.probe2, g, reference_options(cfg), img, err),
        "render_basis_images (truth check)", err);
    out["mixture_vs_images"] = num(
        relative_rms(merlfit::rerender(img, merlfit::material_weights(*basis, held[0])), mix));
    out["mixture_check_map"] = res;
    return out;
}

/// The part of a leave-one-out run that depends on the solver settings.
struct LooRun {
    std::size_t m = 0;
    std::string name;
    std::shared_ptr<merlfit::Basis> basis;
    std::vector<std::size_t> keep;
    merlfit::BasisImages images; ///< basis images of the smaller basis under probe 1
    merlfit::ClassModel model;
    merlfit::ReflectanceMap map; ///< the held-out material's map (its own column)
    merlfit::ReflectanceMap noisy; ///< the same with Gaussian noise (cfg.noise)
};

/// `map` with zero-mean Gaussian noise of `sigma` × its RMS value added to
/// every value (fixed seed: the same noise in every run).
inline merlfit::ReflectanceMap add_noise(merlfit::ReflectanceMap map, double sigma, unsigned seed)
{
    double ss = 0;
    for (float v : map.rgb)
        ss += double(v) * v;
    double rms = map.rgb.empty() ? 0.0 : std::sqrt(ss / double(map.rgb.size()));
    std::mt19937 rng(seed);
    std::normal_distribution<double> n(0.0, sigma * rms);
    for (float& v : map.rgb)
        v = float(v + n(rng));
    return map;
}

/// One group of settings sharing (quality, map, count): cold and warm basis
/// rendering and the class model are measured once; then, per setting of the
/// group, leave-one-out estimation of every held-out material, its relit error
/// (probe 2 and a directional light), and the basis-image error against the
/// converged reference. Returns one result object per setting.
inline Json measure_group(const Config& cfg, const std::vector<Setting>& group, const Json& truth,
    int index, bool check_subset)
{
    const Setting& s0 = group.front();
    std::string err;
    Json shared;
    double rss_start = self_current_rss_mb();
    Lighting light = load_lighting(cfg);
    std::string spec = synth_spec(s0.count);

    double t = now_seconds();
    auto basis = open_basis(spec);
    shared["seconds_open"] = now_seconds() - t;
    auto truth_basis = s0.count == cfg.base.count ? basis : open_basis(synth_spec(cfg.base.count));

    merlfit::ReflectanceMap geom = merlfit::sphere_geometry(s0.map_res);
    merlfit::RenderOptions ro;
    ro.quality = s0.quality;
    ro.nthreads = cfg.nthreads;
    ro.cache_dir = cfg.tmp_dir + "/cache_" + std::to_string(index);
    fs::remove_all(ro.cache_dir);

    merlfit::BasisImages images;
    merlfit::RenderStats cold;
    t = now_seconds();
    require(merlfit::render_basis_images(*basis, light.probe1, geom, ro, images, err, &cold),
        "render_basis_images (cold)", err);
    double render_cold = now_seconds() - t;
    std::fprintf(stderr, "  %s: basis images %.2f s (env %d, %zu pairs, %zu bins)\n",
        s0.name.c_str(), render_cold, cold.env_width, cold.pairs, cold.bins);
    merlfit::RenderStats warm;
    double render_warm = 0;
    {
        merlfit::BasisImages again;
        t = now_seconds();
        require(merlfit::render_basis_images(*basis, light.probe1, geom, ro, again, err, &warm),
            "render_basis_images (warm)", err);
        render_warm = now_seconds() - t;
        shared["cache_hit"] = warm.cache_hit;
        shared["cache_roundtrip_error"] = num(relative_rms(again.values, images.values));
    }
    fs::remove_all(ro.cache_dir);
    shared["render"] = {{"cold", render_cold}, {"warm", render_warm}, {"pairs", cold.seconds_pairs},
        {"gather", cold.seconds_gather}, {"product", cold.seconds_product},
        {"cache_store", cold.seconds_cache}, {"cache_load", warm.seconds_cache},
        {"env_width", cold.env_width}, {"pixels", cold.pixels}, {"texels", cold.texels},
        {"pair_count", cold.pairs}, {"bins", cold.bins},
        {"image_mb", images.values.size() * sizeof(float) / 1048576.0}};
    // A converged render is its own reference: keep it for the other children.
    std::string ref_path = reference_path(cfg, "p1", s0.map_res, s0.count);
    if (s0.quality == cfg.ref_quality && !fs::exists(ref_path))
        write_floats(ref_path, images.values);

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
    shared["class_model"]
        = {{"cold", class_cold}, {"warm", class_warm}, {"classes", model.classes.size()}};

    // One fit as a user runs it (the map of basis material 0, full basis): the
    // peak RSS of render + class model + estimate is taken here, before any
    // evaluation data (truths, leave-one-out copies, references) is loaded.
    // ru_maxrss is the high-water mark of this process, which starts as a copy
    // of the small parent.
    {
        merlfit::ReflectanceMap umap = geom;
        umap.rgb = merlfit::rerender(images, merlfit::material_weights(*basis, 0));
        merlfit::Estimate ue;
        merlfit::Error e;
        t = now_seconds();
        bool ok = merlfit::estimate_brdf(
            images, umap, model, estimate_options(s0, cfg.nthreads), ue, e);
        shared["user_estimate"] = {{"material", basis->names()[0]}, {"ok", ok},
            {"seconds", now_seconds() - t}, {"rmse", num(ue.rmse)}};
        shared["rss_mb"] = self_peak_rss_mb();
        shared["rss_start_mb"] = num(rss_start);
    }

    // Truth maps: the held-out material's own column of the converged basis
    // images of the default database at this map size.
    double ref_seconds = 0;
    merlfit::BasisImages truth_ref = reference_images(cfg, *truth_basis, light.probe1, geom,
        reference_path(cfg, "p1", s0.map_res, cfg.base.count), &ref_seconds);

    // Leave-one-out inputs: the held-out material dropped from the basis (and
    // so from its class model).
    std::vector<LooRun> runs;
    bool direct = false;
    for (const Json& h : truth["heldout"]) {
        LooRun l;
        l.m = h["index"].get<std::size_t>();
        l.name = h["name"].get<std::string>();
        std::vector<std::string> drop = matching_materials(*basis, *truth_basis, l.m);
        l.basis = drop.empty() ? basis : open_basis(spec, drop);
        l.keep = kept_materials(*basis, *l.basis);
        l.images = subset_images(images, l.keep, "without:" + l.name);
        if (check_subset && runs.empty() && !drop.empty()) {
            // The subset must equal rendering the smaller basis (else render each).
            merlfit::RenderOptions plain = ro;
            plain.cache_dir.clear();
            merlfit::BasisImages rendered;
            require(
                merlfit::render_basis_images(*l.basis, light.probe1, geom, plain, rendered, err),
                "render_basis_images (leave-one-out check)", err);
            double d = relative_rms(l.images.values, rendered.values);
            shared["subset_check_error"] = num(d);
            direct = !(d <= 1e-5);
        }
        if (direct) {
            merlfit::RenderOptions plain = ro;
            plain.cache_dir.clear();
            require(
                merlfit::render_basis_images(*l.basis, light.probe1, geom, plain, l.images, err),
                "render_basis_images (leave-one-out)", err);
        }
        merlfit::ClassModelOptions lco;
        lco.nthreads = cfg.nthreads;
        lco.cache_dir = cfg.tmp_dir + "/classes";
        require(merlfit::build_class_model(*l.basis, lco, l.model, err),
            "build_class_model (without " + l.name + ")", err);
        l.map = geom;
        l.map.rgb = merlfit::rerender(truth_ref, merlfit::material_weights(*truth_basis, l.m));
        l.noisy = add_noise(l.map, cfg.noise, unsigned(1000 + l.m));
        runs.push_back(std::move(l));
    }
    truth_ref = {};
    shared["loo_images"] = direct ? "rendered" : "subset";

    // Estimates of every setting of the group.
    std::vector<std::vector<merlfit::Estimate>> estimates(group.size());
    std::vector<std::vector<double>> est_seconds(group.size());
    std::vector<std::vector<std::string>> est_errors(group.size());
    std::vector<std::vector<bool>> est_ok(group.size());
    std::vector<std::vector<merlfit::Estimate>> noisy(group.size());
    for (std::size_t g = 0; g < group.size(); ++g)
        for (LooRun& l : runs) {
            merlfit::EstimateOptions eo = estimate_options(group[g], cfg.nthreads);
            merlfit::Estimate est;
            merlfit::Error e;
            // A digest per setting: estimate_brdf keeps Gram matrices per
            // digest, and every row should time a first fit.
            std::string digest = l.images.digest;
            l.images.digest = digest + ":" + group[g].name;
            t = now_seconds();
            bool ok = merlfit::estimate_brdf(l.images, l.map, l.model, eo, est, e);
            est_seconds[g].push_back(now_seconds() - t);
            est_ok[g].push_back(ok);
            est_errors[g].push_back(e.message);
            estimates[g].push_back(std::move(est));
            // The noisy map (not timed; a failure leaves no candidates).
            merlfit::Estimate nest;
            merlfit::EstimateOptions neo = eo;
            neo.noise_sigma = cfg.noise;
            if (!merlfit::estimate_brdf(l.images, l.noisy, l.model, neo, nest, e))
                nest = merlfit::Estimate();
            l.images.digest = digest;
            noisy[g].push_back(std::move(nest));
        }
    shared["rss_after_loo_mb"] = self_peak_rss_mb();
    for (LooRun& l : runs)
        l.images = {};

    // Relit under probe 2: converged basis images (rendered once per count)
    // times the weights, against the held-out material's own column of the
    // default database's; directional light through render_mixture_directional.
    merlfit::ReflectanceMap eval = merlfit::sphere_geometry(cfg.eval_res);
    merlfit::BasisImages y2 = reference_images(
        cfg, *basis, light.probe2, eval, reference_path(cfg, "p2", cfg.eval_res, s0.count));
    std::vector<std::vector<float>> truth_p2, truth_dir;
    {
        merlfit::BasisImages ty2 = s0.count == cfg.base.count
            ? merlfit::BasisImages()
            : reference_images(cfg, *truth_basis, light.probe2, eval,
                reference_path(cfg, "p2", cfg.eval_res, cfg.base.count));
        const merlfit::BasisImages& tref = s0.count == cfg.base.count ? y2 : ty2;
        for (LooRun& l : runs) {
            merlfit::MixtureWeights w = merlfit::material_weights(*truth_basis, l.m);
            truth_p2.push_back(merlfit::rerender(tref, w));
            std::vector<float> rgb;
            require(merlfit::render_mixture_directional(
                        *truth_basis, w, cfg.light_dir, merlfit::kPi, eval, rgb, err, cfg.nthreads),
                "render_mixture_directional (truth)", err);
            truth_dir.push_back(std::move(rgb));
        }
    }
    std::vector<merlfit::BasisImages> y2l;
    for (LooRun& l : runs)
        y2l.push_back(subset_images(y2, l.keep, "without:" + l.name));
    y2 = {};

    // Basis-image error against the converged reference of this (map, count).
    double basis_error = 0;
    if (s0.quality != cfg.ref_quality) {
        merlfit::BasisImages ref
            = reference_images(cfg, *basis, light.probe1, geom, ref_path, &ref_seconds);
        basis_error = relative_rms(images.values, ref.values);
        // Per image (channel c, basis BRDF k): the worst and the median.
        std::vector<double> per;
        for (int c = 0; c < 3; ++c)
            for (std::size_t k = 0; k < images.brdfs; ++k) {
                double e = relative_rms(images.column(c, k), ref.column(c, k), images.pixels);
                if (std::isfinite(e))
                    per.push_back(e);
            }
        shared["basis_error_max"]
            = num(per.empty() ? NAN : *std::max_element(per.begin(), per.end()));
        shared["basis_error_median"] = num(median(per));
    } else {
        shared["basis_error_max"] = 0.0;
        shared["basis_error_median"] = 0.0;
    }
    shared["basis_error"] = num(basis_error);
    shared["is_reference"] = s0.quality == cfg.ref_quality;
    images = {};

    Json results = Json::array();
    for (std::size_t g = 0; g < group.size(); ++g) {
        Json out = shared;
        out["name"] = group[g].name;
        if (g > 0)
            out["render_shared_with"] = s0.name;
        Json per = Json::array();
        std::vector<double> relit, directional, fit, relit_noisy;
        bool all_ok = true;
        for (std::size_t k = 0; k < runs.size(); ++k) {
            const LooRun& l = runs[k];
            const merlfit::Estimate& est = estimates[g][k];
            Json j = {
                {"material", l.name}, {"ok", bool(est_ok[g][k])}, {"seconds", est_seconds[g][k]}};
            if (!est_ok[g][k]) {
                j["error"] = est_errors[g][k];
                all_ok = false;
                relit.push_back(std::numeric_limits<double>::quiet_NaN());
                per.push_back(j);
                continue;
            }
            double e2 = relative_rms(merlfit::rerender(y2l[k], est.weights), truth_p2[k]);
            std::vector<float> rgb;
            double ed = std::numeric_limits<double>::quiet_NaN();
            if (merlfit::render_mixture_directional(*l.basis, est.weights, cfg.light_dir,
                    merlfit::kPi, eval, rgb, err, cfg.nthreads))
                ed = relative_rms(rgb, truth_dir[k]);
            else
                j["directional_error"] = err;
            const merlfit::Estimate& ne = noisy[g][k];
            double en = ne.weights[0].empty()
                ? std::numeric_limits<double>::quiet_NaN()
                : relative_rms(merlfit::rerender(y2l[k], ne.weights), truth_p2[k]);
            j["relit_error"] = num(e2);
            j["directional_relit_error"] = num(ed);
            j["noisy_relit_error"] = num(en);
            relit_noisy.push_back(en);
            j["solve"] = solve_summary(est);
            relit.push_back(e2);
            directional.push_back(ed);
            fit.push_back(est.rmse);
            per.push_back(j);
        }
        out["loo"] = per;
        out["loo_ok"] = all_ok;
        out["loo_median"] = num(median(relit));
        out["loo_directional_median"] = num(median(directional));
        out["loo_noisy_median"] = num(median(relit_noisy));
        out["fit_rmse_median"] = num(median(fit));
        double est_s = median(est_seconds[g]);
        out["estimate_seconds"] = num(est_s);
        out["total_cold"] = num(render_cold + class_cold + est_s);
        out["total_warm"] = num(render_warm + class_warm + est_s);
        results.push_back(out);
    }
    return results;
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
        merlfit::Error perr;
        require(
            merlfit::load_probe(spec, {}, colors, p, perr), "load_probe \"" + spec + "\"", perr);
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
    merlfit::ReflectanceMap geom = merlfit::sphere_geometry(cfg.scaling_map);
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
        // The faster of two runs: other processes share the cores.
        double best = INFINITY;
        for (int rep = 0; rep < 2; ++rep) {
            merlfit::BasisImages img;
            double t = now_seconds();
            require(merlfit::render_basis_images(*basis, p, g, ro, img, err, &st),
                "render_basis_images (probe " + std::to_string(p.width) + ", quality "
                    + std::to_string(q) + ")",
                err);
            best = std::min(best, now_seconds() - t);
        }
        return best;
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
    merlfit::Error perr;
    require(
        merlfit::load_probe(path, {}, colors, probe, perr), "load_probe \"" + path + "\"", perr);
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
