#!/bin/bash
# Rendering seconds of several attend builds, interleaved N times on one scene (this
# shared VM drifts by ±10 % within minutes, so builds alternate), with each build's
# minimum, median and mean and, against the first build given, the median of the
# round-by-round ratios. The order rotates from round to round (A B, B A, …): on this VM
# the first render of a pair ran measurably slower than the second (session 20), which a
# fixed order credits to the build that always goes second. Used for BENCHMARKS.md's
# A/B timings; set RAYON_NUM_THREADS=1 for one thread.
#
#   tools/ab_time.sh N SPP SCENE BIN...
#   RAYON_NUM_THREADS=1 tools/ab_time.sh 6 32 ../shared/scenes/reference/cbox/cbox.gltf OLD NEW
set -euo pipefail
n=$1 spp=$2 scene=$3
shift 3
bins=("$@")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for r in $(seq "$n"); do
    for k in $(seq 0 $((${#bins[@]} - 1))); do
        bin=${bins[$(((k + r) % ${#bins[@]}))]}
        secs=$("$bin" still "$scene" --spp "$spp" --size 320x240 --seed 1 --out "$out/img.exr" 2>&1 |
            sed -n 's/.*(\([0-9.]*\) s rendering).*/\1/p')
        echo "$r $bin $secs"
    done
done | awk -v first="${bins[0]}" '
    function median(a, n,    i, j, x) {
        for (i = 2; i <= n; i++) { x = a[i]; for (j = i - 1; j > 0 && a[j] > x; j--) a[j + 1] = a[j]; a[j + 1] = x }
        return (n % 2) ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2
    }
    { t[$1, $2] = $3; rounds[$1] = 1; bins[$2] = 1 }
    END {
        for (b in bins) {
            n = 0; sum = 0; min = 1e30
            for (r in rounds) { s[++n] = t[r, b]; sum += t[r, b]; if (t[r, b] < min) min = t[r, b] }
            line = sprintf("%s: min %.3f s, median %.3f s, mean %.3f s over %d runs", b, min, median(s, n), sum / n, n)
            if (b != first) {
                n = 0
                for (r in rounds) q[++n] = t[r, b] / t[r, first]
                line = line sprintf("; per round %.3f× the first build'"'"'s time (median)", median(q, n))
            }
            print line
        }
    }'
