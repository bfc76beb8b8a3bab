# A stored estimate relit later (-i est.exr --relight/--directional, no solve)
# matches the direct relight; --write-merl exports the same BRDF (its render
# agrees with the relight); a hand-made estimate (oiiotool --attrib) relights
# to the analytic Lambert values; a different basis is refused (exit 2).

common=(--basis "$E2E_BASIS" --quality 0)
expect_exit 0 mt "${common[@]}" --probe builtin:sky --resolution 32 \
  --render synth-paint-red -o map.exr
expect_exit 0 mt "${common[@]}" -i map.exr --probe builtin:sky --estimate -o est.exr \
  --relight builtin:indoor -o direct_indoor.exr \
  --directional 0,1,1 -o direct_dir.exr \
  --write-merl est.binary

# Relight the stored estimate: no --probe, no solve, the same pixels.
expect_exit 0 "$MERLTOOL" -q --runstats "${common[@]}" -i est.exr \
  --relight builtin:indoor -o stored_indoor.exr --directional 0,1,1 -o stored_dir.exr
grep -q 'estimate' out.txt && fail "relighting a stored estimate solved again"
grep -q 'basis images' out.txt && fail "relighting a stored estimate rendered basis images"
expect_same stored_indoor.exr direct_indoor.exr 1e-6
expect_same stored_dir.exr direct_dir.exr 1e-6
for f in stored_indoor.exr stored_dir.exr; do
  [ "$(attr $f merlfit:basis_digest)" = "$(attr est.exr merlfit:basis_digest)" ] \
    || fail "$f does not carry the estimate"
done

# The exported MERL file is the same BRDF: rendering it gives the relight.
[ "$(stat -c %s est.binary)" -eq $((12 + 8 * 3 * 1458000)) ] || fail "est.binary size"
expect_exit 0 mt --probe builtin:indoor --resolution 32 --quality 0 --render est.binary -o merl_indoor.exr
expect_lt "$(rel_rmse merl_indoor.exr direct_indoor.exr)" 1e-3 "render of --write-merl vs relight"

# A basis that differs from the fit's is refused with the reason.
expect_exit 2 mt "${common[@]}" --exclude synth-diffuse-white -i est.exr --relight builtin:indoor -o x.exr
expect_err '^merltool ERROR: --relight : estimate of "est.exr": the estimate was fitted with 12 materials'
expect_exit 2 mt --basis builtin:synth:count=13 -i est.exr --write-merl x.binary
expect_err '^merltool ERROR: --write-merl : .*fitted with 12 materials, the current basis .* has 13'
[ ! -e x.exr ] && [ ! -e x.binary ] || fail "a refused relight wrote output"

# Hand-made estimate: weights selecting synth-diffuse-white (material 2, albedo
# 0.8) written with oiiotool into an ordinary image.
onehot() { local s="" i; for i in $(seq 0 35); do [ "$i" -eq "$1" ] && s="$s,1" || s="$s,0"; done; echo "${s#,}"; }
oiiotool est.exr --attrib:type=float[36] merlfit:weights:R "$(onehot 6)" \
  --attrib:type=float[36] merlfit:weights:G "$(onehot 7)" \
  --attrib:type=float[36] merlfit:weights:B "$(onehot 8)" -o white_est.exr
W=64
for l in "0,0,1" "0,1,0" "1,1,1"; do
  expect_exit 0 mt --basis "$E2E_BASIS" --resolution $W -i white_est.exr --directional $l -o lambert.exr
  # Mean of 0.8 max(0, n.l) over the pixel centres of the disk (SPEC §2).
  want=$(awk -v w=$W -v l="$l" 'BEGIN {split(l, d, ","); n = sqrt(d[1]^2 + d[2]^2 + d[3]^2);
    s = 0; c = 0; for (j = 0; j < w; j++) for (i = 0; i < w; i++) {
      x = 2 * (i + 0.5) / w - 1; y = 1 - 2 * (j + 0.5) / w; r = x * x + y * y;
      if (r < 1) { z = sqrt(1 - r); v = (x * d[1] + y * d[2] + z * d[3]) / n; if (v > 0) s += v; c++ } }
    printf "%.9g", 0.8 * s / c}')
  got=$(oiiotool lambert.exr --printstats | awk '/Stats Avg:/ {printf "%.9g", $3 / $6}')
  awk -v a="$got" -v b="$want" 'BEGIN {d = (a - b) / b; if (d < 0) d = -d; exit !(d < 2e-3)}' \
    || fail "directional $l: mean $got on the sphere, Lambert gives $want"
done
oiiotool --pattern constant:color=1,1,1 64x32 3 -d float -o white_probe.exr
expect_exit 0 mt "${common[@]}" --resolution 32 -i white_est.exr --relight white_probe.exr -o furnace.exr
oiiotool furnace.exr --ch A,A,A,A --mulc 0.8,0.8,0.8,1 -o golden.exr
expect_same furnace.exr golden.exr 0.005
