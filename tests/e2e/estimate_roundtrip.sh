# Estimation through the tool: a map rendered from a material inside the basis
# is recovered almost exactly; the re-rendering carries every key of SPEC §5,
# its merlfit:rmse agrees with an independent oiiotool comparison, and
# --json / --runstats report the run.

common=(--basis "$E2E_BASIS" --quality 0)
expect_exit 0 mt "${common[@]}" --probe builtin:sky --resolution 32 \
  --render synth-plastic-red-rough -o map.exr
expect_exit 0 "$MERLTOOL" -q --runstats --json report.json "${common[@]}" -i map.exr \
  --probe builtin:sky --estimate -o est.exr

# Every key of SPEC §5, with the types OpenEXR keeps.
iinfo -v est.exr >meta.txt
for key in merlfit:weights:R merlfit:weights:G merlfit:weights:B merlfit:basis \
           merlfit:basis_digest merlfit:class merlfit:class_index merlfit:lambda \
           merlfit:rmse merlfit:candidate_errors merlfit:probe merlfit:probe_rotate \
           merlfit:working_space merlfit:version oiio:ColorSpace; do
  grep -q "^ *$key:" meta.txt || fail "est.exr lacks $key"
done
grep -Eq 'merlfit:weights:R: .*\[36 x float\]' meta.txt || fail "weights are not float[36]"
[ "$(attr est.exr merlfit:probe)" = builtin:sky ] || fail "merlfit:probe"
names=$(attr est.exr merlfit:basis)
[ "$(echo "$names" | tr ',' '\n' | wc -l)" -eq 12 ] || fail "merlfit:basis names 12 materials"
echo "$names" | tr ',' '\n' | grep -qx synth-plastic-red-rough || fail "basis names"

# The re-rendering matches its input (material inside the basis), and the
# stored rmse is the relative RMSE an independent comparison measures.
err=$(rel_rmse est.exr map.exr)
expect_lt "$err" 0.03 "relative RMSE of the re-rendering"
rmse=$(attr est.exr merlfit:rmse)
awk -v a="$err" -v b="$rmse" 'BEGIN {d = a - b; if (d < 0) d = -d; exit !(d <= 0.02 * b + 1e-6)}' \
  || fail "merlfit:rmse $rmse differs from the measured $err"

# Same size, alpha = the input's mask.
oiiotool est.exr --ch A -o est_alpha.exr
oiiotool map.exr --ch A -o map_alpha.exr
expect_same est_alpha.exr map_alpha.exr 0

# Reports: stage timings on stdout, the JSON document with its sections.
expect_out_file() { grep -Eq -- "$2" "$1" || { cat "$1" >&2; fail "$1 does not match '$2'"; }; }
expect_out_file out.txt '^merltool runstats:'
expect_out_file out.txt '^  basis images +1 '
expect_out_file out.txt '^  estimate +1 '
expect_out_file out.txt '^  peak memory'
for key in '"settings"' '"stages"' '"estimates"' '"candidates"' '"condition"' '"path"' \
           '"chosen": true' '"warnings"' '"exit_code": 0' '"pairs"' '"class"'; do
  expect_out_file report.json "$key"
done
# The relative noise the fit used: estimated (a clean map: small), or as given.
jq -e '.estimates[0].noise > 0 and .estimates[0].noise < 0.01' report.json >/dev/null \
  || fail "the estimate's noise in --json: $(jq '.estimates[0].noise' report.json)"
expect_exit 0 "$MERLTOOL" -q --json given.json "${common[@]}" -i map.exr \
  --probe builtin:sky --estimate:noise=0.02 -o est_given.exr
[ "$(jq '.estimates[0].noise' given.json)" = 0.02 ] || fail "a given :noise= is the noise used"

# The cache keeps the Gram matrices beside the basis images, and the next
# process reads both (test_cache_entries shows the Gram entry is read, not
# rebuilt): the same weights.
for run in 1 2; do
  expect_exit 0 "$MERLTOOL" -q --cache gcache --json gram$run.json "${common[@]}" -i map.exr \
    --probe builtin:sky --estimate -o gram$run.exr
done
[ "$(ls gcache/gram-*.bin | wc -l)" = 1 ] || fail "--estimate left no Gram entry in --cache"
[ "$(jq '.estimates[0].counts.cache_hit' gram2.json)" = true ] || fail "the second fit rendered"
jq -e '.estimates[0].seconds_gram >= 0' gram2.json >/dev/null || fail "no seconds_gram in --json"
[ "$(attr gram1.exr merlfit:weights:R)" = "$(attr gram2.exr merlfit:weights:R)" ] \
  || fail "the fit with a cached Gram has other weights"

# Entries whose header claims a terabyte (sparse files, so valid files of
# that size) are rebuilt like any other bad entry, not allocated.
sparse=1
for entry in gcache/basis-images-*.bin gcache/gram-*.bin; do
  printf '\x00\x00\x00\x00\x00\x01\x00\x00' | dd of="$entry" bs=1 seek=16 conv=notrunc status=none
  truncate -s $(((1 << 40) + 32)) "$entry" 2>/dev/null || sparse=0
done
if [ $sparse = 0 ]; then
  echo "estimate_roundtrip: skipped the terabyte entries (no sparse file of that size here)" >&2
else
  expect_exit 0 "$MERLTOOL" -q --cache gcache --json gram3.json "${common[@]}" -i map.exr \
    --probe builtin:sky --estimate -o gram3.exr
  [ "$(jq '.estimates[0].counts.cache_hit' gram3.json)" = false ] || fail "a forged entry was a hit"
  [ "$(attr gram1.exr merlfit:weights:R)" = "$(attr gram3.exr merlfit:weights:R)" ] \
    || fail "the fit after forged entries has other weights"
  [ "$(stat -c %s gcache/basis-images-*.bin)" -lt 100000000 ] || fail "the forged entry was not replaced"
fi

# Baselines are methods of the same command; their images say so.
for method in lsq tikhonov nnls; do
  expect_exit 0 mt "${common[@]}" -i map.exr --probe builtin:sky \
    --estimate:method=$method -o est_$method.exr
  [ "$(attr est_$method.exr merlfit:method)" = $method ] || fail "merlfit:method $method"
  [ "$(attr est_$method.exr merlfit:class_index)" = -1 ] || fail "baseline class_index"
done
expect_exit 0 mt "${common[@]}" -i map.exr --probe builtin:sky --estimate:lambda=auto -o est_auto.exr
expect_lt "$(rel_rmse est_auto.exr map.exr)" 0.05 "relative RMSE with lambda=auto"

# Leave-one-out: without the material the fit is worse but sane.
expect_exit 0 mt "${common[@]}" --exclude synth-plastic-red-rough -i map.exr --probe builtin:sky \
  --estimate -o est_loo.exr
names=$(attr est_loo.exr merlfit:basis)
echo "$names" | tr ',' '\n' | grep -qx synth-plastic-red-rough && fail "excluded material in basis"
expect_lt "$(rel_rmse est_loo.exr map.exr)" 0.5 "leave-one-out relative RMSE"

# Only the work the outputs need: a render builds no basis images and no class
# model, a baseline no class model.
expect_exit 0 "$MERLTOOL" -q --runstats "${common[@]}" --probe builtin:sky --resolution 24 \
  --render synth-paint-red -o lazy.exr
grep -Eq '^  (basis images|class model) ' out.txt && { cat out.txt >&2; fail "--render did extra work"; }
expect_exit 0 "$MERLTOOL" -q --runstats --no-cache "${common[@]}" -i map.exr --probe builtin:sky \
  --estimate:method=nnls
grep -Eq '^  class model ' out.txt && fail "a baseline built the class model"
grep -Eq '^  basis images +1 ' out.txt || fail "the baseline did not render basis images"
