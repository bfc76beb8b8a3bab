#!/usr/bin/env bash
# Set-up for a new user on Debian 12: installs what is missing (as root) or
# prints the exact apt line, builds into ./build, then
#   bash samples/setup.sh demo      runs the demo job (synthetic basis, built-in probe)
#   bash samples/setup.sh test      builds everything and runs the test suite
#   bash samples/setup.sh sanitize  the same with ASan and UBSan, in ./build-asan (CI runs it too)
set -euo pipefail
mode=${1:-demo}
top=$(cd "$(dirname "$0")/.." && pwd)
build=${MERLFIT_BUILD_DIR:-$top/build}

packages=(build-essential cmake pkg-config libopenimageio-dev openimageio-tools
          libopencolorio-dev opencolorio-tools libopenexr-dev libeigen3-dev
          libgtest-dev nlohmann-json3-dev libxxhash-dev gnuplot-nox
          slurm-wlm munge jq
          python3-dev pybind11-dev python3-numpy python3-pytest python3-openimageio)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  if [ "$(id -u)" -eq 0 ]; then
    echo "setup: installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update
    apt-get install -y --no-install-recommends "${missing[@]}"
  else
    echo "setup: missing Debian packages; run as root:" >&2
    echo "  apt-get update && apt-get install -y --no-install-recommends ${missing[*]}" >&2
    exit 1
  fi
fi

jobs=$(nproc 2>/dev/null || echo 2)
case "$mode" in
  demo)
    cmake -S "$top" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
    cmake --build "$build" -j "$jobs" --target merltool merl.imageio
    exec bash "$top/samples/demo.sh" "$build/plugin/merltool/merltool" "${2:-$top/out/demo}"
    ;;
  test)
    cmake -S "$top" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
    cmake --build "$build" -j "$jobs"
    cd "$build" && exec ctest --output-on-failure -j "$jobs"
    ;;
  sanitize)
    asan=${MERLFIT_ASAN_BUILD_DIR:-$top/build-asan}
    cmake -S "$top" -B "$asan" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMERLFIT_SANITIZE=ON >/dev/null
    cmake --build "$asan" -j "$jobs"
    cd "$asan" && exec ctest --output-on-failure -j "$jobs"
    ;;
  *)
    echo "usage: samples/setup.sh demo|test|sanitize" >&2
    exit 1
    ;;
esac
