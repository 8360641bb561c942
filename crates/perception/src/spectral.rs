//! Bottom-up saliency by the spectral residual (Hou & Zhang 2007, "Saliency Detection: A
//! Spectral Residual Approach", CVPR): what stands out of an image whatever the task. The
//! paper's future work asks to "combine a saliency model with the task map"; Sundstedt et
//! al. 2005 did so as a weighted sum, which the framework follows.
//!
//! The log-amplitude spectrum of natural images is smooth; what departs from its local
//! average (the residual), put back with the original phase, marks the regions that are
//! unlike the rest of the image.
//!
//! ```
//! use attend_perception::spectral::spectral_residual;
//!
//! // A grey field with one bright square: the square is what stands out.
//! let (w, h) = (64, 48);
//! let mut image = vec![0.2f32; w * h];
//! for y in 30..36 {
//!     for x in 10..16 {
//!         image[y * w + x] = 1.0;
//!     }
//! }
//! let s = spectral_residual(&image, w, h);
//! let peak = (0..w * h).max_by(|&a, &b| s[a].total_cmp(&s[b])).unwrap();
//! let (px, py) = (peak % w, peak / w);
//! assert!((8..18).contains(&px) && (28..38).contains(&py));
//! ```

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

/// Width the image is brought to before its spectrum is taken, pixels (Hou & Zhang 2007,
/// §2.3: "64 px … a good estimation of the scale of normal visual conditions").
pub const WIDTH: usize = 64;

/// Side of the box filter that averages the log-amplitude spectrum, bins (Hou & Zhang
/// 2007, eq. 6: h_n with n = 3).
pub const AVERAGE_SIDE: usize = 3;

/// σ of the Gaussian that smooths the saliency map, pixels of the [`WIDTH`]-wide image
/// (Hou & Zhang's published MATLAB code: `fspecial('gaussian', [10, 10], 2.5)`).
pub const SMOOTHING_SIGMA: f64 = 2.5;

/// Radius of that Gaussian's support, pixels (the code's 10×10 window).
pub const SMOOTHING_RADIUS: usize = 5;

/// Contrast of the white noise whose amplitude is the floor of the spectrum, relative to
/// the mean luminance (about Weber's fraction, below which a contrast is not seen). A
/// rendered image always has such noise; a synthetic one has exact zeros in its spectrum
/// whose log would dominate the residual of every bin beside them. White noise of
/// standard deviation σ over N pixels has an amplitude of about σ·√N in every bin.
pub const NOISE_FLOOR_CONTRAST: f64 = 0.01;

/// The spectral-residual saliency of a `width`×`height` luminance image (row-major),
/// computed at the size given (bring it to about [`WIDTH`] pixels wide first, as
/// [`downsample`] does) and scaled to 0..1 (all zero for a flat image).
pub fn spectral_residual(luminance: &[f32], width: usize, height: usize) -> Vec<f32> {
    let n = width * height;
    assert_eq!(
        luminance.len(),
        n,
        "a {width}×{height} image has {n} pixels"
    );
    if n == 0 {
        return Vec::new();
    }
    let mut spectrum: Vec<Complex<f64>> = luminance
        .iter()
        .map(|&l| Complex::new(l as f64, 0.0))
        .collect();
    let mut planner = FftPlanner::new();
    fft_2d(&mut planner, &mut spectrum, width, height, false);
    let mean = luminance.iter().map(|&l| (l as f64).abs()).sum::<f64>() / n as f64;
    let floor = (NOISE_FLOOR_CONTRAST * mean * (n as f64).sqrt()).max(f64::MIN_POSITIVE);
    let log_amplitude: Vec<f64> = spectrum.iter().map(|c| c.norm().max(floor).ln()).collect();
    let average = box_filter(&log_amplitude, width, height, AVERAGE_SIDE / 2);
    for ((c, &l), &a) in spectrum.iter_mut().zip(&log_amplitude).zip(&average) {
        // exp(R + iP): the residual as amplitude, the original phase.
        let phase = c.arg();
        *c = Complex::from_polar((l - a).exp(), phase);
    }
    fft_2d(&mut planner, &mut spectrum, width, height, true);
    let energy: Vec<f64> = spectrum.iter().map(|c| c.norm_sqr()).collect();
    let smooth = gaussian(&energy, width, height, SMOOTHING_SIGMA, SMOOTHING_RADIUS);
    let (lo, hi) = smooth
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let range = hi - lo;
    smooth
        .iter()
        .map(|&v| {
            if range > 1e-300 {
                ((v - lo) / range) as f32
            } else {
                0.0
            }
        })
        .collect()
}

/// A `width`×`height` image brought to at most [`WIDTH`] pixels wide by averaging
/// blocks, the aspect ratio kept; pixels for which `known` is false are left out of their
/// block's mean (a block with none known takes the mean of the known pixels). Returns
/// the small image and its size.
pub fn downsample(
    luminance: &[f32],
    known: &[bool],
    width: usize,
    height: usize,
) -> (Vec<f32>, usize, usize) {
    let sw = width.clamp(1, WIDTH);
    let sh = ((height * sw + width / 2) / width.max(1)).max(1);
    let mut sum = vec![0.0f64; sw * sh];
    let mut count = vec![0u32; sw * sh];
    let (mut all, mut all_count) = (0.0f64, 0u64);
    for y in 0..height {
        let sy = (y * sh / height).min(sh - 1);
        for x in 0..width {
            let i = y * width + x;
            if !known[i] {
                continue;
            }
            let sx = (x * sw / width).min(sw - 1);
            sum[sy * sw + sx] += luminance[i] as f64;
            count[sy * sw + sx] += 1;
            all += luminance[i] as f64;
            all_count += 1;
        }
    }
    let mean = if all_count > 0 {
        all / all_count as f64
    } else {
        0.0
    };
    let small = sum
        .iter()
        .zip(&count)
        .map(|(&s, &c)| if c > 0 { s / c as f64 } else { mean } as f32)
        .collect();
    (small, sw, sh)
}

/// The small image `small` (`sw`×`sh`) brought to `width`×`height` by bilinear
/// interpolation between pixel centres.
pub fn upsample(small: &[f32], sw: usize, sh: usize, width: usize, height: usize) -> Vec<f32> {
    use rayon::prelude::*;
    let coordinate = |p: usize, big: usize, little: usize| {
        let c =
            ((p as f64 + 0.5) * little as f64 / big as f64 - 0.5).clamp(0.0, little as f64 - 1.0);
        let lo = c.floor() as usize;
        (lo, (lo + 1).min(little - 1), c - lo as f64)
    };
    let columns: Vec<(usize, usize, f64)> = (0..width).map(|x| coordinate(x, width, sw)).collect();
    let mut out = vec![0.0f32; width * height];
    out.par_chunks_mut(width.max(1))
        .enumerate()
        .for_each(|(y, row)| {
            let (y0, y1, fy) = coordinate(y, height, sh);
            let (top, bottom) = (&small[y0 * sw..][..sw], &small[y1 * sw..][..sw]);
            for (o, &(x0, x1, fx)) in row.iter_mut().zip(&columns) {
                let t = top[x0] as f64 * (1.0 - fx) + top[x1] as f64 * fx;
                let b = bottom[x0] as f64 * (1.0 - fx) + bottom[x1] as f64 * fx;
                *o = (t * (1.0 - fy) + b * fy) as f32;
            }
        });
    out
}

/// The saliency of a full-size image from the pixels `known` so far: downsampled to
/// [`WIDTH`], the spectral residual, upsampled back; 0..1.
pub fn saliency_map(luminance: &[f32], known: &[bool], width: usize, height: usize) -> Vec<f32> {
    let (small, sw, sh) = downsample(luminance, known, width, height);
    let s = spectral_residual(&small, sw, sh);
    upsample(&s, sw, sh, width, height)
}

/// The 2-D discrete Fourier transform in place (rows, then columns); the inverse is
/// scaled by 1/(w·h).
fn fft_2d(
    planner: &mut FftPlanner<f64>,
    data: &mut [Complex<f64>],
    width: usize,
    height: usize,
    inverse: bool,
) {
    let (row, column) = if inverse {
        (
            planner.plan_fft_inverse(width),
            planner.plan_fft_inverse(height),
        )
    } else {
        (
            planner.plan_fft_forward(width),
            planner.plan_fft_forward(height),
        )
    };
    for r in data.chunks_exact_mut(width) {
        row.process(r);
    }
    let mut col = vec![Complex::new(0.0, 0.0); height];
    for x in 0..width {
        for (y, c) in col.iter_mut().enumerate() {
            *c = data[y * width + x];
        }
        column.process(&mut col);
        for (y, c) in col.iter().enumerate() {
            data[y * width + x] = *c;
        }
    }
    if inverse {
        let scale = 1.0 / (width * height) as f64;
        for c in data.iter_mut() {
            *c *= scale;
        }
    }
}

/// The mean over a (2r + 1)² box around each pixel, edges replicated (MATLAB's
/// `imfilter(…, 'replicate')`, as the reference code filters the spectrum).
fn box_filter(values: &[f64], width: usize, height: usize, r: usize) -> Vec<f64> {
    let weights = vec![1.0; 2 * r + 1];
    separable(values, width, height, &weights)
}

/// A Gaussian of `sigma` on a (2·radius)-wide support, normalised, edges replicated.
fn gaussian(values: &[f64], width: usize, height: usize, sigma: f64, radius: usize) -> Vec<f64> {
    let weights: Vec<f64> = (0..=2 * radius)
        .map(|k| {
            let d = k as f64 - radius as f64;
            (-d * d / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    separable(values, width, height, &weights)
}

/// A separable filter with the 1-D `weights` (odd length, centred), normalised to sum 1,
/// edges replicated.
fn separable(values: &[f64], width: usize, height: usize, weights: &[f64]) -> Vec<f64> {
    let rows = filter_axis(values, width, height, weights, true);
    filter_axis(&rows, width, height, weights, false)
}

/// `weights` (normalised) along x (`along_x`) or y, edges replicated.
fn filter_axis(
    values: &[f64],
    width: usize,
    height: usize,
    weights: &[f64],
    along_x: bool,
) -> Vec<f64> {
    let total: f64 = weights.iter().sum();
    let r = (weights.len() / 2) as isize;
    let (n, step) = if along_x { (width, 1) } else { (height, width) };
    (0..width * height)
        .map(|i| {
            let at = if along_x { i % width } else { i / width } as isize;
            let start = i - at as usize * step;
            weights
                .iter()
                .enumerate()
                .map(|(k, w)| {
                    let j = (at + k as isize - r).clamp(0, n as isize - 1) as usize;
                    w * values[start + j * step]
                })
                .sum::<f64>()
                / total
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saliency_is_finite_and_in_the_unit_range_even_without_contrast() {
        for image in [vec![0.5; 64 * 48], vec![0.0; 64 * 48]] {
            let s = spectral_residual(&image, 64, 48);
            assert!(s.iter().all(|&v| (0.0..=1.0).contains(&v)), "{:?}", &s[..4]);
        }
    }

    #[test]
    fn one_odd_patch_among_repeated_ones_stands_out() {
        // Vertical stripes everywhere but in one 8×8 patch of horizontal ones.
        let (w, h) = (64, 48);
        let mut image = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let (bx, by) = (x / 8, y / 8);
                let odd = (bx, by) == (5, 2);
                let stripe = if odd { y % 4 < 2 } else { x % 4 < 2 };
                image[y * w + x] = if stripe { 1.0 } else { 0.0 };
            }
        }
        let s = spectral_residual(&image, w, h);
        let mean_in = |x0: usize, y0: usize| {
            let mut t = 0.0;
            for y in y0..y0 + 8 {
                for x in x0..x0 + 8 {
                    t += s[y * w + x] as f64;
                }
            }
            t / 64.0
        };
        let odd = mean_in(40, 16);
        let others: Vec<f64> = [(8, 8), (16, 32), (24, 8), (48, 32), (8, 24)]
            .iter()
            .map(|&(x, y)| mean_in(x, y))
            .collect();
        for o in others {
            assert!(odd > 2.0 * o, "odd patch {odd} against {o}");
        }
    }

    #[test]
    fn resampling_keeps_a_constant_and_the_aspect_ratio() {
        let (w, h) = (320, 240);
        let known: Vec<bool> = (0..w * h).map(|i| i % 3 == 0).collect();
        let (small, sw, sh) = downsample(&vec![0.25; w * h], &known, w, h);
        assert_eq!((sw, sh), (64, 48));
        assert!(small.iter().all(|&v| (v - 0.25).abs() < 1e-6));
        let big = upsample(&small, sw, sh, w, h);
        assert_eq!(big.len(), w * h);
        assert!(big.iter().all(|&v| (v - 0.25).abs() < 1e-6));
        // An image narrower than WIDTH is kept at its size.
        let (_, sw, sh) = downsample(&[1.0; 12], &[true; 12], 4, 3);
        assert_eq!((sw, sh), (4, 3));
    }
}
