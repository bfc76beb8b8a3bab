#!/usr/bin/env bash
# One task of a Slurm job array = one shard of a merltool batch.
#   sbatch --array=0-$((N-1)) --cpus-per-task=C --mem=MB --output=LOGS/%A_%a.log \
#          merltool_array.sbatch N REPORTS MERLTOOL ARGS... --batch LIST ARGS...
# Task I runs, with the same arguments,
#   MERLTOOL --threads C --cache $MERLFIT_CACHE --json REPORTS/shard-I.json \
#            ARGS... --batch LIST:shard=I/N:skip-done=1 ARGS...
# so a resubmitted array redoes only the maps whose outputs are missing or
# older than their inputs. REPORTS/shard-I.json is the shard's report for
# merltool --batch-summary. MERLFIT_CACHE (exported by submit.sh, inherited by
# the job) should be on a file system every node sees; tasks take turns on its
# entries, so each probe's basis images are rendered once.
#SBATCH --job-name=merltool
#SBATCH --ntasks=1
set -euo pipefail
[ $# -ge 4 ] || { echo "usage: sbatch --array=0-(N-1) $0 N REPORTS MERLTOOL ARGS..." >&2; exit 1; }
shards=$1 reports=$2 merltool=$3
shift 3
task=${SLURM_ARRAY_TASK_ID:?not run as a task of a job array}
threads=${SLURM_CPUS_PER_TASK:-1}
args=()
while [ $# -gt 0 ]; do
  if [ "$1" = "--batch" ] && [ $# -ge 2 ]; then
    args+=("$1" "$2:shard=$task/$shards:skip-done=1")
    shift 2
  else
    args+=("$1")
    shift
  fi
done
mkdir -p "$reports"
cache=()
[ -n "${MERLFIT_CACHE:-}" ] && cache=(--cache "$MERLFIT_CACHE")
echo "merltool_array: task $task of $shards on $(hostname), $threads threads, $(date -u +%FT%TZ)"
exec "$merltool" --threads "$threads" "${cache[@]}" --json "$reports/shard-$task.json" "${args[@]}"
