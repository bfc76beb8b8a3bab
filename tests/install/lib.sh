# Helpers of the install cases (sourced). Environment: MERLFIT_BUILD_DIR,
# MERLFIT_SOURCE_DIR. Each case works in a scratch directory WORK outside both
# trees (so no path of the case can lead back into them), removed when the case
# passes and kept for inspection when it fails.
set -euo pipefail
: "${MERLFIT_BUILD_DIR:?}" "${MERLFIT_SOURCE_DIR:?}"
WORK=$(mktemp -d "${TMPDIR:-/tmp}/merlfit-$(basename "$0" .sh).XXXXXX")
trap 'rc=$?; if [ $rc -eq 0 ]; then rm -rf "$WORK"; else echo "kept $WORK" >&2; fi' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
cd "$WORK"

# in_prefix P CMD... : runs CMD with the build and source trees out of every
# path: a bare environment, no $OCIO (merltool must find its bundled config),
# the plugin folder of P on OIIO_LIBRARY_PATH, P's Python modules on PYTHONPATH.
in_prefix() {
  local p=$1; shift
  # (A sanitized build puts its LD_PRELOAD wrappers of Debian's tools first.)
  env -i PATH="${MERLFIT_WRAP_PATH:+$MERLFIT_WRAP_PATH:}/usr/bin:/bin" HOME="$WORK" OPENIMAGEIO_DEBUG=0 \
    OIIO_LIBRARY_PATH="$p/lib/merlfit/plugins" PYTHONPATH="$p/lib/python3/dist-packages" \
    MERLFIT_CACHE="$WORK/cache" "$@"
}

# expect_no_tree_paths DIR : no file under DIR names the build or source tree
# (RUNPATHs, compiled-in paths, CMake and pkg-config files).
expect_no_tree_paths() {
  local t hits
  # A sanitized build's debug info and ASan metadata name its source files.
  [ -z "${MERLFIT_SANITIZED:-}" ] || return 0
  for t in "$MERLFIT_BUILD_DIR" "$MERLFIT_SOURCE_DIR"; do
    hits=$(grep -rlF -- "$t" "$1" || true)
    [ -z "$hits" ] || fail "files under $1 name $t: $hits"
  done
}

# expect_runpath FILE WANT : the ELF RUNPATH of FILE is exactly WANT.
expect_runpath() {
  local got
  got=$(readelf -d "$1" | sed -n 's/.*(RUNPATH).*\[\(.*\)\]/\1/p')
  [ "$got" = "$2" ] || fail "RUNPATH of $1 is '$got', expected '$2'"
}

# merltool_job P DIR : with P's merltool on the embedded defaults (built-in
# basis and probe, bundled config), renders a held-out material, estimates it
# and writes DIR/est.exr, DIR/est.binary and DIR/report.json.
merltool_job() {
  local mt=$1/bin/merltool basis=builtin:synth:count=12 held=synth-plastic-red-rough
  mkdir -p "$2"
  in_prefix "$1" "$mt" -q --basis $basis --probe builtin:sky --resolution 32 --render $held \
    -o "$2/map.exr" || fail "$mt --render exited $?"
  in_prefix "$1" "$mt" -q --basis $basis --exclude $held -i "$2/map.exr" --probe builtin:sky \
    --estimate -o "$2/est.exr" --write-merl "$2/est.binary" --json "$2/report.json" ||
    fail "$mt --estimate exited $?"
}
