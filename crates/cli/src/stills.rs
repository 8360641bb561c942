//! The experiment's stills (paper §3, SPEC §10): high quality (HQ), low quality (LQ) and
//! selective quality (SQ: LQ everywhere but HQ within a foveal circle around each task
//! object).
//!
//! A *sampling rate* is per display pixel: the paper's 3072² on a 1024² display is 9;
//! 768² is 0.5625. What a rate buys is the study's [`Stimuli`]:
//!
//! * [`Stimuli::Resolution`] (the paper's): rates of at least one are primary rays, n×n
//!   stratified at the centres of a pixel's n×n cells (n = √rate, rounded), and every
//!   pixel takes the same number of light paths (`paths`, default [`PATHS_PER_PIXEL`])
//!   shared among its primary rays — so that levels differ in spatial sampling (aliasing,
//!   lost detail) and not in noise, as the paper's converged Radiance renders did;
//! * [`Stimuli::Noise`]: rates are path samples per pixel on average (an evenly spread
//!   share of the pixels one more where the rate is fractional).
//!
//! Rates below one render a coarser image (side × √rate) at one primary ray (converged,
//! or one sample) per coarse pixel and reconstruct the display image bilinearly.

use anyhow::{Result, bail};
use attend_framework::NO_OBJECT;
use attend_scene::Shot;
use attend_study::config::{Level, Stimuli};
use attend_trace::PixelSample;
use attend_trace::integrator::samples_at_rate;
use attend_trace::{PathTracer, RenderedImage};
use glam::{Vec2, Vec3};
use rayon::prelude::*;

/// Width of the blend at the rim of an SQ circle, as a share of its radius.
pub const SQ_RIM_SHARE: f32 = 0.1;
/// Light paths per display pixel of a resolution-type still, shared among its primary
/// rays (our choice: a sixteenth of a one-path image's noise, below what the paper's
/// display shows at a glance; the paper's Radiance renders were converged).
pub const PATHS_PER_PIXEL: u32 = 256;
/// Most light paths per pixel (`--paths-per-pixel`, `paths_per_pixel`): each primary ray's
/// paths take sample indices of their own below it.
pub const MAX_PATHS_PER_PIXEL: u32 = 65536;

/// One display pixel rendered: its colour, samples (light paths) and rays.
#[derive(Clone, Copy, Default)]
struct Pixel {
    color: Vec3,
    samples: u64,
    rays: u64,
    invalid: u64,
}

impl Pixel {
    /// The mean of `n` samples, the k-th drawn by `sample(k)`.
    fn mean_of(n: u32, sample: impl Fn(u32) -> PixelSample) -> Pixel {
        let mut p = Pixel::default();
        for k in 0..n {
            let smp = sample(k);
            p.color += smp.radiance;
            p.rays += smp.rays as u64;
            p.invalid += smp.invalid as u64;
        }
        p.samples = n as u64;
        p.color /= n as f32;
        p
    }
}

/// Pixel (`x`, `y`) at `rate` (≥ 1) as `stimuli` spend it (`paths` per pixel for
/// resolution stimuli).
fn pixel(tracer: &PathTracer, x: u32, y: u32, rate: f64, kind: Kind) -> Pixel {
    match kind.stimuli {
        Stimuli::Resolution => {
            let side = (rate.sqrt().round() as u32).max(1);
            let rays = side * side;
            // The pixel's paths dealt out among its rays (each at least one).
            let per_ray = |r: u32| (kind.paths / rays + u32::from(r < kind.paths % rays)).max(1);
            let mut out = Pixel::default();
            for j in 0..side {
                for i in 0..side {
                    let pos = Vec2::new(
                        x as f32 + (i as f32 + 0.5) / side as f32,
                        y as f32 + (j as f32 + 0.5) / side as f32,
                    );
                    // The ray's paths, along the primary ray through `pos`, take sample
                    // indices of their own.
                    let r = j * side + i;
                    let p = Pixel::mean_of(per_ray(r), |k| {
                        tracer.sample_at(x, y, pos, r * MAX_PATHS_PER_PIXEL + k)
                    });
                    out.color += p.color * p.samples as f32;
                    out.samples += p.samples;
                    out.rays += p.rays;
                    out.invalid += p.invalid;
                }
            }
            // Each path weighs the same, whichever ray it follows.
            out.color /= out.samples as f32;
            out
        }
        Stimuli::Noise => Pixel::mean_of(samples_at_rate(x, y, rate), |k| tracer.sample(x, y, k)),
    }
}

/// What a still's rates buy: the stimuli, and light paths per pixel for resolution ones.
#[derive(Clone, Copy, Debug)]
pub struct Kind {
    /// Resolution or noise.
    pub stimuli: Stimuli,
    /// Light paths per display pixel (resolution stimuli).
    pub paths: u32,
}

/// Every pixel of `tracer`'s image at `rate` (≥ 1), in parallel.
fn full(tracer: &PathTracer, rate: f64, kind: Kind) -> RenderedImage {
    let [w, h] = tracer.camera().size;
    let pixels: Vec<Pixel> = (0..w as usize * h as usize)
        .into_par_iter()
        .map(|i| pixel(tracer, i as u32 % w, i as u32 / w, rate, kind))
        .collect();
    RenderedImage {
        size: [w, h],
        pixels: pixels.iter().map(|p| p.color).collect(),
        samples: pixels.iter().map(|p| p.samples).sum(),
        rays: pixels.iter().map(|p| p.rays).sum(),
        invalid: pixels.iter().map(|p| p.invalid).sum(),
    }
}

/// Renders `tracer`'s full image at `rate` per display pixel, as `kind` spends it.
pub fn uniform(tracer: &PathTracer, rate: f64, kind: Kind) -> Result<RenderedImage> {
    if !(rate > 0.0 && rate.is_finite()) {
        bail!("sampling rate {rate}: expected a positive number of samples per pixel");
    }
    let [w, h] = tracer.camera().size;
    if rate >= 1.0 {
        return Ok(match kind.stimuli {
            Stimuli::Noise => tracer.render_rate(rate, &|_| {}),
            Stimuli::Resolution => full(tracer, rate, kind),
        });
    }
    // A coarser image, one primary ray per coarse pixel, upsampled bilinearly.
    let s = rate.sqrt();
    let (cw, ch) = (
        ((w as f64 * s).round() as u32).max(1),
        ((h as f64 * s).round() as u32).max(1),
    );
    let coarse_camera = attend_trace::Camera::new(tracer.camera().view, [cw, ch]);
    let coarse = full(&tracer.with_camera(coarse_camera), 1.0, kind);
    let at = |x: i64, y: i64| {
        coarse.pixels[(y.clamp(0, ch as i64 - 1) * cw as i64 + x.clamp(0, cw as i64 - 1)) as usize]
    };
    let mut pixels = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            // Centre of the display pixel in coarse-pixel coordinates.
            let u = (x as f32 + 0.5) * cw as f32 / w as f32 - 0.5;
            let v = (y as f32 + 0.5) * ch as f32 / h as f32 - 0.5;
            let (x0, y0) = (u.floor(), v.floor());
            let (fx, fy) = (u - x0, v - y0);
            let (xi, yi) = (x0 as i64, y0 as i64);
            let top = at(xi, yi).lerp(at(xi + 1, yi), fx);
            let bottom = at(xi, yi + 1).lerp(at(xi + 1, yi + 1), fx);
            pixels.push(top.lerp(bottom, fy));
        }
    }
    Ok(RenderedImage {
        size: [w, h],
        pixels,
        ..coarse
    })
}

/// The projected centre (centroid of the visible pixels) of each visible object of
/// importance > 1: the task objects a viewer would count.
pub fn task_centres(tracer: &PathTracer, importance: &[f32]) -> Vec<Vec2> {
    let [w, h] = tracer.camera().size;
    let n = (w * h) as usize;
    // Centroid of each task object's visible pixels.
    let mut sums: std::collections::BTreeMap<u32, (Vec2, u32)> = std::collections::BTreeMap::new();
    for i in 0..n {
        let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
        let object = tracer
            .primary(Vec2::new(x as f32 + 0.5, y as f32 + 0.5))
            .map_or(NO_OBJECT, |p| p.object);
        if object != NO_OBJECT && importance.get(object as usize).is_some_and(|&s| s > 1.0) {
            let e = sums.entry(object).or_insert((Vec2::ZERO, 0));
            e.0 += Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            e.1 += 1;
        }
    }
    sums.values().map(|(s, k)| *s / *k as f32).collect()
}

/// The SQ mask: 1 inside a circle of `radius_px` around each of `centres`, a smooth fall
/// to 0 over the rim, 0 elsewhere.
pub fn sq_mask(size: [u32; 2], centres: &[Vec2], radius_px: f32) -> Vec<f32> {
    let [w, h] = size;
    let n = (w * h) as usize;
    let rim = (radius_px * SQ_RIM_SHARE).max(1.0);
    (0..n)
        .map(|i| {
            let p = Vec2::new((i % w as usize) as f32 + 0.5, (i / w as usize) as f32 + 0.5);
            centres
                .iter()
                .map(|c| {
                    let d = (p - *c).length();
                    let t = ((radius_px - d) / rim + 0.5).clamp(0.0, 1.0);
                    t * t * (3.0 - 2.0 * t)
                })
                .fold(0.0, f32::max)
        })
        .collect()
}

/// SQ: the LQ image with HQ pixels blended in where `mask` > 0.
pub fn selective(
    tracer: &PathTracer,
    lq: &RenderedImage,
    hq_rate: f64,
    mask: &[f32],
    kind: Kind,
) -> Result<RenderedImage> {
    if !(hq_rate >= 1.0 && hq_rate.is_finite()) {
        bail!("HQ rate {hq_rate}: SQ needs at least one sample per pixel inside the circles");
    }
    let [w, _] = tracer.camera().size;
    let hq: Vec<Option<Pixel>> = mask
        .par_iter()
        .enumerate()
        .map(|(i, &m)| {
            (m > 0.0).then(|| {
                let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
                pixel(tracer, x, y, hq_rate, kind)
            })
        })
        .collect();
    let extra = hq.iter().flatten().fold((0, 0, 0), |(s, r, v), p| {
        (s + p.samples, r + p.rays, v + p.invalid)
    });
    let pixels = lq
        .pixels
        .iter()
        .zip(&hq)
        .zip(mask)
        .map(|((l, h), &m)| match h {
            Some(h) => l.lerp(h.color, m),
            None => *l,
        })
        .collect();
    Ok(RenderedImage {
        size: lq.size,
        pixels,
        samples: lq.samples + extra.0,
        rays: lq.rays + extra.1,
        invalid: lq.invalid + extra.2,
    })
}

/// A still at one quality level, with the SQ mask for selective levels.
pub struct LevelStill {
    /// The image and its cost.
    pub still: RenderedImage,
    /// Where the foveal rate applies (selective levels only).
    pub mask: Option<Vec<f32>>,
}

/// Renders the shot's frame in `tracer` at `level`. A selective level's circles have the
/// foveal angle's diameter under the shot's viewing conditions, scaled to the tracer's
/// image size, around the objects that are task objects at `frame` (the still's).
pub fn render_level(
    tracer: &PathTracer,
    shot: &Shot,
    level: &Level,
    frame: u32,
    kind: Kind,
) -> Result<LevelStill> {
    match *level {
        Level::Uniform { spp } => Ok(LevelStill {
            still: uniform(tracer, spp, kind)?,
            mask: None,
        }),
        Level::Selective {
            spp,
            foveal_spp,
            foveal_deg,
        } => {
            if !(foveal_deg > 0.0 && foveal_deg.is_finite()) {
                bail!("foveal angle {foveal_deg}: expected a positive number of degrees");
            }
            let size = tracer.camera().size;
            let radius = (foveal_deg * 0.5 * crate::render::viewing(shot).ppd * size[0] as f64
                / shot.resolution[0] as f64) as f32;
            let centres = task_centres(tracer, &shot.task.at_frame(frame));
            if centres.is_empty() {
                eprintln!(
                    "warning: no task object (importance above 1) is in view, so the SQ still has no high-quality circles: it is the LQ still"
                );
            }
            let mask = sq_mask(size, &centres, radius);
            let lq = uniform(tracer, spp, kind)?;
            let still = selective(tracer, &lq, foveal_spp, &mask, kind)?;
            Ok(LevelStill {
                still,
                mask: Some(mask),
            })
        }
    }
}

/// Writes an SQ mask (the paper's Figure 4 circles) as a false-colour PNG, atomically.
pub fn write_mask(path: &std::path::Path, mask: &[f32], [w, h]: [u32; 2]) -> Result<()> {
    let png = crate::output::false_colour_png(mask, [w, h], Some(1.0))?;
    crate::output::write_atomic(path, &png)
}
