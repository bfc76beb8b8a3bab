# MERL files are ordinary images to merltool (the in-process merl format, no
# OIIO_LIBRARY_PATH needed): -i gold.binary -o gold.exr and back gives the same
# file bit for bit (values that are exact in float, as the synthetic ones).

expect_exit 0 mt --synth-basis db:count=12:only=synth-gold-glossy
env -u OIIO_LIBRARY_PATH "$MERLTOOL" -q -i db/synth-gold-glossy.binary -o gold.exr \
  || fail "merltool could not read a MERL file without OIIO_LIBRARY_PATH"
iinfo gold.exr | grep -q '180 x 8100, 4 channel' || fail "gold.exr is not the 180x8100 RGBA image"
env -u OIIO_LIBRARY_PATH "$MERLTOOL" -q -i gold.exr -o gold_back.binary || fail "EXR -> MERL"
cmp db/synth-gold-glossy.binary gold_back.binary || fail "MERL -> EXR -> MERL changed the file"

# The written file and the procedural basis material render the same map.
expect_exit 0 mt --basis "$E2E_BASIS" --quality 0 --probe builtin:sky --resolution 24 \
  --render db/synth-gold-glossy.binary -o from_file.exr \
  --render synth-gold-glossy -o from_basis.exr
expect_same from_file.exr from_basis.exr 1e-5
