// libFuzzer target: merltool's ":name=value" modifier parser. The input is a
// command token ("--estimate:lambda=1:method=lsq") given to split_command and
// an argument ("sky.exr:rotate=90") given to peel_modifiers; every modifier
// found is then read with each getter. Whatever the bytes, parsing either
// succeeds with modifiers that rebuild the input or fails with a usage error;
// a number getter returns a finite value or a usage error, never throws
// anything else.

#include "args.h"

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace {

using merltool::ExitCode;
using merltool::Modifiers;
using merltool::ToolError;

void check(bool ok)
{
    if (!ok)
        __builtin_trap();
}

// Every getter on every modifier: a value or a usage error.
void read_all(const Modifiers& mods)
{
    for (const auto& [key, value] : mods.values()) {
        check(mods.has(key) && mods.get(key, "fallback") == value);
        try {
            check(std::isfinite(mods.get_double(key, 0.0, "--fuzz")));
        } catch (const ToolError& e) {
            check(e.code == ExitCode::Usage && e.command == "--fuzz" && *e.what());
        }
        try {
            (void)mods.get_int(key, 0, "--fuzz");
        } catch (const ToolError& e) {
            check(e.code == ExitCode::Usage && e.command == "--fuzz" && *e.what());
        }
    }
    // A name no input can set (split_command never keeps a ':' in one).
    const std::string absent = ":absent";
    check(!mods.has(absent) && mods.get(absent, "f") == "f");
    check(mods.get_double(absent, 2.5, "--fuzz") == 2.5);
    check(mods.get_int(absent, 7, "--fuzz") == 7);
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size)
{
    const std::string input(reinterpret_cast<const char*>(data), size);

    // As a command token.
    {
        std::string name;
        Modifiers mods;
        try {
            merltool::split_command(input, name, mods);
            check(input.compare(0, name.size(), name) == 0);
            check(name.find(':') == std::string::npos);
            for (const auto& [key, value] : mods.values()) {
                check(!key.empty() && key.find(':') == std::string::npos
                    && key.find('=') == std::string::npos);
                check(value.find(':') == std::string::npos);
                check(input.find(":" + key + "=" + value) != std::string::npos);
            }
            read_all(mods);
        } catch (const ToolError& e) {
            check(e.code == ExitCode::Usage && *e.what());
        }
    }

    // As an argument with trailing modifiers; a modifier already set (as one
    // on the command would be) wins.
    {
        static const std::vector<std::string> allowed
            = {"rotate", "exposure", "layout", "colorspace", "intensity"};
        Modifiers mods;
        mods.set("exposure", "1");
        const std::string rest = merltool::peel_modifiers(input, allowed, mods);
        check(input.compare(0, rest.size(), rest) == 0);
        check(mods.get("exposure") == "1");
        std::string tail = input.substr(rest.size());
        while (!tail.empty()) { // the peeled part is ":key=value" segments of allowed keys
            const std::size_t colon = tail.rfind(':');
            check(colon != std::string::npos);
            const std::string seg = tail.substr(colon + 1);
            const std::size_t eq = seg.find('=');
            check(eq != std::string::npos);
            const std::string key = seg.substr(0, eq);
            check(mods.has(key));
            bool known = false;
            for (const std::string& a : allowed)
                known = known || a == key;
            check(known);
            tail.erase(colon);
        }
        read_all(mods);
    }

    // The number parsers alone: a success is finite and in range.
    double d = 0;
    if (merltool::parse_double(input, d))
        check(std::isfinite(d));
    int i = 0;
    if (merltool::parse_int(input, i))
        check(i >= -2147483647);
    return 0;
}
