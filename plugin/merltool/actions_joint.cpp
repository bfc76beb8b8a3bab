// merltool joint fit and uncertainty: the maps a --estimate:joint=1 fits
// together (every -i since the last --estimate, each under the probe current
// when it was read), and the sigma channels of -o :uncertainty=1.

#include "commands.h"

#include <merlfit/estimate.h>

#include <OpenImageIO/strutil.h>

namespace merltool {

using OIIO::Strutil::fmt::format;

void remember_input(State& st)
{
    PendingMap m;
    m.image = st.image;
    m.probe = st.probe;
    m.probe_spec = st.probe_spec;
    st.pending.push_back(std::move(m));
    st.probe_unused = false;
}

void remember_probe(State& st)
{
    // A map read before any --probe is lit by the first one after it.
    bool used = false;
    for (PendingMap& m : st.pending)
        if (!m.probe) {
            m.probe = st.probe;
            m.probe_spec = st.probe_spec;
            used = true;
        }
    st.probe_unused = !used;
}

std::vector<FitInput> joint_inputs(State& st, const std::string& command)
{
    if (st.pending.empty())
        throw ToolError(
            ExitCode::Usage, command + ":joint=1", "no map read with -i since the last --estimate");
    if (st.probe_unused)
        throw ToolError(ExitCode::Usage, command + ":joint=1",
            format("--probe \"{}\" lights no map of the joint fit: each map is fitted under the "
                   "probe current when it was read (give --probe before its -i)",
                st.probe_spec));
    std::vector<FitInput> in;
    CurrentImage keep = st.image;
    for (PendingMap& m : st.pending) {
        if (!m.probe)
            throw ToolError(ExitCode::Usage, command + ":joint=1",
                format("map \"{}\" has no probe (set one with --probe before or after its -i)",
                    m.image.name));
        st.image = m.image;
        FitInput f;
        f.name = m.image.name;
        f.map = current_map(st, command);
        f.probe = m.probe;
        f.probe_spec = m.probe_spec;
        in.push_back(std::move(f));
    }
    st.image = std::move(keep);
    return in;
}

namespace {

const merlfit::WeightPosterior& posterior(State& st, const std::string& command)
{
    FitContext& fit = *st.estimate.fit;
    if (!fit.posterior) {
        std::vector<merlfit::JointView> views;
        for (std::size_t v = 0; v < fit.images.size(); ++v)
            views.push_back({fit.images[v].get(), &fit.maps[v], fit.names[v]});
        auto post = std::make_shared<merlfit::WeightPosterior>();
        std::string error;
        StageTimer timer(*st.shared, "uncertainty");
        if (!merlfit::weight_posterior(views, fit.estimate, *fit.model, fit.options, *post, error))
            throw ToolError(ExitCode::Input, command, error);
        fit.posterior = post;
    }
    return *fit.posterior;
}

} // namespace

OIIO::ImageBuf with_sigma_channels(
    State& st, const OIIO::ImageBuf& image, const std::string& command)
{
    const std::string opt = command + ":uncertainty=1";
    const SigmaSource& src = st.image.sigma;
    if (src.kind == SigmaSource::None || !st.image.has_map)
        throw ToolError(ExitCode::Usage, opt,
            format(
                "\"{}\" is not an image of --estimate, --relight or --directional", st.image.name));
    if (!st.estimate.fit)
        throw ToolError(ExitCode::Usage, opt,
            "the current estimate was not fitted in this run (read from a file or --material): "
            "its uncertainty is not known");
    const merlfit::WeightPosterior& post = posterior(st, command);
    const merlfit::ReflectanceMap& geo = st.image.map;
    std::vector<float> sigma;
    std::string error;
    {
        StageTimer timer(*st.shared, "uncertainty");
        bool ok = true;
        if (src.kind == SigmaSource::Fit) {
            sigma = merlfit::pixel_sigma(*st.estimate.fit->images.at(std::size_t(src.view)), post);
        } else if (src.kind == SigmaSource::Relight && src.images) {
            // The images the relight summed: the σ of their pixels at its rows.
            const std::vector<float> disk = merlfit::pixel_sigma(*src.images, post);
            sigma.resize(3 * src.rows.size());
            for (std::size_t i = 0; i < src.rows.size(); ++i)
                for (std::size_t c = 0; c < 3; ++c)
                    sigma[3 * i + c] = disk[3 * std::size_t(src.rows[i]) + c];
        } else if (src.kind == SigmaSource::Relight) {
            ok = merlfit::relit_sigma(*st.estimate.basis, post, *src.probe, geo,
                render_options(st, src.quality), sigma, error);
            st.shared->end_progress();
        } else {
            ok = merlfit::directional_sigma(*st.estimate.basis, post, src.light, src.intensity, geo,
                sigma, error, st.settings.threads);
        }
        if (!ok)
            throw ToolError(ExitCode::Input, command, error);
    }
    OIIO::ImageBuf out;
    if (!merlfit::append_sigma_channels(image, geo, sigma, out, error))
        throw ToolError(ExitCode::Input, command, error);
    out.specmod().attribute("merlfit:uncertainty", float(post.relative_sigma));
    return out;
}

} // namespace merltool
