#!/bin/bash
# Instructions the renderer executes per path on SCENE, counted by valgrind's cachegrind
# (deterministic, unlike seconds on a shared machine): one thread, W×H pixels, the
# difference between LO and HI samples per pixel over the paths it adds (so loading and
# BVH building cancel out). Used for BENCHMARKS.md's instruction counts.
#
#   tools/instructions_per_path.sh BIN SCENE [W H LO HI]
#   tools/instructions_per_path.sh target/release/attend ../shared/scenes/reference/cbox/cbox.gltf
#
# ATTEND_ARGS adds arguments to `attend still`, e.g. "--sampler blue-noise".
set -euo pipefail
bin=$1 scene=$2 w=${3:-160} h=${4:-120} lo=${5:-2} hi=${6:-10}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
count() {
    RAYON_NUM_THREADS=1 valgrind --tool=cachegrind --cache-sim=no \
        --cachegrind-out-file="$out/cg" "$bin" still "$scene" --spp "$1" \
        --size "${w}x$h" --seed 1 --out "$out/img.exr" ${ATTEND_ARGS:-} 2>&1 |
        sed -n 's/.*I *refs: *//p' | tr -d ,
}
# One run first, uncounted: a scene in a .zip is unpacked on its first load only, and that
# unpacking, counted in the LO run alone, would be subtracted from the paths' share.
"$bin" still "$scene" --spp 1 --size 8x6 --seed 1 --out "$out/img.exr" ${ATTEND_ARGS:-} >/dev/null 2>&1
a=$(count "$lo")
b=$(count "$hi")
echo "$scene: $(( (b - a) / (w * h * (hi - lo)) )) instructions a path; $a at $lo spp"
