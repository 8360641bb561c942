#!/bin/bash
# Rendering seconds of several attend builds, interleaved N times on one scene (this
# shared VM drifts by ±10 % within minutes, so builds alternate and the minimum, median
# and mean of each are reported). Used for BENCHMARKS.md's A/B timings (sessions 18 and 19); set
# RAYON_NUM_THREADS=1 for one thread.
#
#   tools/ab_time.sh N SPP SCENE BIN...
#   RAYON_NUM_THREADS=1 tools/ab_time.sh 6 32 ../shared/scenes/reference/cbox/cbox.gltf OLD NEW
set -euo pipefail
n=$1 spp=$2 scene=$3
shift 3
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for _ in $(seq "$n"); do
    for bin in "$@"; do
        secs=$("$bin" still "$scene" --spp "$spp" --size 320x240 --seed 1 --out "$out/img.exr" 2>&1 |
            sed -n 's/.*(\([0-9.]*\) s rendering).*/\1/p')
        echo "$bin $secs"
    done
done | sort -k1,1 -k2,2n | awk '
    # Sorted by binary, then by seconds: the median is the middle of each run of lines.
    { t[$1, ++k[$1]] = $2; sum[$1] += $2 }
    END {
        for (b in k) {
            n = k[b]; med = (n % 2) ? t[b, (n + 1) / 2] : (t[b, n / 2] + t[b, n / 2 + 1]) / 2
            printf "%s: min %.3f s, median %.3f s, mean %.3f s over %d runs\n", b, t[b, 1], med, sum[b] / n, n
        }
    }'
