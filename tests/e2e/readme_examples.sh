# Every fenced ```sh block of README.md runs as printed, in order, in one shell,
# so the README cannot drift. The blocks start in a stand-in of the repository
# root (its build, ocio_configs and samples linked to the real ones) with OCIO
# and OIIO_LIBRARY_PATH unset: the README must set what the tools need. A block
# whose first line is "# needs: PATH" runs only where PATH exists.

readme=$MERLFIT_SOURCE_DIR/README.md
build=$(cd "$(dirname "$MERLTOOL")/../.." && pwd)
[ -x "$build/plugin/merltool/merltool" ] || fail "build tree not found from MERLTOOL=$MERLTOOL"

mkdir repo
ln -s "$build" repo/build
ln -s "$MERLFIT_SOURCE_DIR/ocio_configs" repo/ocio_configs
ln -s "$MERLFIT_SOURCE_DIR/samples" repo/samples

# One script of all blocks; each block's commands are echoed as they run.
awk -v out="$WORK/blocks" '
  /^```sh[ \t]*$/ { n++; inblock = 1; first = 1; file = sprintf("%s.%03d.sh", out, n); next }
  inblock && /^```/ { inblock = 0; close(file); next }
  inblock { print > file }
' "$readme"
count=$(ls "$WORK"/blocks.*.sh 2>/dev/null | wc -l)
[ "$count" -ge 5 ] || fail "README.md has $count sh blocks, expected at least 5"

{
  echo 'set -euo pipefail'
  for b in "$WORK"/blocks.*.sh; do
    need=$(awk 'NR == 1 && /^# needs: / {print $3}' "$b")
    echo "echo '== README block $(basename "$b")'"
    if [ -n "$need" ]; then
      echo "if [ -e '$need' ]; then"
      echo 'set -x'
      cat "$b"
      echo 'set +x'
      echo "else echo 'skipped: needs $need'; fi"
    else
      echo 'set -x'
      cat "$b"
      echo 'set +x'
    fi
  done
} >readme_all.sh

cd repo
set +e
env -u OCIO -u OIIO_LIBRARY_PATH bash ../readme_all.sh >../readme_out.txt 2>&1
rc=$?
set -e
cd ..
[ "$rc" -eq 0 ] || { tail -n 40 readme_out.txt >&2; fail "a README block failed (exit $rc)"; }

# The examples made what they say.
for f in map.exr est.exr indoor.png studio.exr studio_look.png gold_est.binary out/red_est.exr \
  out/0_red_indoor.exr out/gold.binary map_acescg.exr gold2.binary; do
  [ -s "repo/try/$f" ] || fail "README examples did not make try/$f"
done
