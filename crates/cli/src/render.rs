//! `attend render`: the perceptual framework driving the path tracer over a shot.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use attend_framework::{Combine, FrameSettings, Mode};
use attend_pipeline::ImportanceSource;
pub use attend_pipeline::{TracedFrame, frame_settings, traced_frame, viewing};
use attend_scene::Shot;

use crate::checkpoint::{self, Carry};
use crate::output;

/// Least time between two refreshes of the per-frame progress message, milliseconds.
const PROGRESS_INTERVAL_MS: u64 = 200;

/// What `attend render` was asked to do.
pub struct RenderJob<'a> {
    /// The shot.
    pub shot: &'a Shot,
    /// Frames to render (A included, B not).
    pub frames: std::ops::Range<u32>,
    /// Samples per frame.
    pub samples: u64,
    /// Rays per frame.
    pub rays: Option<u64>,
    /// Seconds per frame.
    pub seconds: Option<f64>,
    /// Shutter fraction.
    pub shutter: f32,
    /// Noticeable difference in JNDs (ND of the EC formula).
    pub jnd: f64,
    /// Stop a frame early when no error is conspicuous.
    pub until_invisible: bool,
    /// Carry each frame's unspent budget to the next (at most [`MAX_CARRY_FRAMES`]
    /// frames' worth).
    pub carry_over: bool,
    /// Task or uniform.
    pub mode: Mode,
    /// Write diagnostic maps.
    pub maps: bool,
    /// Output folder.
    pub out: &'a Path,
    /// Seed.
    pub seed: u64,
    /// Start again from the first frame, replacing another render's checkpoint.
    pub restart: bool,
    /// One chunk of a render cut at key frames into the same output folder (see
    /// [`chunk_dir`]).
    pub chunk: bool,
    /// Write `report.html`: the frames as a flipbook, the maps, per-frame plots.
    pub report: bool,
    /// Importance per pixel from outside the task file, and how it combines with the
    /// task map.
    pub importance: Option<(ImportanceSource, Combine)>,
}

/// Most budget carried over, in frames' worth of the per-frame budget: enough to absorb
/// a run of frames that stopped early, bounded so one expensive frame after a long still
/// stretch cannot take many seconds (our choice: SPEC §6 and ranimove name no limit).
pub const MAX_CARRY_FRAMES: f64 = 4.0;

/// The budget of the next frame given what the last one left: (samples, rays, seconds).
fn with_carry(job: &RenderJob, carry: Carry, cap: u64) -> (u64, Option<u64>, Option<f64>) {
    (
        (job.samples + carry.samples).min(cap),
        job.rays.map(|r| r + carry.rays),
        job.seconds.map(|s| s + carry.seconds),
    )
}

/// What a frame with `budget` (samples, rays, seconds) leaves to the next after spending
/// `used` (samples, rays) in `spent` seconds, capped at [`MAX_CARRY_FRAMES`] frames'
/// worth of the job's per-frame budget.
fn next_carry(
    job: &RenderJob,
    budget: (u64, Option<u64>, Option<f64>),
    used: (u64, u64),
    spent: f64,
) -> Carry {
    let cap = |per_frame: f64| per_frame * MAX_CARRY_FRAMES;
    Carry {
        samples: (budget.0.saturating_sub(used.0) as f64).min(cap(job.samples as f64)) as u64,
        rays: budget.1.map_or(0, |r| {
            (r.saturating_sub(used.1) as f64).min(cap(job.rays.unwrap_or(0) as f64)) as u64
        }),
        seconds: budget.2.map_or(0.0, |s| {
            (s - spent).max(0.0).min(cap(job.seconds.unwrap_or(0.0)))
        }),
    }
}

/// Refuses a frame range the shot does not have.
pub fn check_frames(frames: &std::ops::Range<u32>, shot: &Shot) -> Result<()> {
    if frames.start >= frames.end || frames.end > shot.frames.count {
        bail!(
            "--frames {}..{}: the shot has frames 0..{} (A included, B not)",
            frames.start,
            frames.end,
            shot.frames.count
        );
    }
    Ok(())
}

/// What a job's frames depend on (see [`checkpoint::RunKey`]): the shot's scene, camera,
/// timing, viewing, task and model by their fingerprints, and every setting by value. The
/// first frame counts (it starts without a previous frame to reuse), the last does not, so
/// a run can be extended.
fn run_key(job: &RenderJob) -> checkpoint::RunKey {
    let shot = job.shot;
    let optional = |v: Option<String>| v.unwrap_or_else(|| "none".into());
    let mut key = checkpoint::RunKey::default();
    for (name, fingerprint) in shot.fingerprints() {
        key = key.digest(name, fingerprint);
    }
    let key = key
        .value(
            "resolution",
            format!("{}x{}", shot.resolution[0], shot.resolution[1]),
        )
        .value("first frame", job.frames.start)
        .value("samples per frame", job.samples)
        .value("rays per frame", optional(job.rays.map(|r| r.to_string())))
        .value(
            "seconds per frame",
            optional(job.seconds.map(|s| s.to_string())),
        )
        .value("mode", format!("{:?}", job.mode).to_lowercase())
        .value("seed", job.seed)
        .value("shutter", job.shutter)
        .value("jnd", job.jnd)
        .value("until invisible", job.until_invisible)
        .value("carry over", job.carry_over);
    let key = key.value(
        "key frame every",
        optional(shot.budget.keyframe_every.map(|n| n.to_string())),
    );
    match &job.importance {
        // Only when given, so that the checkpoints of runs without one stay valid.
        Some((source, combine)) => key.digest("importance", source.fingerprint()).value(
            "importance combined by",
            format!("{combine:?}").to_lowercase(),
        ),
        None => key,
    }
}

/// Folder of the checkpoint and statistics of the chunk `frames` of a render into
/// `out`: chunks share the frames' folder and nothing else.
pub fn chunk_dir(out: &Path, frames: &std::ops::Range<u32>) -> std::path::PathBuf {
    out.join(CHUNKS_DIR)
        .join(format!("{:04}-{:04}", frames.start, frames.end))
}

/// Sub-folder of a render's output folder holding one folder per chunk.
pub const CHUNKS_DIR: &str = "chunks";

/// Renders the job's frames; returns the summary lines.
pub fn render(job: &RenderJob) -> Result<String> {
    let shot = job.shot;
    check_frames(&job.frames, shot)?;
    if job.chunk {
        if job.frames.start != 0 && !shot.budget.is_keyframe(job.frames.start) {
            bail!(
                "--chunk --frames {}..{}: a chunk must start at a key frame, so that it renders what one uninterrupted run would{}",
                job.frames.start,
                job.frames.end,
                match shot.budget.keyframe_every {
                    Some(n) => format!(" (the shot has one every {n} frames)"),
                    None => " (the shot has none: set [budget] keyframe_every)".into(),
                }
            );
        }
        if job.report {
            bail!("--report covers a whole render, not one --chunk of it");
        }
    }
    std::fs::create_dir_all(job.out)
        .with_context(|| format!("cannot create {}", job.out.display()))?;
    let state_dir = if job.chunk {
        chunk_dir(job.out, &job.frames)
    } else {
        job.out.to_path_buf()
    };
    std::fs::create_dir_all(&state_dir)
        .with_context(|| format!("cannot create {}", state_dir.display()))?;
    let maps_dir = job.out.join("maps");
    if job.maps {
        std::fs::create_dir_all(&maps_dir)
            .with_context(|| format!("cannot create {}", maps_dir.display()))?;
    }
    let mut sequence = attend_pipeline::Sequence::new(shot, job.seed);
    let settings = FrameSettings {
        samples: job.samples,
        rays: job.rays,
        seconds: job.seconds,
        until_invisible: job.until_invisible,
        mode: job.mode,
        ..frame_settings(shot, job.shutter, job.jnd)
    };
    // Continue an interrupted run of the same job: the checkpoint holds the state after
    // its last finished frame.
    let key = run_key(job);
    let mut carry = Carry::default();
    let mut first = job.frames.start;
    let resumed = if job.restart {
        None
    } else {
        checkpoint::load(&state_dir, &key)?
    };
    if let Some((last, carried, state)) = resumed {
        if last + 1 >= job.frames.end {
            return Ok(format!(
                "{}: frames {}..{} are already rendered (--restart renders them again)\n",
                job.out.display(),
                job.frames.start,
                job.frames.end,
            ));
        }
        if last >= job.frames.start {
            first = last + 1;
            sequence.resume(last, state);
            carry = carried;
        }
    }
    // The records of the frames before the first rendered now (a resumed run).
    let mut stats: Vec<crate::stats::FrameRecord> = Vec::new();
    let stats_path = state_dir.join(crate::stats::FILE);
    if first > job.frames.start && stats_path.is_file() {
        stats = crate::stats::read(&stats_path)?;
        stats.retain(|r| r.frame < first);
    }
    let bar = indicatif::ProgressBar::new((job.frames.end - first) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "frame {pos}/{len} {bar:30} [{elapsed_precise} < {eta_precise}] {msg}",
        )
        .expect("the template is valid"),
    );
    let mut totals = [0.0f64; attend_framework::STAGES.len()];
    let mut scene_total = 0.0f64;
    let mut stops: Vec<(&'static str, u32)> = Vec::new();
    let (mut samples, mut rays) = (0u64, 0u64);
    let start = Instant::now();
    for f in first..job.frames.end {
        if shot.budget.is_keyframe(f) {
            // A key frame starts afresh (the sequence drops the previous frame), as the
            // first frame of a chunk starting here does.
            carry = Carry::default();
        }
        let t = shot.frames.time(f);
        let frame_start = Instant::now();
        let outside = job
            .importance
            .as_ref()
            .map(|(source, combine)| {
                let (time, interval) = (t as f64, shot.frames.interval() as f64);
                let frame = source.frame(f, time, interval, shot.resolution, settings.viewing);
                frame.map(|frame| (frame, *combine))
            })
            .transpose()?;
        let scene_s = frame_start.elapsed().as_secs_f64();
        let pixels = shot.resolution[0] as u64 * shot.resolution[1] as u64;
        let (samples_budget, rays_budget, seconds_budget) =
            with_carry(job, carry, pixels * attend_framework::MAX_SAMPLES_PER_PIXEL);
        let frame_settings = FrameSettings {
            samples: samples_budget,
            rays: rays_budget,
            seconds: seconds_budget,
            ..settings
        };
        let frame_bar = &bar;
        // The message is refreshed at most every PROGRESS_INTERVAL_MS: its EC maximum is
        // a pass over the map, which would otherwise run after every round.
        let shown = std::sync::atomic::AtomicU64::new(0);
        let (frame, scene_update_s) = sequence.render(
            f,
            &frame_settings,
            outside
                .as_ref()
                .map(|(o, c)| (o as &dyn attend_framework::PixelImportance, *c)),
            outside.as_ref().and_then(|(o, _)| o.fixations.as_deref()),
            &|p| {
                let now = frame_start.elapsed().as_millis() as u64;
                let last = shown.load(std::sync::atomic::Ordering::Relaxed);
                if p.round > 1 && now < last + PROGRESS_INTERVAL_MS {
                    return;
                }
                shown.store(now, std::sync::atomic::Ordering::Relaxed);
                frame_bar.set_message(format!(
                    "frame {f}: {:.0} % of {} samples, round {}, EC max {:.2}",
                    100.0 * p.samples as f64 / p.budget.max(1) as f64,
                    p.budget,
                    p.round,
                    p.ec_max()
                ))
            },
        )?;
        let scene_s = scene_s + scene_update_s;
        if job.carry_over {
            carry = next_carry(
                job,
                (samples_budget, rays_budget, seconds_budget),
                (frame.stats.samples, frame.stats.rays),
                frame_start.elapsed().as_secs_f64(),
            );
        }
        let out_t = Instant::now();
        attend_pipeline::output::write_frame(job.out, f, &frame, shot.resolution)?;
        if job.maps {
            attend_pipeline::output::write_maps(&maps_dir, f, &frame, shot.resolution)?;
        }
        let output_s = out_t.elapsed().as_secs_f64();
        let s = frame.stats.clone();
        for (t, v) in totals.iter_mut().zip(s.seconds) {
            *t += v;
        }
        samples += s.samples;
        rays += s.rays;
        scene_total += scene_s;
        match stops.iter_mut().find(|(n, _)| *n == s.stop.name()) {
            Some((_, k)) => *k += 1,
            None => stops.push((s.stop.name(), 1)),
        }
        stats.push(crate::stats::FrameRecord::new(
            f,
            t,
            crate::stats::BudgetRecord {
                samples: samples_budget,
                rays: rays_budget,
                seconds: seconds_budget,
            },
            (scene_s, output_s, frame_start.elapsed().as_secs_f64()),
            &s,
        ));
        let lines: String = stats.iter().map(|r| r.line() + "\n").collect();
        output::write_atomic(&stats_path, lines.as_bytes())?;
        sequence.keep(f, frame);
        let (_, state) = sequence.previous().expect("the frame was just kept");
        output::write_atomic(
            &state_dir.join(checkpoint::FILE),
            &checkpoint::encode(&key, f, carry, state),
        )?;
        bar.set_message(format!(
            "frame {f}: {} samples, stopped on {}",
            s.samples,
            s.stop.name()
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let mut summary = String::new();
    let _ = writeln!(
        summary,
        "rendered frames {}..{} of {} to {} in {wall:.2} s: {samples} samples, {:.2} M rays/s",
        first,
        job.frames.end,
        shot.path.display(),
        job.out.display(),
        rays as f64 / wall / 1e6
    );
    let _ = writeln!(
        summary,
        "time per stage (all frames): scene update {scene_total:.2} s, object map {:.2} s, first-order samples {:.2} s, IBR {:.2} s, error map {:.2} s, EC map {:.2} s, ordering {:.2} s, refinement {:.2} s, filtering {:.2} s; outside shading: {:.1} %",
        totals[0],
        totals[1],
        totals[2],
        totals[3],
        totals[4],
        totals[5],
        totals[6],
        totals[7],
        100.0
            * (scene_total + totals[0] + totals[2] + totals[3] + totals[4] + totals[5] + totals[7])
            / (scene_total + totals.iter().sum::<f64>()).max(1e-9)
    );
    let stopped: Vec<String> = stops
        .iter()
        .map(|(why, k)| format!("{k} on {why}"))
        .collect();
    let _ = writeln!(summary, "frames stopped: {}", stopped.join(", "));
    if job.report {
        let header = crate::report::Header {
            title: format!("attend render: {}", shot.path.display()),
            lines: vec![format!(
                "{}×{} px at {} fps, {} mode; frames {}..{} rendered by this run",
                shot.resolution[0],
                shot.resolution[1],
                shot.frames.fps,
                crate::sweep::mode_name(job.mode),
                first,
                job.frames.end
            )],
            command: std::env::args().collect::<Vec<_>>().join(" "),
        };
        crate::report::write_render_report(job.out, &header, shot.frames.fps)?;
        let _ = writeln!(summary, "report: {}", job.out.join("report.html").display());
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unspent_budget_carries_over_up_to_the_cap() {
        let shot = attend_scene::demo::demo_shot();
        let job = RenderJob {
            shot: &shot,
            frames: 0..2,
            samples: 1000,
            rays: Some(5000),
            seconds: Some(2.0),
            shutter: 0.0,
            jnd: 2.0,
            until_invisible: true,
            carry_over: true,
            mode: Mode::Task,
            maps: false,
            out: Path::new("unused"),
            seed: 0,
            restart: false,
            chunk: false,
            report: false,
            importance: None,
        };
        // A frame that stopped early, at 300 samples, 1200 rays and 0.5 s of its budget.
        let c = next_carry(&job, (1000, Some(5000), Some(2.0)), (300, 1200), 0.5);
        assert_eq!((c.samples, c.rays), (700, 3800));
        assert!((c.seconds - 1.5).abs() < 1e-12);
        assert_eq!(with_carry(&job, c, u64::MAX), (1700, Some(8800), Some(3.5)));
        // The next frame's budget includes the carry; never more than 4 frames' worth.
        let c = next_carry(&job, (100_000, Some(100_000), Some(60.0)), (0, 0), 0.0);
        assert_eq!((c.samples, c.rays), (4000, 20_000));
        assert_eq!(c.seconds, 8.0);
        // An overrun carries nothing (no debt either).
        let c = next_carry(&job, (1000, Some(5000), Some(2.0)), (1000, 5000), 2.5);
        assert_eq!(c, Carry::default());
        // The total stays below the pixel cap.
        assert_eq!(with_carry(&job, Carry { samples: 10, ..c }, 1005).0, 1005);
    }
}
