#!/usr/bin/env bash
# Maps per minute of a batch run as a Slurm job array of 1, 2, 3 … tasks, and
# where the time goes (summed over the tasks' --json stage timings).
#   throughput.sh MERLTOOL [MAPS [TASKS...]]   (defaults: 24 maps; 1 2 3 tasks)
# MAPS maps (128², default quality, the built-in 100-material basis) under two
# probe files, half each; every run starts from an empty cache, so each probe's
# basis images are rendered once per run. Uses $SLURM_CONF when set, else a
# local one-node cluster (local_cluster.sh) under a scratch directory.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
merltool=$(cd "$(dirname "$1")" && pwd)/$(basename "$1")
maps=${2:-24}
shift $(($# >= 2 ? 2 : 1))
tasks=("$@")
((${#tasks[@]})) || tasks=(1 2 3)
work=$(mktemp -d /tmp/merlfit-throughput.XXXXXX)
cd "$work"
trap 'rm -rf "$work"' EXIT
if [ -z "${SLURM_CONF:-}" ]; then
  trap 'bash "$here/local_cluster.sh" stop "$work/slurm"; rm -rf "$work"' EXIT
  eval "$(bash "$here/local_cluster.sh" start "$work/slurm")"
fi
export PATH=$PATH:/usr/sbin
mkdir -p a b
oiiotool --pattern fill:top=3,3,2.5:bottom=0.2,0.25,0.3 256x128 3 -d float -o a/probe.exr
oiiotool --pattern fill:left=0.4,0.3,0.2:right=2,2.5,3 256x128 3 -d float -o b/probe.exr
names=($("$merltool" --synth-basis basis:count=100 >/dev/null && ls basis | sed 's/\.binary$//'))
: >list.txt
for ((k = 0; k < maps; k++)); do
  d=$([ $((k % 2)) = 0 ] && echo a || echo b)
  m=${names[$(((k * 37) % ${#names[@]}))]}
  "$merltool" -q --probe $d/probe.exr --resolution 128 --render "basis/$m.binary" -o $d/$k.exr
  echo $d/$k.exr >>list.txt
done
printf '| tasks | wall s | maps/min | basis images s | class model s | estimates s | rest s |\n'
printf '|---|---|---|---|---|---|---|\n'
for t in "${tasks[@]}"; do
  rm -rf cache run out && mkdir -p out
  start=$(date +%s.%N)
  out=$(bash "$here/submit.sh" --tasks "$t" --cpus 1 --mem 2000 --cache "$work/cache" \
    --work "$work/run" -- "$merltool" -q --batch list.txt --probe '{dir}/probe.exr' --estimate \
    -o 'out/{index}_est.exr')
  jobs=$(awk '{printf "%s%s", sep, $2; sep = ","}' <<<"$out")
  while [ -n "$(squeue -h -j "$jobs" 2>/dev/null)" ]; do sleep 0.2; done
  wall=$(awk -v s="$start" -v e="$(date +%s.%N)" 'BEGIN {printf "%.1f", e - s}')
  [ "$(jq .done run/reports/summary.json)" = "$maps" ] || { echo "run of $t tasks: not all maps done" >&2; exit 1; }
  stage() { jq -s --arg n "$1" '[.[].stages[]? | select(.stage == $n) | .seconds] | add // 0' run/reports/shard-*.json; }
  total=$(jq -s '[.[].total_seconds] | add' run/reports/shard-*.json)
  bi=$(stage "basis images") cm=$(stage "class model") es=$(stage "estimate")
  awk -v t="$t" -v w="$wall" -v m="$maps" -v bi="$bi" -v cm="$cm" -v es="$es" -v tot="$total" \
    'BEGIN {printf "| %d | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f |\n", t, w, m / w * 60, bi, cm, es, tot - bi - cm - es}'
done
