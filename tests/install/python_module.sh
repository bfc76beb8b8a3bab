#!/usr/bin/env bash
# The Python module from an installed, moved prefix, with the build tree out of
# every path: the pytest suite of plugin/python/tests, whose fit must match the
# installed merltool's weights to float precision.
source "$(dirname "$0")/lib.sh"

cmake --install "$MERLFIT_BUILD_DIR" --prefix "$WORK/staged" >install.log
mkdir moved && mv "$WORK/staged" moved/prefix
P=$WORK/moved/prefix
module=$(ls "$P"/lib/python3/dist-packages/merlfit.*.so)
expect_runpath "$module" '$ORIGIN/../..'
cp "$MERLFIT_SOURCE_DIR/plugin/python/tests/test_merlfit.py" .
in_prefix "$P" env MERLTOOL="$P/bin/merltool" python3 -m pytest -q -p no:cacheprovider \
  --basetemp="$WORK/pytest" test_merlfit.py || fail "pytest of the installed module"
# Every ```python block of the README runs as printed with the installed module.
awk '/^```python[ \t]*$/ {n++; inblock = 1; next} /^```/ {inblock = 0} inblock {print > sprintf("readme.%03d.py", n)}' \
  "$MERLFIT_SOURCE_DIR/README.md"
ls readme.*.py >/dev/null 2>&1 || fail "no python block in README.md"
for b in readme.*.py; do
  mkdir -p "run-$b" && (cd "run-$b" && in_prefix "$P" python3 "../$b") >"$b.log" 2>&1 \
    || { cat "$b.log" >&2; fail "README python block $b"; }
done
echo "PASS python_module"
