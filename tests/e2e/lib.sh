# Helpers for end-to-end cases (sourced by run_case.sh). Environment: MERLTOOL,
# OCIO, OIIO_LIBRARY_PATH, MERLFIT_SOURCE_DIR, WORK (the current directory).

fail() { echo "FAIL: $*" >&2; exit 1; }

# expect_exit CODE CMD... : runs CMD, keeps stdout/stderr in out.txt/err.txt,
# fails unless it exits with CODE.
expect_exit() {
  local want=$1; shift
  set +e
  "$@" >out.txt 2>err.txt
  local got=$?
  set -e
  [ "$got" -eq "$want" ] || { cat err.txt >&2; fail "'$*' exited $got, expected $want"; }
}

# expect_err PATTERN : err.txt of the last expect_exit matches the grep -E PATTERN.
expect_err() {
  grep -Eq -- "$1" err.txt || { cat err.txt >&2; fail "stderr does not match '$1'"; }
}
