# Processes sharing a cache directory: a second process that needs the basis
# images another one is rendering waits for it and reads its entry (rendered
# once); a process killed while rendering leaves no entry, and the next run
# renders them again and succeeds. A size limit evicts the least recently used.

common=(--basis "$E2E_BASIS" --quality 2)
export MERLFIT_CACHE=$WORK/cache
expect_exit 0 mt --basis "$E2E_BASIS" --quality 0 --probe builtin:sky --resolution 48 \
  --render synth-paint-red -o map.exr --resolution 160 --render synth-paint-red -o big.exr
entries() { ls cache/basis-images-*.bin 2>/dev/null | wc -l; }
locks() { ls cache/basis-images-*.lock 2>/dev/null | wc -l; }
wait_render() { # until a process holds the lock of basis images not yet in the cache (bounded)
  for _ in $(seq 500); do
    [ "$(locks)" -gt "$(entries)" ] && return 0
    sleep 0.02
  done
  fail "no render started"
}
# fit JSON ROTATE [MAP]: a fit under the rotated indoor probe (a cache key of its
# own); run in the background as "fit ... &", $! is merltool itself.
fit() { exec "$MERLTOOL" -q "${common[@]}" --json "$1" -i "${3:-map.exr}" \
  --probe builtin:indoor:rotate="$2" --estimate -o "${1%.json}.exr"; }

# Two at once: one renders, the other waits and reads.
mt "${common[@]}" -i map.exr --probe builtin:indoor --estimate -o warm.exr # class model cached
rm -f cache/basis-images-*
(fit a.json 30) &
pa=$!
wait_render
(fit b.json 30)
wait $pa || fail "the first process failed"
hits=$(jq -s '[.[].estimates[0].counts.cache_hit] | sort | map(tostring) | join(",")' a.json b.json)
[ "$hits" = '"false,true"' ] || fail "cache hits of the two processes: $hits (expected one render)"
expect_same a.exr b.exr 0

# Killed while rendering (a map large enough that the render outlasts the
# kill): no entry; the next run renders and succeeds.
n=$(entries)
(fit c.json 60 big.exr) &
pc=$!
wait_render
sleep 0.1
kill -9 $pc
wait $pc 2>/dev/null || true
[ "$(entries)" = "$n" ] || fail "a killed render left a cache entry"
(fit d.json 60 big.exr) || fail "the run after the killed one failed"
[ "$(jq '.estimates[0].counts.cache_hit' d.json)" = false ] || fail "the run after the kill did not render"
[ "$(entries)" = $((n + 1)) ] || fail "the run after the kill wrote no entry"

# A size limit below the entries evicts the least recently used one.
size=$(du -cb cache/*.bin | awk 'END {print $1}')
(MERLFIT_CACHE_LIMIT=$((size - 1)) fit e.json 90)
[ "$(du -cb cache/*.bin | awk 'END {print $1}')" -lt "$size" ] || fail "the cache limit evicted nothing"
# The entry just written stays; the images used longest ago (rotate=30) went.
(fit f.json 90)
[ "$(jq '.estimates[0].counts.cache_hit' f.json)" = true ] || fail "the newest entry was evicted"
(fit g.json 30)
[ "$(jq '.estimates[0].counts.cache_hit' g.json)" = false ] || fail "the least recently used entry was kept"
