#!/usr/bin/env bash
# `cmake --install` into a scratch prefix, which is then moved, and used with
# the build tree out of every path: merltool on its embedded defaults, iinfo on
# a MERL file through the installed plugin, the samples built as a separate
# project with find_package(merlfit), and pkg-config.
source "$(dirname "$0")/lib.sh"

cmake --install "$MERLFIT_BUILD_DIR" --prefix "$WORK/staged" >install.log
mkdir moved && mv "$WORK/staged" moved/prefix
P=$WORK/moved/prefix

for f in bin/merltool lib/merlfit/plugins/merl.imageio.so lib/pkgconfig/merlfit.pc \
         lib/cmake/merlfit/merlfitConfig.cmake lib/cmake/merlfit/merlfitConfigVersion.cmake \
         include/merlfit/estimate.h share/merlfit/ocio_configs/merlfit.ocio \
         share/merlfit/ocio_configs/README.md share/merlfit/samples/api_example.cpp \
         share/merlfit/samples/demo.sh share/merlfit/samples/rel_rmse.sh; do
  [ -f "$P/$f" ] || fail "installed prefix lacks $f"
done
lib=$(readlink -f "$P/lib/libmerlfit.so")
soname=$(readelf -d "$lib" | sed -n 's/.*(SONAME).*\[\(.*\)\]/\1/p')
[[ "$soname" =~ ^libmerlfit\.so\.[0-9]+(\.[0-9]+)?$ ]] || fail "SONAME of $lib is '$soname'"
[ -e "$P/lib/$soname" ] || fail "no $soname link in $P/lib"
expect_runpath "$P/bin/merltool" '$ORIGIN/../lib'
expect_runpath "$P/lib/merlfit/plugins/merl.imageio.so" '$ORIGIN/../..'
expect_no_tree_paths "$P"

# merltool, found config included: the report names the bundled config of P.
merltool_job "$P" job
grep -q "\"$P/share/merlfit/ocio_configs/merlfit.ocio\"" job/report.json ||
  fail "merltool did not use the bundled config of $P: $(grep -i colorconfig job/report.json)"
in_prefix "$P" iinfo -v job/est.exr | grep -q 'merlfit:weights:R' || fail "est.exr has no weights"

# iinfo reads the MERL file through the installed plugin (180x8100 RGBA float).
info=$(in_prefix "$P" iinfo job/est.binary)
[[ "$info" == *"180 x 8100, 4 channel, float merl"* ]] || fail "iinfo job/est.binary: $info"

# The samples as a project of their own.
in_prefix "$P" cmake -S "$P/share/merlfit/samples" -B samples-build -DCMAKE_PREFIX_PATH="$P" \
  -DCMAKE_BUILD_TYPE=Release >samples.log 2>&1 || { cat samples.log; fail "samples: cmake configure"; }
in_prefix "$P" cmake --build samples-build >>samples.log 2>&1 || { cat samples.log; fail "samples: build"; }
! readelf -d samples-build/api_example | grep -qF "$MERLFIT_BUILD_DIR" ||
  fail "samples-build/api_example links the build tree"
# (Built without ASan, it needs the runtime first against a sanitized library.)
in_prefix "$P" ${MERLFIT_SANITIZED:+env LD_PRELOAD=$MERLFIT_SANITIZED} samples-build/api_example >api_example.txt || { cat api_example.txt; fail "api_example exited $?"; }
grep -q '^class ' api_example.txt || fail "api_example printed no class"

# pkg-config finds the moved prefix by the .pc file's own place.
cflags=$(in_prefix "$P" env PKG_CONFIG_PATH="$P/lib/pkgconfig" pkg-config --cflags --libs merlfit)
[[ "$cflags" == *"-I$P/lib/pkgconfig/../../include"* || "$cflags" == *"-I$P/include"* ]] ||
  fail "pkg-config merlfit: $cflags"
echo "PASS installed_prefix"
