#pragma once
/// \file error.h
/// The library's error: what went wrong (kind) and a message naming the file
/// and the values at fault. The library never prints or exits; a front end
/// maps the kind to its own reporting (merltool: exit codes of SPEC §4).
///
/// One rule for failures: a function returns false and fills an Error when a
/// caller must tell its failures apart (e.g. an all-black probe from an
/// unreadable one); a function whose failures are all of one kind keeps
/// `std::string& error` and documents the kind (nearly always InvalidInput).

#include <iosfwd>
#include <string>
#include <utility>

namespace merlfit {

enum class ErrorKind {
    None, ///< no error
    Usage, ///< a malformed request: unknown option, bad value, wrong order
    InvalidInput, ///< an input is unreadable, malformed or inconsistent (sizes included)
    NoSignal, ///< the inputs are valid but hold nothing to estimate from (black map or probe)
    Output, ///< an output could not be written
};

struct Error {
    ErrorKind kind = ErrorKind::None;
    std::string message;

    Error() = default;
    Error(ErrorKind kind, std::string message)
        : kind(kind)
        , message(std::move(message))
    {
    }
    explicit operator bool() const { return kind != ErrorKind::None; }
};

/// "usage", "invalid input", "no signal", "output" (for logs and bindings).
const char* error_kind_name(ErrorKind kind);

/// Writes "<kind>: <message>" (for logs and test failures).
std::ostream& operator<<(std::ostream& os, const Error& error);

} // namespace merlfit
