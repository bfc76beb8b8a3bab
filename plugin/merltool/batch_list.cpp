#include "batch_list.h"

#include "args.h"

#include <merlfit/files.h>

#include <OpenImageIO/strutil.h>

#include <filesystem>
#include <sstream>

namespace merltool {

using OIIO::Strutil::fmt::format;
namespace fs = std::filesystem;

std::vector<std::string> read_batch_list(const std::string& list, const std::string& command)
{
    std::vector<std::string> items;
    std::error_code ec;
    const bool exists = fs::exists(list, ec);
    if (exists || (ec && list.find(',') == std::string::npos)) {
        // A FIFO, a directory, a link loop or an over-long name is named, not read.
        std::string text, why;
        if (!merlfit::read_text_file(list, "cannot read list", 64u << 20, text, why))
            throw ToolError(ExitCode::Input, command, why);
        std::istringstream in(text);
        fs::path base = fs::path(list).parent_path();
        std::string line;
        while (std::getline(in, line)) {
            std::string s = OIIO::Strutil::strip(line);
            if (s.empty() || s[0] == '#')
                continue;
            fs::path p(s);
            items.push_back(p.is_absolute() || base.empty() ? s : (base / p).string());
        }
        if (items.empty())
            throw ToolError(ExitCode::Input, command, format("list \"{}\" names no map", list));
        return items;
    }
    if (list.find(',') == std::string::npos)
        throw ToolError(ExitCode::Input, command,
            format("cannot read list \"{}\": no such file (give a file of paths, "
                   "one per line, or a comma list)",
                list));
    for (auto& s : OIIO::Strutil::splits(list, ","))
        if (!OIIO::Strutil::strip(s).empty())
            items.push_back(OIIO::Strutil::strip(s));
    if (items.empty())
        throw ToolError(ExitCode::Input, command, "the batch list names no map");
    return items;
}

} // namespace merltool
