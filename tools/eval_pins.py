#!/usr/bin/env python3
"""Reference values for crates/eval/tests/pinned.rs, from the metrics' own Python packages.

    pip install flip-evaluator==1.7 cvvdp==0.5.7 pyfvvdp==1.2.2 numpy torch
    python3 tools/eval_pins.py

Builds the same procedural images as the Rust test (integer hash noise, f64 arithmetic
rounded to f32) and prints, for each test image: LDR-FLIP and HDR-FLIP means (NVIDIA's
flip-evaluator 1.7), ColorVideoVDP 0.5.7 JOD on the office display (100 cd/m², 1000:1,
250 lux, k_refl 0.005, 20 pixels per degree; images shown sRGB-encoded after clipping),
and FovVideoVDP 1.2.2's foveated JOD fixating the task square's centre.
"""
import numpy as np
import torch
import flip_evaluator
import pycvvdp
import pyfvvdp
from pyfvvdp.fvvdp_display_model import fvvdp_display_geometry, fvvdp_display_photo_gog

W, H, PPD = 256, 128, 20.0
TASK = (120, 136, 56, 72)  # x0, x1, y0, y1 (exclusive ends); the fixation is its centre
FIXATION = (128.0, 64.0)
PERIPHERY = (224.0, 64.0)  # 4.8° to the right of the fixation


def noise(k):
    y, x = np.mgrid[0:H, 0:W].astype(np.uint64)
    m = np.uint64(0xFFFFFFFF)
    h = ((x * np.uint64(0x8DA6B343)) ^ (y * np.uint64(0xD8163841)) ^ (np.uint64(k) * np.uint64(0xCB1AB31F))) & m
    h ^= h >> np.uint64(16)
    h = (h * np.uint64(0x7FEB352D)) & m
    h ^= h >> np.uint64(15)
    h = (h * np.uint64(0x846CA68B)) & m
    h ^= h >> np.uint64(16)
    return (h >> np.uint64(8)).astype(np.float64) / float(1 << 24) - 0.5


def reference():
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    checker = ((x // 8 + y // 8) % 2)
    r = 0.02 + 0.5 * x / W + 0.3 * checker
    g = 0.1 + 0.4 * y / H
    b = 0.05 + 0.3 * ((x + y) % 32) / 32
    img = np.stack([r, g, b], -1)
    img[8:11, 100:103] = 4.0  # a highlight above the display's white
    return img


def tests(ref):
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    disc = lambda c: ((x - c[0]) ** 2 + (y - c[1]) ** 2 <= 12.0 ** 2)[..., None]
    n1 = noise(1)[..., None] * np.array([1.0, 0.9, 1.1])
    return {
        "fovea_strong": ref + 0.2 * n1 * disc(FIXATION),
        "fovea_weak": ref + 0.07 * n1 * disc(FIXATION),
        "periphery_strong": ref + 0.2 * n1 * disc(PERIPHERY),
        "periphery_weak": ref + 0.07 * n1 * disc(PERIPHERY),
        "everywhere_weak": ref + 0.03 * n1,
        "brighter": ref * 1.05,
    }


def f32(img):
    return np.maximum(img, 0.0).astype(np.float32)


def srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055).astype(np.float32)


def main():
    ref = f32(reference())
    cv = pycvvdp.cvvdp(
        display_photometry=pycvvdp.vvdp_display_photo_eotf(100, contrast=1000, source_colorspace="sRGB", E_ambient=250, k_refl=0.005),
        display_geometry=pycvvdp.vvdp_display_geometry((W, H), ppd=PPD),
        quiet=True, device=torch.device("cpu"))
    fv = pyfvvdp.fvvdp(
        display_photometry=fvvdp_display_photo_gog(Y_peak=100, contrast=1000, E_ambient=250),
        display_geometry=fvvdp_display_geometry((W, H), distance_m=0.45, fov_horizontal=W / PPD),
        foveated=True, quiet=True, device=torch.device("cpu"))
    for name, t in tests(ref).items():
        t = f32(t)
        _, ldr, _ = flip_evaluator.evaluate(srgb(ref), srgb(t), "LDR", inputsRGB=True, applyMagma=False, parameters={"ppd": PPD})
        _, hdr, _ = flip_evaluator.evaluate(ref, t, "HDR", inputsRGB=False, applyMagma=False, parameters={"ppd": PPD})
        jod, _ = cv.predict(torch.tensor(srgb(t)), torch.tensor(srgb(ref)), dim_order="HWC")
        fjod, _ = fv.predict(torch.tensor(srgb(t)), torch.tensor(srgb(ref)), dim_order="HWC", fixation_point=np.array(FIXATION))
        print(f"{name}: flip_ldr {ldr:.6f} flip_hdr {hdr:.6f} cvvdp {float(jod):.5f} fovvdp {float(fjod):.4f}")


if __name__ == "__main__":
    main()
