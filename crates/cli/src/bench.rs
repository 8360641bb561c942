//! `attend bench speedup`: what the task buys, against the simplest thing a user would do
//! instead — render every pixel with the same number of samples.
//!
//! For each budget (average samples per pixel) it renders a frame of the shot in each
//! mode (`uniform`, `adaptive`, `task`) with several seeds and compares each with a
//! converged reference (rendered here, or any renderer's EXR): relMSE over the task
//! objects dilated by one degree (the paper's region of interest), over the rest of the
//! frame and over the whole frame, and the channel means against the uniform frame's.
//! The equal-spp curve — every pixel the same samples, as `attend still` renders them —
//! is followed up to where its task-region error falls below the task mode's; the
//! matching budget, interpolated log-linearly, is confirmed by a uniform render at it.
//! The saving is that budget over the task mode's. The curve renders only the pixels the
//! task region's (motion-blurred) values depend on — each pixel's samples depend on that
//! pixel alone, so its scores are those of whole frames, at a fraction of their cost; the
//! confirmation renders whole frames, whose scores outside the region it prints.
//!
//! Over a sequence of frames (`--frames`) each mode renders them in order with reuse
//! from frame to frame, plain rendering renders each on its own, and the scores are
//! means over the frames.
//!
//! relMSE: Σ (x − r)² / (r² + ε) averaged over the colour channels of the region's
//! pixels, ε = [`attend_eval::metrics::RELMSE_EPSILON`].

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use attend_eval::Region;
use attend_eval::metrics::{channel_means, relmse};
use attend_framework::{FrameSettings, Mode, Quality, Renderer, render_frame};
use attend_scene::Shot;
use attend_trace::MeshBvhs;
use rayon::prelude::*;

use crate::render::{TracedFrame, traced_frame, viewing};

/// The equal-spp curve is followed up to this multiple of the task mode's budget.
pub const MAX_UNIFORM_FACTOR: f64 = 64.0;
/// Seed of the reference render's sample streams (apart from every measured run's).
pub const REFERENCE_SEED: u64 = 0xC0FFEE;
/// Fewest reference samples per pixel that keep the reference's own noise well below the
/// errors measured at 64 spp; fewer are refused with a warning in the report.
pub const MIN_REFERENCE_SPP: u32 = 1024;

/// Where the converged reference comes from.
pub enum Reference {
    /// Rendered here with this many samples per pixel.
    Spp(u32),
    /// Read from a linear OpenEXR image (another renderer's, or a saved one).
    File(PathBuf),
}

/// Options of the benchmark.
pub struct SpeedupJob<'a> {
    /// The shot (its task defines the task objects).
    pub shot: &'a Shot,
    /// Frames to measure (one, or a sequence rendered with reuse from frame to frame).
    pub frames: std::ops::Range<u32>,
    /// Budgets, average samples per pixel.
    pub budgets: Vec<f64>,
    /// The reference.
    pub reference: Reference,
    /// Where to save the reference rendered here (EXR), to pass as `--reference` later.
    pub save_reference: Option<PathBuf>,
    /// Seeds per measurement.
    pub seeds: u32,
    /// The frame settings of the shot (viewing, model); budgets and mode are set here.
    pub settings: FrameSettings,
    /// Whether to measure error-driven adaptive sampling.
    pub adaptive: bool,
    /// Whether to measure the task mode without reuse (over several frames).
    pub no_reuse: bool,
}

/// The pixels a score is taken over.
struct Regions {
    /// The task objects (importance above 1) dilated by one degree.
    task: Vec<bool>,
    /// Everything else.
    outside: Vec<bool>,
}

/// How one image compares with the reference.
#[derive(Clone, Copy, Debug, Default)]
struct Scores {
    task: f64,
    outside: f64,
    whole: f64,
    means: [f64; 3],
    /// Samples per pixel (what each pixel's estimate is worth) in the task region and
    /// outside it.
    spp: [f64; 2],
}

impl Regions {
    fn new(task_map: &[f32], [w, h]: [u32; 2], ppd: f64) -> Result<Self> {
        let r = attend_eval::Regions::from_importance(task_map, w as usize, h as usize, ppd)?;
        Ok(Self {
            task: r.mask(Region::Task),
            outside: r.mask(Region::Rest),
        })
    }

    fn score(
        &self,
        img: &[[f32; 3]],
        reference: &[[f32; 3]],
        worth: impl Fn(usize) -> f64,
    ) -> Scores {
        let mut spp = [(0.0f64, 0.0f64); 2];
        for (i, &t) in self.task.iter().enumerate() {
            let s = &mut spp[usize::from(!t)];
            s.0 += worth(i);
            s.1 += 1.0;
        }
        Scores {
            task: relmse(img, reference, Some(&self.task)),
            outside: relmse(img, reference, Some(&self.outside)),
            whole: relmse(img, reference, None),
            means: channel_means(img),
            spp: spp.map(|(s, n)| s / n.max(1.0)),
        }
    }
}

/// Mean and sample standard deviation.
pub fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let var = if xs.len() > 1 {
        xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

/// Equal samples per pixel, accumulated seed by seed in sample order: the image at s spp
/// holds each pixel's samples 0..s, so one pass to the largest budget gives every smaller
/// one on the way (what `attend still --spp s` renders).
///
/// A tracer may be given the pixels to render (the rest stay black): each pixel's samples
/// depend on that pixel alone, so the pixels rendered are exactly those of a whole frame.
struct EqualSpp<'a> {
    tracers: Vec<TracedFrame<'a>>,
    /// Per tracer, the pixels rendered (all where `None`).
    only: Vec<Option<&'a [bool]>>,
    sums: Vec<Vec<[f64; 3]>>,
    spp: u32,
    seconds: f64,
}

impl<'a> EqualSpp<'a> {
    fn new(tracers: Vec<TracedFrame<'a>>) -> Self {
        let only = vec![None; tracers.len()];
        Self::only(tracers, only)
    }

    /// Renders, for each tracer, only the pixels its mask marks (all where `None`).
    fn only(tracers: Vec<TracedFrame<'a>>, only: Vec<Option<&'a [bool]>>) -> Self {
        let n = tracers.first().map_or(0, |t| {
            let [w, h] = t.size();
            (w * h) as usize
        });
        Self {
            sums: vec![vec![[0.0; 3]; n]; tracers.len()],
            tracers,
            only,
            spp: 0,
            seconds: 0.0,
        }
    }

    fn extend_to(&mut self, spp: u32) {
        let t = Instant::now();
        let from = self.spp;
        for ((tracer, sums), only) in self.tracers.iter().zip(&mut self.sums).zip(&self.only) {
            let w = tracer.size()[0] as usize;
            sums.par_iter_mut().enumerate().for_each(|(i, acc)| {
                if only.is_some_and(|m| !m[i]) {
                    return;
                }
                for k in from..spp {
                    let c = tracer
                        .shade((i % w) as u32, (i / w) as u32, k, Quality::Full)
                        .color;
                    for (a, v) in acc.iter_mut().zip(c) {
                        *a += v as f64;
                    }
                }
            });
        }
        self.spp = self.spp.max(spp);
        self.seconds += t.elapsed().as_secs_f64();
    }

    fn image(&self, seed: usize) -> Vec<[f32; 3]> {
        let n = self.spp.max(1) as f64;
        self.sums[seed]
            .iter()
            .map(|s| s.map(|v| (v / n) as f32))
            .collect()
    }
}

/// The task's importance at frame `frame` of `shot`: an error if the shot has no such
/// frame or its task marks no object above importance 1 (no task region to judge).
pub fn task_importance(shot: &Shot, frame: u32) -> Result<Vec<f32>> {
    if frame >= shot.frames.count {
        bail!(
            "--frame {frame}: the shot has frames 0..{}",
            shot.frames.count
        );
    }
    let importance = shot.task.at_frame(frame);
    if !importance.iter().any(|&i| i > 1.0) {
        bail!("the shot's task marks no object with importance above 1: no task region to judge");
    }
    Ok(importance)
}

/// The converged reference of frame `frame`: read (and checked against the shot's size)
/// or rendered here with equal samples per pixel and saved to `save`; what it did goes to
/// `report`.
pub fn reference_image(
    shot: &Shot,
    meshes: &MeshBvhs,
    frame: u32,
    reference: &Reference,
    save: Option<&std::path::Path>,
    report: &mut dyn std::io::Write,
) -> Result<Vec<[f32; 3]>> {
    let size = shot.resolution;
    let t = Instant::now();
    Ok(match reference {
        Reference::File(path) => {
            let image = attend_eval::Image::read_exr(path)?;
            let got = [image.width as u32, image.height as u32];
            if got != size {
                bail!(
                    "--reference {}: {}×{} pixels, the shot renders {}×{}",
                    path.display(),
                    got[0],
                    got[1],
                    size[0],
                    size[1]
                );
            }
            let _ = writeln!(report, "reference: {}", path.display());
            image.pixels
        }
        Reference::Spp(spp) => {
            let mut r = EqualSpp::new(vec![traced_frame(shot, meshes, frame, REFERENCE_SEED)?]);
            r.extend_to(*spp);
            let _ = writeln!(
                report,
                "reference: {spp} spp rendered here in {:.1} s{}",
                t.elapsed().as_secs_f64(),
                if *spp < MIN_REFERENCE_SPP {
                    format!(
                        " (warning: under {MIN_REFERENCE_SPP} spp its own noise inflates every error below)"
                    )
                } else {
                    String::new()
                }
            );
            let img = r.image(0);
            if let Some(path) = save {
                let px: Vec<glam::Vec3> = img.iter().map(|&c| glam::Vec3::from(c)).collect();
                crate::output::write_exr(path, &px, size)?;
                let _ = writeln!(report, "reference saved to {}", path.display());
            }
            img
        }
    })
}

/// One frame the benchmark judges: its task, regions, maps and converged reference.
struct Judged {
    frame: u32,
    importance: Vec<f32>,
    maps: attend_framework::Maps,
    regions: Regions,
    /// The pixels the task region's blurred values depend on: all the equal-spp curve
    /// renders ([`attend_framework::blur::sources`]).
    curve_pixels: Vec<bool>,
    reference: Vec<[f32; 3]>,
}

impl Scores {
    /// The mean of each score over `xs` (a sequence's frames).
    fn mean(xs: &[Scores]) -> Scores {
        let n = xs.len().max(1) as f64;
        let sum = |pick: fn(&Scores) -> f64| xs.iter().map(pick).sum::<f64>() / n;
        Scores {
            task: sum(|s| s.task),
            outside: sum(|s| s.outside),
            whole: sum(|s| s.whole),
            means: std::array::from_fn(|c| xs.iter().map(|s| s.means[c]).sum::<f64>() / n),
            spp: [sum(|s| s.spp[0]), sum(|s| s.spp[1])],
        }
    }
}

/// What one mode's renders of the frames gave, over the seeds.
struct Run {
    /// Per seed, the scores averaged over the frames.
    scores: Vec<Scores>,
    /// Seconds per frame, the scene update included.
    seconds: f64,
    /// Share of the pixels reused from the previous frame, averaged over the frames.
    reused: f64,
}

/// The converged reference of each of `frames`: one reference image for a single frame,
/// a folder of `frame_NNNN.exr` for several (read or saved alike).
fn reference_frames(
    job: &SpeedupJob,
    meshes: &MeshBvhs,
    report: &mut dyn std::io::Write,
) -> Result<Vec<Vec<[f32; 3]>>> {
    let several = job.frames.len() > 1;
    let per_frame = |dir: &std::path::Path, f: u32| dir.join(format!("frame_{f:04}.exr"));
    if let Some(save) = &job.save_reference {
        if several {
            std::fs::create_dir_all(save)
                .map_err(|e| anyhow::anyhow!("--save-reference {}: {e}", save.display()))?;
        }
    }
    job.frames
        .clone()
        .map(|f| {
            let reference = match &job.reference {
                Reference::File(path) if path.is_dir() => Reference::File(per_frame(path, f)),
                Reference::File(path) if several => bail!(
                    "--reference {}: several frames need a folder of frame_NNNN.exr, one per frame",
                    path.display()
                ),
                Reference::File(path) => Reference::File(path.clone()),
                Reference::Spp(spp) => Reference::Spp(*spp),
            };
            let save = job
                .save_reference
                .as_ref()
                .map(|p| if several { per_frame(p, f) } else { p.clone() });
            reference_image(job.shot, meshes, f, &reference, save.as_deref(), report)
        })
        .collect()
}

/// Runs the benchmark, writing its report to `report` line by line as each measurement
/// completes (a run at several budgets takes minutes).
///
/// Over several frames each mode renders them in order as `attend render` does, each
/// frame handed the previous one for image-based reuse (key frames start afresh), and
/// every score is the mean over the frames; the equal-spp baseline renders each frame on
/// its own, as plain rendering does. A task mode without reuse is measured beside, so
/// that what reuse buys is visible apart from what the task buys.
pub fn speedup(job: &SpeedupJob, report: &mut dyn std::io::Write) -> Result<()> {
    let shot = job.shot;
    if job.frames.is_empty() || job.frames.end > shot.frames.count {
        bail!(
            "--frames {}..{}: the shot has frames 0..{}",
            job.frames.start,
            job.frames.end,
            shot.frames.count
        );
    }
    if job.seeds == 0 || job.budgets.is_empty() {
        bail!("--seeds and --spp need at least one value");
    }
    let importances = job
        .frames
        .clone()
        .map(|f| task_importance(shot, f))
        .collect::<Result<Vec<_>>>()?;
    let meshes = MeshBvhs::build(&shot.scene);
    let size = shot.resolution;
    let n = (size[0] * size[1]) as usize;
    let shutter = job.settings.ec.shutter as f32;
    let mut references = reference_frames(job, &meshes, report)?;
    let ppd = viewing(shot).ppd;
    let mut judged = Vec::new();
    for (f, importance) in job.frames.clone().zip(importances) {
        let maps = attend_framework::Maps::build(&traced_frame(shot, &meshes, f, 0)?, &importance);
        let regions = Regions::new(&maps.task, size, ppd)?;
        let mut reference = std::mem::take(&mut references[judged.len()]);
        if matches!(job.reference, Reference::Spp(_)) {
            reference = attend_framework::blur::motion_blur(&reference, &maps, shutter);
        }
        let curve_pixels = attend_framework::blur::sources(&maps, shutter, &regions.task);
        judged.push(Judged {
            frame: f,
            importance,
            maps,
            regions,
            curve_pixels,
            reference,
        });
    }
    let task_px = judged
        .iter()
        .map(|j| j.regions.task.iter().filter(|&&t| t).count())
        .sum::<usize>() as f64
        / judged.len() as f64;
    let frames_text = if job.frames.len() == 1 {
        format!("frame {}", job.frames.start)
    } else {
        format!(
            "frames {}..{} (each mode with reuse from frame to frame, as `attend render`; scores are means over the frames)",
            job.frames.start, job.frames.end
        )
    };
    let _ = writeln!(
        report,
        "shot {}, {frames_text}, {}×{}: task region {task_px:.0} px ({:.1} % of the frame: task objects dilated by 1° = {:.1} px); {} seeds, mean ± sd",
        shot.path.display(),
        size[0],
        size[1],
        100.0 * task_px / n as f64,
        ppd,
        job.seeds
    );
    let curve_px = judged
        .iter()
        .map(|j| j.curve_pixels.iter().filter(|&&t| t).count())
        .sum::<usize>() as f64
        / judged.len() as f64;
    let _ = writeln!(
        report,
        "the equal-spp curve renders the {curve_px:.0} px ({:.1} %) the task region's values depend on; its confirmation renders whole frames",
        100.0 * curve_px / n as f64
    );
    if shutter > attend_framework::blur::MIN_SHUTTER {
        let _ = writeln!(
            report,
            "motion blur: shutter {shutter}, applied to every mode's frames and to the equal-spp curve{}",
            if matches!(job.reference, Reference::Spp(_)) {
                " and the reference rendered here"
            } else {
                "; the reference is taken as it is"
            }
        );
    }
    let seeds: Vec<u64> = (0..job.seeds as u64).collect();
    let run = |mode: Mode, samples: u64, reuse: bool| -> Result<Run> {
        let settings = FrameSettings {
            samples,
            mode,
            ..job.settings
        };
        let t = Instant::now();
        let mut scores = Vec::new();
        let mut reused = 0.0;
        for &seed in &seeds {
            let mut previous = None;
            let mut frames = Vec::new();
            for j in &judged {
                if !reuse || shot.budget.is_keyframe(j.frame) {
                    previous = None;
                }
                let r = traced_frame(shot, &meshes, j.frame, seed)?;
                let f = render_frame(&r, &j.importance, &settings, previous.as_ref());
                reused += f.stats.reused_share;
                frames.push(
                    j.regions
                        .score(&f.pixels, &j.reference, |i| f.samples.worth(i) as f64),
                );
                previous = Some(f.into_previous());
            }
            scores.push(Scores::mean(&frames));
        }
        let renders = (seeds.len() * judged.len()) as f64;
        Ok(Run {
            scores,
            seconds: t.elapsed().as_secs_f64() / renders,
            reused: reused / renders,
        })
    };
    let summary =
        |xs: &[Scores], pick: fn(&Scores) -> f64| mean_sd(&xs.iter().map(pick).collect::<Vec<_>>());
    let cell = |xs: &[Scores], pick: fn(&Scores) -> f64| {
        let (m, sd) = summary(xs, pick);
        format!("{m:.5} ± {sd:.5}")
    };
    let mut modes = vec![("uniform", Mode::Uniform, false)];
    if job.adaptive {
        modes.push(("adaptive", Mode::Adaptive, true));
    }
    if judged.len() > 1 && job.no_reuse {
        modes.push(("task, no reuse", Mode::Task, false));
    }
    modes.push(("task", Mode::Task, true));
    for &spp in &job.budgets {
        // Equal spp per (frame, seed), frame-major; the curve is judged on the task
        // region alone, so only the pixels its blurred values depend on are rendered.
        let mut curve = EqualSpp::only(
            judged
                .iter()
                .flat_map(|j| seeds.iter().map(move |&s| (j.frame, s)))
                .map(|(f, s)| traced_frame(shot, &meshes, f, s))
                .collect::<attend_scene::Result<Vec<_>>>()?,
            judged
                .iter()
                .flat_map(|j| seeds.iter().map(|_| Some(&j.curve_pixels[..])))
                .collect(),
        );
        let budget = (spp * n as f64).round() as u64;
        let _ = writeln!(report, "\nbudget {spp} spp ({budget} samples a frame):");
        let _ = writeln!(
            report,
            "  {:<14} {:>20} {:>20} {:>20} {:>13} {:>9} {:>7} {:>24}",
            "mode",
            "task relMSE",
            "outside relMSE",
            "whole relMSE",
            "spp in/out",
            "s/frame",
            "reused",
            "R, G, B mean / uniform"
        );
        let mut uniform_means = [1.0f64; 3];
        let mut task = None;
        for &(name, mode, reuse) in &modes {
            let r = run(mode, budget, reuse)?;
            let means: [f64; 3] = std::array::from_fn(|c| {
                r.scores.iter().map(|s| s.means[c]).sum::<f64>() / r.scores.len() as f64
            });
            if mode == Mode::Uniform {
                uniform_means = means;
            }
            let _ = writeln!(
                report,
                "  {:<14} {:>20} {:>20} {:>20} {:>13} {:>9.2} {:>6.1}% {:>24}",
                name,
                cell(&r.scores, |s| s.task),
                cell(&r.scores, |s| s.outside),
                cell(&r.scores, |s| s.whole),
                format!(
                    "{:.1} / {:.1}",
                    summary(&r.scores, |s| s.spp[0]).0,
                    summary(&r.scores, |s| s.spp[1]).0
                ),
                r.seconds,
                100.0 * r.reused,
                format!(
                    "{:.4}, {:.4}, {:.4}",
                    means[0] / uniform_means[0],
                    means[1] / uniform_means[1],
                    means[2] / uniform_means[2]
                )
            );
            if mode == Mode::Task {
                task = Some(r);
            }
        }
        let task = task.expect("the task mode is always measured");
        // The equal-spp curve, by √2 steps from an eighth of the budget (the task mode
        // may be worse than plain sampling) until its task error is the task mode's.
        let target = summary(&task.scores, |s| s.task).0;
        let mut points: Vec<(f64, f64)> = Vec::new();
        let mut k = -6;
        let matched = loop {
            let s = (spp * std::f64::consts::SQRT_2.powi(k)).round().max(1.0);
            k += 1;
            if s > spp * MAX_UNIFORM_FACTOR {
                break None;
            }
            if points.last().is_some_and(|p| p.0 >= s) {
                continue;
            }
            curve.extend_to(s as u32);
            let errs: Vec<f64> = (0..seeds.len())
                .map(|i| {
                    judged
                        .iter()
                        .enumerate()
                        .map(|(jf, j)| {
                            let img = attend_framework::blur::motion_blur(
                                &curve.image(jf * seeds.len() + i),
                                &j.maps,
                                shutter,
                            );
                            relmse(&img, &j.reference, Some(&j.regions.task))
                        })
                        .sum::<f64>()
                        / judged.len() as f64
                })
                .collect();
            let e = mean_sd(&errs).0;
            points.push((s, e));
            if e <= target {
                break Some(match points.len() {
                    1 => s,
                    l => {
                        let ((s0, e0), (s1, e1)) = (points[l - 2], points[l - 1]);
                        let u = ((e0 / target).ln() / (e0 / e1).ln()).clamp(0.0, 1.0);
                        (s0.ln() + u * (s1.ln() - s0.ln())).exp()
                    }
                });
            }
        };
        let listed: Vec<String> = points
            .iter()
            .map(|(s, e)| format!("{s} spp {e:.5}"))
            .collect();
        let _ = writeln!(report, "  equal spp, task relMSE: {}", listed.join(", "));
        match matched {
            Some(s) => {
                let confirm = run(Mode::Uniform, (s * n as f64).round() as u64, false)?;
                let _ = writeln!(
                    report,
                    "  uniform matches the task mode's task relMSE {target:.5} at {s:.2} spp (interpolated); a uniform render there: task {}, outside {}, whole {}, {:.2} s/frame",
                    cell(&confirm.scores, |s| s.task),
                    cell(&confirm.scores, |s| s.outside),
                    cell(&confirm.scores, |s| s.whole),
                    confirm.seconds
                );
                let _ = writeln!(
                    report,
                    "  saving at equal task quality: {:.2}× in samples, {:.2}× in seconds",
                    s / spp,
                    confirm.seconds / task.seconds.max(1e-9)
                );
            }
            None => {
                let _ = writeln!(
                    report,
                    "  saving at equal task quality: more than {MAX_UNIFORM_FACTOR}× (equal spp never reached the task mode's task relMSE {target:.5})"
                );
            }
        }
        report.flush()?;
    }
    Ok(())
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
        ..crate::render::frame_settings(shot, shot.frames.shutter, shot.budget.jnd)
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
        "budget {:.3} s per frame over {}: mean {mean:.3} s, sd {sd:.3} s ({:.1} %), min {min:.3} s, max {max:.3} s (overrun at most {:.1} % of the budget)",
        job.seconds,
        crate::output::count(times.len() as u64, "frame", "frames"),
        100.0 * sd / mean,
        100.0 * (max - job.seconds).max(0.0) / job.seconds
    );
    Ok(report)
}
