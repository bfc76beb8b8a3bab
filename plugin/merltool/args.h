#pragma once
// oiiotool-style argument parsing for merltool: commands with ":name=value"
// modifiers, either on the command (--estimate:lambda=0.1) or trailing the
// argument (--probe sky.exr:rotate=90), and the errors and exit codes the tool
// reports.

#include <merlfit/error.h>

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace merltool {

/// Exit codes of SPEC §4 (one enum, as idiff documents its codes).
enum class ExitCode : int {
    Ok = 0, ///< success
    Usage = 1, ///< unknown flag, missing or malformed argument, wrong order
    Input = 2, ///< unreadable or invalid input
    NoSignal = 3, ///< estimation impossible (e.g. all-black map or probe)
    Output = 4, ///< output could not be written
};

/// The exit code of a library error kind: the one place kinds become codes.
ExitCode exit_code(merlfit::ErrorKind kind);

/// The error of one command; caught by the driver, printed as
/// "merltool ERROR: <command> : <message>".
struct ToolError : std::runtime_error {
    ToolError(ExitCode code, std::string command, const std::string& message)
        : std::runtime_error(message)
        , code(code)
        , command(std::move(command))
    {
    }
    /// A library failure of kind `kind`, reported with its exit code.
    ToolError(std::string command, merlfit::ErrorKind kind, const std::string& message)
        : ToolError(exit_code(kind), std::move(command), message)
    {
    }
    ExitCode code;
    std::string command;
};

/// ":name=value" options of one command.
class Modifiers {
public:
    void set(const std::string& name, const std::string& value) { m_values[name] = value; }
    bool has(const std::string& name) const { return m_values.count(name) != 0; }
    std::string get(const std::string& name, const std::string& fallback = "") const;
    /// Parsed number; a malformed value is a usage error naming `command`.
    double get_double(const std::string& name, double fallback, const std::string& command) const;
    int get_int(const std::string& name, int fallback, const std::string& command) const;
    const std::map<std::string, std::string>& values() const { return m_values; }

private:
    std::map<std::string, std::string> m_values;
};

/// Splits "--estimate:lambda=1:method=lsq" into "--estimate" and modifiers.
/// A segment without '=' is a usage error.
void split_command(const std::string& token, std::string& name, Modifiers& mods);

/// Peels trailing ":key=value" segments off an argument ("sky.exr:rotate=90"
/// -> "sky.exr"). Colons that do not start a ":word=" suffix are kept, so
/// "builtin:sky" and paths with colons survive; a ":word=" suffix whose word is
/// not in `allowed` is a usage error naming it and `command`.
std::string peel_modifiers(const std::string& arg, const std::vector<std::string>& allowed,
    Modifiers& mods, const std::string& command);

/// Throws ToolError(Usage): `:key=` is not an option of `command`.
[[noreturn]] void unknown_modifier(
    const std::string& command, const std::string& key, const std::vector<std::string>& allowed);

/// Strict number parsing (whole string, finite); false when malformed.
bool parse_double(const std::string& s, double& v);
bool parse_int(const std::string& s, int& v);

} // namespace merltool
