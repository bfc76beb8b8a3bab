# --batch: many maps, one probe and basis, in one process. The basis images are
# rendered once and reused, maps run in parallel, a bad map is reported on one
# ERROR line and the others complete; the exit code is the worst one.

common=(--basis "$E2E_BASIS" --quality 0)
mkdir -p maps out
for m in synth-diffuse-red synth-paint-red synth-silver-rough; do
  expect_exit 0 mt "${common[@]}" --probe builtin:sky --resolution 32 --render $m -o maps/$m.exr
done
printf '%s\n' synth-diffuse-red.exr '# a comment' missing.exr '' synth-paint-red.exr \
  synth-silver-rough.exr >maps/list.txt

expect_exit 2 "$MERLTOOL" -q --runstats --threads 2 --json batch.json "${common[@]}" \
  --probe builtin:sky --batch maps/list.txt --estimate -o out/{stem}_est.exr \
  --relight builtin:indoor -o out/{index}_{stem}_indoor.exr
[ "$(grep -c '^merltool ERROR: ' err.txt)" -eq 1 ] || { cat err.txt >&2; fail "expected one ERROR line"; }
expect_err '^merltool ERROR: -i : batch map 1 "maps/missing.exr": .*no such file'
expect_err 'batch: 4 maps, 1 failed'
for m in synth-diffuse-red synth-paint-red synth-silver-rough; do
  [ -s out/${m}_est.exr ] || fail "out/${m}_est.exr not written"
done
[ -s out/0_synth-diffuse-red_indoor.exr ] && [ -s out/3_synth-silver-rough_indoor.exr ] \
  || fail "{index} outputs missing"
grep -Eq '^  basis images +1 ' out.txt || { cat out.txt >&2; fail "basis images were not rendered once"; }
grep -Eq '^  estimate +3 ' out.txt || fail "three estimates expected"
grep -q '"exit_code": 2' batch.json || fail "json lacks the batch failure"
grep -q '"input": "maps/missing.exr"' batch.json || fail "json lacks the bad map"

# The shared basis images give the same estimate as a run on its own.
expect_exit 0 mt "${common[@]}" -i maps/synth-paint-red.exr --probe builtin:sky --estimate \
  -o alone.exr --relight builtin:indoor -o alone_indoor.exr
expect_same out/synth-paint-red_est.exr alone.exr 1e-6
expect_same out/2_synth-paint-red_indoor.exr alone_indoor.exr 1e-6

# A batch of 8 maps or more relights each from the relight probe's basis
# images over the whole disk, rendered once, and gives the light of a render of
# each map's mixture (within quality 0's render error): also a masked map,
# whose pixels are picked among the disk's. A probe named with a token renders
# each mixture, as a shorter list does.
oiiotool --pattern constant:color=0,0,0,0 12x32 4 maps/synth-paint-red.exr --paste +0+0 \
  -o maps/masked.exr
expect_exit 0 mt "${common[@]}" -i maps/masked.exr --probe builtin:sky --estimate \
  --relight builtin:indoor -o masked_alone.exr:uncertainty=1
printf '%s\n' synth-paint-red.exr masked.exr synth-diffuse-red.exr synth-silver-rough.exr \
  synth-paint-red.exr synth-diffuse-red.exr synth-silver-rough.exr synth-paint-red.exr \
  >maps/eight.txt
expect_exit 0 "$MERLTOOL" -q --runstats --json eight.json "${common[@]}" --probe builtin:sky \
  --batch maps/eight.txt --estimate --relight builtin:indoor -o out/{index}_eight.exr:uncertainty=1
[ "$(jq '[.relights[] | select(.basis_images)] | length' eight.json)" = 8 ] \
  || fail "a batch of 8 maps did not relight from basis images"
# Rendered once each: the fits' under the sky (the disk, the masked map), the relights'.
grep -Eq '^  basis images +3 ' out.txt || { cat out.txt >&2; fail "expected three sets of images"; }
expect_lt "$(rel_rmse out/0_eight.exr alone_indoor.exr)" 0.01 "paint relit from basis images"
expect_lt "$(rel_rmse out/1_eight.exr masked_alone.exr)" 0.01 "masked map relit from basis images"
# Its σ from the same images: the images of its materials alone, as without them.
sigma() { oiiotool "$1" --ch R=sigma.R,G=sigma.G,B=sigma.B -o "$2"; }
sigma out/1_eight.exr sigma_batch.exr
sigma masked_alone.exr sigma_alone.exr
expect_lt "$(rel_rmse sigma_batch.exr sigma_alone.exr)" 1e-4 "σ of the masked map from basis images"
oiiotool --pattern constant:color=0.5,0.6,0.7 64x32 3 -d float -o maps/probe.hdr
expect_exit 0 mt --json eight_token.json "${common[@]}" --probe builtin:sky \
  --batch maps/eight.txt --estimate --relight '{dir}/probe.hdr' -o out/{index}_token.exr
[ "$(jq '[.relights[] | select(.basis_images)] | length' eight_token.json)" = 0 ] \
  || fail "a per-map relight probe relit from basis images"
[ "$(jq '[.relights[] | select(.basis_images)] | length' batch.json)" = 0 ] \
  || fail "a batch of 4 maps relit from basis images"
# Relit at 440² with 300 basis BRDFs, the images would take 547 MB (over 512
# MiB): each map renders its mixture.
expect_exit 0 mt --json eight_big.json --basis builtin:synth --quality 0 --probe builtin:sky \
  --batch maps/eight.txt --estimate --resolution 440 --relight builtin:indoor -o out/{index}_big.exr
[ "$(jq '[.relights[] | select(.basis_images)] | length' eight_big.json)" = 0 ] \
  || fail "a batch relit at 440² from basis images of 547 MB"

# A relight of MERL files keeps its mixture's table in the cache for the next
# relight of the same weights; the maps of a batch, each fitted there, do not.
expect_exit 0 mt --synth-basis files:count=12
m=synth-silver-rough # left out of the basis: its fit mixes several materials
files=(--cache mcache --basis files --exclude $m --quality 0)
mixture_entries() { ls mcache/mixture-table-*.bin 2>/dev/null | wc -l; }
expect_exit 0 mt "${files[@]}" --probe builtin:sky --batch maps/$m.exr,maps/synth-paint-red.exr \
  --estimate -o out/{stem}_files.exr --relight builtin:indoor -o out/{stem}_files_indoor.exr
[ "$(mixture_entries)" = 0 ] || fail "a batch stored the mixture tables of its maps"
for k in 1 2; do
  expect_exit 0 mt "${files[@]}" --json again_$k.json -i out/${m}_files.exr \
    --relight builtin:indoor -o again_$k.exr
  [ "$(mixture_entries)" = 1 ] || fail "a relight of a stored estimate left $(mixture_entries) tables"
  expect_same out/${m}_files_indoor.exr again_$k.exr 0
done
[ "$(jq '.relights[0].cache_hit' again_1.json)" = false ] || fail "the first relight found a table"
[ "$(jq '.relights[0].cache_hit' again_2.json)" = true ] || fail "the second relight read the files"


# Comma lists; the worst exit code wins (all-black map: 3, beats missing: 2).
oiiotool --pattern constant:color=0,0,0,1 32x32 4 -d float -o maps/black.exr
expect_exit 3 mt "${common[@]}" --probe builtin:sky \
  --batch maps/missing.exr,maps/black.exr,maps/synth-diffuse-red.exr --estimate \
  --write-merl out/{stem}.binary
[ "$(grep -c '^merltool ERROR: ' err.txt)" -eq 2 ] || fail "expected two ERROR lines"
[ -s out/synth-diffuse-red.binary ] || fail "the good map of the comma list was not exported"

# An output without a token would be overwritten by every map: usage error.
expect_exit 1 mt "${common[@]}" --probe builtin:sky --batch maps/list.txt --estimate -o same.exr
expect_err '^merltool ERROR: -o : "same.exr" would be written by each of the 4 maps'
expect_exit 2 mt --probe builtin:sky --batch no_list.txt --estimate
expect_err '^merltool ERROR: --batch : cannot read list "no_list.txt"'
