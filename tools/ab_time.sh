#!/bin/bash
# Rendering seconds of several attend builds, interleaved N times on one scene (this
# shared VM drifts by ±10 % within minutes, so builds alternate and the minimum and mean
# of each are reported). Used for BENCHMARKS.md's session 18 A/B timings; set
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
done | awk '{ if (!($1 in lo) || $2 < lo[$1]) lo[$1] = $2; sum[$1] += $2; k[$1]++ }
    END { for (b in lo) printf "%s: min %.3f s, mean %.3f s over %d runs\n", b, lo[b], sum[b] / k[b], k[b] }'
