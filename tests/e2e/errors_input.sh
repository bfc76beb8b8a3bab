# Every bad input of SPEC §6 fails with its exit code and one ERROR line that
# names the command, the file and the values; never a crash or a zero image.

common=(--basis "$E2E_BASIS" --quality 0)
expect_exit 0 mt "${common[@]}" --probe builtin:sky --resolution 32 \
  --render synth-diffuse-red -o map.exr
one_error() { [ "$(grep -c '^merltool ERROR: ' err.txt)" -eq 1 ] || { cat err.txt >&2; fail "expected one ERROR line"; }; }

# Missing files.
expect_exit 2 mt -i missing.exr
expect_err '^merltool ERROR: -i : cannot read "missing.exr"'
one_error
expect_exit 2 mt --probe missing_probe.hdr
expect_err '^merltool ERROR: --probe : .*"missing_probe.hdr"'
expect_exit 2 mt --probe builtin:nowhere
expect_err '^merltool ERROR: --probe : .*nowhere'
expect_exit 2 mt --probe builtin:sky --render missing.binary
expect_err '^merltool ERROR: --render : .*"missing.binary"'

# MERL files: truncated, header that does not match the layout.
v=0.1
oiiotool --pattern constant:color=$v,$v,$v,1 180x8100 4 -d float -o good.binary
head -c 100000 good.binary >truncated.binary
expect_exit 2 mt --probe builtin:sky --resolution 16 --render truncated.binary
expect_err '^merltool ERROR: --render : read_merl "truncated.binary": .*100000'
cp good.binary wrong_dims.binary
printf '\x5a\x00\x00\x00' | dd of=wrong_dims.binary bs=1 seek=8 conv=notrunc 2>/dev/null
expect_exit 2 mt --probe builtin:sky --resolution 16 --render wrong_dims.binary
expect_err '^merltool ERROR: --render : read_merl "wrong_dims.binary": .*90x90x90'

# Maps: non-square, NaN pixels (count and first position), all black (exit 3).
oiiotool --pattern constant:color=0.5,0.5,0.5,1 32x16 4 -d float -o wide.exr
expect_exit 2 mt "${common[@]}" -i wide.exr --probe builtin:sky --estimate
expect_err '^merltool ERROR: --estimate : .*"wide.exr".*square.*32x16'
one_error
oiiotool --pattern constant:color=2,2,2,1 3x2 4 -d float --powc 1e39 --mulc 0,0,0,1 -o nan_patch.exr
oiiotool nan_patch.exr map.exr --paste +14+15 -o map_nan.exr
expect_exit 2 mt "${common[@]}" -i map_nan.exr --probe builtin:sky --estimate -o never.exr
expect_err '^merltool ERROR: --estimate : .*"map_nan.exr".*6 .*NaN/Inf.*\(14, 15\)'
[ ! -e never.exr ] || fail "a failed estimate wrote its output"
oiiotool --pattern constant:color=0,0,0,1 32x32 4 -d float -o black_map.exr
expect_exit 3 mt "${common[@]}" -i black_map.exr --probe builtin:sky --estimate
expect_err '^merltool ERROR: --estimate : .*"black_map.exr".*black'

# Probes: all black (exit 3), NaN, a shape that is neither 2:1 nor 1:1.
oiiotool --pattern constant:color=0,0,0 64x32 3 -d float -o black_probe.exr
expect_exit 3 mt "${common[@]}" -i map.exr --probe black_probe.exr --estimate
expect_err '^merltool ERROR: --probe : .*"black_probe.exr".*black'
oiiotool nan_patch.exr --resize 64x32 -o nan_probe.exr
expect_exit 2 mt --probe nan_probe.exr
expect_err '^merltool ERROR: --probe : .*"nan_probe.exr".*NaN'
oiiotool --pattern constant:color=1,1,1 48x32 3 -d float -o odd_probe.exr
expect_exit 2 mt --probe odd_probe.exr
expect_err '^merltool ERROR: --probe : .*"odd_probe.exr".*48x32'

# Unknown colour spaces, on input, probe and output.
expect_exit 2 mt -i map.exr:colorspace=NoSuchSpace
expect_err '^merltool ERROR: -i : unknown colour space "NoSuchSpace"'
expect_exit 2 mt --probe builtin:sky:colorspace=NoSuchSpace
expect_err '^merltool ERROR: --probe : unknown colour space "NoSuchSpace"'
expect_exit 2 mt -i map.exr -o out.exr:colorspace=NoSuchSpace
expect_err '^merltool ERROR: -o : unknown colour space "NoSuchSpace"'
[ ! -e out.exr ] || fail "output written in an unknown colour space"
expect_exit 2 mt --colorconfig missing.ocio -i map.exr -o out.exr
expect_err '^merltool ERROR: --colorconfig : .*missing.ocio'

# Bases: empty directory, missing path, excluded name that does not exist.
mkdir -p empty_basis
expect_exit 2 mt --basis empty_basis --quality 0 -i map.exr --probe builtin:sky --estimate
expect_err '^merltool ERROR: --estimate : .*"empty_basis".*empty'
expect_exit 2 mt --basis no_such_dir --quality 0 -i map.exr --probe builtin:sky --estimate
expect_err '^merltool ERROR: --estimate : .*"no_such_dir"'
expect_exit 2 mt "${common[@]}" --exclude synth-unobtainium -i map.exr --probe builtin:sky --estimate
expect_err '^merltool ERROR: --estimate : .*"synth-unobtainium"'

# An image carrying a damaged estimate is refused when read.
expect_exit 0 mt "${common[@]}" -i map.exr --probe builtin:sky --estimate -o est.exr
oiiotool est.exr --attrib merlfit:basis "synth-a,synth-b" -o damaged.exr
expect_exit 2 mt "${common[@]}" -i damaged.exr --relight builtin:indoor -o x.exr
expect_err '^merltool ERROR: -i : "damaged.exr": read_estimate_metadata: merlfit:weights:R holds 36 weights'
