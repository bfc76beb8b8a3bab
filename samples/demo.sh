#!/usr/bin/env bash
# The merlfit demo job: a held-out synthetic material is rendered into a
# reflectance map under the built-in sky, estimated from the other materials of
# the built-in synthetic basis (leave-one-out), relit under the built-in indoor
# probe and a directional light, and compared with the held-out material's own
# renders. Prints the errors and the time; writes EXRs and viewable PNGs.
#
#   demo.sh MERLTOOL OUTDIR
#
# Environment: MERLFIT_DEMO_MATERIAL (default synth-gold-rough),
# MERLFIT_DEMO_RESOLUTION (default 128), MERLFIT_DEMO_QUALITY (default: the
# tool's default quality).
set -euo pipefail
if [ $# -ne 2 ]; then
  echo "usage: demo.sh MERLTOOL OUTDIR" >&2
  exit 1
fi
merltool=$1
out=$2
held=${MERLFIT_DEMO_MATERIAL:-synth-gold-rough}
res=${MERLFIT_DEMO_RESOLUTION:-128}
quality=()
[ -n "${MERLFIT_DEMO_QUALITY:-}" ] && quality=(--quality "$MERLFIT_DEMO_QUALITY")
light=0.5,1,1
export OPENIMAGEIO_DEBUG=0
command -v oiiotool >/dev/null || { echo "demo: oiiotool (openimageio-tools) is needed" >&2; exit 1; }
# shellcheck source=rel_rmse.sh
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/rel_rmse.sh"
mkdir -p "$out"
cd "$out"

now() { date +%s.%N; }
t0=$(now)
step() { printf '\n== %s\n' "$1"; }

# Relative RMS difference of the RGB of $1 against the reference $2, in percent.
rel_rmse_pct() {
  image_rel_rmse "$1" "$2" | awk '{printf "%.2f%%", 100 * $1}'
}

step "1. the held-out material $held as a MERL file (--synth-basis)"
"$merltool" --synth-basis "truth:only=$held"
ls -l "truth/$held.binary"

step "2. its ${res}x${res} reflectance map under builtin:sky (--render)"
"$merltool" "${quality[@]}" --probe builtin:sky --resolution "$res" \
  --render "truth/$held.binary" -o map_sky.exr -o map_sky.png

step "3. estimate it from the basis without $held, relight, export"
t1=$(now)
"$merltool" --runstats --json report.json "${quality[@]}" --exclude "$held" \
  -i map_sky.exr --probe builtin:sky \
  --estimate -o estimate_sky.exr -o estimate_sky.png \
  --relight builtin:indoor -o relit_indoor.exr -o relit_indoor.png \
  --directional $light -o relit_directional.exr -o relit_directional.png \
  --write-merl estimate.binary
t2=$(now)

step "4. the held-out material itself under the new lighting (the truth)"
"$merltool" "${quality[@]}" --resolution "$res" --material "$held" \
  --relight builtin:indoor -o truth_indoor.exr -o truth_indoor.png \
  --directional $light -o truth_directional.exr -o truth_directional.png

attr() {
  iinfo -v "$1" | awk -v k="$2:" '$1 == k {$1 = ""; sub(/^ /, ""); print; exit}' | sed 's/^"//; s/"$//'
}
t3=$(now)
printf '\n== merlfit demo: %s held out of builtin:synth, %dx%d map under builtin:sky\n' \
  "$held" "$res" "$res"
printf '  %-34s %s\n' "chosen class" "$(attr estimate_sky.exr merlfit:class)"
printf '  %-34s %s\n' "lambda" "$(attr estimate_sky.exr merlfit:lambda)"
printf '  %-34s %s\n' "fit under builtin:sky (rel. RMSE)" "$(rel_rmse_pct estimate_sky.exr map_sky.exr)"
printf '  %-34s %s\n' "relit builtin:indoor vs truth" "$(rel_rmse_pct relit_indoor.exr truth_indoor.exr)"
printf '  %-34s %s\n' "relit directional $light vs truth" \
  "$(rel_rmse_pct relit_directional.exr truth_directional.exr)"
printf '  %-34s %.1f s (estimate + relights + export)\n' "time of step 3" \
  "$(awk -v a="$t1" -v b="$t2" 'BEGIN {print b - a}')"
printf '  %-34s %.1f s\n' "total time" "$(awk -v a="$t0" -v b="$t3" 'BEGIN {print b - a}')"
printf '  outputs (EXR with metadata, PNG quick looks, report.json, estimate.binary) in %s\n' "$(pwd)"
