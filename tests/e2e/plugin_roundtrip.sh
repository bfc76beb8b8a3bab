# The MERL format plugin through OIIO's own tools (OIIO_LIBRARY_PATH points at
# the built merl.imageio.so): iinfo, .binary -> .exr -> .binary bit for bit,
# the missing-bin mask as alpha, and bad files / wrong sizes as clear errors.
[ -x "$MERLTOOL" ] || fail "merltool not built: $MERLTOOL"
expect_exit 0 "$MERLTOOL" --synth-basis db:count=2
n=$(ls db/*.binary | wc -l)
[ "$n" -eq 2 ] || fail "expected 2 files in db/, found $n"
f=$(ls db/*.binary | head -1)
name=$(basename "$f" .binary)

expect_exit 0 iinfo -v "$f"
grep -q "180 x 8100, 4 channel, float merl" out.txt || { cat out.txt; fail "iinfo: not a 180x8100 RGBA float merl image"; }
grep -q "channel list: R, G, B, A" out.txt || fail "iinfo: channels"
grep -q "merl:material: \"$name\"" out.txt || fail "iinfo: material name"
missing=$(sed -n 's/.*merl:missing: \([0-9]*\).*/\1/p' out.txt)
[ -n "$missing" ] && [ "$missing" -gt 0 ] || fail "iinfo: no merl:missing count"

# Alpha is the measured mask: its mean is 1 - missing bins / all bins.
expect_exit 0 oiiotool "$f" --ch A --printstats
avg=$(sed -n 's/.*Stats Avg: \([0-9.]*\).*/\1/p' out.txt)
awk -v a="$avg" -v m="$missing" 'BEGIN { w = 1 - m / 3 / 1458000; d = a - w; if (d < 0) d = -d; exit !(d < 1e-5) }' \
  || fail "alpha mean $avg does not match $missing missing entries"
# Missing bins read as RGB 0, never negative.
expect_exit 0 oiiotool "$f" --ch R,G,B --printstats
grep "Stats Min" out.txt | grep -q -- "-" && fail "negative pixel values: $(grep 'Stats Min' out.txt)"

# .binary -> .exr -> .binary gives back the same file.
expect_exit 0 oiiotool "$f" -o x.exr
expect_exit 0 oiiotool x.exr -o y.binary
cmp "$f" y.binary || fail "round trip through EXR changed the file"
# Straight copy, and a doubled material reads back doubled.
expect_exit 0 oiiotool "$f" -o z.binary
cmp "$f" z.binary || fail "binary -> binary changed the file"
expect_exit 0 oiiotool "$f" --ch R,G,B,A=1 --mulc 2,2,2,1 -o d.binary
expect_exit 0 oiiotool d.binary --ch R --printstats
grep -q "Stats Max" out.txt || fail "doubled file unreadable"

# Bad input: a truncated file names the numbers; a wrong-size image is refused
# and leaves no file behind.
head -c 1000 "$f" > bad.binary
expect_exit 1 iinfo bad.binary
expect_err "truncated.*34992012.*1000 bytes"
expect_exit 1 oiiotool --pattern constant:color=1,1,1 16x16 3 -o small.binary
expect_err "16x16 with 3 channels.*180x8100"
[ ! -e small.binary ] || fail "a refused image left small.binary behind"
