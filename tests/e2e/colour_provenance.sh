# Colour provenance: -i uses what a file carries (merltool's tag, EXR
# chromaticities, oiio:ColorSpace) and refuses when those disagree; a stored
# estimate relit under a config with another working space is lit in the
# space of its weights; outputs record the probe by absolute path and digest,
# and the command line (Software, Exif:ImageHistory).

common=(--basis "$E2E_BASIS" --quality 0)
lin="Linear Rec.709 (sRGB)"
ap1="0.713,0.293,0.165,0.830,0.128,0.044,0.32168,0.33767"
expect_exit 0 mt "${common[@]}" --probe builtin:sky --resolution 32 \
  --render synth-paint-red -o map.exr
expect_exit 0 mt "${common[@]}" -i map.exr --probe builtin:sky --estimate -o est.exr
iinfo -v est.exr | grep -q 'chromaticities: 0.64, 0.33, 0.3, 0.6, 0.15, 0.06, 0.3127, 0.329' ||
  fail "est.exr has no Rec.709 chromaticities"

# oiiotool converts the pixels after merltool tagged them: refused, with the fix.
oiiotool est.exr --colorconvert "$lin" ACEScg -o y.exr
expect_exit 2 mt -i y.exr -o z.exr
expect_err 'merlfit:colorspace says "Linear Rec.709 \(sRGB\)", but another program changed the pixels.*colorconvert.*:colorspace=CS'
[ ! -e z.exr ] || fail "z.exr written"
expect_exit 0 mt -i y.exr:colorspace=ACEScg -o z.exr
expect_same z.exr est.exr 1e-4
# A rewrite that leaves colours alone keeps the tag.
oiiotool est.exr --attrib note hello -o noted.exr
expect_exit 0 mt -i noted.exr -o noted2.exr
expect_same noted2.exr est.exr 0

# Chromaticities: a file without merltool's tag is read in the space they name;
# a tag that contradicts them is refused.
oiiotool map.exr --eraseattrib merlfit:colorspace --eraseattrib chromaticities --colorconvert "$lin" ACEScg \
  --attrib:type=float[8] chromaticities "$ap1" -o acescg_chroma.exr
expect_exit 0 mt -v -i acescg_chroma.exr -o from_chroma.exr
expect_out 'pixels in "ACEScg" \(from chromaticities\)'
expect_same from_chroma.exr map.exr 1e-4
oiiotool map.exr --attrib:type=float[8] chromaticities "$ap1" -o contradict.exr
expect_exit 2 mt -i contradict.exr -o bad.exr
expect_err 'chromaticities are R 0.7130,0.2930.*"ACEScg"'
oiiotool map.exr --eraseattrib 'merlfit:colorspace' \
  --attrib:type=float[8] chromaticities 0.6,0.3,0.3,0.6,0.2,0.1,0.3,0.3 -o odd.exr
expect_exit 0 "$MERLTOOL" -i odd.exr -o odd2.exr
expect_err 'WARNING: -i : "odd.exr": chromaticities .* match no colour space'

# A stored estimate relit under a config whose working space is ACEScg: the
# same light (a probe file tagged Rec.709) as under the fit's config, in
# ACEScg pixels. (Built-in probes are numbers in the working space of each
# config, so they are not the same light.)
sed -e 's/^  scene_linear: .*/  scene_linear: ACEScg/' "$MERLFIT_SOURCE_DIR/ocio_configs/merlfit.ocio" >acescg.ocio
expect_exit 0 mt --probe builtin:indoor --write-probe indoor.exr
expect_exit 0 mt "${common[@]}" -i est.exr --relight indoor.exr -o relit.exr \
  --directional 0,1,1 -o dir.exr
expect_exit 0 mt "${common[@]}" --colorconfig acescg.ocio -i est.exr --relight indoor.exr \
  -o relit_ap1.exr:colorspace=ACEScg --directional 0,1,1 -o dir_ap1.exr:colorspace=ACEScg
oiiotool relit.exr --colorconvert "$lin" ACEScg -o relit_ref.exr
oiiotool dir.exr --colorconvert "$lin" ACEScg -o dir_ref.exr
expect_same relit_ap1.exr relit_ref.exr 2e-3
expect_same dir_ap1.exr dir_ref.exr 1e-4
[ "$(attr relit_ap1.exr merlfit:working_space)" = "$lin" ] || fail "relit keeps the fit's working space"
# A config that lacks the fit's working space: refused naming both.
sed -e 's/^  scene_linear: .*/  scene_linear: ACEScg/' -e 's/Linear Rec.709 (sRGB)/Lin709/g' \
  "$MERLFIT_SOURCE_DIR/ocio_configs/merlfit.ocio" >other.ocio
expect_exit 2 mt "${common[@]}" --colorconfig other.ocio -i est.exr:colorspace=ACEScg \
  --relight builtin:indoor -o x.exr
expect_err 'fitted in working space "Linear Rec.709 \(sRGB\)", which config ".*other.ocio" \(working space "ACEScg"\) does not define'

# Provenance: absolute probe path, its digest, the command line.
expect_exit 0 mt --probe builtin:sky --write-probe sky.exr
expect_exit 0 mt "${common[@]}" -i map.exr --probe sky.exr --estimate -o est_file.exr
[ "$(attr est_file.exr merlfit:probe)" = "$PWD/sky.exr" ] || fail "merlfit:probe $(attr est_file.exr merlfit:probe)"
[ "$(attr est_file.exr merlfit:probe_digest)" = "$(attr est.exr merlfit:probe_digest)" ] ||
  fail "the same probe read from a file has another digest"
[ "$(attr est_file.exr merlfit:probe_digest)" = "$(attr sky.exr merlfit:probe_digest)" ] ||
  fail "probe digest of --write-probe"
attr est_file.exr Software | grep -q "^merltool .* : merltool -q --basis $E2E_BASIS --quality 0 -i map.exr --probe sky.exr --estimate -o est_file.exr" ||
  fail "Software: $(attr est_file.exr Software)"
iinfo -v est_file.exr | grep -q 'Exif:ImageHistory: "merltool.*--render synth-paint-red -o map.exr\\nmerltool.*--estimate -o est_file.exr"' ||
  fail "Exif:ImageHistory: $(iinfo -v est_file.exr | grep ImageHistory)"
