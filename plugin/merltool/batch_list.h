#pragma once
// The map list of --batch: a list file (one path per line, '#' comments;
// relative paths are relative to the list's directory) or a comma-separated
// list of paths.

#include <string>
#include <vector>

namespace merltool {

/// The maps `list` names, never empty; a ToolError (exit 2) naming `command`
/// when the list cannot be read or names no map.
std::vector<std::string> read_batch_list(const std::string& list, const std::string& command);

} // namespace merltool
