# A real Slurm cluster on this machine (samples/farm/local_cluster.sh: munged,
# slurmctld, slurmd under the scratch directory, stopped whatever happens)
# runs a batch of 12 maps under two probes (one map missing) as a 3-task job
# array through samples/farm/submit.sh, with the merge as a dependent job.
# Checks every output, the merged summary (11 done, 1 failed), the exit code,
# that each probe's basis images were rendered once across all tasks sharing
# the cache, then that a resubmission after a task cancelled mid-run redoes
# only the maps whose outputs are missing. Skips (77) where Slurm cannot start.

farm=$MERLFIT_SOURCE_DIR/samples/farm
cluster=$WORK/slurm
command -v jq >/dev/null || { echo "SKIP: jq is not installed" >&2; exit 77; }
cleanup() { bash "$farm/local_cluster.sh" stop "$cluster" >/dev/null 2>&1 || true; }
trap cleanup EXIT
set +e
started=$(bash "$farm/local_cluster.sh" start "$cluster" 2>start_err.txt)
rc=$?
set -e
if [ $rc -eq 77 ]; then
  echo "SKIP: $(cat start_err.txt)" >&2
  exit 77
fi
[ $rc -eq 0 ] || { cat start_err.txt >&2; fail "local_cluster.sh start exited $rc"; }
eval "$started" # SLURM_CONF
export PATH=$PATH:/usr/sbin

# Two probe files; six maps rendered under each, listed interleaved; one listed
# map does not exist. {dir}/probe.exr is each map's probe.
common=(--basis "$E2E_BASIS" --quality 0)
mkdir -p a b out out2
oiiotool --pattern fill:top=3,3,2.5:bottom=0.2,0.25,0.3 64x32 3 -d float -o a/probe.exr
oiiotool --pattern fill:left=0.4,0.3,0.2:right=2,2.5,3 64x32 3 -d float -o b/probe.exr
mats=(synth-diffuse-red synth-paint-red synth-silver-rough synth-gold-glossy synth-plastic-red-rough synth-velvet-blue)
for d in a b; do
  for m in "${mats[@]}"; do
    expect_exit 0 mt "${common[@]}" --probe $d/probe.exr --resolution 32 --render $m -o $d/$m.exr
  done
done
: >list.txt
for k in 0 1 2 3 4 5; do
  if [ $k = 3 ]; then echo a/missing-map.exr >>list.txt; else echo a/${mats[k]}.exr >>list.txt; fi
  echo b/${mats[k]}.exr >>list.txt
done

job=(-q "${common[@]}" --batch list.txt --probe '{dir}/probe.exr' --estimate
     -o 'out/{index}_{stem}_est.exr' --write-merl 'out/{index}_{stem}.binary')
wait_jobs() { # bounded wait until none of the jobs is pending or running
  for _ in $(seq 600); do
    [ -z "$(squeue -h -j "$1" 2>/dev/null)" ] && return 0
    sleep 0.25
  done
  squeue >&2; tail -n 20 "$cluster"/log/*.log >&2
  fail "jobs $1 still queued after 150 s"
}
submit() { # submit.sh output -> $array $merge
  bash "$farm/submit.sh" "$@" >submit.txt 2>submit_err.txt || { cat submit_err.txt >&2; fail "submit.sh $*"; }
  array=$(awk '$1 == "array" {print $2}' submit.txt)
  merge=$(awk '$1 == "merge" {print $2}' submit.txt)
  [ -n "$array" ] && [ -n "$merge" ] || { cat submit.txt >&2; fail "submit.sh printed no job ids"; }
}

# --- 1. the whole list: 3 tasks, memory from a calibration run of the first map
submit --tasks 3 --cpus 1 --cache "$WORK/cache" --work "$WORK/farm" -- "$MERLTOOL" "${job[@]}"
grep -Eq "^array [0-9]+ \(3 tasks over 12 maps, 1 CPUs and [0-9]+ MB each\)" submit.txt \
  || { cat submit.txt >&2; fail "submit.sh did not size the array"; }
wait_jobs "$array,$merge"
for k in 0 1 2 3 4 5; do
  for d in a b; do
    [ $d = a ] && i=$((2 * k)) || i=$((2 * k + 1))
    [ "$d$k" = a3 ] && continue
    [ -s "out/${i}_${mats[k]}_est.exr" ] && [ -s "out/${i}_${mats[k]}.binary" ] \
      || fail "outputs of map $i ($d/${mats[k]}) missing"
  done
done
s=farm/reports/summary.json
[ -s $s ] || { cat farm/logs/*merge.log >&2; fail "the merge job wrote no summary"; }
[ "$(jq .maps $s)" = 12 ] && [ "$(jq .done $s)" = 11 ] && [ "$(jq .failed $s)" = 1 ] \
  && [ "$(jq .missing $s)" = 0 ] || { cat $s >&2; fail "summary is not 12 maps, 11 done, 1 failed"; }
[ "$(jq -r '.failures[0].input' $s)" = a/missing-map.exr ] && [ "$(jq '.failures[0].index' $s)" = 6 ] \
  || fail "the failure is not map 6 a/missing-map.exr"
jq -r '.failures[0].error' $s | grep -q "missing-map.exr" || fail "the failure has no error message"
[ "$(jq .exit_code $s)" = 2 ] || fail "summary exit code is not 2"
expect_exit 2 "$MERLTOOL" --batch-summary again.json farm/reports/shard-{0,1,2}.json
expect_out '12 maps, 11 done .*1 failed, 0 missing'
# The merge job's own exit code is the summary's.
scontrol show job "$merge" | grep -q "ExitCode=2:0" || { scontrol show job "$merge" >&2; fail "merge job did not exit 2"; }
# Every task ran its share; maps of one probe stay together (shard 0: probe a only).
[ "$(jq -c '.shard.maps' farm/reports/shard-0.json)" = "[0,2,4,6]" ] || fail "shard 0 is not maps 0,2,4,6"
[ "$(jq -c '.shard.maps' farm/reports/shard-2.json)" = "[5,7,9,11]" ] || fail "shard 2 is not maps 5,7,9,11"
# Each probe's basis images were rendered once, by one task (the others read the cache).
# (merlfit:probe and the report name a probe file by its absolute path.)
rendered=$(jq -r '.estimates[]? | select(.counts.cache_hit == false) | .probe' farm/reports/*.json |
  sed "s|^$PWD/||" | sort)
[ "$(echo $rendered)" = "a/probe.exr b/probe.exr" ] || fail "basis images rendered for: $rendered (expected once per probe)"

# --- 2. a new array; one task is cancelled while it runs; the resubmission
# redoes only the maps without outputs. Each map relights under its own
# probe, so that each renders its mixture and the task is still running when
# cancelled (under one probe, 12 maps relight from its basis images: every
# map after the first would take milliseconds).
job2=(-q "${common[@]}" --resolution 64 --batch list.txt --probe '{dir}/probe.exr' --estimate
      --relight '{dir}/probe.exr' -o 'out2/{index}_{stem}_indoor.exr')
submit --tasks 3 --cpus 1 --mem 600 --cache "$WORK/cache" --work "$WORK/farm2" -- "$MERLTOOL" "${job2[@]}"
# Task 1 (maps 1, 3, 8, 10) is cancelled once its first map is written.
for _ in $(seq 400); do
  ls out2/1_*_indoor.exr >/dev/null 2>&1 && break
  sleep 0.05
done
scancel "${array}_1"
wait_jobs "$array,$merge"
[ "$(jq .missing farm2/reports/summary.json)" -ge 1 ] || fail "the cancelled task's maps are not missing"
before=$(ls out2 | sort)
missing=()
for i in $(seq 0 11); do
  ls out2/${i}_*_indoor.exr >/dev/null 2>&1 || missing+=($i)
done
submit --tasks 3 --cpus 1 --mem 600 --cache "$WORK/cache" --work "$WORK/farm2" -- "$MERLTOOL" "${job2[@]}"
wait_jobs "$array,$merge"
ran=$(jq -r '.batch[] | select(.skipped != true) | .index' farm2/reports/shard-*.json | sort -n)
[ "$(echo $ran)" = "${missing[*]}" ] || fail "reran maps '$(echo $ran)', expected the missing '${missing[*]}'"
s=farm2/reports/summary.json
[ "$(jq .done $s)" = 11 ] && [ "$(jq .failed $s)" = 1 ] && [ "$(jq .missing $s)" = 0 ] \
  || { cat $s >&2; fail "after the resubmission: not 11 done, 1 failed"; }
[ "$(jq .skipped $s)" = $((12 - ${#missing[@]})) ] || fail "skipped count is not $((12 - ${#missing[@]}))"
