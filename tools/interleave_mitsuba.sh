#!/bin/bash
# Paths per second on the reference Cornell box, attend and Mitsuba 3 interleaved in one
# run (this shared VM's speed drifts by ±10 % within minutes, so each comparison is made
# round by round): per round Mitsuba llvm_ad_rgb with its independent sampler, each
# attend binary given and Mitsuba with multijitter, in a rotating order; Russian roulette
# at attend's depth (MI_RR_DEPTH=4). Used for BENCHMARKS.md, sessions 18-20;
# tools/paired_rounds.py reads its output.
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
# The order rotates from round to round (Mitsuba independent, each attend build, Mitsuba
# multijitter; then starting one later, and so on), so that each takes every place in a
# round equally often: on this VM the first of two renders in a row ran slower than the
# second (BENCHMARKS.md, session 20).
runs=("mitsuba independent" "$@" "mitsuba multijitter")
for r in $(seq "$rounds"); do
    echo "round $r"
    for k in $(seq 0 $((${#runs[@]} - 1))); do
        run=${runs[$(((k + r - 1) % ${#runs[@]}))]}
        case $run in
        "mitsuba "*) echo "  mitsuba $(mitsuba "${run#mitsuba }")" ;;
        *)
            echo "  $run: $("$run" still "$scene" --spp "$spp" --size 320x240 --seed 1 \
                --out "$out/attend.exr" 2>&1 | tail -1)"
            ;;
        esac
    done
done
