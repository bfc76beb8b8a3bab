// merltool light and material commands: --probe, --estimate, --relight,
// --directional, --render. Each does only the work its output needs: a render
// or a relight builds no basis images, only --estimate:method=classes builds
// the class model.

#include "commands.h"
#include "order.h"

#include <merlfit/merl.h>

#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <filesystem>

namespace merltool {

using OIIO::Strutil::fmt::format;
namespace fs = std::filesystem;

namespace {

int quality_of(const State& st, const Invocation& inv)
{
    int q = inv.mods.get_int("quality", st.settings.quality, inv.name());
    if (q < 0 || q > merlfit::kMaxQuality)
        throw ToolError(ExitCode::Usage, inv.name(),
            format(":quality={} is outside 0..{}", q, merlfit::kMaxQuality));
    return q;
}

const merlfit::Probe& need_probe(const State& st, const std::string& command)
{
    if (!st.probe)
        throw ToolError(ExitCode::Usage, command,
            "no current probe (set one with --probe FILE or --probe builtin:NAME)");
    return *st.probe;
}

const CurrentEstimate& need_estimate(const State& st, const std::string& command)
{
    if (!st.estimate.valid)
        throw ToolError(ExitCode::Usage, command,
            "no current estimate (run --estimate, or -i an image carrying one)");
    return st.estimate;
}

nlohmann::json candidate_json(const merlfit::Candidate& c, bool chosen)
{
    nlohmann::json channels = nlohmann::json::array();
    const char* names[3] = {"R", "G", "B"};
    for (int k = 0; k < 3; ++k)
        channels.push_back({{"channel", names[k]}, {"lambda", c.channel[k].lambda},
            {"condition", c.channel[k].condition}, {"path", c.channel[k].path},
            {"residual", c.channel[k].residual}});
    return {{"class_index", c.class_index}, {"class", c.class_name}, {"error", c.error},
        {"residual_term", c.residual_term}, {"prior_term", c.prior_term}, {"chosen", chosen},
        {"channels", channels}};
}

// The colour space of the current estimate's weights when it is not this
// config's working space (empty when it is): relighting then runs in it and
// converts the pixels. Refused when the config does not define that space.
std::string estimate_space(const State& st, const std::string& command)
{
    const merlfit::ColorContext& colors = st.shared->colors();
    const std::string& fitted = st.estimate.record.working_space;
    if (fitted.empty() || colors.canonical_space(fitted) == colors.working_space())
        return {};
    std::string cs = colors.canonical_space(fitted);
    if (cs.empty())
        throw ToolError(ExitCode::Input, command,
            format("the estimate of \"{}\" was fitted in working space \"{}\", which config "
                   "\"{}\" (working space \"{}\") does not define; relight it under a config "
                   "that does",
                st.image.name, fitted, colors.config_path(), colors.working_space()));
    return cs;
}

// RGB triples converted between two colour spaces of the config.
void convert_triples(const State& st, std::vector<float>& rgb, const std::string& from,
    const std::string& to, const std::string& command)
{
    const std::size_t n = rgb.size() / 3;
    if (n == 0)
        return;
    OIIO::ImageBuf buf(OIIO::ImageSpec(int(n), 1, 3, OIIO::TypeDesc::FLOAT), rgb.data());
    OIIO::ImageBuf tmp;
    tmp.copy(buf);
    std::string error;
    if (!st.shared->colors().convert(tmp, from, to, error))
        throw ToolError(ExitCode::Input, command, error);
    tmp.get_pixels(OIIO::ROI(0, int(n), 0, 1, 0, 1, 0, 3), OIIO::TypeDesc::FLOAT, rgb.data());
}

// The probe in the estimate's colour space `space`: its weights describe
// channels of that space, so it is relit in it (said in a warning).
std::shared_ptr<const merlfit::Probe> probe_in_space(
    State& st, const merlfit::Probe& probe, const std::string& space, const std::string& command)
{
    const std::string& working = st.shared->colors().working_space();
    auto converted = std::make_shared<merlfit::Probe>(probe);
    convert_triples(st, converted->rgb, working, space, command);
    for (float& v : converted->rgb)
        v = std::max(v, 0.0f);
    st.shared->warn(st.settings, command,
        format("the estimate of \"{}\" was fitted in \"{}\": relit in it, pixels converted to "
               "the working space \"{}\"",
            st.image.name, space, working));
    return converted;
}

void relit_metadata(State& st, const std::string& lighting)
{
    st.image.buf.specmod().attribute("merlfit:lighting", lighting);
}

} // namespace

merlfit::ProbeOptions probe_options(const Invocation& inv)
{
    merlfit::ProbeOptions o;
    std::string layout = inv.mods.get("layout");
    if (layout == "latlong" || layout == "lat-long")
        o.layout = merlfit::ProbeLayout::LatLong;
    else if (layout == "angular")
        o.layout = merlfit::ProbeLayout::Angular;
    else if (!layout.empty() && layout != "auto")
        throw ToolError(ExitCode::Usage, inv.name(),
            ":layout=" + layout + " is not one of latlong, angular, auto");
    o.colorspace = inv.mods.get("colorspace");
    o.rotate_deg = inv.mods.get_double("rotate", 0.0, inv.name());
    o.exposure_ev = inv.mods.get_double("exposure", 0.0, inv.name());
    return o;
}

merlfit::RenderOptions render_options(State& st, int quality)
{
    merlfit::RenderOptions opt;
    opt.quality = quality;
    opt.nthreads = st.settings.threads;
    opt.cache_dir = st.settings.cache_dir;
    if (!st.settings.quiet && st.settings.render_progress) {
        Shared* shared = st.shared;
        Settings settings = st.settings;
        opt.progress = [shared, settings](
                           const char* stage, double f) { shared->progress(settings, stage, f); };
    }
    return opt;
}

std::shared_ptr<const merlfit::Basis> estimate_basis(State& st, const std::string& command)
{
    const CurrentEstimate& est = need_estimate(st, command);
    if (est.basis)
        return est.basis;
    auto basis
        = st.shared->basis(command, st.settings.basis_spec, st.settings.exclude, st.settings);
    std::string error;
    if (!merlfit::check_record_basis(est.record, *basis, error))
        throw ToolError(
            ExitCode::Input, command, format("estimate of \"{}\": {}", st.image.name, error));
    st.estimate.basis = basis;
    return basis;
}

// The light of --directional: unit direction toward it and intensity.
merlfit::Vec3 directional_light(const Invocation& inv, double& intensity)
{
    const std::string cmd = inv.name();
    std::vector<std::string> parts = OIIO::Strutil::splits(inv.args.at(0), ",");
    merlfit::Vec3 d;
    double v[3];
    bool ok = parts.size() == 3;
    for (int k = 0; ok && k < 3; ++k)
        ok = parse_double(OIIO::Strutil::strip(parts[k]), v[k]);
    if (!ok)
        throw ToolError(ExitCode::Usage, cmd,
            "\"" + inv.args.at(0) + "\" is not a direction X,Y,Z (three numbers)");
    // Scaled by the largest component first, so 1e-300 or 1e30 components
    // give their direction instead of underflowing or overflowing the length.
    const double big = std::max({std::fabs(v[0]), std::fabs(v[1]), std::fabs(v[2])});
    if (big > FLT_MAX)
        throw ToolError(ExitCode::Usage, cmd,
            "\"" + inv.args.at(0) + "\": a component is beyond float range (3.4e38)");
    if (!(big > 0))
        throw ToolError(ExitCode::Usage, cmd, "the direction toward the light is zero");
    d = merlfit::normalize(merlfit::Vec3{v[0] / big, v[1] / big, v[2] / big});
    intensity = inv.mods.get_double("intensity", merlfit::kPi, cmd);
    if (!(intensity >= 0 && intensity <= FLT_MAX))
        throw ToolError(ExitCode::Usage, cmd,
            format(":intensity={} must be >= 0 and at most 3.4e38", intensity));
    return d;
}

// Options of --estimate, checked as the Python module checks them.
merlfit::EstimateOptions estimate_options(const Invocation& inv)
{
    merlfit::EstimateOptions opt;
    const double noise = inv.mods.has("noise") ? inv.mods.get_double("noise", 0, inv.name())
                                               : std::nan(""); // else estimated from the map
    std::string error;
    if (!merlfit::estimate_options_from(
            inv.mods.get("method", "classes"), inv.mods.get("lambda"), noise, opt, error))
        throw ToolError(ExitCode::Usage, inv.name(), ":" + error);
    return opt;
}

void cmd_probe(State& st, const Invocation& inv)
{
    merlfit::ProbeOptions o = probe_options(inv);
    const std::string spec = expand_pattern(inv.args.at(0), st.item); // per map in a batch
    st.probe = st.shared->probe(inv.name(), spec, o, st.settings);
    st.probe_spec = merlfit::probe_key(spec, o);
    remember_probe(st);
}

namespace {

// The maps of --estimate: the current map, or those of a joint fit.
std::vector<FitInput> fit_inputs(State& st, const std::string& cmd, bool joint)
{
    if (joint)
        return joint_inputs(st, cmd);
    FitInput f;
    f.name = st.image.name;
    f.map = current_map(st, cmd);
    need_probe(st, cmd);
    f.probe = st.probe;
    f.probe_spec = st.probe_spec;
    return {std::move(f)};
}

// The maps of a fit with their basis images (kept in `fit` for -o :uncertainty=1).
std::vector<merlfit::FitMap> fit_maps(State& st, const std::string& cmd,
    const merlfit::Basis& basis, const std::vector<FitInput>& inputs, int quality, FitContext& fit,
    nlohmann::json& counts)
{
    for (const FitInput& f : inputs) {
        fit.images.push_back(
            st.shared->basis_images(cmd, basis, *f.probe, f.map, quality, st.settings, &counts));
        fit.maps.push_back(f.map);
        fit.names.push_back(f.name);
    }
    std::vector<merlfit::FitMap> maps;
    for (std::size_t v = 0; v < inputs.size(); ++v)
        maps.push_back({fit.images[v].get(), &fit.maps[v], fit.names[v], inputs[v].probe.get(),
            inputs[v].probe_spec});
    return maps;
}

// The -v lines of a fit: the choice and every candidate.
void print_fit(const std::string& input, const merlfit::FitResult& fit)
{
    const merlfit::Estimate& est = fit.estimate;
    const merlfit::EstimateRecord& rec = fit.record;
    std::printf("merltool: --estimate \"%s\": method %s, class %s (%d), lambda %g, relative rmse "
                "%.4g\n",
        input.c_str(), rec.method.c_str(), rec.class_name.c_str(), rec.class_index, est.lambda,
        est.rmse);
    for (std::size_t j = 0; j < est.candidates.size(); ++j) {
        const auto& c = est.candidates[j];
        std::printf("merltool:   candidate %d %-16s error %.6g (residual %.6g, prior %.6g), p "
                    "%.3g%s\n",
            c.class_index, c.class_name.c_str(), c.error, c.residual_term, c.prior_term,
            j < est.class_probabilities.size() ? est.class_probabilities[j] : 0.0,
            c.class_index == est.class_index ? "  <- chosen" : "");
    }
}

// The --json entry and the -v lines of a fit.
void report_fit(State& st, const merlfit::FitResult& fit, const std::vector<FitInput>& inputs,
    const merlfit::Basis& basis, const nlohmann::json& settings, const nlohmann::json& counts)
{
    const merlfit::Estimate& est = fit.estimate;
    const merlfit::EstimateRecord& rec = fit.record;
    const bool joint = !fit.map_weights.empty();
    nlohmann::json cands = nlohmann::json::array();
    for (std::size_t j = 0; j < est.candidates.size(); ++j) {
        nlohmann::json cj
            = candidate_json(est.candidates[j], est.candidates[j].class_index == est.class_index);
        if (j < est.class_probabilities.size())
            cj["probability"] = est.class_probabilities[j];
        cands.push_back(cj);
    }
    nlohmann::json maps = nlohmann::json::array();
    for (std::size_t v = 0; v < inputs.size(); ++v) {
        nlohmann::json m = {{"input", inputs[v].name}, {"probe", inputs[v].probe_spec}};
        if (joint) {
            m["weight"] = fit.map_weights.at(v);
            m["rmse"] = fit.map_rmse.at(v);
        }
        maps.push_back(m);
    }
    const std::string input = joint ? format("{} maps", inputs.size()) : inputs[0].name;
    nlohmann::json entry = {{"input", input}, {"probe", rec.probe}, {"method", rec.method},
        {"class", rec.class_name}, {"class_index", rec.class_index}, {"lambda", est.lambda},
        {"noise", est.noise}, {"rmse", est.rmse}, {"seconds", est.seconds},
        {"seconds_gram", est.seconds_gram}, {"joint", joint},
        {"maps", maps}, {"class_probabilities", est.class_probabilities},
        {"basis",
            {{"source", basis.source()}, {"materials", basis.materials()}, {"brdfs", basis.brdfs()},
                {"digest", basis.digest()}}},
        {"counts", counts}, {"candidates", cands}, {"warnings", est.warnings}};
    entry.update(settings);
    st.shared->report_append("estimates", std::move(entry));
    if (st.settings.verbose)
        print_fit(input, fit);
}

} // namespace

void cmd_estimate(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    const bool joint = inv.mods.get_int("joint", 0, cmd) != 0;
    std::vector<FitInput> inputs = fit_inputs(st, cmd, joint);
    merlfit::EstimateOptions opt = estimate_options(inv);
    opt.nthreads = st.settings.threads;
    opt.cache_dir = st.settings.cache_dir; // the Gram matrices too, not only the images
    const int quality = quality_of(st, inv);
    auto basis = st.shared->basis(cmd, st.settings.basis_spec, st.settings.exclude, st.settings);
    auto fit = std::make_shared<FitContext>();
    fit->model = opt.method == merlfit::EstimateMethod::Classes
        ? st.shared->class_model(cmd, *basis, st.settings)
        : std::make_shared<merlfit::ClassModel>();
    fit->options = opt;
    nlohmann::json counts = nlohmann::json::object();
    std::vector<merlfit::FitMap> maps = fit_maps(st, cmd, *basis, inputs, quality, *fit, counts);
    merlfit::FitResult result;
    merlfit::Error error;
    {
        StageTimer timer(*st.shared, "estimate");
        if (!merlfit::fit_estimate(maps, joint, *basis, *fit->model, opt,
                st.shared->colors().working_space(), result, error))
            throw ToolError(cmd, error.kind, error.message);
    }
    const std::string input = joint ? format("{} maps", inputs.size()) : inputs[0].name;
    for (const auto& w : result.estimate.warnings)
        st.shared->warn(st.settings, cmd, format("\"{}\": {}", input, w));
    fit->estimate = result.estimate;
    st.estimate = {true, result.record, basis, fit};
    st.pending.clear();
    st.probe_unused = false;
    // The current image: the re-rendering of the last map under its probe.
    set_rendered_image(st, "estimate of " + inputs.back().name, inputs.back().map,
        result.estimate.rerendered, true);
    st.image.sigma.kind = SigmaSource::Fit;
    st.image.sigma.view = int(inputs.size()) - 1;
    relit_metadata(st, inputs.back().probe_spec);
    report_fit(st, result, inputs, *basis,
        {{"lambda_rule", opt.lambda_auto ? "auto" : (std::isnan(opt.lambda) ? "default" : "given")},
            {"quality", quality}},
        counts);
}

namespace {

/// A batch of at least this many maps relights each map under a probe named
/// without a per-map token as the weighted sum of that probe's basis images
/// over the whole disk of the map's width: they are rendered (or read from the
/// cache) once, and each map then costs a few milliseconds instead of a render
/// of its mixture. The choice follows the command line alone, never what the
/// cache holds, so a map relights the same on every machine of a farm.
constexpr int kBatchMapsForImages = 8;
/// …and when those images take at most this many bytes (46 MB for 300 BRDFs
/// at 128²; a 512² map would need 741 MB): larger maps render their mixtures,
/// which hold one table of the bins instead. A fixed size, not the memory of
/// the machine, so that the choice is the same everywhere.
constexpr std::size_t kMaxBatchImagesBytes = std::size_t(512) << 20;

/// The basis images a batch relights from (kBatchMapsForImages), and in `rows`
/// where the pixels of `geometry` lie among theirs; null when the relight
/// renders its mixture.
std::shared_ptr<const merlfit::BasisImages> batch_relight_images(State& st, const Invocation& inv,
    const merlfit::Basis& basis, const merlfit::Probe& probe,
    const merlfit::ReflectanceMap& geometry, int quality, std::vector<uint32_t>& rows)
{
    if (!st.item.active || st.item.count < kBatchMapsForImages
        || has_pattern_token(inv.args.at(0)) || geometry.pixels.empty())
        return nullptr;
    const merlfit::ReflectanceMap disk = merlfit::sphere_geometry(geometry.width);
    if (3 * basis.brdfs() * disk.pixels.size() * sizeof(float) > kMaxBatchImagesBytes)
        return nullptr;
    rows.clear();
    for (uint32_t p : geometry.pixels) { // the disk's pixels are in increasing order
        const auto at = std::lower_bound(disk.pixels.begin(), disk.pixels.end(), p);
        if (at == disk.pixels.end() || *at != p)
            return nullptr; // not a pixel of the disk: render the mixture
        rows.push_back(uint32_t(at - disk.pixels.begin()));
    }
    return st.shared->basis_images(inv.name(), basis, probe, disk, quality, st.settings, nullptr);
}

} // namespace

void cmd_relight(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    need_estimate(st, cmd);
    auto basis = estimate_basis(st, cmd);
    merlfit::ProbeOptions o = probe_options(inv);
    const std::string spec = expand_pattern(inv.args.at(0), st.item); // per map in a batch
    auto probe = st.shared->probe(cmd, spec, o, st.settings);
    const std::string key = merlfit::probe_key(spec, o);
    merlfit::ReflectanceMap geometry = render_geometry(st, cmd);
    const int quality = quality_of(st, inv);
    const std::string space = estimate_space(st, cmd);
    const std::string& working = st.shared->colors().working_space();
    if (!space.empty())
        probe = probe_in_space(st, *probe, space, cmd);
    std::vector<float> rgb;
    std::string error;
    merlfit::RenderStats stats;
    std::vector<uint32_t> rows;
    const auto images = batch_relight_images(st, inv, *basis, *probe, geometry, quality, rows);
    {
        StageTimer timer(*st.shared, "relight");
        if (images) {
            rgb = merlfit::rerender(*images, st.estimate.record.weights, rows);
            stats.pixels = geometry.size();
        } else {
            merlfit::RenderOptions options = render_options(st, quality);
            // Each map of a batch has weights of its own, fitted there: their
            // table would only fill the cache (17.5 MB per map).
            options.store_mixture_table = !(st.item.active && st.estimate.fit);
            if (!merlfit::render_mixture(*basis, st.estimate.record.weights, *probe, geometry,
                    options, rgb, error, &stats)) {
                st.shared->end_progress();
                throw ToolError(ExitCode::Input, cmd, error);
            }
            st.shared->end_progress();
        }
    }
    if (!space.empty())
        convert_triples(st, rgb, space, working, cmd);
    std::string from = st.image.name;
    set_rendered_image(st, "relight of " + from + " under " + key, geometry, std::move(rgb), true);
    st.image.sigma.kind = SigmaSource::Relight;
    st.image.sigma.probe = probe;
    st.image.sigma.quality = quality;
    st.image.sigma.images = images;
    st.image.sigma.rows = std::move(rows);
    relit_metadata(st, key);
    st.shared->report_append("relights",
        {{"image", from}, {"probe", key}, {"resolution", geometry.width}, {"pixels", stats.pixels},
            {"texels", stats.texels}, {"env_width", stats.env_width}, {"quality", quality},
            {"cache_hit", stats.cache_hit}, {"basis_images", images != nullptr}});
    if (st.settings.verbose)
        std::printf(
            "merltool: --relight \"%s\": %dx%d\n", key.c_str(), geometry.width, geometry.width);
}

void cmd_directional(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    need_estimate(st, cmd);
    double intensity = 0;
    const merlfit::Vec3 d = directional_light(inv, intensity);
    auto basis = estimate_basis(st, cmd);
    merlfit::ReflectanceMap geometry = render_geometry(st, cmd);
    std::vector<float> rgb;
    std::string error;
    {
        StageTimer timer(*st.shared, "directional");
        if (!merlfit::render_mixture_directional(*basis, st.estimate.record.weights, d, intensity,
                geometry, rgb, error, st.settings.threads))
            throw ToolError(ExitCode::Input, cmd, error);
    }
    // A white light in the estimate's space, pixels converted to the working space.
    const std::string space = estimate_space(st, cmd);
    if (!space.empty())
        convert_triples(st, rgb, space, st.shared->colors().working_space(), cmd);
    std::string light = format("directional {},{},{} intensity {}", d.x, d.y, d.z, intensity);
    set_rendered_image(st, light, geometry, std::move(rgb), true);
    st.image.sigma.kind = SigmaSource::Directional;
    st.image.sigma.light = d;
    st.image.sigma.intensity = intensity;
    relit_metadata(st, light);
    if (st.settings.verbose)
        std::printf(
            "merltool: --directional %s: %dx%d\n", light.c_str(), geometry.width, geometry.width);
}

bool render_reads_file(const std::string& what)
{
    std::error_code ec; // a link loop or an over-long name is a file path too
    return fs::exists(what, ec) || ec
        || OIIO::Strutil::ends_with(OIIO::Strutil::lower(what), ".binary");
}

namespace {

// The weights that make `what` (a MERL file, else a material of --basis) and
// the basis they refer to.
void render_source(State& st, const std::string& cmd, const std::string& what, PendingRender& r)
{
    StageTimer timer(*st.shared, "load material");
    std::string error;
    if (render_reads_file(what)) {
        merlfit::MerlTable table;
        if (!merlfit::read_merl(what, table, error))
            throw ToolError(ExitCode::Input, cmd, error);
        if (table.missing == 3 * merlfit::kMerlBins)
            throw ToolError(ExitCode::Input, cmd,
                format(
                    "\"{}\": every bin is missing (all values negative): nothing to render", what));
        r.material = table.name.empty() ? fs::path(what).stem().string() : table.name;
        std::vector<merlfit::MerlTable> tables;
        tables.push_back(std::move(table));
        r.basis = merlfit::Basis::from_tables(std::move(tables));
        r.weights = merlfit::material_weights(*r.basis, 0);
        return;
    }
    // A material of the current --basis by name (exclusions ignored, so a
    // held-out material can still be rendered).
    r.basis = st.shared->basis(cmd, st.settings.basis_spec, {}, st.settings);
    const auto& names = r.basis->names();
    auto it = std::find(names.begin(), names.end(), what);
    if (it == names.end()) {
        std::vector<std::string> some(
            names.begin(), names.begin() + std::min<std::size_t>(names.size(), 24));
        throw ToolError(ExitCode::Input, cmd,
            format("\"{}\" is neither a file nor a material of basis \"{}\" (materials: {}{})",
                what, r.basis->source(), merlfit::join_names(some),
                names.size() > some.size() ? ",..." : ""));
    }
    r.material = what;
    r.weights = merlfit::material_weights(*r.basis, std::size_t(it - names.begin()));
}

} // namespace

// The material is read now (a bad file fails here); the image is rendered
// when a later command first needs it (realize_image), so that a later
// --resolution or --quality applies to it (SPEC §7).
void cmd_render(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    need_probe(st, cmd);
    auto r = std::make_shared<PendingRender>();
    r->command = cmd;
    r->probe = st.probe;
    r->probe_spec = st.probe_spec;
    r->quality = inv.mods.has("quality") ? quality_of(st, inv) : -1;
    render_source(st, cmd, inv.args.at(0), *r);
    if (st.image.pending) {
        r->base = st.image.pending->base;
        r->history = st.image.pending->history;
    } else if (st.image.valid) {
        r->base = std::make_shared<merlfit::ReflectanceMap>(render_geometry(st, cmd));
        r->history = st.image.buf.spec().get_string_attribute("Exif:ImageHistory");
    }
    CurrentImage img;
    img.valid = true;
    img.name = r->material;
    img.pending = std::move(r);
    st.image = std::move(img);
}

void realize_image(State& st)
{
    if (!st.image.pending)
        return;
    const std::shared_ptr<const PendingRender> r = std::move(st.image.pending);
    const std::string& cmd = r->command;
    const int quality = r->quality >= 0 ? r->quality : st.settings.quality;
    const merlfit::ReflectanceMap geometry = st.settings.resolution > 0
        ? merlfit::sphere_geometry(st.settings.resolution)
        : (r->base ? *r->base : merlfit::sphere_geometry(128));
    std::vector<float> rgb;
    std::string error;
    merlfit::RenderStats stats;
    {
        StageTimer timer(*st.shared, "render");
        bool ok = merlfit::render_mixture(*r->basis, r->weights, *r->probe, geometry,
            render_options(st, quality), rgb, error, &stats);
        st.shared->end_progress();
        if (!ok)
            throw ToolError(ExitCode::Input, cmd, error);
    }
    set_rendered_image(st, r->material, geometry, std::move(rgb), false);
    OIIO::ImageSpec& spec = st.image.buf.specmod();
    if (!r->history.empty())
        spec.attribute("Exif:ImageHistory", r->history);
    spec.attribute("merlfit:material", r->material);
    spec.attribute("merlfit:probe", r->probe_spec);
    spec.attribute("merlfit:probe_rotate", float(r->probe->rotate_deg));
    spec.attribute("merlfit:probe_digest", merlfit::probe_digest(*r->probe));
    relit_metadata(st, r->probe_spec);
    st.shared->report_append("renders",
        {{"material", r->material}, {"probe", r->probe_spec}, {"resolution", geometry.width},
            {"pixels", stats.pixels}, {"texels", stats.texels}, {"env_width", stats.env_width},
            {"quality", quality}});
    if (st.settings.verbose)
        std::printf("merltool: --render \"%s\" under \"%s\": %dx%d\n", r->material.c_str(),
            r->probe_spec.c_str(), geometry.width, geometry.width);
}

void cmd_material(State& st, const Invocation& inv)
{
    const std::string cmd = inv.name();
    const std::string& name = inv.args.at(0);
    auto basis = st.shared->basis(cmd, st.settings.basis_spec, st.settings.exclude, st.settings);
    const auto& names = basis->names();
    auto it = std::find(names.begin(), names.end(), name);
    if (it == names.end())
        throw ToolError(ExitCode::Input, cmd,
            format("no material \"{}\" in basis \"{}\" ({} materials{})", name, basis->source(),
                names.size(), st.settings.exclude.empty() ? "" : ", after --exclude"));
    merlfit::EstimateRecord rec;
    rec.weights = merlfit::material_weights(*basis, std::size_t(it - names.begin()));
    rec.basis_names = names;
    rec.basis_digest = basis->digest();
    rec.class_name = "none";
    rec.method = "material:" + name;
    rec.probe = "none";
    rec.working_space = st.shared->colors().working_space();
    rec.version = merlfit::version();
    st.estimate.valid = true;
    st.estimate.record = std::move(rec);
    st.estimate.basis = basis;
    st.estimate.fit.reset();
}

void check_probe(const Invocation& inv, const OrderCheck& order)
{
    order.check_space(inv, probe_options(inv).colorspace);
}

void check_relight(const Invocation& inv, const OrderCheck& order)
{
    check_probe(inv, order);
    quality_of(State(), inv);
}

void check_render(const Invocation& inv, const OrderCheck&) { quality_of(State(), inv); }

void check_estimate(const Invocation& inv, const OrderCheck&)
{
    const std::string n = inv.name();
    quality_of(State(), inv);
    estimate_options(inv);
    const int joint = inv.mods.get_int("joint", 0, n);
    if (joint != 0 && joint != 1)
        throw ToolError(ExitCode::Usage, n, format(":joint={} is not 0 or 1", joint));
}

void check_directional(const Invocation& inv, const OrderCheck&)
{
    double intensity = 0;
    directional_light(inv, intensity);
}

} // namespace merltool
