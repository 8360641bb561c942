#!/bin/bash
# Load-and-render seconds of a scene of N coincident copies of one triangle over a floor
# (the input that made obvhs's PLOC build quadratic; BENCHMARKS.md, session 19): writes
# the OBJ and a shot for it to a temporary folder, then times `attend still` at 32×32,
# 4 spp, for each binary given.
#
#   tools/stacked_triangles.sh N BIN...
#   tools/stacked_triangles.sh 50000 target/release/attend /tmp/attend_old
set -euo pipefail
n=$1
shift
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
{
    printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nv -5 -5 -1\nv 5 -5 -1\nv 0 5 -1\n'
    awk -v n="$n" 'BEGIN { for (i = 0; i < n; i++) print "f 1 2 3" }'
    echo 'f 4 5 6'
} > "$out/stack.obj"
cat > "$out/stack.toml" <<TOML
scene = "$out/stack.obj"
resolution = [32, 32]
[camera]
keys = [{ time = 0.0, eye = [0, 0, 5], target = [0, 0, 0] }]
TOML
for bin in "$@"; do
    start=$(date +%s.%N)
    "$bin" still "$out/stack.toml" --spp 4 --out "$out/img.exr" >/dev/null 2>&1
    awk -v a="$start" -v b="$(date +%s.%N)" -v bin="$bin" -v n="$n" \
        'BEGIN { printf "%s: %.2f s for %d stacked triangles\n", bin, b - a, n }'
done
