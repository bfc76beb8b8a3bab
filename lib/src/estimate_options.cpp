// The options of an estimate as the front ends spell them (merltool's
// --estimate modifiers, the Python module's arguments): one parse and one set
// of checks, so both refuse the same values with the same words.

#include <merlfit/estimate.h>

#include <OpenImageIO/strutil.h>

#include <cerrno>
#include <cfloat>
#include <cmath>
#include <cstdlib>

namespace merlfit {

bool estimate_options_from(const std::string& method, const std::string& lambda, double noise,
    EstimateOptions& options, std::string& error)
{
    using OIIO::Strutil::fmt::format;
    if (!parse_estimate_method(method, options.method)) {
        error = "method=" + method + " is not one of classes, lsq, tikhonov, nnls";
        return false;
    }
    if (lambda == "auto") {
        options.lambda_auto = true;
    } else if (!lambda.empty()) {
        // The whole text is a finite number, stored as float metadata.
        const char* begin = lambda.c_str();
        char* end = nullptr;
        errno = 0;
        const double value = std::strtod(begin, &end);
        if (end != begin + lambda.size() || errno == ERANGE || !(value >= 0 && value <= FLT_MAX)) {
            error = "lambda=" + lambda + " must be >= 0 and at most 3.4e38, or auto";
            return false;
        }
        options.lambda = value;
    }
    if (!lambda.empty()
        && (options.method == EstimateMethod::Lsq || options.method == EstimateMethod::Nnls)) {
        error = format(
            "lambda={} can affect nothing: method={} has no regularisation", lambda, method);
        return false;
    }
    if (!std::isnan(noise) && !(noise > 0 && noise <= FLT_MAX)) {
        error = format("noise={} must be > 0 (relative noise of the map)", noise);
        return false;
    }
    options.noise_sigma = noise;
    return true;
}

} // namespace merlfit
