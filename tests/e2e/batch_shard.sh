# --batch LIST:shard=I/N and :skip-done=1 in one process, and --batch-summary:
# shards split the list without overlap (maps of one probe together, {index}
# the position in the whole list), a rerun skips maps whose outputs are newer
# than their inputs, the summary counts done, failed and missing maps and exits
# with the code to act on.

common=(--basis "$E2E_BASIS" --quality 0)
mkdir -p p q out
oiiotool --pattern fill:top=3,3,2.5:bottom=0.2,0.25,0.3 64x32 3 -d float -o p/probe.exr
oiiotool --pattern fill:left=0.4,0.3,0.2:right=2,2.5,3 64x32 3 -d float -o q/probe.exr
for d in p q; do
  for m in synth-diffuse-red synth-paint-red; do
    expect_exit 0 mt "${common[@]}" --probe $d/probe.exr --resolution 32 --render $m -o $d/$m.exr
  done
done
printf '%s\n' p/synth-diffuse-red.exr q/synth-diffuse-red.exr p/synth-paint-red.exr \
  q/missing.exr q/synth-paint-red.exr >list.txt
body=(--probe '{dir}/probe.exr' --estimate -o 'out/{index}_{stem}.exr')

# Shard 0 of 2 takes probe p's maps (0, 2), shard 1 those of q (1, 3, 4).
expect_exit 0 mt "${common[@]}" --json s0.json --batch list.txt:shard=0/2 "${body[@]}"
[ "$(jq -c .shard.maps s0.json)" = "[0,2]" ] || fail "shard 0 is $(jq -c .shard.maps s0.json)"
[ -s out/0_synth-diffuse-red.exr ] && [ -s out/2_synth-paint-red.exr ] || fail "{index} is not the list position"
# Before shard 1 runs, its maps are missing: exit 2, one report file missing.
expect_exit 2 "$MERLTOOL" --batch-summary sum.json s0.json s1.json
expect_out '5 maps, 2 done .*0 failed, 3 missing'
[ "$(jq -c '[.missing_maps[].index]' sum.json)" = "[1,3,4]" ] || fail "missing maps are not 1, 3, 4"
[ "$(jq -r '.missing_reports[0]' sum.json)" = s1.json ] || fail "s1.json is not listed as missing"
expect_exit 2 mt "${common[@]}" --json s1.json --batch list.txt:shard=1/2 "${body[@]}"
[ "$(jq -c .shard.maps s1.json)" = "[1,3,4]" ] || fail "shard 1 is $(jq -c .shard.maps s1.json)"
expect_exit 2 "$MERLTOOL" --batch-summary sum.json s0.json s1.json
expect_out '5 maps, 4 done .*1 failed, 0 missing'
[ "$(jq -r '.failures[0].input' sum.json)" = q/missing.exr ] || fail "the failure is not q/missing.exr"
[ "$(jq '.seconds_per_map.maps_timed' sum.json)" = 4 ] || fail "time per map not reported"

# skip-done: nothing to redo but the bad map; a newer input is redone.
expect_exit 2 mt "${common[@]}" --json r.json --batch list.txt:skip-done=1 "${body[@]}"
[ "$(jq -c '[.batch[] | select(.skipped != true) | .index] | sort' r.json)" = "[3]" ] \
  || fail "skip-done reran $(jq -c '[.batch[] | select(.skipped != true) | .index]' r.json)"
touch -d '+2 seconds' p/synth-paint-red.exr
expect_exit 2 mt "${common[@]}" --json r.json --batch list.txt:skip-done=1 "${body[@]}"
[ "$(jq -c '[.batch[] | select(.skipped != true) | .index] | sort' r.json)" = "[2,3]" ] \
  || fail "a map newer than its output was not redone"
# Reports of different runs of the same list merge; the latest result of a map wins.
expect_exit 2 "$MERLTOOL" --batch-summary sum.json s0.json s1.json r.json
expect_out '5 maps, 4 done'

# Usage errors, before any work.
expect_exit 1 mt "${common[@]}" --batch list.txt:shard=2/2 "${body[@]}"
expect_err '^merltool ERROR: --batch : :shard=2/2: need 0 <= I < N'
expect_exit 1 mt "${common[@]}" --batch list.txt:shard=x "${body[@]}"
expect_err ':shard=x is not I/N'
expect_exit 1 mt "${common[@]}" --batch list.txt:skip-done=1 --probe p/probe.exr --estimate
expect_err ':skip-done=1 can affect nothing'
expect_exit 1 "$MERLTOOL" --batch-summary sum.json
expect_err '^merltool ERROR: --batch-summary : needs OUT.json and at least one REPORT.json'
expect_exit 2 "$MERLTOOL" --batch-summary sum.json none1.json none2.json
expect_err 'none of the 2 reports exists'
echo '{"not": "a report"}' >bad.json
expect_exit 2 "$MERLTOOL" --batch-summary sum.json bad.json
expect_err '"bad.json" is not the --json report of a --batch run'
