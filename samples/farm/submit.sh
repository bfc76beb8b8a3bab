#!/usr/bin/env bash
# Submits a merltool batch as a Slurm job array plus a dependent merge job.
#   submit.sh [options] -- MERLTOOL ARGS... --batch LIST ARGS...
# Options:
#   --maps-per-task K  array size = ceil(maps / K), at most one task per map (default 20)
#   --tasks N          array size (overrides --maps-per-task)
#   --cpus C           CPUs per task (merltool --threads) (default 2)
#   --mem MB           memory per task; default: the peak memory merltool reports
#                      for the first map of the list (run here, its outputs kept) x 1.5 + 256 MB
#   --cache DIR        shared cache directory (default $MERLFIT_CACHE, else ./merlfit-cache)
#   --work DIR         logs (DIR/logs/JOB_TASK.log) and reports (DIR/reports) (default ./farm)
#   --partition P, --time T   passed to sbatch
# Prints "array JOB" and "merge JOB"; the summary lands in DIR/reports/summary.json.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
per_task=20 tasks="" cpus=2 mem="" cache=${MERLFIT_CACHE:-$PWD/merlfit-cache} work=$PWD/farm
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --maps-per-task) per_task=$2; shift 2 ;;
    --tasks) tasks=$2; shift 2 ;;
    --cpus) cpus=$2; shift 2 ;;
    --mem) mem=$2; shift 2 ;;
    --cache) cache=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    --partition) extra+=(--partition "$2"); shift 2 ;;
    --time) extra+=(--time "$2"); shift 2 ;;
    --) shift; break ;;
    *) echo "submit.sh: unknown option $1 (options end with --)" >&2; exit 1 ;;
  esac
done
[ $# -ge 1 ] || { echo "usage: submit.sh [options] -- MERLTOOL ARGS... --batch LIST ARGS..." >&2; exit 1; }
merltool=$1
shift
args=("$@")
list=""
for ((i = 0; i < ${#args[@]}; i++)); do
  [ "${args[i]}" = "--batch" ] && list=${args[i + 1]:-}
done
[ -n "$list" ] || { echo "submit.sh: the merltool arguments have no --batch LIST" >&2; exit 1; }
# Maps in the list, counted as merltool counts them (a file of paths or a comma list).
if [ -f "$list" ]; then
  maps=$(grep -cvE '^[[:space:]]*(#|$)' "$list" || true)
else
  maps=$(tr ',' '\n' <<<"$list" | grep -cv '^[[:space:]]*$' || true)
fi
[ "$maps" -gt 0 ] || { echo "submit.sh: list \"$list\" names no map" >&2; exit 1; }
[ -n "$tasks" ] || tasks=$(((maps + per_task - 1) / per_task))
((tasks > maps)) && tasks=$maps
((tasks >= 1)) || tasks=1
mkdir -p "$work/logs" "$work/reports" "$cache"
work=$(cd "$work" && pwd)
cache=$(cd "$cache" && pwd)
export MERLFIT_CACHE=$cache

if [ -z "$mem" ]; then
  # Memory from merltool's own figure: the first map as shard 0 of a one-map
  # split, with its real outputs (the array skips it) and the cache warmed.
  calib=()
  for ((i = 0; i < ${#args[@]}; i++)); do
    if [ "${args[i]}" = "--batch" ]; then
      calib+=(--batch "${args[i + 1]}:shard=0/$maps:skip-done=1"); i=$((i + 1))
    else
      calib+=("${args[i]}")
    fi
  done
  "$merltool" -q --threads "$cpus" --cache "$cache" --json "$work/reports/calibration.json" \
    "${calib[@]}" || true
  peak=$(sed -n 's/^ *"peak_rss_mb": *\([0-9.]*\).*/\1/p' "$work/reports/calibration.json" 2>/dev/null | head -1)
  [ -n "$peak" ] || { echo "submit.sh: no peak memory in the calibration run; give --mem MB" >&2; exit 1; }
  mem=$(awk -v p="$peak" 'BEGIN {printf "%d", p * 1.5 + 256}')
fi

array=$(sbatch --parsable "${extra[@]}" --array=0-$((tasks - 1)) --cpus-per-task="$cpus" \
  --mem="$mem" --output="$work/logs/%A_%a.log" --export=ALL \
  "$here/merltool_array.sbatch" "$tasks" "$work/reports" "$merltool" "${args[@]}")
array=${array%%;*}
merge=$(sbatch --parsable "${extra[@]}" --dependency=afterany:"$array" \
  --output="$work/logs/%j_merge.log" --export=ALL \
  "$here/merge.sbatch" "$merltool" "$tasks" "$work/reports")
merge=${merge%%;*}
echo "array $array ($tasks tasks over $maps maps, $cpus CPUs and ${mem} MB each)"
echo "merge $merge"
