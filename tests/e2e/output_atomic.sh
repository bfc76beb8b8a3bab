# Outputs are written whole or not at all (temporary file + rename): a failed
# write exits 4 and leaves an existing file byte for byte as it was, and no
# temporary file behind; a failed run never touches outputs.

common=(--basis "$E2E_BASIS" --quality 0)
expect_exit 0 mt "${common[@]}" --probe builtin:sky --resolution 32 \
  --render synth-diffuse-red -o map.exr
no_temp_files() { ! ls -A | grep -q 'merltool-' || { ls -A >&2; fail "temporary files left behind"; }; }

# Missing directories of an output are created; unwritable destinations exit 4
# naming the file.
expect_exit 0 mt -i map.exr -o new_dir/sub/out.exr
[ -s new_dir/sub/out.exr ] || fail "new_dir/sub/out.exr not written"
touch plain_file
expect_exit 4 mt -i map.exr -o plain_file/out.exr
expect_err '^merltool ERROR: -o : cannot write "plain_file/out.exr": cannot create directory "plain_file"'
mkdir -p taken.exr
expect_exit 4 mt -i map.exr -o taken.exr
expect_err '^merltool ERROR: -o : cannot write "taken.exr"'
expect_exit 4 mt -i map.exr -o out.unknownformat
expect_err '^merltool ERROR: -o : cannot write "out.unknownformat"'
expect_exit 4 mt "${common[@]}" -i map.exr --probe builtin:sky --estimate --write-merl plain_file/x.binary
expect_err '^merltool ERROR: --write-merl : .*plain_file/x.binary'
expect_exit 4 mt --synth-basis plain_file/db:count=1
expect_err '^merltool ERROR: --synth-basis : .*plain_file/db'
expect_exit 4 mt --json plain_file/report.json -i map.exr
expect_err '^merltool ERROR: --json : cannot write "plain_file/report.json"'
no_temp_files

# A write that fails half-way (file size limit) leaves the existing file intact.
oiiotool --pattern noise:type=uniform:min=0:max=1 256x256 4 -d float -o big.exr
cp big.exr precious.exr
cp precious.exr precious.orig
expect_exit 4 bash -c 'trap "" XFSZ; ulimit -f 64; exec "$0" -q -i big.exr -o:type=float precious.exr' "$MERLTOOL"
expect_err '^merltool ERROR: -o : cannot write "precious.exr"'
cmp -s precious.exr precious.orig || fail "a failed write changed the existing precious.exr"
no_temp_files

# A run that fails before its -o leaves the existing output alone.
oiiotool --pattern constant:color=0,0,0,1 32x32 4 -d float -o black.exr
cp map.exr est.exr
cp est.exr est.orig
expect_exit 3 mt "${common[@]}" -i black.exr --probe builtin:sky --estimate -o est.exr
cmp -s est.exr est.orig || fail "a failed run changed est.exr"

# A successful write replaces the file whole.
expect_exit 0 mt "${common[@]}" -i map.exr --probe builtin:sky --estimate -o est.exr
cmp -s est.exr est.orig && fail "est.exr was not replaced"
[ -n "$(attr est.exr merlfit:weights:R)" ] || fail "replaced est.exr lacks the estimate"
no_temp_files
