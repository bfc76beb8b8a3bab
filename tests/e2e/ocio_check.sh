# The bundled OCIO config loads and validates with OCIO's own checker, and
# its names resolve through OIIO: sRGB encoding of 0.5, white stays white.
config="$MERLFIT_SOURCE_DIR/ocio_configs/merlfit.ocio"
[ -f "$config" ] || fail "missing $config"
expect_exit 0 ociocheck --iconfig "$config"
grep -q "^passed" out.txt || { cat out.txt; fail "ociocheck did not pass"; }
grep -qi "error" out.txt && { cat out.txt; fail "ociocheck reported errors"; }
for cs in "ACES2065-1" "ACEScg" "Linear Rec.709 (sRGB)" "sRGB - Texture" "Raw" "CIE-XYZ-D65"; do
  grep -qx -- "$cs" out.txt || fail "colour space '$cs' missing"
done
for role in "(scene_linear)" "(rendering)" "(compositing_linear" "(texture_paint)" \
            "(color_picking)" "(data)" "(default)" "(reference)" "(aces_interchange)" \
            "(cie_xyz_d65_interchange)"; do
  grep -qF -- "$role" out.txt || fail "role $role missing"
done

# stats_of SRC DST R,G,B : average of a constant image converted SRC -> DST.
stats_of() {
  OCIO="$config" oiiotool --pattern constant:color=$3 2x2 3 --colorconvert "$1" "$2" --printstats 2>&1 |
    sed -n 's/.*Stats Avg: \([-0-9.e]*\) \([-0-9.e]*\) \([-0-9.e]*\).*/\1 \2 \3/p'
}
near() {  # near "a b c" "x y z" tol
  awk -v a="$1" -v b="$2" -v t="$3" 'BEGIN { split(a, p, " "); split(b, q, " ");
    for (i = 1; i <= 3; i++) { d = p[i] - q[i]; if (d < 0) d = -d; if (d > t || p[i] == "") exit 1 } }'
}
near "$(stats_of lin_rec709 srgb_tx 0.5,0.5,0.5)" "0.735357 0.735357 0.735357" 1e-5 || fail "sRGB encoding of 0.5"
near "$(stats_of srgb_tx lin_rec709 0.735357,0.5,0.1)" "0.5 0.214041 0.010023" 1e-5 || fail "sRGB decoding"
near "$(stats_of "Linear Rec.709 (sRGB)" ACEScg 1,1,1)" "1 1 1" 1e-5 || fail "white Rec.709 -> ACEScg"
near "$(stats_of lin_srgb aces2065_1 1,1,1)" "1 1 1" 1e-5 || fail "white Rec.709 -> ACES2065-1"
near "$(stats_of lin_rec709 ACEScg 1,0,0)" "0.613097 0.070194 0.020616" 1e-5 || fail "red Rec.709 -> ACEScg"
# D65 white in XYZ is (0.9505, 1, 1.089).
near "$(stats_of lin_rec709 CIE-XYZ-D65 1,1,1)" "0.950456 1 1.089058" 2e-4 || fail "white -> XYZ D65"
# Names OIIO writes into files resolve to this config's spaces.
near "$(stats_of sRGB linear 0.735357,0.735357,0.735357)" "0.5 0.5 0.5" 1e-5 || fail "sRGB -> linear"
near "$(stats_of raw lin_rec709 0.3,0.2,0.1)" "0.3 0.2 0.1" 1e-6 || fail "Raw is data"
