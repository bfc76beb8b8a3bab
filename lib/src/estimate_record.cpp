// The fit of --estimate as one call: the solve of one map or the joint solve
// of several, and the record (SPEC §5) an image carrying the estimate stores,
// so every front end writes the same metadata.

#include <merlfit/estimate.h>
#include <merlfit/merlfit.h>

#include <OpenImageIO/strutil.h>

namespace merlfit {

using OIIO::Strutil::fmt::format;

namespace {

EstimateRecord record_of(const Estimate& est, const std::vector<FitMap>& maps, const Basis& basis,
    const std::string& working_space)
{
    EstimateRecord rec;
    rec.weights = est.weights;
    rec.basis_names = basis.names();
    rec.basis_digest = basis.digest();
    rec.method = estimate_method_name(est.method);
    rec.class_name = est.class_index >= 0 ? est.class_name : std::string("none");
    rec.class_index = est.class_index;
    rec.lambda = float(est.lambda);
    rec.rmse = float(est.rmse);
    for (const auto& c : est.candidates)
        rec.candidate_errors.push_back(float(c.error));
    for (double p : est.class_probabilities)
        rec.class_probabilities.push_back(float(p));
    rec.maps = int(maps.size());
    for (const FitMap& m : maps) {
        rec.probes.push_back(m.probe_key);
        rec.map_names.push_back(m.name);
    }
    const FitMap& last = maps.back();
    rec.probe = last.probe_key;
    rec.probe_rotate = float(last.probe->rotate_deg);
    rec.probe_digest = probe_digest(*last.probe);
    rec.working_space = working_space;
    rec.version = version();
    return rec;
}

} // namespace

bool fit_estimate(const std::vector<FitMap>& maps, bool joint, const Basis& basis,
    const ClassModel& model, const EstimateOptions& options, const std::string& working_space,
    FitResult& result, Error& error)
{
    if (maps.empty() || (!joint && maps.size() != 1)) {
        error = {ErrorKind::Usage,
            format("fit_estimate: {} maps for a{} fit", maps.size(), joint ? " joint" : " single")};
        return false;
    }
    for (const FitMap& m : maps)
        if (!m.images || !m.map || !m.probe) {
            error = {ErrorKind::Usage,
                format("fit_estimate: map \"{}\" lacks its images, values or probe", m.name)};
            return false;
        }
    std::vector<JointView> views;
    for (const FitMap& m : maps)
        views.push_back({m.images, m.map, m.name});
    FitResult out;
    Estimate& est = out.estimate;
    if (joint) {
        if (!estimate_brdf_joint(views, model, options, est, error))
            return false;
        if (!view_weights(views, out.map_weights, error))
            return false;
        out.map_rmse = view_rmse(views, est.weights);
    } else if (!estimate_brdf(*maps[0].images, *maps[0].map, model, options, est, error)) {
        error.message
            = format("\"{}\" under \"{}\": {}", maps[0].name, maps[0].probe_key, error.message);
        return false;
    }
    out.record = record_of(est, maps, basis, working_space);
    out.record.map_weights.assign(out.map_weights.begin(), out.map_weights.end());
    out.record.map_rmse.assign(out.map_rmse.begin(), out.map_rmse.end());
    result = std::move(out);
    return true;
}

} // namespace merlfit
