// Python bindings of what a fit starts from: a basis, a light probe read with
// its options, a reflectance map read from a file or taken from an array.

#include "scene.h"

#include <OpenImageIO/strutil.h>

#include <pybind11/stl.h>

namespace merlfit_python {

using OIIO::Strutil::fmt::format;

FloatArray map_array(const merlfit::ReflectanceMap& geometry, const std::vector<float>& rgb)
{
    return image_to_array(merlfit::map_to_image(geometry, rgb));
}

namespace {

merlfit::ProbeLayout parse_layout(const std::string& layout)
{
    if (layout == "latlong" || layout == "lat-long")
        return merlfit::ProbeLayout::LatLong;
    if (layout == "angular")
        return merlfit::ProbeLayout::Angular;
    if (layout.empty() || layout == "auto")
        return merlfit::ProbeLayout::Auto;
    fail(merlfit::ErrorKind::Usage, "layout=" + layout + " is not one of latlong, angular, auto");
}

PyProbe load(const std::string& spec, const std::string& layout, const std::string& colorspace,
    double rotate, double exposure)
{
    PyProbe p;
    merlfit::ProbeOptions o;
    o.layout = parse_layout(layout);
    o.colorspace = colorspace;
    o.rotate_deg = rotate;
    o.exposure_ev = exposure;
    p.key = merlfit::probe_key(spec, o);
    auto c = colors();
    merlfit::Error error;
    bool ok;
    {
        py::gil_scoped_release release;
        ok = merlfit::load_probe(spec, o, *c, p.probe, error);
    }
    check(ok, error);
    return p;
}

PyMap read_map(const std::string& path, const std::string& colorspace)
{
    PyMap m;
    m.name = path;
    auto c = colors();
    merlfit::Error error;
    bool ok;
    {
        py::gil_scoped_release release;
        ok = merlfit::read_reflectance_map(path, colorspace, *c, m.map, error);
    }
    check(ok, error);
    return m;
}

PyMap map_from_array(
    const FloatArray& array, const std::string& name, const std::string& colorspace)
{
    PyMap m;
    m.name = name;
    OIIO::ImageBuf view = array_to_image(array, name);
    merlfit::Error error;
    if (colorspace.empty()) {
        check(merlfit::map_from_image(view, name, m.map, error), error);
        return m;
    }
    // A conversion changes pixels: on a copy, never on the caller's array.
    OIIO::ImageBuf copy;
    copy.copy(view);
    std::string why;
    check(colors()->to_working(copy, colorspace, why), format("\"{}\": {}", name, why));
    check(merlfit::map_from_image(copy, name, m.map, error), error);
    return m;
}

} // namespace

void bind_scene(py::module_& m)
{
    py::class_<merlfit::Basis, std::shared_ptr<merlfit::Basis>>(m, "Basis",
        "A basis database: n materials, 3n single-channel basis BRDFs (m0.R, m0.G, m0.B, m1.R, "
        "...).")
        .def(py::init([](const std::string& spec, const std::vector<std::string>& exclude) {
            std::string error;
            std::shared_ptr<merlfit::Basis> b;
            {
                py::gil_scoped_release release;
                b = merlfit::Basis::open(spec, exclude, error);
            }
            check(b != nullptr, error);
            return b;
        }),
            py::arg("spec") = "builtin:synth", py::arg("exclude") = std::vector<std::string>(),
            "Opens a MERL directory, a list file, builtin:synth[:count=N] or nbrdf:DIR (as "
            "--basis), "
            "without the materials named in `exclude` (as --exclude).")
        .def_property_readonly("names", &merlfit::Basis::names, "Material names, basis order.")
        .def_property_readonly("digest", &merlfit::Basis::digest, "Digest of the basis contents.")
        .def_property_readonly("source", &merlfit::Basis::source)
        .def_property_readonly("materials", &merlfit::Basis::materials)
        .def_property_readonly("brdfs", &merlfit::Basis::brdfs)
        .def("__len__", &merlfit::Basis::materials)
        .def("__repr__", [](const merlfit::Basis& b) {
            return format("<merlfit.Basis {} ({} materials)>", b.source(), b.materials());
        });

    py::class_<PyProbe>(m, "Probe", "An HDR light probe in the working space.")
        .def(py::init(&load), py::arg("spec"), py::arg("layout") = "auto",
            py::arg("colorspace") = "", py::arg("rotate") = 0.0, py::arg("exposure") = 0.0,
            "Reads a lat-long or angular probe file, or builtin:NAME, with the options of --probe: "
            "layout (auto, latlong, angular), colorspace (default: the file's, else scene_linear), "
            "rotate (degrees about +Y) and exposure (EV).")
        .def_property_readonly(
            "name", [](const PyProbe& p) { return p.key; },
            "The probe and its options, as merlfit:probe.")
        .def_property_readonly("width", [](const PyProbe& p) { return p.probe.width; })
        .def_property_readonly("height", [](const PyProbe& p) { return p.probe.height; })
        .def_property_readonly("rotate", [](const PyProbe& p) { return p.probe.rotate_deg; })
        .def_property_readonly("exposure", [](const PyProbe& p) { return p.probe.exposure_ev; })
        .def_property_readonly("layout",
            [](const PyProbe& p) {
                return p.probe.layout == merlfit::ProbeLayout::Angular ? "angular" : "latlong";
            })
        .def(
            "array",
            [](const PyProbe& p) {
                FloatArray a(
                    {py::ssize_t(p.probe.height), py::ssize_t(p.probe.width), py::ssize_t(3)});
                std::copy(p.probe.rgb.begin(), p.probe.rgb.end(), a.mutable_data());
                return a;
            },
            "Radiance, H x W x 3 float32 (working space, rotation and exposure applied).")
        .def("__repr__", [](const PyProbe& p) {
            return format("<merlfit.Probe {} {}x{}>", p.key, p.probe.width, p.probe.height);
        });
    m.def("builtin_probes", &merlfit::builtin_probe_names, "Names of the built-in probes.");

    py::class_<PyMap>(m, "Map",
        "A reflectance map: the used pixels (disk and alpha > 0.5) of a square image of a sphere.")
        .def(py::init(&read_map), py::arg("path"), py::arg("colorspace") = "",
            "Reads a map (as -i), converting `colorspace` (default: the file's, else scene_linear) "
            "to the working space.")
        .def_static("from_array", &map_from_array, py::arg("array"), py::arg("name") = "array",
            py::arg("colorspace") = "",
            "A map from an H x W x C float32 array (C = 3 or 4; alpha > 0.5 masks), e.g. "
            "OpenImageIO.ImageBuf.get_pixels(OpenImageIO.FLOAT); converted from `colorspace` "
            "when given (else taken as the working space). The array is read, never changed.")
        .def_property_readonly("name", [](const PyMap& p) { return p.name; })
        .def_property_readonly("width", [](const PyMap& p) { return p.map.width; })
        .def_property_readonly(
            "pixels", [](const PyMap& p) { return p.map.size(); }, "Number of used pixels.")
        .def(
            "array", [](const PyMap& p) { return map_array(p.map, p.map.rgb); },
            "The map as an H x W x 4 float32 array (RGB on used pixels, alpha 1 there, 0 "
            "elsewhere).")
        .def("__repr__", [](const PyMap& p) {
            return format("<merlfit.Map {} {}x{}, {} used pixels>", p.name, p.map.width,
                p.map.width, p.map.size());
        });
    m.def(
        "sphere",
        [](int width) {
            if (width < 1 || width > 16384)
                fail(merlfit::ErrorKind::Usage,
                    format("sphere: width {} is outside 1..16384", width));
            PyMap p;
            p.name = format("sphere {}", width);
            p.map = merlfit::sphere_geometry(width);
            return p;
        },
        py::arg("width"), "The full disk of a width x width map, without values (for renders).");
}

} // namespace merlfit_python
