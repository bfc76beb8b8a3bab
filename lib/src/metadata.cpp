// The estimate metadata of SPEC §5 in an OIIO::ImageSpec, both directions.

#include <merlfit/estimate.h>
#include <merlfit/merlfit.h>

#include <OpenImageIO/strutil.h>

#include <cmath>

namespace merlfit {

namespace {

const char* const kChannelKeys[3] = {"merlfit:weights:R", "merlfit:weights:G", "merlfit:weights:B"};

void put_floats(OIIO::ImageSpec& spec, const char* key, const std::vector<float>& v)
{
    if (v.empty()) {
        spec.erase_attribute(key);
        return;
    }
    spec.attribute(key, OIIO::TypeDesc(OIIO::TypeDesc::FLOAT, int(v.size())), v.data());
}

// A float array (or a single float) attribute; false when absent or not float.
bool get_floats(
    const OIIO::ImageSpec& spec, const char* key, std::vector<float>& v, std::string& error)
{
    const OIIO::ParamValue* p = spec.find_attribute(key);
    if (!p) {
        error = OIIO::Strutil::fmt::format("read_estimate_metadata: missing key {}", key);
        return false;
    }
    OIIO::TypeDesc t = p->type();
    // OpenEXR gives 2 and 3 floats back as float2 / float3 (vec aggregates).
    if (t.basetype != OIIO::TypeDesc::FLOAT || t.aggregate > OIIO::TypeDesc::VEC4) {
        error = OIIO::Strutil::fmt::format(
            "read_estimate_metadata: key {} has type {}, expected float[]", key, t.c_str());
        return false;
    }
    std::size_t n = std::size_t(p->nvalues()) * t.basevalues();
    const float* data = static_cast<const float*>(p->data());
    v.assign(data, data + n);
    return true;
}

bool get_string(const OIIO::ImageSpec& spec, const char* key, std::string& s, std::string& error)
{
    const OIIO::ParamValue* p = spec.find_attribute(key, OIIO::TypeString);
    if (!p) {
        error = OIIO::Strutil::fmt::format("read_estimate_metadata: missing string key {}", key);
        return false;
    }
    s = p->get_string();
    return true;
}

bool get_float(const OIIO::ImageSpec& spec, const char* key, float& f, std::string& error)
{
    std::vector<float> v;
    if (!get_floats(spec, key, v, error))
        return false;
    if (v.size() != 1) {
        error = OIIO::Strutil::fmt::format("read_estimate_metadata: key {} holds {} values, "
                                           "expected 1",
            key, v.size());
        return false;
    }
    f = v[0];
    return true;
}

} // namespace

void write_estimate_metadata(OIIO::ImageSpec& spec, const EstimateRecord& record)
{
    for (int c = 0; c < 3; ++c)
        put_floats(spec, kChannelKeys[c], record.weights[c]);
    spec.attribute("merlfit:basis", join_names(record.basis_names));
    spec.attribute("merlfit:basis_digest", record.basis_digest);
    spec.attribute("merlfit:class", record.class_name.empty() ? "none" : record.class_name);
    spec.attribute("merlfit:class_index", record.class_index);
    spec.attribute("merlfit:method", record.method);
    spec.attribute("merlfit:lambda", record.lambda);
    spec.attribute("merlfit:rmse", record.rmse);
    put_floats(spec, "merlfit:candidate_errors", record.candidate_errors);
    put_floats(spec, "merlfit:class_probabilities", record.class_probabilities);
    if (record.maps > 0) {
        spec.attribute("merlfit:maps", record.maps);
        spec.attribute("merlfit:probes", join_names(record.probes));
        spec.attribute("merlfit:map_names", join_names(record.map_names));
    } else {
        for (const char* k : {"merlfit:maps", "merlfit:probes", "merlfit:map_names"})
            spec.erase_attribute(k);
    }
    put_floats(spec, "merlfit:map_weights", record.map_weights);
    put_floats(spec, "merlfit:map_rmse", record.map_rmse);
    if (record.uncertainty >= 0)
        spec.attribute("merlfit:uncertainty", record.uncertainty);
    else
        spec.erase_attribute("merlfit:uncertainty");
    spec.attribute("merlfit:probe", record.probe);
    spec.attribute("merlfit:probe_rotate", record.probe_rotate);
    if (!record.probe_digest.empty())
        spec.attribute("merlfit:probe_digest", record.probe_digest);
    spec.attribute("merlfit:working_space", record.working_space);
    spec.attribute("merlfit:version", record.version.empty() ? version() : record.version);
}

bool has_estimate_metadata(const OIIO::ImageSpec& spec)
{
    return spec.find_attribute(kChannelKeys[0]) != nullptr;
}

bool read_estimate_metadata(const OIIO::ImageSpec& spec, EstimateRecord& record, std::string& error)
{
    EstimateRecord r;
    std::string names;
    if (!get_string(spec, "merlfit:basis", names, error))
        return false;
    r.basis_names = split_names(names);
    if (r.basis_names.empty()) {
        error = "read_estimate_metadata: merlfit:basis names no material";
        return false;
    }
    const std::size_t want = 3 * r.basis_names.size();
    for (int c = 0; c < 3; ++c) {
        if (!get_floats(spec, kChannelKeys[c], r.weights[c], error))
            return false;
        if (r.weights[c].size() != want) {
            error = OIIO::Strutil::fmt::format(
                "read_estimate_metadata: {} holds {} weights, but merlfit:basis names {} "
                "materials ({} basis BRDFs)",
                kChannelKeys[c], r.weights[c].size(), r.basis_names.size(), want);
            return false;
        }
        for (std::size_t k = 0; k < want; ++k) {
            if (!std::isfinite(r.weights[c][k])) {
                error = OIIO::Strutil::fmt::format(
                    "read_estimate_metadata: {}[{}] = {} is not finite", kChannelKeys[c], k,
                    r.weights[c][k]);
                return false;
            }
        }
    }
    if (!get_string(spec, "merlfit:basis_digest", r.basis_digest, error)
        || !get_string(spec, "merlfit:class", r.class_name, error)
        || !get_float(spec, "merlfit:lambda", r.lambda, error)
        || !get_float(spec, "merlfit:rmse", r.rmse, error)
        || !get_string(spec, "merlfit:probe", r.probe, error)
        || !get_float(spec, "merlfit:probe_rotate", r.probe_rotate, error)
        || !get_string(spec, "merlfit:working_space", r.working_space, error)
        || !get_string(spec, "merlfit:version", r.version, error))
        return false;
    const OIIO::ParamValue* ci = spec.find_attribute("merlfit:class_index");
    if (!ci || ci->type().basetype != OIIO::TypeDesc::INT32 || ci->type().aggregate != 1) {
        error = "read_estimate_metadata: missing int key merlfit:class_index";
        return false;
    }
    r.class_index = ci->get_int();
    // Optional: absent for baseline methods (no candidates) and older writers.
    if (spec.find_attribute("merlfit:candidate_errors")
        && !get_floats(spec, "merlfit:candidate_errors", r.candidate_errors, error))
        return false;
    if (const OIIO::ParamValue* m = spec.find_attribute("merlfit:method", OIIO::TypeString))
        r.method = m->get_string();
    // Optional keys of joint fits and uncertainty (older writers lack them).
    for (auto kv : {std::make_pair("merlfit:class_probabilities", &r.class_probabilities),
             std::make_pair("merlfit:map_weights", &r.map_weights),
             std::make_pair("merlfit:map_rmse", &r.map_rmse)})
        if (spec.find_attribute(kv.first) && !get_floats(spec, kv.first, *kv.second, error))
            return false;
    if (const OIIO::ParamValue* m = spec.find_attribute("merlfit:maps")) {
        if (m->type().basetype != OIIO::TypeDesc::INT32 || m->type().aggregate != 1) {
            error = "read_estimate_metadata: key merlfit:maps has type "
                + std::string(m->type().c_str()) + ", expected int";
            return false;
        }
        r.maps = m->get_int();
    }
    if (const OIIO::ParamValue* p = spec.find_attribute("merlfit:probes", OIIO::TypeString))
        r.probes = split_names(p->get_string());
    if (const OIIO::ParamValue* p = spec.find_attribute("merlfit:map_names", OIIO::TypeString))
        r.map_names = split_names(p->get_string());
    if (spec.find_attribute("merlfit:uncertainty")
        && !get_float(spec, "merlfit:uncertainty", r.uncertainty, error))
        return false;
    if (const OIIO::ParamValue* d = spec.find_attribute("merlfit:probe_digest", OIIO::TypeString))
        r.probe_digest = d->get_string();
    record = std::move(r);
    return true;
}

bool check_record_basis(const EstimateRecord& record, const Basis& basis, std::string& error)
{
    const auto& names = basis.names();
    if (names != record.basis_names) {
        std::size_t i = 0;
        while (
            i < names.size() && i < record.basis_names.size() && names[i] == record.basis_names[i])
            ++i;
        std::string have = i < names.size() ? names[i] : std::string("(end)");
        std::string want
            = i < record.basis_names.size() ? record.basis_names[i] : std::string("(end)");
        error = OIIO::Strutil::fmt::format(
            "the estimate was fitted with {} materials, the current basis \"{}\" has {}; "
            "first difference at position {}: estimate \"{}\", basis \"{}\" "
            "(use the same --basis and --exclude as the fit)",
            record.basis_names.size(), basis.source(), names.size(), i, want, have);
        return false;
    }
    if (record.basis_digest != basis.digest()) {
        error = OIIO::Strutil::fmt::format(
            "the estimate's basis digest {} differs from the current basis \"{}\" digest {} "
            "(same names, different contents)",
            record.basis_digest, basis.source(), basis.digest());
        return false;
    }
    return true;
}

} // namespace merlfit
