# --write-probe writes the current probe as an image that reads back as the
# same light: exposure applied, a lat-long rotation baked into the pixels.

common=(--basis "$E2E_BASIS" --quality 0 --resolution 32)
expect_exit 0 mt --probe builtin:sky:rotate=90:exposure=-1 --write-probe sky90.exr \
  --probe builtin:indoor --write-probe probes/indoor.hdr
iinfo sky90.exr | grep -q '512 x  256, 3 channel, float openexr' || fail "sky90.exr: $(iinfo sky90.exr)"
[ -s probes/indoor.hdr ] || fail "probes/indoor.hdr (a new directory) not written"
[ "$(attr sky90.exr merlfit:probe)" = "builtin:sky:rotate=90:exposure=-1" ] || fail "merlfit:probe"

# The file lights a material as the built-in probe with the same options does.
expect_exit 0 mt "${common[@]}" --probe builtin:sky:rotate=90:exposure=-1 \
  --render synth-paint-red -o ref.exr --probe sky90.exr --render synth-paint-red -o file.exr
expect_same file.exr ref.exr 1e-5
expect_exit 0 mt "${common[@]}" --probe builtin:indoor --render synth-gold-glossy -o ref2.exr \
  --probe probes/indoor.hdr --render synth-gold-glossy -o file2.exr
e=$(rel_rmse file2.exr ref2.exr)
expect_lt "$e" 0.01 "Radiance HDR round trip of builtin:indoor (RGBE)"

# An angular map cannot take a baked rotation; no probe is a usage error.
oiiotool --pattern constant:color=1,1,1 64x64 3 -d float -o ang.exr
expect_exit 1 mt --probe ang.exr:rotate=30 --write-probe bad.exr
expect_err 'rotation 30 degrees of an angular map'
[ ! -e bad.exr ] || fail "bad.exr written"
expect_exit 1 mt --write-probe bad.exr
expect_err 'no current probe'
