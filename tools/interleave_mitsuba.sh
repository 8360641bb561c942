#!/bin/bash
# Paths per second on the reference Cornell box, attend and Mitsuba 3 interleaved in one
# run (this shared VM's speed drifts by ±10 % within minutes, so each comparison is made
# round by round): per round Mitsuba llvm_ad_rgb with its independent sampler, each
# attend binary given, then Mitsuba with multijitter; Russian roulette at attend's depth
# (MI_RR_DEPTH=4). Used for BENCHMARKS.md, session 18.
#
#   tools/interleave_mitsuba.sh ROUNDS SPP PYTHON BIN...
#   tools/interleave_mitsuba.sh 3 256 /tmp/pyenv/bin/python target/release/attend /tmp/attend_old
#
# PYTHON is an interpreter with `mitsuba` installed (pip install mitsuba); the llvm
# variant needs Debian's libllvm19 (DRJIT_LIBLLVM_PATH below).
set -euo pipefail
rounds=$1 spp=$2 py=$3
shift 3
cd "$(dirname "$0")/.."
scene=../shared/scenes/reference/cbox/cbox.gltf
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
mitsuba() {
    DRJIT_LIBLLVM_PATH=${DRJIT_LIBLLVM_PATH:-/usr/lib/x86_64-linux-gnu/libLLVM-19.so} \
        MI_VARIANT=llvm_ad_rgb MI_RR_DEPTH=4 "$py" tools/mitsuba_cbox.py "$spp" "$1" \
        "$out/mitsuba.exr" 2>&1 | tail -1
}
for r in $(seq "$rounds"); do
    echo "round $r"
    echo "  mitsuba $(mitsuba independent)"
    for bin in "$@"; do
        echo "  $bin: $("$bin" still "$scene" --spp "$spp" --size 320x240 --seed 1 \
            --out "$out/attend.exr" 2>&1 | tail -1)"
    done
    echo "  mitsuba $(mitsuba multijitter)"
done
