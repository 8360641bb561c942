#!/usr/bin/env python3
"""FovVideoVDP 1.2.2 (foveated) of linear EXR images against a reference, as the paper's
viewer sees them: a 34.5 cm wide display at 45 cm (the paper's set-up), 100 cd/m² peak,
contrast 1000:1, office ambient light (250 lux); the images are shown as `attend` writes
its PNGs (sRGB, exposure 0).

    python3 tools/fovvdp.py REF.exr FIX_X FIX_Y TEST.exr [TEST.exr ...]

prints one line per test image: its path and its JOD (10 = indistinguishable from the
reference). FIX_X, FIX_Y: the fixation point in pixels (the task object's centre).

Needs `pip install pyfvvdp==1.2.2 openexr` (pyfvvdp brings PyTorch; it runs on the CPU).
"""
import math
import sys

import numpy as np
import OpenEXR
import pyfvvdp
import torch
from pyfvvdp.fvvdp_display_model import fvvdp_display_geometry, fvvdp_display_photo_gog

SCREEN_WIDTH_M = 0.345
DISTANCE_M = 0.45
PEAK_CD_M2 = 100
CONTRAST = 1000
AMBIENT_LUX = 250


def load(path):
    with OpenEXR.File(path) as f:
        return np.array(f.channels()["RGB"].pixels, dtype=np.float32)


def srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055).astype(np.float32)


def main():
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    ref = load(sys.argv[1])
    fixation = np.array([float(sys.argv[2]), float(sys.argv[3])])
    h, w, _ = ref.shape
    fov = 2 * math.degrees(math.atan(SCREEN_WIDTH_M / 2 / DISTANCE_M))
    metric = pyfvvdp.fvvdp(
        display_photometry=fvvdp_display_photo_gog(Y_peak=PEAK_CD_M2, contrast=CONTRAST, E_ambient=AMBIENT_LUX),
        display_geometry=fvvdp_display_geometry((w, h), distance_m=DISTANCE_M, fov_horizontal=fov),
        foveated=True,
        quiet=True,
        device=torch.device("cpu"),
    )
    reference = torch.tensor(srgb(ref))
    for path in sys.argv[4:]:
        q, _ = metric.predict(torch.tensor(srgb(load(path))), reference, dim_order="HWC", fixation_point=fixation)
        print(f"{path} {float(q):.4f}")


if __name__ == "__main__":
    main()
