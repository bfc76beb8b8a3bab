# --batch with --estimate:joint=1: a list line names the maps of one material
# (';' between them), each read under its own probe ({dir}/probe.exr); the
# fit equals the same joint fit on one command line, outputs take the first
# map's tokens, :skip-done=1 looks at every map of a line, and a bad map fails
# only its line.

common=(--basis "$E2E_BASIS" --quality 0)
mkdir -p a b
oiiotool --pattern fill:top=3,3,2.5:bottom=0.2,0.25,0.3 64x32 3 -d float -o a/probe.exr
oiiotool --pattern fill:left=0.4,0.3,0.2:right=2,2.5,3 64x32 3 -d float -o b/probe.exr
for m in synth-paint-red synth-plastic-red-rough; do
  for d in a b; do
    expect_exit 0 mt "${common[@]}" --probe $d/probe.exr --resolution 32 --render $m -o $d/$m.exr
  done
done
printf '%s\n' 'a/synth-paint-red.exr;b/synth-paint-red.exr' \
  'a/synth-plastic-red-rough.exr ; b/synth-plastic-red-rough.exr' 'a/synth-paint-red.exr;b/missing.exr' \
  >list.txt
body=(--batch list.txt:skip-done=1 --probe '{dir}/probe.exr' --estimate:joint=1 -o 'out/{index}_{stem}.exr')
expect_exit 2 mt "${common[@]}" --exclude synth-plastic-red-rough --json r.json "${body[@]}"
[ "$(jq '[.batch[] | select(.exit_code == 0)] | length' r.json)" = 2 ] || fail "not 2 lines done"
[ "$(jq -r '.batch[] | select(.exit_code != 0) | .index' r.json)" = 2 ] || fail "line 2 did not fail alone"
[ "$(attr out/1_synth-plastic-red-rough.exr merlfit:maps)" = 2 ] || fail "merlfit:maps is not 2"
attr out/1_synth-plastic-red-rough.exr merlfit:probes | grep -q "a/probe.exr,.*b/probe.exr" \
  || fail "merlfit:probes does not list both probes in map order"

# The same joint fit on one command line: the same weights.
expect_exit 0 mt "${common[@]}" --exclude synth-plastic-red-rough \
  --probe a/probe.exr -i a/synth-plastic-red-rough.exr --probe b/probe.exr -i b/synth-plastic-red-rough.exr \
  --estimate:joint=1 -o one.exr
for c in R G B; do
  [ "$(attr one.exr merlfit:weights:$c)" = "$(attr out/1_synth-plastic-red-rough.exr merlfit:weights:$c)" ] \
    || fail "weights:$c of the batch line differ from the command-line joint fit"
done

# A rerun skips the lines whose outputs are newer than all their maps; touching
# the second map of line 0 makes it run again.
sleep 1
touch b/synth-paint-red.exr
expect_exit 2 mt "${common[@]}" --exclude synth-plastic-red-rough --json r2.json "${body[@]}"
[ "$(jq -c '[.batch[] | select(.skipped == true) | .index]' r2.json)" = "[1]" ] \
  || fail "skipped lines are $(jq -c '[.batch[] | select(.skipped == true) | .index]' r2.json), expected [1]"

# Only --probe may come before the joint estimate inside --batch.
expect_exit 1 mt "${common[@]}" --batch list.txt --probe '{dir}/probe.exr' --directional 0,0,1 \
  --estimate:joint=1 -o 'out/{index}.exr'
expect_err "only --probe may come before the estimate"
