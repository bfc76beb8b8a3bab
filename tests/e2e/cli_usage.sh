# Usage errors (exit 1, one ERROR line naming the command), --help and --version.

expect_exit 0 "$MERLTOOL" --help
expect_out '^Global options:'
expect_out '^Estimation:'
expect_out '^Rendering and relighting:'
expect_out '^Batch:'
expect_out '^Examples:'
expect_out '--write-merl FILE.binary'

expect_exit 0 "$MERLTOOL" --version
expect_out '^merltool [0-9]+\.[0-9]+\.[0-9]+'

expect_exit 1 "$MERLTOOL" --frobnicate
expect_err '^merltool ERROR: --frobnicate : unknown command'
[ "$(grep -c 'merltool ERROR' err.txt)" -eq 1 ] || fail "more than one ERROR line"

expect_exit 1 "$MERLTOOL"                    # nothing to do: usage on stderr
expect_err '^Usage: merltool'

expect_exit 1 "$MERLTOOL" --probe builtin:sky -o
expect_err '^merltool ERROR: -o : missing argument FILE'

expect_exit 1 "$MERLTOOL" --estimate:lamda=0.1
expect_err 'merltool ERROR: --estimate : :lamda= is not an option of --estimate'

expect_exit 1 "$MERLTOOL" --estimate:lambda
expect_err 'merltool ERROR: --estimate : modifier "lambda" .* is not of the form :name=value'

expect_exit 1 "$MERLTOOL" --resolution big
expect_err 'merltool ERROR: --resolution : "big" is not a resolution'

expect_exit 1 "$MERLTOOL" --threads -3
expect_err 'merltool ERROR: --threads : "-3" is not a thread count'

expect_exit 1 "$MERLTOOL" --quality 9
expect_err 'merltool ERROR: --quality : "9" is not a quality level 0..4'

# Commands in an impossible order fail before any work: nothing is written.
expect_exit 1 "$MERLTOOL" --probe builtin:sky --resolution 16 --render synth-diffuse-white \
  -o first.exr --write-merl x.binary
expect_err 'merltool ERROR: --write-merl : no current estimate'
[ ! -e first.exr ] || fail "a doomed run wrote first.exr"

expect_exit 1 "$MERLTOOL" -i nothing.exr --estimate
expect_err 'merltool ERROR: --estimate : no current probe'

expect_exit 1 "$MERLTOOL" --relight builtin:indoor
expect_err 'merltool ERROR: --relight : no current estimate'

# Malformed option values are usage errors found before any work.
expect_exit 1 "$MERLTOOL" --basis "$E2E_BASIS" --probe builtin:sky --resolution 16 \
  --render synth-diffuse-white -o early.exr --estimate:method=magic
expect_err 'merltool ERROR: --estimate : :method=magic is not one of classes, lsq, tikhonov, nnls'
[ ! -e early.exr ] || fail "a run with a usage error wrote early.exr"
expect_exit 1 "$MERLTOOL" --probe builtin:sky --resolution 16 --render synth-diffuse-white \
  --estimate --directional 1,0
expect_err 'merltool ERROR: --directional : "1,0" is not a direction X,Y,Z'
expect_exit 1 "$MERLTOOL" --probe builtin:sky --resolution 16 --render synth-diffuse-white \
  --estimate --directional 0,0,0
expect_err 'merltool ERROR: --directional : the direction toward the light is zero'
expect_exit 1 "$MERLTOOL" --probe builtin:sky:layout=cube
expect_err 'merltool ERROR: --probe : :layout=cube is not one of latlong, angular, auto'
expect_exit 1 "$MERLTOOL" --probe builtin:sky:rotate=left
expect_err 'merltool ERROR: --probe : :rotate=left is not a finite number'
expect_exit 1 "$MERLTOOL" --probe builtin:sky --render x.binary:quality=7
expect_err 'merltool ERROR: --render : :quality=7 is outside 0..4'
expect_exit 1 "$MERLTOOL" -i x.exr -o y.exr:type=int128
expect_err 'merltool ERROR: -o : :type=int128 is not one of half, float, uint8, uint16'
expect_exit 1 "$MERLTOOL" --probe builtin:sky -i x.exr --estimate:lambda=-1
expect_err 'merltool ERROR: --estimate : :lambda=-1 must be >= 0 and at most 3.4e38, or auto'
expect_exit 1 "$MERLTOOL" --synth-basis db:count=0
expect_err 'merltool ERROR: --synth-basis : :count=0 must be in 1..100'
