//! The experiment's stills (paper §3, SPEC §10): high quality (HQ), low quality (LQ) and
//! selective quality (SQ: LQ everywhere but HQ within a foveal circle around each task
//! object).
//!
//! A *sampling rate* is samples per display pixel: the paper's 3072² samples on a 1024²
//! display is 9 spp; 768² is 0.5625. Rates of at least one take that many samples per
//! pixel on average (an evenly spread share of the pixels one more where the rate is
//! fractional); rates below one render one sample per pixel of a coarser image
//! (side × √rate) and reconstruct the display image by bilinear interpolation.

use anyhow::{Result, bail};
use attend_framework::NO_OBJECT;
use attend_scene::Shot;
use attend_study::config::Level;
use attend_trace::integrator::takes_extra_sample;
use attend_trace::{PathTracer, RenderedImage};
use glam::{Vec2, Vec3};

/// Width of the blend at the rim of an SQ circle, as a share of its radius.
pub const SQ_RIM_SHARE: f32 = 0.1;

/// Renders `tracer`'s full image at `rate` samples per display pixel.
pub fn uniform(tracer: &PathTracer, rate: f64) -> Result<RenderedImage> {
    if !(rate > 0.0 && rate.is_finite()) {
        bail!("sampling rate {rate}: expected a positive number of samples per pixel");
    }
    let [w, h] = tracer.camera().size;
    if rate >= 1.0 {
        return Ok(tracer.render_rate(rate, &|_| {}));
    }
    // A coarser image, one sample per coarse pixel, upsampled bilinearly.
    let s = rate.sqrt();
    let (cw, ch) = (
        ((w as f64 * s).round() as u32).max(1),
        ((h as f64 * s).round() as u32).max(1),
    );
    let coarse_camera = attend_trace::Camera::new(tracer.camera().view, [cw, ch]);
    let coarse = tracer.with_camera(coarse_camera).render(1, &|_| {});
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

/// SQ: the LQ image with HQ samples blended in where `mask` > 0.
pub fn selective(
    tracer: &PathTracer,
    lq: &RenderedImage,
    hq_rate: f64,
    mask: &[f32],
) -> Result<RenderedImage> {
    if !(hq_rate >= 1.0 && hq_rate.is_finite()) {
        bail!("HQ rate {hq_rate}: SQ needs at least one sample per pixel inside the circles");
    }
    let (whole, share) = (hq_rate.floor() as u32, hq_rate.fract());
    let [w, _] = tracer.camera().size;
    use rayon::prelude::*;
    // Each circle pixel's HQ mean with its samples and rays.
    let hq: Vec<Option<(Vec3, u64, u64)>> = mask
        .par_iter()
        .enumerate()
        .map(|(i, &m)| {
            (m > 0.0).then(|| {
                let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
                let n = whole + u32::from(takes_extra_sample(x, y, share));
                let (mut sum, mut rays) = (Vec3::ZERO, 0u64);
                for k in 0..n {
                    let smp = tracer.sample(x, y, k);
                    sum += smp.radiance;
                    rays += smp.rays as u64;
                }
                (sum / n as f32, n as u64, rays)
            })
        })
        .collect();
    let (extra, extra_rays) = hq
        .iter()
        .flatten()
        .fold((0, 0), |(s, r), &(_, n, rays)| (s + n, r + rays));
    let pixels = lq
        .pixels
        .iter()
        .zip(&hq)
        .zip(mask)
        .map(|((l, h), &m)| match h {
            Some((h, _, _)) => l.lerp(*h, m),
            None => *l,
        })
        .collect();
    Ok(RenderedImage {
        size: lq.size,
        pixels,
        samples: lq.samples + extra,
        rays: lq.rays + extra_rays,
        invalid: lq.invalid,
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
) -> Result<LevelStill> {
    match *level {
        Level::Uniform { spp } => Ok(LevelStill {
            still: uniform(tracer, spp)?,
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
            let lq = uniform(tracer, spp)?;
            let still = selective(tracer, &lq, foveal_spp, &mask)?;
            Ok(LevelStill {
                still,
                mask: Some(mask),
            })
        }
    }
}

/// Writes an SQ mask (the paper's Figure 4 circles) as a false-colour PNG, atomically.
pub fn write_mask(path: &std::path::Path, mask: &[f32], [w, h]: [u32; 2]) -> Result<()> {
    let png = attend_perception::colormap::false_colour_png(mask, w, h, Some(1.0))?;
    crate::output::write_atomic(path, &png)
}
