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

# --- merltool cases ---------------------------------------------------------
# Small, fast settings shared by the cases: a 12-material procedural basis,
# 32-pixel maps, a coarse environment grid.
E2E_BASIS="builtin:synth:count=12"
mt() { "$MERLTOOL" -q "$@"; }

# expect_out PATTERN : out.txt of the last expect_exit matches the grep -E PATTERN.
expect_out() {
  grep -Eq -- "$1" out.txt || { cat out.txt >&2; fail "stdout does not match '$1'"; }
}

# expect_same A B [FAIL [FAILPERCENT]] : idiff passes (exit 0 or warning 1) with
# a per-value threshold FAIL (default 1e-6) allowed on FAILPERCENT % of pixels.
expect_same() {
  local a=$1 b=$2 f=${3:-1e-6} p=${4:-0}
  set +e
  idiff -q -fail "$f" -failpercent "$p" -warn "$f" -warnpercent 100 "$a" "$b" >idiff.txt 2>&1
  local rc=$?
  set -e
  [ "$rc" -le 1 ] || { cat idiff.txt >&2; fail "idiff $a $b (fail $f, $p%) exited $rc"; }
}

# rel_rmse A REF : relative RMS difference of the RGB of A against REF (the
# samples' helper, also used by the demo); failing to compare fails the case.
# shellcheck source=../../samples/rel_rmse.sh
source "$MERLFIT_SOURCE_DIR/samples/rel_rmse.sh"
rel_rmse() { image_rel_rmse "$1" "$2" || fail "rel_rmse $1 $2: could not compare"; }

# expect_lt X LIMIT WHAT : the number X is below LIMIT.
expect_lt() {
  awk -v x="$1" -v l="$2" 'BEGIN {exit !(x + 0 < l + 0)}' || fail "$3: $1 is not below $2"
}

# attr FILE KEY : the value iinfo -v prints for metadata KEY (quotes removed).
attr() {
  iinfo -v "$1" | awk -v k="$2:" '$1 == k {$1 = ""; sub(/^ /, ""); print; exit}' | sed 's/^"//; s/"$//'
}
