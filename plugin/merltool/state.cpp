// Shared stage of a merltool run: caches (so a batch renders the basis images of
// one probe and map geometry once), timings, warnings, progress and report.

#include "state.h"

#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/strutil.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <unistd.h>

namespace merltool {

using OIIO::Strutil::fmt::format;

double now_seconds()
{
    using clock = std::chrono::steady_clock;
    return std::chrono::duration<double>(clock::now().time_since_epoch()).count();
}

StageTimer::StageTimer(Shared& shared, std::string name)
    : m_shared(shared)
    , m_name(std::move(name))
    , m_start(now_seconds())
{
}

StageTimer::~StageTimer() { m_shared.add_time(m_name, seconds()); }

double StageTimer::seconds() const { return now_seconds() - m_start; }

Shared::Shared(const Settings& settings)
    : m_colors(std::make_unique<merlfit::ColorContext>(settings.colorconfig))
{
}

template <class T>
std::shared_ptr<Shared::Slot<T>> Shared::slot(
    std::map<std::string, std::shared_ptr<Slot<T>>>& table, const std::string& key)
{
    std::lock_guard<std::mutex> lock(m_mutex);
    auto& s = table[key];
    if (!s)
        s = std::make_shared<Slot<T>>();
    return s;
}

std::shared_ptr<const merlfit::Basis> Shared::basis(const std::string& command,
    const std::string& spec, const std::vector<std::string>& exclude, const Settings& settings)
{
    auto s = slot(m_bases, spec + "\n" + merlfit::join_names(exclude));
    std::lock_guard<std::mutex> lock(s->mutex);
    if (!s->done) {
        StageTimer t(*this, "open basis");
        std::string error;
        auto b = merlfit::Basis::open(spec, exclude, error);
        if (b)
            s->value = b;
        else
            s->failure = ToolError(ExitCode::Input, command,
                error.empty() ? "cannot open basis \"" + spec + "\"" : error);
        s->done = true;
        if (b && settings.verbose)
            std::printf("merltool: basis \"%s\": %zu materials, %zu basis BRDFs, digest %s\n",
                b->source().c_str(), b->materials(), b->brdfs(), b->digest().c_str());
    }
    if (!s->value)
        throw ToolError(s->failure.code, command, s->failure.what());
    return s->value;
}

std::shared_ptr<const merlfit::Probe> Shared::probe(const std::string& command,
    const std::string& spec, const merlfit::ProbeOptions& options, const Settings& settings)
{
    std::string key = format("{}\n{}\n{}\n{}\n{}", spec, int(options.layout), options.colorspace,
        options.rotate_deg, options.exposure_ev);
    auto s = slot(m_probes, key);
    std::lock_guard<std::mutex> lock(s->mutex);
    if (!s->done) {
        StageTimer t(*this, "read probe");
        if (!options.colorspace.empty() && !m_colors->has_space(options.colorspace)) {
            s->failure = ToolError(ExitCode::Input, command,
                format("unknown colour space \"{}\" in config \"{}\"", options.colorspace,
                    m_colors->config_path()));
        } else {
            auto p = std::make_shared<merlfit::Probe>();
            merlfit::Error error;
            if (merlfit::load_probe(spec, options, *m_colors, *p, error)) {
                s->value = p;
                if (settings.verbose)
                    std::printf("merltool: probe \"%s\": %s %dx%d, rotate %g, exposure %g EV\n",
                        spec.c_str(),
                        p->layout == merlfit::ProbeLayout::Angular ? "angular" : "lat-long",
                        p->width, p->height, p->rotate_deg, p->exposure_ev);
            } else {
                s->failure = ToolError(command, error.kind, error.message);
            }
        }
        s->done = true;
    }
    if (!s->value)
        throw ToolError(s->failure.code, command, s->failure.what());
    return s->value;
}

std::shared_ptr<const merlfit::ClassModel> Shared::class_model(
    const std::string& command, const merlfit::Basis& basis, const Settings& settings)
{
    auto s = slot(m_models, basis.digest());
    std::lock_guard<std::mutex> lock(s->mutex);
    if (!s->done) {
        StageTimer t(*this, "class model");
        merlfit::ClassModelOptions opt;
        opt.cache_dir = settings.cache_dir;
        opt.nthreads = settings.threads;
        auto m = std::make_shared<merlfit::ClassModel>();
        std::string error;
        if (merlfit::build_class_model(basis, opt, *m, error))
            s->value = m;
        else
            s->failure = ToolError(ExitCode::Input, command,
                "class model of basis \"" + basis.source() + "\": " + error);
        s->done = true;
        if (s->value && settings.verbose)
            std::printf("merltool: class model: %zu classes over %zu basis BRDFs\n",
                m->classes.size(), basis.brdfs());
    }
    if (!s->value)
        throw ToolError(s->failure.code, command, s->failure.what());
    return s->value;
}

std::shared_ptr<const merlfit::BasisImages> Shared::basis_images(const std::string& command,
    const merlfit::Basis& basis, const merlfit::Probe& probe,
    const merlfit::ReflectanceMap& geometry, int quality, const Settings& settings,
    nlohmann::json* counts)
{
    merlfit::RenderOptions opt;
    opt.quality = quality;
    opt.nthreads = settings.threads;
    opt.cache_dir = settings.cache_dir;
    auto s = slot(m_images, merlfit::basis_images_key(basis, probe, geometry, opt));
    std::lock_guard<std::mutex> lock(s->mutex);
    if (!s->done) {
        StageTimer t(*this, "basis images");
        if (!settings.quiet && settings.render_progress)
            opt.progress
                = [this, &settings](const char* stage, double f) { progress(settings, stage, f); };
        auto images = std::make_shared<merlfit::BasisImages>();
        merlfit::RenderStats stats;
        std::string error;
        bool ok = merlfit::render_basis_images(basis, probe, geometry, opt, *images, error, &stats);
        end_progress();
        if (ok) {
            s->value = images;
            if (counts)
                *counts = {{"pixels", stats.pixels}, {"texels", stats.texels},
                    {"pairs", stats.pairs}, {"bins", stats.bins}, {"env_width", stats.env_width},
                    {"cache_hit", stats.cache_hit}, {"seconds_pairs", stats.seconds_pairs},
                    {"seconds_gather", stats.seconds_gather},
                    {"seconds_product", stats.seconds_product},
                    {"seconds_cache", stats.seconds_cache}};
            if (settings.verbose)
                std::printf("merltool: basis images: %zu BRDFs x %zu pixels, %zu texels "
                            "(env %d wide), %zu pairs, %zu bins%s\n",
                    images->brdfs, images->pixels, stats.texels, stats.env_width, stats.pairs,
                    stats.bins, stats.cache_hit ? ", from cache" : "");
        } else {
            s->failure = ToolError(ExitCode::Input, command, error);
        }
        s->done = true;
    }
    if (!s->value)
        throw ToolError(s->failure.code, command, s->failure.what());
    return s->value;
}

void Shared::add_time(const std::string& name, double seconds)
{
    std::lock_guard<std::mutex> lock(m_mutex);
    for (auto& st : m_stages)
        if (st.name == name) {
            st.calls++;
            st.seconds += seconds;
            return;
        }
    m_stages.push_back({name, 1, seconds});
}

std::vector<Shared::Stage> Shared::stages() const
{
    std::lock_guard<std::mutex> lock(m_mutex);
    return m_stages;
}

void Shared::warn(const Settings& settings, const std::string& command, const std::string& message)
{
    std::lock_guard<std::mutex> lock(m_mutex);
    m_warnings.push_back(command + " : " + message);
    if (!settings.quiet) {
        if (m_progress_shown) {
            std::fprintf(stderr, "\r\033[K");
            m_progress_shown = false;
        }
        std::fprintf(stderr, "merltool WARNING: %s : %s\n", command.c_str(), message.c_str());
    }
}

std::vector<std::string> Shared::warnings() const
{
    std::lock_guard<std::mutex> lock(m_mutex);
    return m_warnings;
}

std::string eta_text(double elapsed, double fraction)
{
    if (fraction <= 0.02 || fraction >= 1.0)
        return format("{:.1f} s", elapsed);
    return format("{:.1f} s, ETA {:.1f} s", elapsed, elapsed * (1.0 - fraction) / fraction);
}

void Shared::progress(const Settings& settings, const char* stage, double fraction)
{
    if (settings.quiet || !m_progress_enabled || !isatty(2))
        return;
    std::lock_guard<std::mutex> lock(m_mutex);
    const double now = now_seconds();
    fraction = std::min(1.0, std::max(0.0, fraction));
    if (stage != m_progress_stage || fraction < m_progress_last / 100.0) {
        m_progress_stage = stage;
        m_progress_start = now;
        m_progress_last = -1;
    }
    // Short stages show nothing; then at most one update per percent.
    const double elapsed = now - m_progress_start;
    int pct = int(std::floor(100.0 * fraction));
    if (elapsed < 1.0 || pct == int(m_progress_last))
        return;
    m_progress_last = pct;
    std::fprintf(
        stderr, "\r\033[Kmerltool: %s %3d%%  %s", stage, pct, eta_text(elapsed, fraction).c_str());
    std::fflush(stderr);
    m_progress_shown = true;
}

void Shared::log_line(const Settings& settings, const std::string& line)
{
    if (settings.quiet || isatty(2))
        return;
    std::lock_guard<std::mutex> lock(m_mutex);
    std::fprintf(stderr, "%s\n", line.c_str());
    std::fflush(stderr);
}

void Shared::end_progress()
{
    std::lock_guard<std::mutex> lock(m_mutex);
    if (m_progress_shown) {
        std::fprintf(stderr, "\r\033[K");
        std::fflush(stderr);
        m_progress_shown = false;
    }
}

void Shared::report_append(const std::string& key, nlohmann::json value)
{
    std::lock_guard<std::mutex> lock(m_mutex);
    m_report[key].push_back(std::move(value));
}

void Shared::report_set(const std::string& key, nlohmann::json value)
{
    std::lock_guard<std::mutex> lock(m_mutex);
    m_report[key] = std::move(value);
}

nlohmann::json Shared::report() const
{
    std::lock_guard<std::mutex> lock(m_mutex);
    return m_report;
}

} // namespace merltool
