# Colour management of outputs and inputs: -o :colorspace= converts through
# OCIO like oiiotool does and records the space so -i converts it back; PNG
# quick looks go through the config's sRGB display; an oiiotool chain (crop,
# colour conversion) prepares a map that merltool fits like the original.

common=(--basis "$E2E_BASIS" --quality 0)
lin="Linear Rec.709 (sRGB)"
expect_exit 0 mt "${common[@]}" --probe builtin:sky --resolution 32 \
  --render synth-paint-red -o map.exr
[ "$(attr map.exr merlfit:working_space)" = "$lin" ] || fail "working space of map.exr"

# ACEScg output agrees with oiiotool's own OCIO conversion, and reads back.
expect_exit 0 mt -i map.exr -o map_acescg.exr:colorspace=ACEScg
oiiotool map.exr --colorconvert "$lin" ACEScg -o ref_acescg.exr
expect_same map_acescg.exr ref_acescg.exr 1e-4
[ "$(attr map_acescg.exr merlfit:colorspace)" = ACEScg ] || fail "merlfit:colorspace"
[ "$(attr map_acescg.exr merlfit:working_space)" = "$lin" ] || fail "merlfit:working_space"
expect_exit 0 mt -i map_acescg.exr -o back.exr
expect_same back.exr map.exr 1e-4
# The oiiotool file (no merlfit:colorspace) needs the space said on -i.
expect_exit 0 mt -i ref_acescg.exr:colorspace=ACEScg -o back2.exr
expect_same back2.exr map.exr 1e-4
# The command-modifier form is the same as the argument form.
expect_exit 0 mt -i:colorspace=ACEScg ref_acescg.exr -o:colorspace=ACEScg again.exr
expect_same again.exr map_acescg.exr 1e-5

# 8-bit quick looks: the sRGB display transform of the config, quantised.
expect_exit 0 mt -i map.exr -o look.png -o look.jpg
iinfo look.png | grep -q 'uint8 png' || fail "look.png is not 8-bit"
[ -s look.jpg ] || fail "look.jpg"
oiiotool map.exr --ociodisplay "sRGB - Display" Standard -d uint8 -o ref_look.png
expect_same look.png ref_look.png 0.0041

# half-float EXR on request.
expect_exit 0 mt -i map.exr -o:type=half half.exr
iinfo half.exr | grep -q 'half openexr' || fail "half.exr is not half"

# An oiiotool chain: the sphere inside a larger "photo", cropped (keeping its
# offset), converted to ACEScg, then fitted; the fit equals that of the map.
oiiotool map.exr --pattern constant:color=0.02,0.03,0.04,1 48x40 4 -d float --paste +5+3 -o photo.exr
oiiotool photo.exr --crop 32x32+5+3 --colorconvert "$lin" ACEScg -o prepared.exr
expect_exit 0 mt "${common[@]}" -i prepared.exr:colorspace=ACEScg --probe builtin:sky \
  --estimate -o est_prepared.exr
expect_exit 0 mt "${common[@]}" -i map.exr --probe builtin:sky --estimate -o est_direct.exr
expect_same est_prepared.exr est_direct.exr 1e-3 1

# Renderer outputs with extra channels are read as their R, G, B, A; grey maps
# become RGB.
oiiotool map.exr --ch R,G,B,A,Z=0.5 -o with_depth.exr
expect_exit 0 mt -i with_depth.exr -o rgba.exr
expect_same rgba.exr map.exr 0
oiiotool map.exr --ch G -o grey.exr
expect_exit 0 mt -i grey.exr -o grey_rgb.exr
iinfo -v grey_rgb.exr | grep -q 'channel list: R, G, B$' || fail "grey map not expanded to RGB"
