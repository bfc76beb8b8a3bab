# Joint fit of several maps (--estimate:joint=1) and uncertainty outputs
# (-o :uncertainty=1): metadata of SPEC §7, the sigma channels, the class
# posterior in --json, and the usage errors of the order rules.

common=(--basis "$E2E_BASIS" --quality 0 --exclude synth-paint-red)
# Maps of one material (held out of the fitting basis) under two probes, the
# second three stops darker.
expect_exit 0 mt --basis "$E2E_BASIS" --quality 0 --resolution 32 \
  --probe builtin:sky --render synth-paint-red -o sky.exr \
  --probe builtin:indoor:exposure=-3 --render synth-paint-red -o indoor.exr \
  --probe builtin:studio --render synth-paint-red -o studio_truth.exr

# Joint fit: each map under the probe current when it was read.
expect_exit 0 mt "${common[@]}" --json joint.json \
  --probe builtin:sky -i sky.exr --probe builtin:indoor:exposure=-3 -i indoor.exr \
  --estimate:joint=1 -o joint.exr:uncertainty=1 \
  --relight builtin:studio -o studio.exr:uncertainty=1 \
  --directional 0,1,1 -o dir.exr:uncertainty=1 -o dir_plain.exr
[ "$(attr joint.exr merlfit:maps)" = "2" ] || fail "merlfit:maps is not 2: $(attr joint.exr merlfit:maps)"
probes=$(attr joint.exr merlfit:probes)
case "$probes" in builtin:sky*,builtin:indoor*) ;; *) fail "merlfit:probes: $probes" ;; esac
[ -n "$(attr joint.exr merlfit:map_weights)" ] || fail "no merlfit:map_weights"
[ -n "$(attr joint.exr merlfit:uncertainty)" ] || fail "no merlfit:uncertainty"
for f in joint.exr studio.exr dir.exr; do
  iinfo -v "$f" | grep -q 'sigma.R, sigma.G, sigma.B' || { iinfo -v "$f" >&2; fail "$f has no sigma channels"; }
done
iinfo -v dir_plain.exr | grep -q sigma && fail "a plain -o wrote sigma channels"
[ -z "$(attr dir_plain.exr merlfit:uncertainty)" ] || fail "a plain -o wrote merlfit:uncertainty"
# σ is positive somewhere on the sphere and finite (oiiotool stats of the channels).
max=$(oiiotool studio.exr --ch sigma.R,sigma.G,sigma.B --printstats | awk '/Stats Max:/ {m = $3; for (i = 4; i <= 5; i++) if ($i > m) m = $i; print m}')
expect_lt 0 "$max" "max sigma of the relit image"
oiiotool studio.exr --ch sigma.R,sigma.G,sigma.B --printstats |
  awk '/NanCount|InfCount/ {for (i = 3; i <= NF; i++) if ($i != 0) bad = 1} END {exit bad}' || fail "non-finite sigma"
# The joint fit relights the held-out material: the error is small.
expect_lt "$(rel_rmse studio.exr studio_truth.exr)" 0.25 "joint fit relit under studio"

# Class posterior in the metadata and --json: K probabilities summing to 1.
python3 - joint.json <<'PY' || fail "class probabilities in --json"
import json, sys
e = json.load(open(sys.argv[1]))["estimates"][0]
p = e["class_probabilities"]
assert len(p) == len(e["candidates"]) > 0, p
assert abs(sum(p) - 1) < 1e-9, p
assert e["joint"] and len(e["maps"]) == 2, e["maps"]
assert all("probability" in c for c in e["candidates"])
PY
probs=$(attr joint.exr merlfit:class_probabilities)
[ -n "$probs" ] || fail "no merlfit:class_probabilities"
awk -v s="$probs" 'BEGIN {n = split(s, a, ","); t = 0; for (i = 1; i <= n; i++) t += a[i]; exit !(t > 0.999 && t < 1.001)}' \
  || fail "merlfit:class_probabilities do not sum to 1: $probs"

# A single estimate carries the class posterior too, and maps = 1.
expect_exit 0 mt "${common[@]}" -i sky.exr --probe builtin:sky --estimate -o single.exr
[ "$(attr single.exr merlfit:maps)" = "1" ] || fail "single estimate: merlfit:maps"
[ -n "$(attr single.exr merlfit:class_probabilities)" ] || fail "single: no class probabilities"
iinfo -v single.exr | grep -q sigma && fail "a plain estimate wrote sigma channels"

# A probe given after the last map lights nothing of the joint fit.
expect_exit 1 mt "${common[@]}" --probe builtin:sky -i sky.exr --probe builtin:indoor \
  --estimate:joint=1 -o x.exr
expect_err '^merltool ERROR: --estimate:joint=1 : --probe "builtin:indoor" lights no map'
# uncertainty=1 on an image that is not an estimate's, on a stored estimate, on PNG.
expect_exit 1 mt -i sky.exr -o x.exr:uncertainty=1
expect_err 'uncertainty=1 : "sky.exr" is not an image of --estimate'
expect_exit 1 mt "${common[@]}" -i joint.exr --relight builtin:indoor -o x.exr:uncertainty=1
expect_err 'not fitted in this run'
expect_exit 1 mt "${common[@]}" -i sky.exr --probe builtin:sky --estimate -o x.png:uncertainty=1
expect_err 'sigma channels are in the working space'
expect_exit 1 mt "${common[@]}" -i sky.exr --probe builtin:sky --estimate:joint=2
expect_err ':joint=2 is not 0 or 1'
[ ! -e x.exr ] && [ ! -e x.png ] || fail "a refused run wrote output"
