# Sourced by the demo and the end-to-end tests (needs oiiotool):
#   image_rel_rmse A REF   prints the relative RMS difference of the RGB of image A
#                          against REF, sqrt(mean (A-REF)^2) / sqrt(mean REF^2)
#                          ("inf" for a black REF); returns 1 when the images
#                          cannot be compared.
# Pixels outside the sphere are 0 in both maps, so the ratio is that of the
# used pixels.
image_rel_rmse() {
  local err ms
  # With --fail 0 oiiotool prints the error figures for any difference; PASS means none.
  err=$( (oiiotool --fail 0 --warn 0 "$1" --ch R,G,B "$2" --ch R,G,B --diff 2>/dev/null || true) |
        awk '/RMS error/ {print $4} /^PASS/ {print 0}')
  ms=$(oiiotool "$2" --ch R,G,B --printstats | awk '
    /Stats Avg:/    {for (i = 3; i <= 5; i++) a[i] = $i}
    /Stats StdDev:/ {for (i = 3; i <= 5; i++) s[i] = $i}
    END {t = 0; for (i = 3; i <= 5; i++) t += a[i] * a[i] + s[i] * s[i]; print t / 3}')
  [ -n "$err" ] && [ -n "$ms" ] || return 1
  awk -v e="$err" -v m="$ms" 'BEGIN {if (m <= 0) print "inf"; else printf "%.6g\n", e / sqrt(m)}'
}
