# White furnace through the whole tool: a Lambertian MERL table made with
# oiiotool and the merl.imageio plugin (an independent path to the file
# format), rendered by merltool under constant probes in both layouts, must be
# its albedo on every sphere pixel; the mask must be the disk of SPEC §2.

W=48
albedo=0.5
v=$(awk -v a=$albedo 'BEGIN {printf "%.9g", a / 3.14159265358979}')
oiiotool --pattern constant:color=$v,$v,$v,1 180x8100 4 -d float -o lambert.binary
[ "$(stat -c %s lambert.binary)" -eq $((12 + 8 * 3 * 1458000)) ] || fail "MERL file size"

oiiotool --pattern constant:color=1,1,1 64x32 3 -d float -o white_latlong.exr
oiiotool --pattern constant:color=1,1,1 32x32 3 -d float -o white_angular.exr

# Pixel centres inside the unit disk (SPEC §2), counted independently.
disk=$(awk -v w=$W 'BEGIN {n = 0; for (j = 0; j < w; j++) for (i = 0; i < w; i++) {
  x = 2 * (i + 0.5) / w - 1; y = 1 - 2 * (j + 0.5) / w; if (x * x + y * y < 1) n++ }; print n}')

for probe in white_latlong.exr white_angular.exr; do
  for q in 0 1; do
    out=furnace_${q}_$probe
    expect_exit 0 mt --probe $probe --resolution $W --quality $q --render lambert.binary -o $out
    oiiotool $out --ch A,A,A,A --mulc $albedo,$albedo,$albedo,1 -o golden.exr
    expect_same $out golden.exr 0.005
    alpha_sum=$(oiiotool $out --ch A --printstats | awk -v n=$((W * W)) '/Stats Avg:/ {printf "%.0f", $3 * n}')
    [ "$alpha_sum" -eq "$disk" ] || fail "$out: $alpha_sum pixels on the sphere, expected $disk"
  done
done

# Exposure scales light exactly; rotating a constant probe changes nothing
# beyond the discretisation error of the furnace.
expect_exit 0 mt --probe white_latlong.exr:exposure=1 --resolution $W --quality 0 \
  --render lambert.binary -o furnace_exposed.exr
oiiotool furnace_0_white_latlong.exr --mulc 2,2,2,1 -o doubled.exr
expect_same furnace_exposed.exr doubled.exr 1e-5
expect_exit 0 mt --probe white_latlong.exr:rotate=37 --resolution $W --quality 0 \
  --render lambert.binary -o furnace_rotated.exr
expect_same furnace_rotated.exr furnace_0_white_latlong.exr 0.005

# The map records what made it.
[ "$(attr furnace_0_white_latlong.exr merlfit:material)" = lambert ] || fail "merlfit:material"
[ -n "$(attr furnace_0_white_latlong.exr merlfit:working_space)" ] || fail "merlfit:working_space"
