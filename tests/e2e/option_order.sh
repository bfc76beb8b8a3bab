# Option order (SPEC §7) and nothing silently ignored: a pending --render takes
# a later --resolution/--quality; a setting, modifier or batch token that can
# affect nothing, an unknown colour space, display or view, and an output that
# cannot be written are errors found before any work, with no output written.

P=(--probe builtin:sky)

# A --resolution after --render applies to it; so does a --quality.
expect_exit 0 mt "${P[@]}" --render synth-gold-glossy --resolution 32 -o late.exr
iinfo late.exr | grep -q ' 32 x   32' || { iinfo late.exr >&2; fail "late --resolution ignored"; }
expect_exit 0 mt "${P[@]}" --resolution 32 --render synth-gold-glossy --quality 0 -o q0.exr
expect_exit 0 mt "${P[@]}" --resolution 32 --quality 0 --render synth-gold-glossy -o q0_first.exr
expect_same q0.exr q0_first.exr
# Each render takes the settings current when its image is first used.
expect_exit 0 mt "${P[@]}" --render synth-gold-glossy --resolution 16 -o a16.exr \
  --render synth-gold-glossy --resolution 24 -o a24.exr
iinfo a16.exr | grep -q ' 16 x   16' || fail "first render not 16x16"
iinfo a24.exr | grep -q ' 24 x   24' || fail "second render not 24x24"

# no_output FILE...: none of the files exists (the refused run wrote nothing).
no_output() { local f; for f in "$@"; do [ ! -e "$f" ] || fail "a refused run wrote $f"; done; }

# Settings that can affect nothing: exit 1 naming them, before any work.
expect_exit 1 mt "${P[@]}" --render synth-gold-glossy -o x1.exr --quality 3
expect_err '^merltool ERROR: --quality : --quality 3 can affect nothing'
no_output x1.exr
expect_exit 1 mt "${P[@]}" --resolution 32 -i late.exr -o x2.exr
expect_err '^merltool ERROR: --resolution : --resolution 32 can affect nothing: no --render'
no_output x2.exr
expect_exit 1 mt --basis "$E2E_BASIS" "${P[@]}" -i late.exr --estimate -o x3.exr --exclude synth-gold-glossy
expect_err '^merltool ERROR: --exclude : --exclude synth-gold-glossy can affect nothing'
no_output x3.exr
expect_exit 1 mt "${P[@]}" --resolution 16 --resolution 32 --render synth-gold-glossy -o x4.exr
expect_err '^merltool ERROR: --resolution : --resolution 16 can affect nothing: --resolution 32 replaces it'
no_output x4.exr
expect_exit 1 mt "${P[@]}" --render synth-gold-glossy:quality=1 --quality 2 -o x5.exr
expect_err '^merltool ERROR: --quality : --quality 2 can affect nothing'
no_output x5.exr
expect_exit 1 mt --basis "$E2E_BASIS" "${P[@]}" -i late.exr -o x6.exr
expect_err '^merltool ERROR: --basis : --basis builtin:synth:count=12 can affect nothing'
no_output x6.exr
# The same value given twice is one setting.
expect_exit 0 mt --quality 0 "${P[@]}" --quality 0 --render synth-gold-glossy --resolution 16 -o twice.exr

# Unknown :name=value modifiers on a file name, and unknown batch tokens.
expect_exit 1 mt -i late.exr -o t.exr:bogus=1
expect_err '^merltool ERROR: -o : :bogus= is not an option of -o'
no_output t.exr t.exr:bogus=1
expect_exit 1 mt -i late.exr:bogus=1 -o t.exr
expect_err '^merltool ERROR: -i : :bogus= is not an option of -i'
expect_exit 1 mt --probe builtin:sky:bogus=1 --render synth-gold-glossy -o t.exr
expect_err '^merltool ERROR: --probe : :bogus= is not an option of --probe'
expect_exit 1 mt --basis "$E2E_BASIS" "${P[@]}" -i late.exr --estimate --write-merl t.binary:bogus=1
expect_err '^merltool ERROR: --write-merl : :bogus= is not an option of --write-merl \(it takes none\)'
no_output t.binary t.binary:bogus=1
expect_exit 1 mt -i late.exr -o 'out_{bogus}.exr'
expect_err '^merltool ERROR: -o : "\{bogus\}" in "out_\{bogus\}.exr" is not a batch token'
expect_exit 1 mt --basis "$E2E_BASIS" "${P[@]}" --batch late.exr,q0.exr --estimate -o 'o_{stem}_{bogus}.exr'
expect_err '"\{bogus\}" in "o_\{stem\}_\{bogus\}.exr" is not a batch token'
expect_exit 1 mt -i late.exr -o '{stem}.exr'
expect_err '^merltool ERROR: -o : "\{stem\}" in "\{stem\}.exr" is a batch token, but no --batch'
no_output out_*.exr o_*.exr '{stem}.exr'
# Colons that do not start a :word= suffix stay in the name.
cp late.exr 'a:b.exr'
expect_exit 0 mt -i 'a:b.exr' -o 'c:1.exr'
[ -s 'c:1.exr' ] || fail "a name with a colon was not written"

# Colour spaces, displays and views are checked against the config before the
# first stage (the fit below would take seconds).
fit=(--basis "$E2E_BASIS" "${P[@]}" --estimate)
expect_exit 2 mt -i late.exr:colorspace=nonsense "${fit[@]}" -o x7.exr
expect_err '^merltool ERROR: -i : unknown colour space "nonsense"'
expect_exit 2 mt -i late.exr "${fit[@]}" -o ok.exr -o x7.exr:colorspace=nonsense
expect_err '^merltool ERROR: -o : unknown colour space "nonsense"'
expect_exit 1 mt -i late.exr "${fit[@]}" -o ok.exr -o x7.png:display=nonsense
expect_err '^merltool ERROR: -o : "x7.png": .*no display "nonsense"'
expect_exit 1 mt -i late.exr "${fit[@]}" -o ok.exr -o x7.png:view=nonsense
expect_err '^merltool ERROR: -o : "x7.png": .*no view "nonsense"'
expect_exit 2 mt -i late.exr "${fit[@]}" -o ok.exr --relight builtin:indoor:colorspace=nonsense -o x7.exr
expect_err '^merltool ERROR: --relight : unknown colour space "nonsense"'
expect_exit 2 mt "${P[@]}" --write-probe x7.exr:colorspace=nonsense
expect_err '^merltool ERROR: --write-probe : unknown colour space "nonsense"'
no_output ok.exr x7.exr x7.png
grep -q 'stage' err.txt && fail "work started before the check"

# Outputs that cannot be written, --json among them, are found before any work.
touch plain
mkfifo fifo.json
mkdir dir.json
for bad in plain/sub/r.json fifo.json dir.json; do
  expect_exit 4 mt --json "$bad" -i late.exr "${fit[@]}" -o ok.exr
  expect_err "^merltool ERROR: --json : cannot write \"$bad\""
  no_output ok.exr
done
expect_exit 4 mt -i late.exr "${fit[@]}" -o ok.exr -o plain/x.exr
expect_err '^merltool ERROR: -o : cannot write "plain/x.exr": cannot create directory "plain"'
expect_exit 4 mt -i late.exr "${fit[@]}" -o ok.exr -o x.qqq
expect_err '^merltool ERROR: -o : cannot write "x.qqq": no image format writes the extension'
expect_exit 4 mt -i late.exr "${fit[@]}" -o ok.exr --write-merl plain/x.binary
expect_err '^merltool ERROR: --write-merl : write_merl "plain/x.binary": cannot create directory'
no_output ok.exr
# A --json report into a missing directory: the directory is made.
expect_exit 0 mt --json new/dir/r.json -i late.exr -o copy.exr
[ -s new/dir/r.json ] || fail "no --json report in a new directory"

# A modifier that can affect nothing: λ of a method without regularisation.
expect_exit 1 mt --basis "$E2E_BASIS" "${P[@]}" -i late.exr --estimate:method=lsq:lambda=0.1 -o x8.exr
expect_err '^merltool ERROR: --estimate : :lambda=0.1 can affect nothing: method=lsq has no regularisation'
no_output x8.exr
