#!/usr/bin/env python3
"""Where a frame's samples went: pixels, mean samples per pixel and share of all samples
on the task objects and in rings by distance to the nearest task-object pixel (< 1°,
1-3°, 3-6°, beyond), from the `task` and `spp` layers of a `--maps` EXR.

    python3 tools/sample_rings.py MAPS.exr [PIXELS_PER_DEGREE]

Example (BENCHMARKS.md): attend render SHOT --frames 24..25 --spp 4 --maps --out /tmp/r
then python3 tools/sample_rings.py /tmp/r/maps/frame_0024.exr 7.6. Needs numpy, scipy,
openexr.
"""
import sys

import numpy as np
import OpenEXR
from scipy import ndimage


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    ppd = float(sys.argv[2]) if len(sys.argv) > 2 else 7.6
    with OpenEXR.File(sys.argv[1]) as f:
        layers = {p.name(): np.array(list(p.channels.values())[0].pixels) for p in f.parts}
    task, spp = layers["task"] > 1.5, layers["spp"]
    distance = ndimage.distance_transform_edt(~task)
    total = spp.sum()
    rings = [
        ("task objects", task),
        ("within 1°", (distance > 0) & (distance < ppd)),
        ("1°-3°", (distance >= ppd) & (distance < 3 * ppd)),
        ("3°-6°", (distance >= 3 * ppd) & (distance < 6 * ppd)),
        ("beyond 6°", distance >= 6 * ppd),
    ]
    for name, m in rings:
        print(f"{name:12s} {100 * m.mean():5.1f} % of the frame, mean spp {spp[m].mean():6.2f}, "
              f"{100 * spp[m].sum() / total:5.1f} % of the samples")


if __name__ == "__main__":
    main()
