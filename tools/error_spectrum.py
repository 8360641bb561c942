#!/usr/bin/env python3
"""Where in spatial frequency an image's error lies (BENCHMARKS.md, "Session 17"): for
each TEST.exr against REF.exr, the luminance error relative to the reference's
(e = (L_test - L_ref) / sqrt(L_ref^2 + 0.01), clipped to ±3 for the spectrum), its
radial power spectrum in bands 0.05 cycles a pixel wide as fractions of the mean power
(white noise: 1 in every band; blue noise: below 1 in the lowest), and the mean square
of e after a Gaussian blur of 1.5 pixels (what the eye integrates).

    python3 tools/error_spectrum.py REF.exr TEST.exr [TEST.exr ...]

Needs numpy and openexr (as tools/fovvdp.py).
"""
import sys

import numpy as np
import OpenEXR

EPSILON = 0.01
BAND = 0.05
BLUR_SIGMA = 1.5


def rgb(path):
    with OpenEXR.File(path) as f:
        return np.array(f.channels()["RGB"].pixels, dtype=np.float64)


def luminance(a):
    return a @ np.array([0.2126, 0.7152, 0.0722])


def blur(a, sigma):
    r = int(3 * sigma) + 1
    k = np.exp(-np.arange(-r, r + 1) ** 2 / (2 * sigma * sigma))
    k /= k.sum()
    row = lambda v: np.convolve(np.pad(v, r, mode="reflect"), k, "valid")
    return np.apply_along_axis(row, 1, np.apply_along_axis(row, 0, a))


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    ref = luminance(rgb(sys.argv[1]))
    for path in sys.argv[2:]:
        e = (luminance(rgb(path)) - ref) / np.sqrt(ref * ref + EPSILON)
        c = np.clip(e, -3, 3)
        power = np.abs(np.fft.fft2(c - c.mean())) ** 2
        h, w = c.shape
        fy, fx = np.meshgrid(np.fft.fftfreq(h), np.fft.fftfreq(w), indexing="ij")
        r = np.hypot(fx, fy)
        mean = power[r > 0].mean()
        bands = [power[(r >= a) & (r < a + BAND)].mean() / mean for a in np.arange(0, 0.7, BAND)]
        print(f"{path}: bands {' '.join(f'{b:.2f}' for b in bands)}; "
              f"blurred error {np.mean(blur(e, BLUR_SIGMA) ** 2):.6f}")


if __name__ == "__main__":
    main()
