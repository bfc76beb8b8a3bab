#pragma once
// The map list of --batch: a list file (one path per line, '#' comments;
// relative paths are relative to the list's directory) or a comma-separated
// list of paths. For a joint fit inside --batch, an item is the maps of one
// material separated by ';' (each resolved as a path of its own).

#include <string>
#include <vector>

namespace merltool {

/// The maps `list` names, never empty; a ToolError (exit 2) naming `command`
/// when the list cannot be read or names no map. With `joint`, every item is
/// split at ';' and each part resolved; the parts are joined again by ';'.
std::vector<std::string> read_batch_list(
    const std::string& list, const std::string& command, bool joint = false);

/// The maps of a joint item ("a.exr;b.exr"); a plain item is one map.
std::vector<std::string> joint_item_maps(const std::string& item);

} // namespace merltool
