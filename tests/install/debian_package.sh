#!/usr/bin/env bash
# The Debian package: built with cpack, its control fields and contents
# checked, unpacked with dpkg -x into a scratch root (no chroot), and its
# merltool run there with the build tree out of every path.
source "$(dirname "$0")/lib.sh"

cpack -G DEB --config "$MERLFIT_BUILD_DIR/CPackConfig.cmake" -B "$WORK/deb" >cpack.log 2>&1 ||
  { cat cpack.log; fail "cpack -G DEB"; }
deb=$(ls deb/merlfit_*_*.deb)
[ "$(dpkg-deb -f "$deb" Package)" = merlfit ] || fail "$deb: package name"
depends=$(dpkg-deb -f "$deb" Depends)
want="libopenimageio2.4 libopencolorio2.1 libxxhash0 libstdc++6"
[ "${MERLFIT_PYTHON:-0}" = 1 ] && want+=" python3-numpy"
for d in $want; do
  [[ "$depends" == *"$d"* ]] || fail "$deb: Depends lacks $d: $depends"
done

dpkg-deb -c "$deb" | awk '{print $6}' | sed 's|^\./||' >contents.txt
for f in usr/bin/merltool usr/lib/merlfit/plugins/merl.imageio.so usr/lib/pkgconfig/merlfit.pc \
         usr/lib/cmake/merlfit/merlfitConfig.cmake usr/include/merlfit/estimate.h \
         usr/share/merlfit/ocio_configs/merlfit.ocio; do
  grep -qx "$f" contents.txt || fail "$deb lacks $f"
done
grep -q '^usr/lib/libmerlfit\.so\.[0-9]' contents.txt || fail "$deb lacks the versioned library"
if [ "${MERLFIT_PYTHON:-0}" = 1 ]; then
  grep -q '^usr/lib/python3/dist-packages/merlfit\..*\.so$' contents.txt || fail "$deb lacks the Python module"
fi

dpkg -x "$deb" root
expect_no_tree_paths root
merltool_job "$WORK/root/usr" job
info=$(in_prefix "$WORK/root/usr" iinfo job/est.binary)
[[ "$info" == *"180 x 8100, 4 channel, float merl"* ]] || fail "iinfo job/est.binary: $info"
if [ "${MERLFIT_PYTHON:-0}" = 1 ]; then
  version=$(in_prefix "$WORK/root/usr" python3 -c 'import merlfit; print(merlfit.__version__)') ||
    fail "import merlfit from the unpacked package"
  [ "$version" = "$(dpkg-deb -f "$deb" Version)" ] || fail "merlfit.__version__ $version"
fi
echo "PASS debian_package"
