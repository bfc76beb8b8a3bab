#!/usr/bin/env bash
# The merge step, a job that runs after every task of the array has ended
# (submit.sh gives it --dependency=afterany:ARRAY, so failed or cancelled
# tasks do not block it): one summary of all shard reports, and its exit code
# (0 only when every map of the list is done) as the job's.
#   sbatch --dependency=afterany:JOB merge.sbatch MERLTOOL N REPORTS
#SBATCH --job-name=merltool-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --mem=256M
set -uo pipefail
merltool=$1 shards=$2 reports=$3
files=()
for ((i = 0; i < shards; i++)); do files+=("$reports/shard-$i.json"); done
"$merltool" --batch-summary "$reports/summary.json" "${files[@]}"
