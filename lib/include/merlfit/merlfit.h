#pragma once
/// \file merlfit.h
/// The whole public interface, and the library's version. Public headers, by
/// what a user touches:
///   merl.h      MERL tables and their OIIO image format
///   basis.h     basis databases (directories, lists, builtin:synth)
///   color.h     OCIO colour management, the working space
///   scene.h     light probes and reflectance maps (frame of geometry.h)
///   render.h    basis images and mixture renderings under a probe
///   estimate.h  material classes, the fit (one map or several), its uncertainty,
///               the metadata an estimate carries
///   error.h     the error type every failing call reports

#include <merlfit/basis.h>
#include <merlfit/color.h>
#include <merlfit/error.h>
#include <merlfit/estimate.h>
#include <merlfit/geometry.h>
#include <merlfit/merl.h>
#include <merlfit/render.h>
#include <merlfit/scene.h>

#include <string>

namespace merlfit {

/// Version of the library ("0.1.0"), written as merlfit:version.
const char* version();

/// Worker threads of an `nthreads` option (every stage takes one): 0 or less
/// means all hardware threads; a count above 4 × the hardware threads (more
/// never helps, and would only exhaust the process) is clamped to that.
int thread_count(int nthreads);

/// Default precomputation cache directory: $MERLFIT_CACHE, else
/// $XDG_CACHE_HOME/merlfit, else ~/.cache/merlfit.
std::string default_cache_dir();

} // namespace merlfit
