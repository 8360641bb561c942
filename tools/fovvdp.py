#!/usr/bin/env python3
"""FovVideoVDP 1.2.2 (foveated) of linear EXR images against a reference, as the paper's
viewer sees them: a 34.5 cm wide display at 45 cm (the paper's set-up), 100 cd/m² peak,
contrast 1000:1, office ambient light (250 lux); the images are shown as `attend` writes
its PNGs (sRGB, exposure 0).

    python3 tools/fovvdp.py REF.exr FIX_X FIX_Y TEST.exr [TEST.exr ...]
    python3 tools/fovvdp.py --video FPS REF_DIR FIX_X FIX_Y TEST_DIR [TEST_DIR ...]

prints one line per test image: its path and its JOD (10 = indistinguishable from the
reference). FIX_X, FIX_Y: the fixation point in pixels (the task object's centre).
With --video, each folder's frame_NNNN.exr (those of REF_DIR, in order) are one video at
FPS frames a second, judged as a whole (flicker included): one JOD per TEST_DIR.

Needs pyfvvdp 1.2.2 and OpenEXR; it runs on the CPU. `bash tools/setup_fovvdp.sh VENV` sets
them up from Debian's CPU build of PyTorch (PyPI's wheels bring CUDA's libraries); then run
this with VENV/bin/python.
"""
import math
import pathlib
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
    with OpenEXR.File(str(path)) as f:
        return np.array(f.channels()["RGB"].pixels, dtype=np.float32)


def srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055).astype(np.float32)


def make_metric(w, h):
    fov = 2 * math.degrees(math.atan(SCREEN_WIDTH_M / 2 / DISTANCE_M))
    return pyfvvdp.fvvdp(
        display_photometry=fvvdp_display_photo_gog(Y_peak=PEAK_CD_M2, contrast=CONTRAST, E_ambient=AMBIENT_LUX),
        display_geometry=fvvdp_display_geometry((w, h), distance_m=DISTANCE_M, fov_horizontal=fov),
        foveated=True,
        quiet=True,
        device=torch.device("cpu"),
    )


def video(args):
    fps = float(args[0])
    ref_dir = pathlib.Path(args[1])
    fixation = np.array([float(args[2]), float(args[3])])
    names = sorted(p.name for p in ref_dir.glob("frame_*.exr"))
    if not names:
        sys.exit(f"{ref_dir}: no frame_NNNN.exr")
    reference = torch.tensor(np.stack([srgb(load(ref_dir / n)) for n in names]))
    _, h, w, _ = reference.shape
    metric = make_metric(w, h)
    for test_dir in args[4:]:
        test = torch.tensor(np.stack([srgb(load(pathlib.Path(test_dir) / n)) for n in names]))
        q, _ = metric.predict(test, reference, dim_order="FHWC", frames_per_second=fps, fixation_point=fixation)
        print(f"{test_dir} {float(q):.4f} ({len(names)} frames)")


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--video":
        if len(sys.argv) < 7:
            sys.exit(__doc__)
        return video(sys.argv[2:])
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    ref = load(sys.argv[1])
    fixation = np.array([float(sys.argv[2]), float(sys.argv[3])])
    h, w, _ = ref.shape
    metric = make_metric(w, h)
    reference = torch.tensor(srgb(ref))
    for path in sys.argv[4:]:
        q, _ = metric.predict(torch.tensor(srgb(load(path))), reference, dim_order="HWC", fixation_point=fixation)
        print(f"{path} {float(q):.4f}")


if __name__ == "__main__":
    main()
