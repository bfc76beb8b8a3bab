# Quick looks go through the config's display transform, as oiiotool
# --ociodisplay does: the default display and view for PNG/JPEG, :display= and
# :view= to pick others (any format then display-referred), :exposure=EV
# before the transform; :colorspace= still writes scene-referred pixels.

lin="Linear Rec.709 (sRGB)"
expect_exit 0 mt --basis "$E2E_BASIS" --quality 0 --probe builtin:sky --resolution 32 \
  --render synth-gold-glossy -o map.exr

# A config whose default display is not sRGB: its default view must be used.
sed -e 's/^displays:$/displays:\n  Flat:\n    - !<View> {name: Log, colorspace: ACEScg}\n    - !<View> {name: Plain, colorspace: sRGB - Texture}/' \
    -e 's/^active_displays: .*/active_displays: [Flat, sRGB - Display]/' \
    -e 's/^active_views: .*/active_views: [Log, Plain, Standard, Raw]/' \
    "$MERLFIT_SOURCE_DIR/ocio_configs/merlfit.ocio" >flat.ocio
oiiotool --colorconfig flat.ocio map.exr --ociodisplay:from="$lin" Flat Log -d uint8 -o ref_flat.png
expect_exit 0 mt --colorconfig flat.ocio -i map.exr -o flat.png
expect_same flat.png ref_flat.png 0.0041
[ "$(attr flat.png merlfit:view)" = Log ] || fail "merlfit:view of flat.png"

# :view= and :exposure= on the bundled config.
oiiotool map.exr --ociodisplay:from="$lin" "sRGB - Display" Raw -d uint8 -o ref_raw.png
expect_exit 0 mt -i map.exr -o raw.png:view=Raw
expect_same raw.png ref_raw.png 0.0041
oiiotool map.exr --mulc 0.25,0.25,0.25,1 --ociodisplay:from="$lin" "sRGB - Display" Standard \
  -d uint8 -o ref_dark.png
expect_exit 0 mt -i map.exr -o dark.jpg:exposure=-2 -o dark.png:exposure=-2
expect_same dark.png ref_dark.png 0.0041
[ -s dark.jpg ] || fail "dark.jpg"

# :display= on an EXR writes display-referred float pixels, tagged as such.
oiiotool map.exr --ociodisplay:from="$lin" "sRGB - Display" Standard -o ref_disp.exr
expect_exit 0 mt -i map.exr -o disp.exr:display="sRGB - Display"
expect_same disp.exr ref_disp.exr 1e-5
[ "$(attr disp.exr merlfit:colorspace)" = "sRGB - Texture" ] || fail "merlfit:colorspace of disp.exr"

# :colorspace= on a PNG: scene-referred pixels converted to that space.
oiiotool map.exr --colorconvert "$lin" ACEScg -d uint8 -o ref_cs.png
expect_exit 0 mt -i map.exr -o cs.png:colorspace=ACEScg
expect_same cs.png ref_cs.png 0.0041

# Unknown display or view, or a transform option that can do nothing: usage errors.
expect_exit 1 mt -i map.exr -o bad.png:view=Filmic
expect_err 'no view "Filmic".*views: Standard, Raw'
expect_exit 1 mt -i map.exr -o bad.png:display=Cinema
expect_err 'no display "Cinema"'
expect_exit 1 mt -i map.exr -o bad.exr:exposure=1
expect_err 'exposure= sets the exposure of a display transform'
expect_exit 1 mt -i map.exr -o bad.png:colorspace=ACEScg:view=Raw
expect_err 'cannot go with :display='
[ ! -e bad.png ] && [ ! -e bad.exr ] || fail "a refused output was written"

# Outputs into missing directories: created.
expect_exit 0 mt -i map.exr -o deep/er/look.png -o deep/map.exr
[ -s deep/er/look.png ] && [ -s deep/map.exr ] || fail "outputs in new directories"
