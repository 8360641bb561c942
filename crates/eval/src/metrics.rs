//! The judges: relMSE, FLIP (LDR on what the display shows, HDR on the linear values) and
//! ColorVideoVDP, each against a reference.

use colorvideovdp::{Color, Cvvdp, Options};
use flip_rs::{HdrOptions, RgbImage};

use crate::display::Display;
use crate::error::{EvalError, Result};
use crate::image::Image;

/// ε of relMSE, keeping dark reference pixels from dominating (the usual 0.01, as in
/// Rousselle et al. 2011 and most adaptive-sampling papers since).
pub const RELMSE_EPSILON: f64 = 0.01;

/// relMSE: (x − r)² / (r² + ε) averaged over the colour channels of the pixels `mask`
/// selects (all without a mask; 0 for an empty selection), ε = [`RELMSE_EPSILON`].
pub fn relmse(test: &[[f32; 3]], reference: &[[f32; 3]], mask: Option<&[bool]>) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (i, (x, r)) in test.iter().zip(reference).enumerate() {
        if mask.is_some_and(|m| !m[i]) {
            continue;
        }
        for (&xc, &rc) in x.iter().zip(r) {
            let d = (xc - rc) as f64;
            sum += d * d / ((rc as f64) * (rc as f64) + RELMSE_EPSILON);
        }
        n += 3;
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// Per-channel mean of an image.
pub fn channel_means(pixels: &[[f32; 3]]) -> [f64; 3] {
    let n = pixels.len().max(1) as f64;
    std::array::from_fn(|c| pixels.iter().map(|p| p[c] as f64).sum::<f64>() / n)
}

/// Mean of `values` over the pixels `mask` selects, weighted by `weights` where given.
pub fn pooled(values: &[f32], mask: Option<&[bool]>, weights: Option<&[f32]>) -> f64 {
    let (mut sum, mut total) = (0.0f64, 0.0f64);
    for (i, &v) in values.iter().enumerate() {
        if mask.is_some_and(|m| !m[i]) {
            continue;
        }
        let w = weights.map_or(1.0, |w| w[i] as f64);
        sum += w * v as f64;
        total += w;
    }
    if total > 0.0 { sum / total } else { 0.0 }
}

/// Exponent of the foveated pooling's Minkowski mean: probability summation of local
/// detection over space (Robson & Graham 1981 measured 3–4; Watson's and Daly's visible
/// difference predictors use 4). With it and [`crate::Regions::foveated_weights`] the
/// pooled FLIP ranks the noise cases of `tests/pinned.rs` as FovVideoVDP's foveated
/// mode does; β = 1, 2 and 3 do not (an unweighted mean lets a large, faint error
/// outweigh a strong one at the fixation).
pub const FOVEATED_BETA: f64 = 4.0;

/// The foveated pool of a per-pixel error map: (Σ w·v^β / Σ w)^(1/β), β =
/// [`FOVEATED_BETA`], with the weights of [`crate::Regions::foveated_weights`].
pub fn foveated(values: &[f32], weights: &[f32]) -> f64 {
    let (sum, total) = foveated_sums(values, weights);
    if total > 0.0 {
        (sum / total).powf(1.0 / FOVEATED_BETA)
    } else {
        0.0
    }
}

/// Σ w·v^β and Σ w of [`foveated`], to pool several frames.
pub fn foveated_sums(values: &[f32], weights: &[f32]) -> (f64, f64) {
    values
        .iter()
        .zip(weights)
        .fold((0.0, 0.0), |(s, t), (&v, &w)| {
            (s + w as f64 * (v as f64).powf(FOVEATED_BETA), t + w as f64)
        })
}

fn flip_image(width: usize, height: usize, px: &[[f32; 3]]) -> Result<RgbImage<f32>> {
    RgbImage::new(width, height, px.iter().flatten().copied().collect())
        .map_err(|e| EvalError::Flip(e.to_string()))
}

/// LDR-FLIP map (per pixel, 0 = no visible difference) of what the display shows: both
/// images clipped and sRGB-encoded, at the display's pixels per degree.
pub fn flip_ldr(test: &Image, reference: &Image, display: &Display) -> Result<Vec<f32>> {
    check_pair(test, reference)?;
    let (w, h) = (reference.width, reference.height);
    let map = flip_rs::ldr_flip(
        &flip_image(w, h, &reference.to_srgb())?,
        &flip_image(w, h, &test.to_srgb())?,
        display.ppd as f32,
    )
    .map_err(|e| flip_error(e, display))?;
    Ok(map.into_pixels())
}

/// HDR-FLIP map of the linear values: the largest LDR-FLIP over the exposures the
/// reference needs (FLIP's automatic range, ACES tone curve).
pub fn flip_hdr(test: &Image, reference: &Image, display: &Display) -> Result<Vec<f32>> {
    check_pair(test, reference)?;
    let (w, h) = (reference.width, reference.height);
    let mut options = HdrOptions::default();
    options.ppd = display.ppd as f32;
    options.return_exposure_map = false;
    let result = flip_rs::hdr_flip(
        &flip_image(w, h, &reference.pixels)?,
        &flip_image(w, h, &test.pixels)?,
        options,
    )
    .map_err(|e| flip_error(e, display))?;
    Ok(result.error_map.into_pixels())
}

fn flip_error(e: flip_rs::FlipError, display: &Display) -> EvalError {
    EvalError::Flip(format!(
        "at {:.2} pixels per degree: {e} (too few pixels per degree for FLIP's filters: view the image closer, or larger)",
        display.ppd
    ))
}

fn check_pair(test: &Image, reference: &Image) -> Result<()> {
    reference.check_size("the test image", test.width, test.height)?;
    reference.check_finite("the reference")?;
    test.check_finite("the test image")
}

fn cvvdp_frame(image: &Image) -> Result<colorvideovdp::Image> {
    colorvideovdp::Image::new(
        image.width,
        image.height,
        3,
        image.to_srgb().into_iter().flatten().collect(),
    )
    .map_err(|e| EvalError::Cvvdp(e.to_string()))
}

/// A ColorVideoVDP judge (model v0.5.7) for one display and image size.
pub struct Jod {
    metric: Cvvdp,
    size: (usize, usize),
}

/// A JOD score (10 = indistinguishable from the reference; 1 JOD lower = 75 % of viewers
/// prefer the reference) with its per-pixel map where asked for.
#[derive(Clone, Debug)]
pub struct JodScore {
    /// Quality, JOD.
    pub jod: f32,
    /// Per pixel (of the last frame for a sequence), `1 − JOD/10` as ColorVideoVDP's raw
    /// heat map.
    pub map: Option<Vec<f32>>,
}

impl Jod {
    /// A judge of `width × height` images on `display`; `map` asks for per-pixel maps.
    pub fn new(display: &Display, width: usize, height: usize, map: bool) -> Result<Self> {
        display.check()?;
        let model = display.cvvdp_model(width, height)?;
        let metric = Cvvdp::new(model, Options::default().with_distortion_map(map))
            .map_err(|e| EvalError::Cvvdp(e.to_string()))?;
        Ok(Self {
            metric,
            size: (width, height),
        })
    }

    /// The JOD of one image against its reference, as the display shows them.
    pub fn image(&self, test: &Image, reference: &Image) -> Result<JodScore> {
        self.sequence(
            std::slice::from_ref(test),
            std::slice::from_ref(reference),
            0.0,
        )
    }

    /// The JOD of a frame sequence at `fps` (one frame: an image) against its reference.
    pub fn sequence(&self, test: &[Image], reference: &[Image], fps: f32) -> Result<JodScore> {
        if test.len() != reference.len() || test.is_empty() {
            return Err(EvalError::Cvvdp(format!(
                "{} test frames against {} reference frames",
                test.len(),
                reference.len()
            )));
        }
        let (w, h) = self.size;
        let mut t = Vec::with_capacity(test.len());
        let mut r = Vec::with_capacity(test.len());
        for (a, b) in test.iter().zip(reference) {
            b.check_size("the reference", w, h)?;
            check_pair(a, b)?;
            t.push(cvvdp_frame(a)?);
            r.push(cvvdp_frame(b)?);
        }
        let prediction = if t.len() == 1 {
            self.metric.predict_image(&t[0], &r[0], Color::Srgb)
        } else {
            self.metric.predict_video(&t, &r, fps, Color::Srgb)
        }
        .map_err(|e| EvalError::Cvvdp(e.to_string()))?;
        let map = prediction.distortion_map.map(|m| {
            let n = m.width * m.height;
            m.data[m.data.len() - n..].to_vec()
        });
        Ok(JodScore {
            jod: prediction.jod,
            map,
        })
    }
}
