#!/usr/bin/env python3
"""Renders one frame of a shot in task and uniform mode at several budgets and seeds with
`attend render`, and scores each against a reference: relMSE (ε = 0.01) over the task
region (task objects dilated by 1°) and the rest, samples per pixel in each, and
FovVideoVDP's JOD fixating the task object (tools/fovvdp.py). Prints means over seeds.

    python3 tools/jod_sweep.py SHOT FRAME REF.exr FIX_X FIX_Y SPP[,SPP...] SEEDS OUT_DIR

SHOT may be builtin:demo. Frames are rendered into OUT_DIR (and reused if there).
ATTEND names the binary (default: target/release/attend); ATTEND_RENDER_ARGS adds
arguments to every `attend render`, e.g. "--sampler blue-noise".
Needs numpy, openexr, and for the JOD the packages of tools/fovvdp.py.
"""
import os
import subprocess
import sys
from collections import defaultdict

import numpy as np
import OpenEXR

HERE = os.path.dirname(os.path.abspath(__file__))
ATTEND = os.environ.get("ATTEND", os.path.join(HERE, "..", "target", "release", "attend"))
EXTRA = os.environ.get("ATTEND_RENDER_ARGS", "").split()
RELMSE_EPSILON = 0.01


def rgb(path):
    with OpenEXR.File(path) as f:
        return np.array(f.channels()["RGB"].pixels, dtype=np.float64)


def layer(path, name):
    with OpenEXR.File(path) as f:
        for part in f.parts:
            if part.name() == name:
                return np.array(part.channels["Y"].pixels, dtype=np.float64)
    raise KeyError(name)


def dilated(task, radius):
    ys, xs = np.nonzero(task)
    h, w = task.shape
    yy, xx = np.mgrid[0:h, 0:w]
    d2 = np.full((h, w), np.inf)
    for y, x in zip(ys, xs):
        d2 = np.minimum(d2, (yy - y) ** 2 + (xx - x) ** 2)
    return d2 <= radius * radius


def main():
    if len(sys.argv) != 9:
        sys.exit(__doc__)
    shot, frame, ref_path, fx, fy, spps, seeds, out = sys.argv[1:]
    frame, seeds = int(frame), int(seeds)
    ref = rgb(ref_path)
    h, w, _ = ref.shape
    # The paper's display: 34.5 cm wide at 45 cm.
    ppd = w / (2 * np.degrees(np.arctan(0.345 / 0.9)))
    region, rows = None, []
    for spp in [float(s) for s in spps.split(",")]:
        for mode in ["task", "uniform"]:
            for seed in range(seeds):
                d = os.path.join(out, f"{mode}_{spp:g}_{seed}")
                exr = os.path.join(d, f"frame_{frame:04d}.exr")
                if not os.path.exists(exr):
                    subprocess.run(
                        [ATTEND, "render", shot, "--frames", f"{frame}..{frame + 1}", "--samples-per-frame",
                         str(round(spp * w * h)), "--mode", mode, "--seed", str(seed), "--maps", "--out", d, *EXTRA],
                        check=True, capture_output=True)
                maps = os.path.join(d, "maps", f"frame_{frame:04d}.exr")
                if region is None and mode == "task":
                    region = dilated(layer(maps, "task") > 1, ppd)
                e = ((rgb(exr) - ref) ** 2 / (ref ** 2 + RELMSE_EPSILON)).mean(axis=2)
                spp_map = layer(maps, "spp")
                rows.append((spp, mode, e[region].mean(), e[~region].mean(), spp_map[region].mean(),
                             spp_map[~region].mean(), exr))
    out_lines = subprocess.run([sys.executable, os.path.join(HERE, "fovvdp.py"), ref_path, fx, fy]
                               + [r[-1] for r in rows], capture_output=True, text=True, check=True).stdout
    jod = {line.split()[0]: float(line.split()[1]) for line in out_lines.splitlines() if line.strip()}
    by = defaultdict(list)
    for r in rows:
        by[(r[0], r[1])].append(list(r[2:6]) + [jod[r[-1]]])
    print("spp   mode     task relMSE  outside relMSE  spp in/out    JOD (sd)")
    for (spp, mode), v in by.items():
        v = np.array(v)
        m = v.mean(axis=0)
        print(f"{spp:<5g} {mode:<8} {m[0]:11.5f} {m[1]:15.5f} {m[2]:6.1f}/{m[3]:<6.1f} {m[4]:.3f} ({v[:, 4].std():.3f})")


if __name__ == "__main__":
    main()
