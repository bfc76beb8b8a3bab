#pragma once
// Farm support for --batch: which maps of a list a shard runs, whether a map's
// outputs are already done, and the merge of shard reports (--batch-summary).

#include <cstddef>
#include <string>
#include <vector>

namespace merltool {

/// Shard I of N of a batch list (0 <= I < N).
struct Shard {
    int index = 0;
    int count = 1;
};

/// Parses ":shard=I/N"; throws ToolError(Usage) naming `command` when malformed.
Shard parse_shard(const std::string& text, const std::string& command);

/// The positions (in the whole list) of the maps of shard `shard`. Maps are
/// grouped by `group` (one key per map, e.g. its probe: maps of one group share
/// their basis images), groups in order of first appearance, then the grouped
/// order is cut into N contiguous blocks whose sizes differ by at most one. A
/// group is split only where the blocks must be balanced, so most groups land
/// on one shard. Every position belongs to exactly one shard.
std::vector<std::size_t> shard_items(const std::vector<std::string>& group, const Shard& shard);

/// True when every file of `outputs` exists, is not empty and is not older than
/// any existing file of `inputs` (a map done by an earlier run). Outputs are
/// written whole or not at all, so an existing output is complete.
bool outputs_done(const std::vector<std::string>& outputs, const std::vector<std::string>& inputs);

/// Merges the --json reports of the shards of one batch into `out` (written
/// atomically) and returns the exit code a pipeline should act on: 0 when every
/// map of the list is done, else the worst code, a map no report lists
/// counting as 2. Missing report files are listed, not errors; throws
/// ToolError when no report is readable or `out` cannot be written. `line`
/// gets a one-line summary.
int merge_batch_reports(
    const std::string& out, const std::vector<std::string>& reports, std::string& line);

} // namespace merltool
