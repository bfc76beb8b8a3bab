// libFuzzer target: the --batch list parser. The first byte chooses the form:
// even, the rest is the text of a list file (read from a scratch directory);
// odd, the rest is a comma-separated list given on the command line. A list
// is either refused with an input error (exit 2) that says why, or gives the
// non-empty, stripped paths it names (a file's one per line, relative ones
// under the list's directory).

#include "batch_list.h"

#include "args.h"
#include "scratch.h"

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace {

void check(bool ok)
{
    if (!ok)
        __builtin_trap();
}

bool stripped(const std::string& s)
{
    const std::string space = " \t\n\r\f\v";
    return !s.empty() && space.find(s.front()) == std::string::npos
        && space.find(s.back()) == std::string::npos;
}

} // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size)
{
    if (size < 1)
        return 0;
    const bool comma_form = data[0] & 1;
    const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
    std::string list = text;
    if (!comma_form) {
        list = fuzz_scratch_dir() + "/list.txt";
        std::FILE* f = std::fopen(list.c_str(), "wb");
        if (!f)
            return 0;
        std::fwrite(text.data(), 1, text.size(), f);
        std::fclose(f);
    } else if (text.find(',') == std::string::npos || text.find('/') != std::string::npos) {
        return 0; // a path, not a list: file reading is the other form's
    }
    try {
        const std::vector<std::string> items = merltool::read_batch_list(list, "--batch");
        check(!items.empty());
        for (const std::string& item : items) {
            check(stripped(item));
            if (comma_form) {
                check(item.find(',') == std::string::npos);
                continue;
            }
            check(item.find('\n') == std::string::npos);
            if (item[0] != '/')
                check(
                    item.compare(0, fuzz_scratch_dir().size() + 1, fuzz_scratch_dir() + "/") == 0);
        }
    } catch (const merltool::ToolError& e) {
        check(e.code == merltool::ExitCode::Input && e.command == "--batch" && *e.what());
    }
    return 0;
}
