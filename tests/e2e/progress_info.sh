# Progress for farm logs (one line per batch map when stderr is not a
# terminal, none under -q) and the information commands --colorconfiginfo and
# --basisinfo.

common=(--basis "$E2E_BASIS" --quality 0 --resolution 32)
expect_exit 0 mt "${common[@]}" --probe builtin:sky --render synth-paint-red -o a.exr \
  --render synth-gold-glossy -o b.exr --render synth-diffuse-white -o c.exr
expect_exit 0 "$MERLTOOL" --basis "$E2E_BASIS" --quality 0 --threads 2 --probe builtin:sky --batch a.exr,b.exr,c.exr \
  --estimate -o 'out/{stem}.exr'
[ "$(grep -c '^merltool: batch map [0-2] ".*\.exr" done ([1-3]/3 done, [0-9.]* s' err.txt)" = 3 ] ||
  { cat err.txt >&2; fail "expected one progress line per batch map on stderr"; }
grep -q '(3/3 done' err.txt || fail "no line for the last map"
expect_exit 0 mt --basis "$E2E_BASIS" --quality 0 --probe builtin:sky --batch a.exr,b.exr --estimate -o 'out/{stem}.exr'
[ ! -s err.txt ] || { cat err.txt >&2; fail "-q printed progress"; }

# The active OCIO config: spaces, roles, displays and views.
expect_exit 0 "$MERLTOOL" --colorconfiginfo
expect_out '^OCIO config: .*merlfit.ocio'
expect_out 'working space \(role scene_linear\): Linear Rec.709 \(sRGB\)'
expect_out '^  ACEScg  \(primaries R 0.713,0.293'
expect_out '^  scene_linear +Linear Rec.709 \(sRGB\)'
expect_out '^  sRGB - Display: Standard, Raw'

# The basis after --exclude, with the classes of the class method.
expect_exit 0 "$MERLTOOL" -q --basis "$E2E_BASIS" --exclude synth-paint-red --basisinfo
expect_out "^Basis $E2E_BASIS: 11 materials, 33 basis BRDFs, digest [0-9a-f]{32}"
expect_out '^  excluded: synth-paint-red'
expect_out '^Classes \([1-9]'
[ "$(grep -c '^ *[0-9]* synth-' out.txt)" = 11 ] || { cat out.txt >&2; fail "11 material lines"; }
grep -q 'synth-paint-red' <(grep '^ *[0-9]* synth-' out.txt) && fail "excluded material listed"
true
