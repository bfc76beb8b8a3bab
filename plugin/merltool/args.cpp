#include "args.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace merltool {

ExitCode exit_code(merlfit::ErrorKind kind)
{
    switch (kind) {
    case merlfit::ErrorKind::None:
        return ExitCode::Ok;
    case merlfit::ErrorKind::Usage:
        return ExitCode::Usage;
    case merlfit::ErrorKind::InvalidInput:
        return ExitCode::Input;
    case merlfit::ErrorKind::NoSignal:
        return ExitCode::NoSignal;
    case merlfit::ErrorKind::Output:
        return ExitCode::Output;
    }
    return ExitCode::Input;
}

bool parse_double(const std::string& s, double& v)
{
    if (s.empty())
        return false;
    const char* begin = s.c_str();
    char* end = nullptr;
    errno = 0;
    double x = std::strtod(begin, &end);
    if (end != begin + s.size() || errno == ERANGE || !std::isfinite(x))
        return false;
    v = x;
    return true;
}

bool parse_int(const std::string& s, int& v)
{
    if (s.empty())
        return false;
    const char* begin = s.c_str();
    char* end = nullptr;
    errno = 0;
    long x = std::strtol(begin, &end, 10);
    if (end != begin + s.size() || errno == ERANGE || x < -2147483647L || x > 2147483647L)
        return false;
    v = int(x);
    return true;
}

std::string Modifiers::get(const std::string& name, const std::string& fallback) const
{
    auto it = m_values.find(name);
    return it == m_values.end() ? fallback : it->second;
}

double Modifiers::get_double(
    const std::string& name, double fallback, const std::string& command) const
{
    auto it = m_values.find(name);
    if (it == m_values.end())
        return fallback;
    double v = 0;
    if (!parse_double(it->second, v))
        throw ToolError(
            ExitCode::Usage, command, ":" + name + "=" + it->second + " is not a finite number");
    return v;
}

int Modifiers::get_int(const std::string& name, int fallback, const std::string& command) const
{
    auto it = m_values.find(name);
    if (it == m_values.end())
        return fallback;
    int v = 0;
    if (!parse_int(it->second, v))
        throw ToolError(
            ExitCode::Usage, command, ":" + name + "=" + it->second + " is not an integer");
    return v;
}

void split_command(const std::string& token, std::string& name, Modifiers& mods)
{
    std::size_t colon = token.find(':');
    name = token.substr(0, colon);
    while (colon != std::string::npos) {
        std::size_t next = token.find(':', colon + 1);
        std::string seg = token.substr(
            colon + 1, next == std::string::npos ? std::string::npos : next - colon - 1);
        std::size_t eq = seg.find('=');
        if (eq == std::string::npos || eq == 0)
            throw ToolError(ExitCode::Usage, name,
                "modifier \"" + seg + "\" in \"" + token + "\" is not of the form :name=value");
        mods.set(seg.substr(0, eq), seg.substr(eq + 1));
        colon = next;
    }
}

void unknown_modifier(
    const std::string& command, const std::string& key, const std::vector<std::string>& allowed)
{
    std::string options = " (it takes none)";
    if (!allowed.empty()) {
        options = " (options: ";
        for (std::size_t k = 0; k < allowed.size(); ++k)
            options += (k ? ", " : "") + allowed[k];
        options += ")";
    }
    throw ToolError(
        ExitCode::Usage, command, ":" + key + "= is not an option of " + command + options);
}

namespace {

// "word" of a ":word=value" suffix: a letter, then letters, digits, '-' or '_'.
bool modifier_word(const std::string& key)
{
    if (key.empty() || !std::isalpha((unsigned char)key[0]))
        return false;
    for (char c : key)
        if (!std::isalnum((unsigned char)c) && c != '-' && c != '_')
            return false;
    return true;
}

} // namespace

std::string peel_modifiers(const std::string& arg, const std::vector<std::string>& allowed,
    Modifiers& mods, const std::string& command)
{
    std::string rest = arg;
    for (;;) {
        std::size_t colon = rest.rfind(':');
        if (colon == std::string::npos)
            break;
        std::string seg = rest.substr(colon + 1);
        std::size_t eq = seg.find('=');
        if (eq == std::string::npos)
            break;
        std::string key = seg.substr(0, eq);
        if (!modifier_word(key))
            break;
        if (std::find(allowed.begin(), allowed.end(), key) == allowed.end())
            unknown_modifier(command, key, allowed);
        // Modifiers on the command itself win over those trailing the argument.
        if (!mods.has(key))
            mods.set(key, seg.substr(eq + 1));
        rest.erase(colon);
    }
    return rest;
}

} // namespace merltool
