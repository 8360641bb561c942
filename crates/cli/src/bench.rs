//! `attend bench speedup`: the samples (and seconds) that uniform refinement needs to
//! reach the task objects' error that task-driven refinement reaches with a given
//! budget — the paper's speedup at equal task quality.
//!
//! Task quality: relMSE against a converged reference, Σ (x − r)² / (r² + ε) averaged
//! over the colour channels of the pixels of task objects (importance > 1), dilated by
//! one degree of visual angle.

use std::fmt::Write as _;
use std::time::Instant;

use anyhow::{Result, bail};
use attend_framework::{FrameSettings, Mode, Renderer, render_frame};
use attend_scene::Shot;
use attend_trace::MeshBvhs;

use crate::render::{traced_frame, viewing};

/// ε of relMSE, keeping dark reference pixels from dominating (the usual 0.01).
pub const RELMSE_EPSILON: f32 = 0.01;
/// Largest multiple of the task budget tried for the uniform baseline.
pub const MAX_UNIFORM_FACTOR: f64 = 64.0;

/// Options of the benchmark.
pub struct SpeedupJob<'a> {
    /// The shot (its task defines the task objects).
    pub shot: &'a Shot,
    /// Frame to measure.
    pub frame: u32,
    /// Task-mode budget, average samples per pixel.
    pub spp: f64,
    /// Samples per pixel of the converged reference.
    pub reference_spp: u32,
}

fn relmse(img: &[[f32; 3]], reference: &[[f32; 3]], mask: &[bool]) -> f64 {
    let mut sum = 0.0f64;
    let mut n = 0usize;
    for ((x, r), &m) in img.iter().zip(reference).zip(mask) {
        if !m {
            continue;
        }
        for (&xc, &rc) in x.iter().zip(r) {
            let d = (xc - rc) as f64;
            sum += d * d / ((rc * rc + RELMSE_EPSILON) as f64);
        }
        n += 3;
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// Runs the benchmark and returns its report.
pub fn speedup(job: &SpeedupJob) -> Result<String> {
    let shot = job.shot;
    if job.frame >= shot.frames.count {
        bail!(
            "--frame {}: the shot has frames 0..{}",
            job.frame,
            shot.frames.count
        );
    }
    let importance = shot.task.at_frame(job.frame);
    if !importance.iter().any(|&i| i > 1.0) {
        bail!("the shot's task marks no object with importance above 1: nothing to measure");
    }
    let meshes = MeshBvhs::build(&shot.scene);
    let renderer = traced_frame(shot, &meshes, job.frame, 0)?;
    let [w, h] = renderer.size();
    let n = (w * h) as usize;
    let mut report = String::new();
    // Converged reference, uniformly sampled (different seed from the tests).
    let t = Instant::now();
    let reference_tracer = traced_frame(shot, &meshes, job.frame, 0xC0FFEE)?;
    let reference: Vec<[f32; 3]> = {
        use rayon::prelude::*;
        (0..n)
            .into_par_iter()
            .map(|i| {
                let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
                let mut acc = [0.0f32; 3];
                for k in 0..job.reference_spp {
                    let s = reference_tracer.shade(x, y, k, attend_framework::Quality::Full);
                    for (a, v) in acc.iter_mut().zip(s.color) {
                        *a += v;
                    }
                }
                acc.map(|a| a / job.reference_spp as f32)
            })
            .collect()
    };
    let _ = writeln!(
        report,
        "reference: {} spp in {:.1} s",
        job.reference_spp,
        t.elapsed().as_secs_f64()
    );
    // Task pixels dilated by 1°.
    let maps = attend_framework::Maps::build(&renderer, &importance);
    let radius = viewing(shot).ppd.round().max(1.0) as i64;
    let task: Vec<bool> = maps.task.iter().map(|&s| s > 1.0).collect();
    let mut mask = vec![false; n];
    for (i, m) in mask.iter_mut().enumerate() {
        let (x, y) = ((i % w as usize) as i64, (i / w as usize) as i64);
        'search: for dy in -radius..=radius {
            for dx in -radius..=radius {
                if dx * dx + dy * dy > radius * radius {
                    continue;
                }
                let (nx, ny) = (x + dx, y + dy);
                if nx >= 0
                    && ny >= 0
                    && nx < w as i64
                    && ny < h as i64
                    && task[(ny * w as i64 + nx) as usize]
                {
                    *m = true;
                    break 'search;
                }
            }
        }
    }
    let masked = mask.iter().filter(|&&m| m).count();
    let settings = |samples: u64, mode: Mode| FrameSettings {
        samples,
        mode,
        viewing: viewing(shot),
        ..FrameSettings::default()
    };
    let budget = (job.spp * n as f64).round() as u64;
    let t = Instant::now();
    let task_frame = render_frame(&renderer, &importance, &settings(budget, Mode::Task), None);
    let task_s = t.elapsed().as_secs_f64();
    let task_err = relmse(&task_frame.pixels, &reference, &mask);
    let _ = writeln!(
        report,
        "task mode: {budget} samples ({:.2} spp), {:.2} s, relMSE on task pixels ({masked} px, task objects dilated by 1°) {task_err:.5}",
        job.spp, task_s
    );
    // Uniform baseline: budgets growing by √2 until its error is as low.
    let mut prev: Option<(u64, f64, f64)> = None;
    let mut factor = 1.0f64;
    while factor <= MAX_UNIFORM_FACTOR {
        let b = (budget as f64 * factor).round() as u64;
        let t = Instant::now();
        let f = render_frame(&renderer, &importance, &settings(b, Mode::Uniform), None);
        let secs = t.elapsed().as_secs_f64();
        let err = relmse(&f.pixels, &reference, &mask);
        let _ = writeln!(
            report,
            "uniform mode: {b} samples ({:.2} spp), {secs:.2} s, relMSE {err:.5}",
            b as f64 / n as f64
        );
        if err <= task_err {
            // Interpolate log-linearly between the last two budgets.
            let (samples, seconds) = match prev {
                Some((pb, pe, ps)) if pe > err => {
                    let u = ((pe / task_err).ln() / (pe / err).ln()).clamp(0.0, 1.0);
                    let s = (pb as f64).ln() + u * ((b as f64).ln() - (pb as f64).ln());
                    (s.exp(), ps + u * (secs - ps))
                }
                _ => (b as f64, secs),
            };
            let _ = writeln!(
                report,
                "speedup at equal task quality: {:.2}× in samples, {:.2}× in seconds",
                samples / budget as f64,
                seconds / task_s
            );
            return Ok(report);
        }
        prev = Some((b, err, secs));
        factor *= std::f64::consts::SQRT_2;
    }
    let _ = writeln!(
        report,
        "speedup at equal task quality: more than {MAX_UNIFORM_FACTOR}× (uniform mode never reached the task error)"
    );
    Ok(report)
}

/// What `attend bench frame-time` measures.
pub struct FrameTimeJob<'a> {
    /// The shot.
    pub shot: &'a Shot,
    /// Frames to render (A included, B not).
    pub frames: std::ops::Range<u32>,
    /// Wall-clock budget per frame.
    pub seconds: f64,
}

/// Frame-time stability: renders the frames with a time budget (image-based reuse from
/// frame to frame, as `attend render`) and reports how the frames' times spread around
/// the budget — the paper's "constant frame rate" (a frame overruns by at most one
/// refinement batch).
pub fn frame_time(job: &FrameTimeJob) -> Result<String> {
    let shot = job.shot;
    if job.frames.start >= job.frames.end || job.frames.end > shot.frames.count {
        bail!(
            "--frames {}..{}: the shot has frames 0..{}",
            job.frames.start,
            job.frames.end,
            shot.frames.count
        );
    }
    if !(job.seconds > 0.0 && job.seconds.is_finite()) {
        bail!("--seconds-per-frame must be a positive number of seconds");
    }
    let meshes = MeshBvhs::build(&shot.scene);
    let pixels = shot.resolution[0] as u64 * shot.resolution[1] as u64;
    let settings = FrameSettings {
        samples: pixels * attend_framework::MAX_SAMPLES_PER_PIXEL,
        seconds: Some(job.seconds),
        viewing: viewing(shot),
        ec: attend_perception::EcParams {
            fps: shot.frames.fps as f64,
            ..attend_perception::EcParams::default()
        },
        ..FrameSettings::default()
    };
    let mut previous = None;
    let mut times = Vec::new();
    let mut report = String::new();
    for f in job.frames.clone() {
        let t = Instant::now();
        let renderer = traced_frame(shot, &meshes, f, 0)?;
        let frame = render_frame(
            &renderer,
            &shot.task.at_frame(f),
            &settings,
            previous.as_ref(),
        );
        let secs = t.elapsed().as_secs_f64();
        let _ = writeln!(
            report,
            "frame {f}: {secs:.3} s, {} samples, {} refinement rounds' worth",
            frame.stats.samples,
            frame.stats.samples / (pixels / attend_framework::REFINE_FRACTION as u64).max(1)
        );
        times.push(secs);
        previous = Some(frame.into_previous());
    }
    let n = times.len() as f64;
    let mean = times.iter().sum::<f64>() / n;
    let sd = (times.iter().map(|t| (t - mean) * (t - mean)).sum::<f64>() / n).sqrt();
    let (min, max) = times
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &t| (a.min(t), b.max(t)));
    let _ = writeln!(
        report,
        "budget {:.3} s per frame over {} frames: mean {mean:.3} s, sd {sd:.3} s ({:.1} %), min {min:.3} s, max {max:.3} s (overrun at most {:.1} % of the budget)",
        job.seconds,
        times.len(),
        100.0 * sd / mean,
        100.0 * (max - job.seconds).max(0.0) / job.seconds
    );
    Ok(report)
}
