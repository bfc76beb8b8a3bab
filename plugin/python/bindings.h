#pragma once
/// \file bindings.h
/// Shared pieces of the Python module: library failures as Python exceptions,
/// the module's settings (threads, colour config, cache), and numpy arrays
/// (float32, H×W×C, C-contiguous) to and from OIIO images.

#include <merlfit/merlfit.h>

#include <OpenImageIO/imagebuf.h>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <memory>
#include <string>

namespace merlfit_python {

namespace py = pybind11;

/// A library failure, raised in Python as the exception of its kind
/// (merlfit.UsageError, InputError, NoSignalError, OutputError) with the
/// library's message, the text merltool prints after "<command> : ".
struct Failure {
    merlfit::ErrorKind kind;
    std::string message;
};

[[noreturn]] inline void fail(merlfit::ErrorKind kind, std::string message)
{
    throw Failure{kind, std::move(message)};
}
inline void check(bool ok, const merlfit::Error& error)
{
    if (!ok)
        fail(error ? error.kind : merlfit::ErrorKind::InvalidInput, error.message);
}
inline void check(
    bool ok, const std::string& error, merlfit::ErrorKind kind = merlfit::ErrorKind::InvalidInput)
{
    if (!ok)
        fail(kind, error);
}

/// Settings every call of the module uses (merltool's global options).
struct Settings {
    int threads = 0; ///< as --threads: 0 = all cores
    std::string colorconfig; ///< as --colorconfig: empty = $OCIO, else the bundled config
    std::string cache_dir; ///< as --cache; empty = no disk cache
};
Settings& settings();

/// The colour context of settings().colorconfig, opened once per path.
std::shared_ptr<const merlfit::ColorContext> colors();

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;

/// Copy of an image's pixels as an H×W×C float32 array.
FloatArray image_to_array(const OIIO::ImageBuf& img);
/// An image over the pixels of an H×W×C (or H×W) array, no copy; the array
/// must outlive it. `what` names the argument in messages.
OIIO::ImageBuf array_to_image(const FloatArray& array, const std::string& what);

void bind_scene(py::module_& m);
void bind_fit(py::module_& m);

} // namespace merlfit_python
