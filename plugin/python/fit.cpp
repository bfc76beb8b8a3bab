// Python bindings of the fit and what follows it: basis images, the estimate
// (with the options of --estimate), relighting under a probe or a directional
// light, renders of a MERL file, the EXR with the estimate's metadata, reading
// that metadata back, and the estimate as a MERL file.

#include "scene.h"

#include <merlfit/files.h>

#include <OpenImageIO/imageio.h>
#include <OpenImageIO/strutil.h>

#include <pybind11/stl.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <mutex>
#include <unistd.h>

namespace merlfit_python {

namespace {

using OIIO::Strutil::fmt::format;
namespace fs = std::filesystem;
using merlfit::ErrorKind;

/// An estimate: the record SPEC §5 stores, the basis it refers to (when
/// known), and, for a fresh fit, the map geometry, re-rendering and solve details.
struct PyEstimate {
    merlfit::EstimateRecord record;
    std::shared_ptr<const merlfit::Basis> basis;
    merlfit::ReflectanceMap geometry; ///< empty for an estimate read from a file
    std::vector<float> rgb; ///< re-rendering, 3 per used pixel of geometry
    std::vector<merlfit::Candidate> candidates;
    std::vector<std::string> warnings;
};

merlfit::RenderOptions render_options(int quality)
{
    if (quality < 0 || quality > merlfit::kMaxQuality)
        fail(
            ErrorKind::Usage, format("quality={} is outside 0..{}", quality, merlfit::kMaxQuality));
    merlfit::RenderOptions o;
    o.quality = quality;
    o.nthreads = settings().threads;
    o.cache_dir = settings().cache_dir;
    return o;
}

// The class model of a basis, built once per basis (and cached on disk).
std::shared_ptr<const merlfit::ClassModel> class_model(const merlfit::Basis& basis)
{
    static std::mutex mutex;
    static std::map<std::string, std::shared_ptr<const merlfit::ClassModel>> models;
    std::lock_guard<std::mutex> lock(mutex);
    auto it = models.find(basis.digest());
    if (it != models.end())
        return it->second;
    merlfit::ClassModelOptions o;
    o.cache_dir = settings().cache_dir;
    o.nthreads = settings().threads;
    auto model = std::make_shared<merlfit::ClassModel>();
    std::string error;
    check(merlfit::build_class_model(basis, o, *model, error), error);
    models[basis.digest()] = model;
    return model;
}

// As merltool's --estimate modifiers: lambda_ None, a number or "auto";
// noise None (estimated from the map) or a number.
merlfit::EstimateOptions estimate_options(
    const std::string& method, py::object lambda, py::object noise)
{
    std::string lambda_text;
    if (!lambda.is_none()) // Python's str() of a float reads back exactly
        lambda_text = py::str(lambda).cast<std::string>();
    merlfit::EstimateOptions o;
    std::string error;
    if (!merlfit::estimate_options_from(
            method, lambda_text, noise.is_none() ? std::nan("") : noise.cast<double>(), o, error))
        fail(ErrorKind::Usage, error);
    o.nthreads = settings().threads;
    o.cache_dir = settings().cache_dir;
    return o;
}

// The fit of maps, each under its probe (one map, or a joint fit of several),
// as --estimate[:joint=1]; the estimate's image is the last map's re-rendering.
PyEstimate fit_views(const std::vector<std::pair<const PyMap*, const PyProbe*>>& views, bool joint,
    std::shared_ptr<const merlfit::Basis> basis, const std::string& method, py::object lambda,
    int quality, py::object noise)
{
    if (views.empty())
        fail(ErrorKind::Usage, "estimate_joint: no maps (give a list of (map, probe) pairs)");
    for (const auto& v : views)
        if (v.first->map.rgb.size() != 3 * v.first->map.size())
            fail(ErrorKind::Usage, format("estimate: map \"{}\" has no values", v.first->name));
    merlfit::EstimateOptions opt = estimate_options(method, lambda, noise);
    merlfit::RenderOptions render = render_options(quality);
    const std::string working = colors()->working_space();
    PyEstimate out;
    merlfit::FitResult fit;
    merlfit::Error error;
    bool ok = true;
    std::string render_error;
    {
        py::gil_scoped_release release;
        auto model = opt.method == merlfit::EstimateMethod::Classes
            ? class_model(*basis)
            : std::make_shared<const merlfit::ClassModel>();
        std::vector<merlfit::BasisImages> images(views.size());
        std::vector<merlfit::FitMap> maps;
        for (std::size_t v = 0; v < views.size() && ok; ++v) {
            const PyMap& map = *views[v].first;
            const PyProbe& probe = *views[v].second;
            ok = merlfit::render_basis_images(
                *basis, probe.probe, map.map, render, images[v], render_error);
            maps.push_back({&images[v], &map.map, map.name, &probe.probe, probe.key});
        }
        if (ok) {
            ok = merlfit::fit_estimate(maps, joint, *basis, *model, opt, working, fit, error);
            if (ok)
                out.rgb = fit.estimate.rerendered;
        }
    }
    check(render_error.empty(), render_error);
    if (!ok)
        fail(error ? error.kind : ErrorKind::NoSignal, error.message);
    out.record = std::move(fit.record);
    out.basis = basis;
    out.geometry = views.back().first->map;
    out.geometry.rgb.clear();
    out.candidates = std::move(fit.estimate.candidates);
    out.warnings = std::move(fit.estimate.warnings);
    return out;
}

PyEstimate estimate(const PyMap& map, const PyProbe& probe,
    std::shared_ptr<const merlfit::Basis> basis, const std::string& method, py::object lambda,
    int quality, py::object noise)
{
    return fit_views({{&map, &probe}}, false, basis, method, lambda, quality, noise);
}

PyEstimate estimate_joint(const std::vector<std::pair<PyMap, PyProbe>>& views,
    std::shared_ptr<const merlfit::Basis> basis, const std::string& method, py::object lambda,
    int quality, py::object noise)
{
    std::vector<std::pair<const PyMap*, const PyProbe*>> v;
    for (const auto& mp : views)
        v.push_back({&mp.first, &mp.second});
    return fit_views(v, true, basis, method, lambda, quality, noise);
}

// The basis of an estimate: its own, or `basis` checked against the record.
std::shared_ptr<const merlfit::Basis> estimate_basis(
    const PyEstimate& e, std::shared_ptr<const merlfit::Basis> basis)
{
    if (!basis)
        basis = e.basis;
    if (!basis)
        fail(ErrorKind::Usage,
            "this estimate was read from a file: pass basis= (the basis it was fitted with)");
    std::string error;
    check(merlfit::check_record_basis(e.record, *basis, error), error);
    return basis;
}

merlfit::ReflectanceMap render_geometry(const PyEstimate* e, int resolution)
{
    if (resolution > 0) {
        if (resolution > 16384)
            fail(ErrorKind::Usage, format("resolution {} is above 16384", resolution));
        return merlfit::sphere_geometry(resolution);
    }
    if (e && e->geometry.width > 0)
        return e->geometry;
    return merlfit::sphere_geometry(128);
}

FloatArray relight(const PyEstimate& e, const PyProbe& probe, int resolution, int quality,
    std::shared_ptr<const merlfit::Basis> basis)
{
    basis = estimate_basis(e, basis);
    merlfit::ReflectanceMap geometry = render_geometry(&e, resolution);
    merlfit::RenderOptions o = render_options(quality);
    std::vector<float> rgb;
    std::string error;
    bool ok;
    {
        py::gil_scoped_release release;
        ok = merlfit::render_mixture(
            *basis, e.record.weights, probe.probe, geometry, o, rgb, error);
    }
    check(ok, error);
    return map_array(geometry, rgb);
}

FloatArray directional(const PyEstimate& e, const std::vector<double>& direction, double intensity,
    int resolution, std::shared_ptr<const merlfit::Basis> basis)
{
    if (direction.size() != 3)
        fail(ErrorKind::Usage, "direction must be three numbers X, Y, Z (toward the light)");
    merlfit::Vec3 d{direction[0], direction[1], direction[2]};
    if (!(merlfit::length(d) > 0) || !std::isfinite(merlfit::length(d)))
        fail(ErrorKind::Usage, "the direction toward the light is zero or not finite");
    if (!(intensity >= 0) || !std::isfinite(intensity))
        fail(ErrorKind::Usage, format("intensity={} must be finite and >= 0", intensity));
    basis = estimate_basis(e, basis);
    merlfit::ReflectanceMap geometry = render_geometry(&e, resolution);
    std::vector<float> rgb;
    std::string error;
    bool ok;
    {
        py::gil_scoped_release release;
        ok = merlfit::render_mixture_directional(*basis, e.record.weights, merlfit::normalize(d),
            intensity, geometry, rgb, error, settings().threads);
    }
    check(ok, error);
    return map_array(geometry, rgb);
}

FloatArray render(const std::string& what, const PyProbe& probe,
    std::shared_ptr<const merlfit::Basis> basis, int resolution, int quality)
{
    merlfit::ReflectanceMap geometry = render_geometry(nullptr, resolution);
    merlfit::RenderOptions o = render_options(quality);
    merlfit::MixtureWeights weights;
    std::shared_ptr<const merlfit::Basis> source;
    std::string error;
    if (basis) {
        const auto& names = basis->names();
        auto it = std::find(names.begin(), names.end(), what);
        if (it == names.end())
            fail(ErrorKind::InvalidInput,
                format("no material \"{}\" in basis \"{}\"", what, basis->source()));
        source = basis;
        weights = merlfit::material_weights(*basis, std::size_t(it - names.begin()));
    } else {
        merlfit::MerlTable table;
        bool ok;
        {
            py::gil_scoped_release release;
            ok = merlfit::read_merl(what, table, error);
        }
        check(ok, error);
        std::vector<merlfit::MerlTable> tables;
        tables.push_back(std::move(table));
        source = merlfit::Basis::from_tables(std::move(tables));
        weights = merlfit::material_weights(*source, 0);
    }
    std::vector<float> rgb;
    bool ok;
    {
        py::gil_scoped_release release;
        ok = merlfit::render_mixture(*source, weights, probe.probe, geometry, o, rgb, error);
    }
    check(ok, error);
    return map_array(geometry, rgb);
}

// Writes `buf` to a temporary file beside `path`, renamed over it only when
// complete: a failed write never leaves a partial file or destroys an old one.
void write_whole(const OIIO::ImageBuf& buf, const std::string& path)
{
    const fs::path target(path);
    const std::string tmp = (target.parent_path()
        / ("." + target.filename().string() + ".tmp" + std::to_string(::getpid())
            + target.extension().string()))
                                .string();
    auto out = OIIO::ImageOutput::create(path);
    if (!out)
        fail(ErrorKind::Output, format("cannot write \"{}\": {}", path, OIIO::geterror()));
    bool ok = out->open(tmp, buf.spec()) && buf.write(out.get()) && out->close();
    std::string why = ok ? std::string() : out->geterror();
    std::error_code ec;
    if (ok) {
        fs::rename(tmp, target, ec);
        ok = !ec;
        why = ec.message();
    }
    if (!ok) {
        fs::remove(tmp, ec);
        fail(ErrorKind::Output, format("cannot write \"{}\": {}", path, why));
    }
}

void write_image(const std::string& path, const FloatArray& array, const PyEstimate* e,
    const std::string& colorspace, const std::string& lighting)
{
    auto c = colors();
    OIIO::ImageBuf buf;
    buf.copy(array_to_image(array, path));
    OIIO::ImageSpec& spec = buf.specmod();
    std::string space = c->working_space();
    if (!colorspace.empty()) {
        if (!c->has_space(colorspace))
            fail(ErrorKind::InvalidInput,
                format(
                    "unknown colour space \"{}\" (config \"{}\")", colorspace, c->config_path()));
        std::string why;
        check(c->from_working(buf, colorspace, why), format("\"{}\": {}", path, why));
        space = colorspace;
    }
    spec.attribute("oiio:ColorSpace", space);
    spec.attribute("merlfit:colorspace", space);
    spec.attribute("merlfit:working_space", c->working_space());
    spec.attribute("Software", std::string("merlfit ") + merlfit::version() + " (Python)");
    if (!lighting.empty())
        spec.attribute("merlfit:lighting", lighting);
    if (e)
        merlfit::write_estimate_metadata(spec, e->record);
    write_whole(buf, path);
}

PyEstimate read_estimate(const std::string& path)
{
    std::string why;
    auto in = merlfit::open_image_file(path, "read_estimate", why);
    if (!in)
        fail(ErrorKind::InvalidInput, why);
    PyEstimate e;
    const OIIO::ImageSpec& spec = in->spec();
    if (!merlfit::has_estimate_metadata(spec))
        fail(ErrorKind::InvalidInput,
            format("\"{}\" carries no estimate (no merlfit:weights:R)", path));
    std::string error;
    check(
        merlfit::read_estimate_metadata(spec, e.record, error), format("\"{}\": {}", path, error));
    return e;
}

py::dict write_merl(
    const PyEstimate& e, const std::string& path, std::shared_ptr<const merlfit::Basis> basis)
{
    basis = estimate_basis(e, basis);
    merlfit::MerlTable table;
    table.name = fs::path(path).stem().string();
    std::size_t clamped = 0;
    std::string error;
    bool ok;
    {
        py::gil_scoped_release release;
        ok = merlfit::mixture_merl_table(
            *basis, e.record.weights, table, clamped, error, settings().threads);
    }
    check(ok, error);
    {
        py::gil_scoped_release release;
        ok = merlfit::write_merl(path, table, error);
    }
    check(ok, error, ErrorKind::Output);
    py::dict d;
    d["missing"] = table.missing;
    d["clamped"] = clamped;
    return d;
}

py::array_t<float> weights_array(const merlfit::MixtureWeights& w)
{
    py::array_t<float> a({py::ssize_t(3), py::ssize_t(w[0].size())});
    for (int c = 0; c < 3; ++c)
        std::copy(w[c].begin(), w[c].end(), a.mutable_data(c, 0));
    return a;
}

// Every key an image carrying the record has (write_estimate_metadata), as
// Python values: numbers, strings, and lists for arrays.
py::dict metadata(const merlfit::EstimateRecord& r)
{
    OIIO::ImageSpec spec;
    merlfit::write_estimate_metadata(spec, r);
    py::dict d;
    for (const OIIO::ParamValue& p : spec.extra_attribs) {
        const OIIO::TypeDesc t = p.type();
        const int n = p.nvalues() * int(t.basevalues());
        py::list values;
        for (int i = 0; i < n; ++i) {
            if (t.basetype == OIIO::TypeDesc::STRING)
                values.append(std::string(p.get_ustring(i)));
            else if (t.basetype == OIIO::TypeDesc::INT)
                values.append(p.get_int_indexed(i));
            else
                values.append(p.get_float_indexed(i));
        }
        const bool array = t.arraylen != 0 || p.nvalues() > 1;
        d[py::str(p.name().string())] = array ? py::object(values) : values[0];
    }
    return d;
}

py::list candidates(const PyEstimate& e)
{
    py::list out;
    for (const auto& c : e.candidates) {
        py::list channels;
        for (int k = 0; k < 3; ++k) {
            py::dict ch;
            ch["lambda"] = c.channel[k].lambda;
            ch["condition"] = c.channel[k].condition;
            ch["path"] = c.channel[k].path;
            ch["residual"] = c.channel[k].residual;
            channels.append(ch);
        }
        py::dict d;
        d["class_index"] = c.class_index;
        d["class"] = c.class_name;
        d["error"] = c.error;
        d["residual_term"] = c.residual_term;
        d["prior_term"] = c.prior_term;
        d["chosen"] = c.class_index == e.record.class_index;
        d["channels"] = channels;
        out.append(d);
    }
    return out;
}

} // namespace

void bind_fit(py::module_& m)
{
    using BasisPtr = std::shared_ptr<merlfit::Basis>;
    m.def(
        "render_basis_images",
        [](BasisPtr basis, const PyProbe& probe, const PyMap& map, int quality) {
            merlfit::RenderOptions o = render_options(quality);
            merlfit::BasisImages images;
            std::string error;
            bool ok;
            {
                py::gil_scoped_release release;
                ok = merlfit::render_basis_images(*basis, probe.probe, map.map, o, images, error);
            }
            check(ok, error);
            // (3n, W, W, 3): the image of basis BRDF k under the probe's R, G, B light.
            const std::size_t w = std::size_t(map.map.width), n = images.brdfs;
            FloatArray out({py::ssize_t(n), py::ssize_t(w), py::ssize_t(w), py::ssize_t(3)});
            float* px = out.mutable_data();
            std::fill(px, px + n * w * w * 3, 0.0f);
            for (std::size_t k = 0; k < n; ++k)
                for (int c = 0; c < 3; ++c) {
                    const float* col = images.column(c, k);
                    for (std::size_t p = 0; p < images.pixels; ++p)
                        px[(k * w * w + map.map.pixels[p]) * 3 + c] = col[p];
                }
            return out;
        },
        py::arg("basis"), py::arg("probe"), py::arg("map"),
        py::arg("quality") = merlfit::kDefaultQuality,
        "Images of the 3n basis BRDFs under the probe at the map's used pixels: float32 "
        "(3n, W, W, 3), light channels last.");

    py::class_<PyEstimate>(m, "Estimate",
        "A data-driven BRDF: weights of each observed channel over the 3n basis BRDFs.")
        .def_property_readonly(
            "weights", [](const PyEstimate& e) { return weights_array(e.record.weights); },
            "float32 (3, 3n): row c holds merlfit:weights:R/G/B.")
        .def_property_readonly(
            "basis_names", [](const PyEstimate& e) { return e.record.basis_names; })
        .def_property_readonly(
            "basis_digest", [](const PyEstimate& e) { return e.record.basis_digest; })
        .def_property_readonly(
            "class_name", [](const PyEstimate& e) { return e.record.class_name; })
        .def_property_readonly(
            "class_index", [](const PyEstimate& e) { return e.record.class_index; })
        .def_property_readonly("method", [](const PyEstimate& e) { return e.record.method; })
        .def_property_readonly("lambda_", [](const PyEstimate& e) { return e.record.lambda; })
        .def_property_readonly("rmse", [](const PyEstimate& e) { return e.record.rmse; })
        .def_property_readonly(
            "candidate_errors", [](const PyEstimate& e) { return e.record.candidate_errors; })
        .def_property_readonly("probe", [](const PyEstimate& e) { return e.record.probe; })
        .def_property_readonly("candidates", &candidates,
            "Every class candidate of a fresh fit (error, terms, per-channel solves).")
        .def_property_readonly("warnings", [](const PyEstimate& e) { return e.warnings; })
        .def_property_readonly(
            "metadata", [](const PyEstimate& e) { return metadata(e.record); },
            "The SPEC metadata keys and values an image carrying this estimate has.")
        .def_property_readonly(
            "image",
            [](const PyEstimate& e) -> py::object {
                if (e.geometry.width == 0)
                    return py::none();
                return map_array(e.geometry, e.rgb);
            },
            "The re-rendering under the probe of the fit (H x W x 4), None when read from a file.")
        .def_property_readonly("basis",
            [](const PyEstimate& e) -> py::object {
                if (!e.basis)
                    return py::none();
                return py::cast(std::const_pointer_cast<merlfit::Basis>(e.basis));
            })
        .def("__repr__", [](const PyEstimate& e) {
            return format("<merlfit.Estimate {} class {}, rmse {:.4g}, {} basis BRDFs>",
                e.record.method, e.record.class_name, e.record.rmse, e.record.weights[0].size());
        });

    m.def("estimate", &estimate, py::arg("map"), py::arg("probe"), py::arg("basis"),
        py::arg("method") = "classes", py::arg("lambda_") = py::none(),
        py::arg("quality") = merlfit::kDefaultQuality, py::arg("noise") = py::none(),
        "Fits the map under the probe (as --estimate): method classes|lsq|tikhonov|nnls, "
        "lambda_ (None = default, a number >= 0, or 'auto'), quality 0..4, noise (relative "
        "noise of the map; None = estimated from the map, as merltool). Raises NoSignalError when "
        "there is nothing to fit.");
    m.def("estimate_joint", &estimate_joint, py::arg("views"), py::arg("basis"),
        py::arg("method") = "classes", py::arg("lambda_") = py::none(),
        py::arg("quality") = merlfit::kDefaultQuality, py::arg("noise") = py::none(),
        "Fits one BRDF to several maps of one material, each under its own probe (as "
        "--estimate:joint=1): views is a list of (Map, Probe) pairs; options as estimate(). "
        "The estimate's image is the last map's re-rendering; metadata has merlfit:maps and "
        "merlfit:probes.");
    m.def("relight", &relight, py::arg("estimate"), py::arg("probe"), py::arg("resolution") = 0,
        py::arg("quality") = merlfit::kDefaultQuality, py::arg("basis") = BasisPtr(),
        "The estimate under another probe (as --relight): H x W x 4; resolution 0 = the fitted "
        "map's pixels (else 128). `basis` is needed for an estimate read from a file.");
    m.def("directional", &directional, py::arg("estimate"), py::arg("direction"),
        py::arg("intensity") = merlfit::kPi, py::arg("resolution") = 0,
        py::arg("basis") = BasisPtr(),
        "The estimate under one directional light toward `direction` (world frame), as "
        "--directional; intensity pi makes a white Lambertian sphere 1 facing the light.");
    m.def(
        "render",
        [](const std::string& what, const PyProbe& probe, BasisPtr basis, int resolution,
            int quality) {
            return render(what, probe, basis, resolution > 0 ? resolution : 128, quality);
        },
        py::arg("material"), py::arg("probe"), py::arg("basis") = BasisPtr(),
        py::arg("resolution") = 128, py::arg("quality") = merlfit::kDefaultQuality,
        "A MERL file (or, with `basis`, the material of that name) rendered under the probe, as "
        "--render: H x W x 4.");
    m.def(
        "write_image",
        [](const std::string& path, const FloatArray& image, const PyEstimate* e,
            const std::string& colorspace,
            const std::string& lighting) { write_image(path, image, e, colorspace, lighting); },
        py::arg("path"), py::arg("image"), py::arg("estimate") = nullptr,
        py::arg("colorspace") = "", py::arg("lighting") = "",
        "Writes an H x W x C working-space image whole (temporary file, then rename), with "
        "oiio:ColorSpace and merlfit:colorspace, converted to `colorspace` when given; with "
        "`estimate`, every merlfit: key of the estimate (EXR keeps them all).");
    m.def("read_estimate", &read_estimate, py::arg("path"),
        "The estimate an image carries (its merlfit: metadata), to relight or export.");
    m.def("write_merl", &write_merl, py::arg("estimate"), py::arg("path"),
        py::arg("basis") = BasisPtr(),
        "Writes the estimate as a MERL .binary file (as --write-merl); returns the counts of "
        "missing entries and of negative values stored as 0.");
}

} // namespace merlfit_python
