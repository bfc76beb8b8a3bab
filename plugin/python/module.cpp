// The Python module `merlfit`: exceptions, settings and array conversion; the
// scene (basis, probe, map) and the fit are bound in scene.cpp and fit.cpp.

#include "bindings.h"

#include <OpenImageIO/imageio.h>

#include <mutex>

namespace merlfit_python {

Settings& settings()
{
    static Settings s{0, "", merlfit::default_cache_dir()};
    return s;
}

std::shared_ptr<const merlfit::ColorContext> colors()
{
    static std::mutex mutex;
    static std::shared_ptr<const merlfit::ColorContext> context;
    static std::string opened;
    static bool have = false;
    std::lock_guard<std::mutex> lock(mutex);
    const std::string& want = settings().colorconfig;
    if (!have || opened != want) {
        auto c = std::make_shared<merlfit::ColorContext>(want);
        if (!c->ok())
            fail(merlfit::ErrorKind::InvalidInput, c->error());
        context = c;
        opened = want;
        have = true;
    }
    return context;
}

FloatArray image_to_array(const OIIO::ImageBuf& img)
{
    const OIIO::ImageSpec& spec = img.spec();
    FloatArray out(
        {py::ssize_t(spec.height), py::ssize_t(spec.width), py::ssize_t(spec.nchannels)});
    if (!img.get_pixels(img.roi(), OIIO::TypeFloat, out.mutable_data()))
        fail(merlfit::ErrorKind::InvalidInput, "image to array: " + img.geterror());
    return out;
}

OIIO::ImageBuf array_to_image(const FloatArray& array, const std::string& what)
{
    if (array.ndim() != 2 && array.ndim() != 3)
        fail(merlfit::ErrorKind::Usage,
            what + ": an image array is H x W x C (or H x W), got " + std::to_string(array.ndim())
                + " dimensions");
    const int h = int(array.shape(0)), w = int(array.shape(1));
    const int c = array.ndim() == 3 ? int(array.shape(2)) : 1;
    if (h < 1 || w < 1 || c < 1)
        fail(merlfit::ErrorKind::Usage, what + ": empty image array");
    OIIO::ImageSpec spec(w, h, c, OIIO::TypeFloat);
    if (c == 4)
        spec.alpha_channel = 3;
    return OIIO::ImageBuf(spec, const_cast<float*>(array.data()));
}

} // namespace merlfit_python

namespace {

using namespace merlfit_python;

// Python classes of the failure kinds, created at import.
struct ExceptionTypes {
    py::object error, usage, input, no_signal, output;
};
ExceptionTypes& exception_types()
{
    static ExceptionTypes* types = new ExceptionTypes(); // lives as long as the interpreter
    return *types;
}

py::object new_exception(py::module_& m, const char* name, py::object bases, const char* doc)
{
    std::string qualified = std::string("merlfit.") + name;
    PyObject* type = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, bases.ptr(), nullptr);
    if (!type)
        throw py::error_already_set();
    py::object t = py::reinterpret_steal<py::object>(type);
    m.attr(name) = t;
    return t;
}

} // namespace

PYBIND11_MODULE(merlfit, m)
{
    m.doc() = "merlfit: data-driven BRDF estimation (linear combinations of MERL BRDFs) from a "
              "reflectance map of a sphere under a known HDR light probe.\n"
              "Images are float32 numpy arrays H x W x C; files are given by path.";
    m.attr("__version__") = merlfit::version();
    merlfit::register_merl_imageio();

    ExceptionTypes& ex = exception_types();
    ex.error = new_exception(m, "Error", py::reinterpret_borrow<py::object>(PyExc_RuntimeError),
        "A merlfit failure; .kind is 'usage', 'invalid input', 'no signal' or 'output'.");
    ex.usage = new_exception(m, "UsageError",
        py::make_tuple(ex.error, py::reinterpret_borrow<py::object>(PyExc_ValueError)),
        "A malformed request (merltool exit code 1).");
    ex.input = new_exception(
        m, "InputError", py::make_tuple(ex.error), "An unreadable or invalid input (exit code 2).");
    ex.no_signal = new_exception(m, "NoSignalError", py::make_tuple(ex.error),
        "Valid inputs with nothing to estimate from (exit code 3).");
    ex.output = new_exception(m, "OutputError",
        py::make_tuple(ex.error, py::reinterpret_borrow<py::object>(PyExc_OSError)),
        "An output that could not be written (exit code 4).");
    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p)
                std::rethrow_exception(p);
        } catch (const Failure& f) {
            ExceptionTypes& t = exception_types();
            py::object type = f.kind == merlfit::ErrorKind::Usage ? t.usage
                : f.kind == merlfit::ErrorKind::NoSignal          ? t.no_signal
                : f.kind == merlfit::ErrorKind::Output            ? t.output
                                                                  : t.input;
            py::object e = type(f.message);
            e.attr("kind") = merlfit::error_kind_name(f.kind);
            PyErr_SetObject(type.ptr(), e.ptr());
        }
    });

    m.def(
        "set_threads",
        [](int n) {
            if (n < 0)
                fail(merlfit::ErrorKind::Usage,
                    "set_threads: " + std::to_string(n) + " is negative");
            settings().threads = n;
            OIIO::attribute("threads", merlfit::thread_count(n));
        },
        py::arg("n"),
        "Worker threads of every call (as merltool --threads; 0 = all cores). OIIO's own pool "
        "follows the same count.");
    m.def(
        "threads", [] { return merlfit::thread_count(settings().threads); },
        "Worker threads the calls use.");
    m.def(
        "set_colorconfig",
        [](const std::string& path) {
            settings().colorconfig = path;
            colors(); // open now, so a bad config fails here
        },
        py::arg("path"),
        "OCIO config of every call (as merltool --colorconfig); '' = $OCIO, else the bundled "
        "merlfit.ocio.");
    m.def(
        "colorconfig", [] { return colors()->config_path(); }, "Path of the OCIO config in use.");
    m.def(
        "working_space", [] { return colors()->working_space(); },
        "The working space (scene_linear role) of the config in use.");
    m.def(
        "set_cache",
        [](py::object dir) {
            settings().cache_dir = dir.is_none() ? std::string() : py::str(dir).cast<std::string>();
        },
        py::arg("dir"),
        "Precomputation cache directory (as merltool --cache); None = no disk cache. Default: "
        "$MERLFIT_CACHE, else $XDG_CACHE_HOME/merlfit, else ~/.cache/merlfit.");
    m.def(
        "cache", [] { return settings().cache_dir; }, "The cache directory ('' = none).");
    m.def("bundled_colorconfig", &merlfit::bundled_ocio_config,
        "Path of the bundled merlfit.ocio (share/merlfit/ocio_configs beside the library).");

    bind_scene(m);
    bind_fit(m);
}
