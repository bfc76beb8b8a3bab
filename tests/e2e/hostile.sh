# Hostile input (SPEC §6): a table of cases, each with the exit code and a
# fragment of the one ERROR line it must give. Every case also writes over an
# existing output that must survive unchanged, must end within its time limit
# (no run blocks on an input) and must leave no temporary file behind.

common=(--basis "$E2E_BASIS" --quality 0)
expect_exit 0 mt "${common[@]}" --probe builtin:sky --resolution 16 \
  --render synth-diffuse-red -o keep.exr
cp keep.exr keep.orig
oiiotool --pattern constant:color=0.1,0.1,0.1,1 180x8100 4 -d float -o good.binary

# merl DIMS VALUE FILE : a MERL file of header DIMS and every stored value VALUE.
merl() {
  perl -e 'my @d = split(/,/, $ARGV[0]); print pack("l<3", @d);
           print pack("d<", $ARGV[1]) x (3 * 90 * 90 * 180)' "$1" "$2" >"$3"
}
merl 90,90,180 1e300 huge.binary
merl 90,90,180 -1 missing_all.binary
perl -e 'print pack("l<3", 1 << 30, 3, 1)' >dims_2p30.binary
perl -e 'print pack("l<3", 0x7fffffff, 0x7fffffff, 0x7fffffff)' >dims_max.binary
perl -e 'print pack("l<3", -90, 90, 180)' >dims_negative.binary
cp good.binary nan.binary
perl -e 'print pack("d<", 9**9**9 / 9**9**9)' | dd of=nan.binary bs=1 seek=$((12 + 8 * 777)) conv=notrunc 2>/dev/null
for n in 0 5 11 12 13 4096 34992011; do head -c "$n" good.binary >"trunc_$n.binary"; done
cp good.binary long.binary && printf 'x' >>long.binary

# Special files and names.
mkfifo fifo.binary fifo.exr fifo.txt fifo.ocio
ln -s loop.binary loop.binary
ln -s loop.exr loop.exr
mkdir -p dir.exr fifo_basis huge_basis
mkfifo fifo_basis/a.binary
cp good.binary fifo_basis/b.binary
cp huge.binary huge_basis/a.binary && cp good.binary huge_basis/b.binary && cp good.binary huge_basis/c.binary
long300=$(printf 'n%.0s' $(seq 300))
deep=$(printf 'd/%.0s' $(seq 2100))x.exr
printf 'fifo.exr\n' >list_fifo.txt
# A sparse terabyte of zeros named as an image (OIIO's search of every reader
# read it for minutes), a misnamed PNG and an image without an extension.
sparse_ok=1
truncate -s 1T zeros.exr 2>/dev/null || sparse_ok=0
oiiotool keep.exr -d uint8 -o png_named.png && mv png_named.png png_named.exr
cp keep.exr no_extension
cp keep.exr keep.qqq

# Numbers.
oiiotool --pattern constant:color=0,0,0,1 16x16 4 -d float -o black.exr

n_cases=0
# case CODE FRAGMENT CMD... : CMD exits CODE within 60 s with one ERROR line
# matching FRAGMENT (grep -E); keep.exr is unchanged; no temporary remains.
case_() {
  local want=$1 frag=$2
  shift 2
  n_cases=$((n_cases + 1))
  set +e
  timeout 60 "$@" >out.txt 2>err.txt
  local got=$?
  set -e
  [ "$got" -ne 124 ] || fail "case $n_cases '$*' blocked (killed after 60 s)"
  [ "$got" -eq "$want" ] || { cat err.txt >&2; fail "case $n_cases '$*' exited $got, expected $want"; }
  if [ -n "$frag" ]; then
    grep -Eq -- "$frag" err.txt || { cat err.txt >&2; fail "case $n_cases '$*': stderr does not match '$frag'"; }
  fi
  if [ "$want" -ne 0 ] && [ "${1##*/}" = merltool ]; then
    [ "$(grep -c '^merltool ERROR: ' err.txt)" -eq 1 ] || { cat err.txt >&2; fail "case $n_cases '$*': expected one ERROR line"; }
  fi
  cmp -s keep.exr keep.orig || fail "case $n_cases '$*' changed an existing output"
  ! ls -a | grep -Eq '^\.mft-|\.tmp$' || fail "case $n_cases '$*' left a temporary: $(ls -a | grep -E '^\.mft-|\.tmp$')"
}
M=("$MERLTOOL" -q)
P=(--probe builtin:sky --resolution 16 --quality 0)
PE=(--probe builtin:sky --quality 0) # for a fit (--resolution sizes renders only)

# --- special files: never opened and waited on, named in the message ---------
case_ 2 'render : read_merl "fifo.binary": is a FIFO' "${M[@]}" "${P[@]}" --render fifo.binary -o keep.exr
case_ 2 '-i : .*"fifo.exr": is a FIFO' "${M[@]}" -i fifo.exr -o keep.exr
case_ 2 'probe : read_probe "fifo.exr": is a FIFO' "${M[@]}" --probe fifo.exr --render good.binary -o keep.exr
case_ 2 'colorconfig : .*"fifo.ocio": is a FIFO' "${M[@]}" --colorconfig fifo.ocio "${P[@]}" --render good.binary -o keep.exr
case_ 2 'batch : .*"fifo.txt": is a FIFO' "${M[@]}" "${common[@]}" "${PE[@]}" --batch fifo.txt --estimate -o 'keep{index}.exr'
case_ 2 '"fifo.txt": is a FIFO' "${M[@]}" --basis fifo.txt "${P[@]}" --render synth-diffuse-red -o keep.exr
case_ 2 '"fifo_basis/a.binary": is a FIFO' "${M[@]}" --basis fifo_basis "${PE[@]}" -i keep.exr --estimate -o keep.exr
case_ 2 'batch map 0 "fifo.exr": .*is a FIFO' "${M[@]}" "${common[@]}" "${PE[@]}" --batch list_fifo.txt --estimate -o 'keep{index}.exr'
case_ 2 '"/dev/null": is a character device' "${M[@]}" -i /dev/null -o keep.exr
case_ 2 '"dir.exr": is a directory' "${M[@]}" -i dir.exr -o keep.exr
case_ 2 '"loop.binary": a symbolic link loop' "${M[@]}" "${P[@]}" --render loop.binary -o keep.exr
case_ 2 '"loop.exr": a symbolic link loop' "${M[@]}" -i loop.exr -o keep.exr
case_ 2 'name too long' "${M[@]}" -i "$long300.exr" -o keep.exr
case_ 2 'name too long' "${M[@]}" "${P[@]}" --render "$long300.binary" -o keep.exr
case_ 2 'name too long' "${M[@]}" -i "$deep" -o keep.exr
if [ $sparse_ok = 1 ]; then
  case_ 2 '-i : .*"zeros.exr": "zeros.exr" is not an OpenEXR file' "${M[@]}" -i zeros.exr -o keep.exr
  case_ 2 'read_probe "zeros.exr": "zeros.exr" is not an OpenEXR file' "${M[@]}" --probe zeros.exr --render good.binary -o keep.exr
else
  echo "hostile: skipped the sparse terabyte image (no sparse file of that size here)" >&2
fi
case_ 2 '"png_named.exr": "png_named.exr" is not an OpenEXR file' "${M[@]}" -i png_named.exr -o keep.exr
case_ 2 '"no_extension": the name has no extension to choose an image format by' "${M[@]}" -i no_extension -o keep.exr
case_ 2 '"keep.qqq": no image format reads the extension ".qqq"' "${M[@]}" -i keep.qqq -o keep.exr
# The plugin never blocks; OIIO itself tries every other reader on a failed
# open, and libtiff would wait on a FIFO, hence try_all_readers=0.
case_ 1 'is a FIFO' env OPENIMAGEIO_OPTIONS=try_all_readers=0 iinfo fifo.binary

# --- MERL files: sizes, dims, values ------------------------------------------
for n in 0 5 11; do
  case_ 2 "read_merl \"trunc_$n.binary\": file has $n bytes, shorter than the 12-byte header" \
    "${M[@]}" "${P[@]}" --render "trunc_$n.binary" -o keep.exr
done
for n in 12 13 4096 34992011; do
  case_ 2 "read_merl \"trunc_$n.binary\": truncated: .*file has $n bytes" \
    "${M[@]}" "${P[@]}" --render "trunc_$n.binary" -o keep.exr
done
case_ 2 'size mismatch: .*file has 34992013 bytes' "${M[@]}" "${P[@]}" --render long.binary -o keep.exr
case_ 2 'dims 1073741824x3x1 give 3221225472 bins' "${M[@]}" "${P[@]}" --render dims_2p30.binary -o keep.exr
case_ 2 'dims 2147483647x2147483647x2147483647 give more than 2\^64 bins' "${M[@]}" "${P[@]}" --render dims_max.binary -o keep.exr
case_ 2 'dims -90x90x180 give no bins' "${M[@]}" "${P[@]}" --render dims_negative.binary -o keep.exr
case_ 2 '"huge.binary": 4374000 NaN/Inf or float-overflowing values, first: value overflowing float 1e\+300 at channel 0 bin 0' \
  "${M[@]}" "${P[@]}" --render huge.binary -o keep.exr
case_ 2 '"nan.binary": 1 NaN/Inf or float-overflowing values, first: NaN/Inf value -?nan at channel 0 bin 777' \
  "${M[@]}" "${P[@]}" --render nan.binary -o keep.exr
case_ 2 '"missing_all.binary": every bin is missing' "${M[@]}" "${P[@]}" --render missing_all.binary -o keep.exr
case_ 2 'Basis::gather "huge_basis/a.binary": value overflowing float 1e\+300' \
  "${M[@]}" --basis huge_basis "${PE[@]}" -i keep.exr --estimate -o keep.exr
case_ 1 'overflowing float' iinfo huge.binary
case_ 1 'overflowing float' oiiotool huge.binary -o keep.exr

# --- outputs: whole or not at all, with a reason ---------------------------------
case_ 4 'cannot write "x.qqq": no image format writes the extension ".qqq"' "${M[@]}" -i keep.exr -o x.qqq
# (a missing directory is created: output_atomic.sh; one under a plain file cannot be)
case_ 4 'cannot write "keep.exr/sub/x.exr": cannot create directory "keep.exr/sub"' "${M[@]}" -i keep.exr -o keep.exr/sub/x.exr
case_ 4 'cannot write "fifo.exr": is a FIFO' "${M[@]}" -i keep.exr -o fifo.exr
case_ 4 'cannot write "dir.exr": is a directory' "${M[@]}" -i keep.exr -o dir.exr
case_ 4 'cannot write "loop.exr": a symbolic link loop' "${M[@]}" -i keep.exr -o loop.exr
case_ 4 '--json : cannot write "fifo.txt": is a FIFO' "${M[@]}" --json fifo.txt -i keep.exr -o json_case.exr # the report is written last; the image may be written before
case_ 4 'write_merl "fifo.binary": is a FIFO' "${M[@]}" "${common[@]}" "${PE[@]}" -i keep.exr --estimate --write-merl fifo.binary

# Legal long names (255 bytes) work: the temporary has a short name.
name255=$(printf 'w%.0s' $(seq 251)).exr
case_ 0 '' "${M[@]}" -i keep.exr -o "$name255"
[ -s "$name255" ] || fail "no output of 255 bytes"
# Replacing an output keeps a symbolic link and the file's mode.
cp keep.exr target.exr && chmod 640 target.exr && ln -s target.exr link.exr
case_ 0 '' "${M[@]}" "${common[@]}" --probe builtin:sky --resolution 8 --render synth-diffuse-red -o link.exr
[ -L link.exr ] || fail "the symbolic link was replaced by a file"
[ "$(stat -c %a target.exr)" = 640 ] || fail "mode of the replaced output is $(stat -c %a target.exr), not 640"
cmp -s target.exr keep.orig && fail "the link target was not rewritten"

# --- absurd numbers -----------------------------------------------------------
oiiotool --pattern constant:color=-1,-1,-1,1 16x16 4 -d float -o negative.exr
oiiotool --pattern constant:color=3e38,3e38,3e38,1 1x1 4 -d float keep.exr --paste +8+8 -o spike.exr
case_ 3 'probe "builtin:sky".* is black: every texel is 0 after exposure -200 EV' \
  "${M[@]}" --probe builtin:sky:exposure=-200 --resolution 16 --quality 0 --render good.binary -o keep.exr
case_ 3 'no positive value' "${M[@]}" "${common[@]}" -i negative.exr --probe builtin:sky --estimate -o keep.exr
case_ 2 '"spike.exr": 1 used pixels with NaN/Inf or a magnitude above 1e\+18, first at \(8, 8\)' \
  "${M[@]}" "${common[@]}" -i spike.exr --probe builtin:sky --estimate -o keep.exr
est=("${M[@]}" "${common[@]}" -i keep.exr --probe builtin:sky --estimate)
case_ 1 ':intensity=1e\+300 must be >= 0 and at most 3.4e38' "${est[@]}" --directional 0,0,1:intensity=1e300 -o keep.exr
case_ 1 ':intensity=-1 must be >= 0' "${est[@]}" --directional 0,0,1:intensity=-1 -o keep.exr
case_ 1 'a component is beyond float range' "${est[@]}" --directional 1e300,1e300,1e300 -o keep.exr
case_ 1 'the direction toward the light is zero' "${est[@]}" --directional 0,0,0 -o keep.exr
case_ 0 '' "${est[@]}" --directional 1e30,1e30,1e30 -o tiny_ok.exr
case_ 0 '' "${est[@]}" --directional 1e-300,1e-300,1e-300 -o huge_ok.exr
expect_same tiny_ok.exr huge_ok.exr
case_ 1 ':lambda=1e300 must be >= 0 and at most 3.4e38' "${M[@]}" "${common[@]}" -i keep.exr \
  --probe builtin:sky --estimate:lambda=1e300 -o keep.exr
case_ 1 ':count=101 must be in 1..100' "${M[@]}" --synth-basis synth_dir:count=101
case_ 1 ':count=0 must be in 1..100' "${M[@]}" --synth-basis synth_dir:count=0
[ ! -e synth_dir ] || fail "a refused --synth-basis made its directory"
case_ 1 'is not a thread count' "${M[@]}" --threads -1 "${P[@]}" --render good.binary -o keep.exr
case_ 0 '' "${M[@]}" --threads 100000 "${P[@]}" --render good.binary -o threads_ok.exr
case_ 1 'quality' "${M[@]}" --quality 99 "${P[@]}" --render good.binary -o keep.exr
# Probes coarser than the environment grid are upsampled: a white Lambertian
# sphere under a 2x1 or 1x1 constant probe is lit as under a fine one.
oiiotool --pattern constant:color=0.8,0.8,0.8,1 180x8100 4 -d float -o lambert.binary
for s in 2x1 1x1 64x32; do oiiotool --pattern constant:color=1,1,1 "$s" 3 -d float -o "const_$s.exr"; done
case_ 0 '' "${M[@]}" --probe const_64x32.exr --resolution 16 --render lambert.binary -o lit_fine.exr
case_ 0 '' "${M[@]}" --probe const_2x1.exr --resolution 16 --render lambert.binary -o lit_2x1.exr
case_ 0 '' "${M[@]}" --probe const_1x1.exr:layout=latlong --resolution 16 --render lambert.binary -o lit_1x1.exr
expect_same lit_2x1.exr lit_fine.exr 0.01
expect_same lit_1x1.exr lit_fine.exr 0.01
# Memory is estimated before the big buffers: refused with the figure, never an abort.
# (Not under ASan: its shadow memory alone exceeds an 8 GB address-space limit.)
if [ -z "${MERLFIT_SANITIZED:-}" ]; then
  case_ 2 'needs about [0-9.]+ GiB, more than the [0-9.]+ GiB this process may use|out of memory' \
    bash -c 'ulimit -v 8000000 && exec "$@"' sh "${M[@]}" --probe builtin:sky --resolution 16384 \
    --render good.binary -o keep.exr
fi

# --- a bad entry of a batch list is one failed map, the batch goes on ----------
printf 'keep.exr\nloop.exr\n%s.exr\nfifo.exr\n' "$long300" >list_bad.txt
expect_exit 2 timeout 120 "${M[@]}" "${common[@]}" --probe builtin:sky --quality 0 --json batch.json \
  --batch list_bad.txt --estimate -o 'out_{index}.exr'
[ "$(grep -c '^merltool ERROR: ' err.txt)" -eq 3 ] || { cat err.txt >&2; fail "expected 3 failed maps"; }
[ -s out_0.exr ] || fail "the good map of the batch was not written"
grep -q '"exit_code": 2' batch.json || fail "no --json report of the batch"

echo "$n_cases hostile cases"
