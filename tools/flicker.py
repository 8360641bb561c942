#!/usr/bin/env python3
"""Flicker of rendered animations: the mean absolute change between consecutive PNG frames
(sRGB, 0-1), over all pixels and split by the pixels IBR reused in a task-mode render
(the `ibr` layer its `--maps` wrote).

    python3 tools/flicker.py MAPS_DIR FIRST COUNT DIR [DIR ...]

MAPS_DIR: the `maps/` folder of a render made with `--maps` (whose IBR mask splits the
pixels); each DIR holds frame_NNNN.png for frames FIRST..FIRST+COUNT. Example (BENCHMARKS.md):

    for m in task uniform adaptive; do
      attend render --demo --frames 0..8 --spp 4 --mode $m --maps --out /tmp/fl_$m; done
    python3 tools/flicker.py /tmp/fl_task/maps 0 8 /tmp/fl_task /tmp/fl_uniform /tmp/fl_adaptive

Needs numpy, pillow, openexr.
"""
import sys

import numpy as np
import OpenEXR
from PIL import Image


def png(d, f):
    return np.asarray(Image.open(f"{d}/frame_{f:04d}.png").convert("RGB"), dtype=np.float32) / 255


def reused(maps, f):
    with OpenEXR.File(f"{maps}/frame_{f:04d}.exr") as x:
        for part in x.parts:
            if part.name() == "ibr":
                return np.array(part.channels["Y"].pixels) > 0.5
    raise KeyError("ibr")


def main():
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    maps, first, count = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    for d in sys.argv[4:]:
        every, kept, rest = [], [], []
        for f in range(first, first + count - 1):
            m = reused(maps, f + 1)
            c = np.abs(png(d, f + 1) - png(d, f)).mean(axis=2)
            every.append(c.mean())
            kept.append(c[m].mean() if m.any() else 0.0)
            rest.append(c[~m].mean())
        print(f"{d}: all {np.mean(every):.4f}, IBR-reused pixels {np.mean(kept):.4f}, others {np.mean(rest):.4f}")


if __name__ == "__main__":
    main()
