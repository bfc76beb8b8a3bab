// Library-wide small things: the version, the worker count, the names of error kinds.

#include <merlfit/error.h>
#include <merlfit/merlfit.h>

#include <algorithm>
#include <ostream>
#include <thread>

#ifndef MERLFIT_VERSION
#define MERLFIT_VERSION "unknown"
#endif

namespace merlfit {

const char* version() { return MERLFIT_VERSION; }

int thread_count(int nthreads)
{
    const int hw = std::max(1, int(std::thread::hardware_concurrency()));
    return nthreads <= 0 ? hw : std::min(nthreads, 4 * hw);
}

const char* error_kind_name(ErrorKind kind)
{
    switch (kind) {
    case ErrorKind::None:
        return "none";
    case ErrorKind::Usage:
        return "usage";
    case ErrorKind::InvalidInput:
        return "invalid input";
    case ErrorKind::NoSignal:
        return "no signal";
    case ErrorKind::Output:
        return "output";
    }
    return "unknown";
}

std::ostream& operator<<(std::ostream& os, const Error& error)
{
    return os << error_kind_name(error.kind) << ": " << error.message;
}

} // namespace merlfit
