//! `attend cluster`: a shot's frames as a Slurm job array, one chunk of frames per array
//! task, each chunk starting at a key frame so that it renders what one machine would.
//!
//! `slurm` plans the chunks and writes `OUT/cluster/render.sbatch` and `plan.json`;
//! every task runs `attend render SHOT --frames A..B --out OUT --chunk`, whose
//! checkpoint and statistics live in `OUT/chunks/AAAA-BBBB/` (so a requeued task resumes
//! after its last finished frame), and records its exit status in
//! `OUT/cluster/logs/chunk_I.exit`. `status` reads those files (and `squeue`/`sacct`
//! where Slurm answers) and prints the command that resubmits what is missing;
//! `collect` checks that every frame is there and merges the chunks' statistics.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::output;
use crate::render::chunk_dir;
use crate::stats::{self, FrameRecord};

/// Sub-folder of the output folder with the job script, the plan and the logs.
pub const CLUSTER_DIR: &str = "cluster";
/// File name of the job script.
pub const SCRIPT: &str = "render.sbatch";
/// File name of the plan.
pub const PLAN: &str = "plan.json";

/// `render` options a chunk's command may not be given: the plan sets them.
const PLANNED_OPTIONS: [&str; 8] = [
    "--frames",
    "--out",
    "--output",
    "--keyframe-every",
    "--chunk",
    "--report",
    "--demo",
    "--restart",
];

/// What `attend cluster slurm` was asked for.
pub struct SlurmRequest {
    /// The shot file as given.
    pub shot: PathBuf,
    /// Frames of the shot the job renders.
    pub frames: std::ops::Range<u32>,
    /// The key-frame interval (the shot's, or the command line's): chunks are cut at
    /// key frames, and every chunk's command is given it.
    pub keyframe_every: Option<u32>,
    /// Output folder.
    pub out: PathBuf,
    /// Frames per chunk (default: the key-frame interval).
    pub chunk: Option<u32>,
    /// `#SBATCH` options: partition, time limit, CPUs per task, memory.
    pub partition: Option<String>,
    /// Time limit per task, HH:MM:SS (or any form sbatch takes).
    pub time: Option<String>,
    /// CPUs per task (attend's threads).
    pub cpus_per_task: Option<u32>,
    /// Memory per task, e.g. 8G.
    pub mem: Option<String>,
    /// Most tasks running at once.
    pub max_parallel: Option<u32>,
    /// Further `attend render` options, passed to every chunk.
    pub render_args: Vec<String>,
}

/// The plan of a cluster render, kept beside the job script.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Plan {
    /// The shot, absolute.
    pub shot: PathBuf,
    /// The output folder, absolute.
    pub out: PathBuf,
    /// Each array task's frames (A included, B not), by array index.
    pub chunks: Vec<[u32; 2]>,
    /// Further `attend render` options of every chunk.
    pub render_args: Vec<String>,
    /// The job ids `--submit` (or `status`'s resubmission) recorded, oldest first.
    #[serde(default)]
    pub job_ids: Vec<String>,
}

impl Plan {
    /// Reads `OUT/cluster/plan.json`.
    pub fn read(out: &Path) -> Result<Plan> {
        let path = out.join(CLUSTER_DIR).join(PLAN);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "cannot read {}: is {} the --out folder of `attend cluster slurm`?",
                path.display(),
                out.display()
            )
        })?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a cluster plan", path.display()))
    }

    fn write(&self) -> Result<()> {
        let path = self.out.join(CLUSTER_DIR).join(PLAN);
        let text = serde_json::to_string_pretty(self).expect("a plan serialises");
        output::write_atomic(&path, text.as_bytes())
    }

    fn script(&self) -> PathBuf {
        self.out.join(CLUSTER_DIR).join(SCRIPT)
    }

    fn logs(&self) -> PathBuf {
        self.out.join(CLUSTER_DIR).join("logs")
    }
}

/// Refuses `render` options that the plan sets for each chunk.
pub fn check_render_args(args: &[String]) -> Result<()> {
    for arg in args {
        let name = arg.split('=').next().unwrap_or(arg);
        if PLANNED_OPTIONS.contains(&name) {
            bail!(
                "{arg}: the plan sets each chunk's {name} (give --frames, --out and --keyframe-every to `cluster slurm` itself; --chunk, --report, --demo and --restart are not for a chunk's command)"
            );
        }
    }
    Ok(())
}

/// Cuts `frames` into chunks of `size` frames aligned to multiples of `size` (so that
/// each starts at a key frame when `size` is a multiple of the key-frame interval).
pub fn chunks(frames: &std::ops::Range<u32>, size: u32) -> Vec<[u32; 2]> {
    let mut out = Vec::new();
    let mut a = frames.start;
    while a < frames.end {
        let b = ((a / size + 1) * size).min(frames.end);
        out.push([a, b]);
        a = b;
    }
    out
}

/// Quotes `s` for bash (single quotes; a quote inside becomes '\'').
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Refuses characters that would break an `#SBATCH` line (a newline would start another
/// directive).
fn sbatch_value(name: &str, v: &str) -> Result<String> {
    if v.is_empty() || v.chars().any(|c| c.is_control() || c.is_whitespace()) {
        bail!("--{name} {v:?}: expected one word without spaces or control characters");
    }
    Ok(v.to_string())
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("cannot make {} absolute", p.display()))
}

/// Plans the chunks, writes the job script and the plan; returns the plan and the
/// script's text.
pub fn plan(req: &SlurmRequest) -> Result<(Plan, String)> {
    let Some(every) = req.keyframe_every else {
        bail!(
            "{}: a cluster render is cut at key frames, and the shot has none: set `keyframe_every = N` in its [budget], or give --keyframe-every N (a frame every N starts afresh, without pixels reused from the frame before)",
            req.shot.display()
        );
    };
    let size = req.chunk.unwrap_or(every);
    if size == 0 || size % every != 0 {
        bail!(
            "--chunk {size}: expected a multiple of the shot's keyframe_every ({every}), so that every chunk starts at a key frame"
        );
    }
    if req.frames.start % every != 0 {
        bail!(
            "--frames {}..{}: the first frame must be a key frame (a multiple of {every})",
            req.frames.start,
            req.frames.end
        );
    }
    if req.max_parallel == Some(0) || req.cpus_per_task == Some(0) {
        bail!("--max-parallel and --cpus-per-task must be at least 1");
    }
    check_render_args(&req.render_args)?;
    let shot = absolute(&req.shot)?;
    if !shot.is_file() {
        bail!("{}: no such shot file", shot.display());
    }
    let out = absolute(&req.out)?;
    let mut render_args = vec!["--keyframe-every".to_string(), every.to_string()];
    render_args.extend(req.render_args.iter().cloned());
    let plan = Plan {
        shot,
        out,
        chunks: chunks(&req.frames, size),
        render_args,
        job_ids: Vec::new(),
    };
    let exe = std::env::current_exe().context("cannot find the attend executable")?;
    let logs = plan.logs();
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(
        s,
        "# Written by `attend cluster slurm`; submit with `sbatch {}`.",
        plan.script().display()
    );
    let _ = writeln!(s, "#SBATCH --job-name=attend");
    let _ = writeln!(
        s,
        "#SBATCH --array=0-{}{}",
        plan.chunks.len() - 1,
        req.max_parallel
            .map(|k| format!("%{k}"))
            .unwrap_or_default()
    );
    let _ = writeln!(s, "#SBATCH --output={}/chunk_%a.log", logs.display());
    let _ = writeln!(s, "#SBATCH --open-mode=append");
    let _ = writeln!(s, "#SBATCH --requeue");
    if let Some(p) = &req.partition {
        let _ = writeln!(s, "#SBATCH --partition={}", sbatch_value("partition", p)?);
    }
    if let Some(t) = &req.time {
        let _ = writeln!(s, "#SBATCH --time={}", sbatch_value("time", t)?);
    }
    if let Some(c) = req.cpus_per_task {
        let _ = writeln!(s, "#SBATCH --cpus-per-task={c}");
    }
    if let Some(m) = &req.mem {
        let _ = writeln!(s, "#SBATCH --mem={}", sbatch_value("mem", m)?);
    }
    let ranges: Vec<String> = plan
        .chunks
        .iter()
        .map(|[a, b]| quote(&format!("{a}..{b}")))
        .collect();
    let _ = writeln!(s, "set -u");
    let _ = writeln!(s, "chunks=({})", ranges.join(" "));
    let _ = writeln!(
        s,
        "i=${{SLURM_ARRAY_TASK_ID:?this script is a Slurm job array: submit it with sbatch}}"
    );
    let _ = writeln!(
        s,
        "if [ -n \"${{SLURM_CPUS_PER_TASK:-}}\" ]; then export RAYON_NUM_THREADS=$SLURM_CPUS_PER_TASK; fi"
    );
    let _ = writeln!(
        s,
        "rm -f {}/chunk_$i.exit",
        quote(&logs.display().to_string())
    );
    let args: Vec<String> = plan.render_args.iter().map(|a| quote(a)).collect();
    let _ = writeln!(
        s,
        "{} render {} --frames \"${{chunks[$i]}}\" --out {} --chunk{}{}",
        quote(&exe.display().to_string()),
        quote(&plan.shot.display().to_string()),
        quote(&plan.out.display().to_string()),
        if args.is_empty() { "" } else { " " },
        args.join(" ")
    );
    let _ = writeln!(s, "rc=$?");
    let _ = writeln!(
        s,
        "echo $rc > {}/chunk_$i.exit",
        quote(&logs.display().to_string())
    );
    let _ = writeln!(s, "exit $rc");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    output::write_atomic(&plan.script(), s.as_bytes())?;
    plan.write()?;
    Ok((plan, s))
}

/// Submits `plan`'s script with `sbatch --parsable` (with `array` replacing the
/// script's `--array` when given) and records the job id.
pub fn submit(plan: &mut Plan, array: Option<&str>) -> Result<String> {
    let mut cmd = Command::new("sbatch");
    cmd.arg("--parsable");
    if let Some(a) = array {
        cmd.arg(format!("--array={a}"));
    }
    cmd.arg(plan.script());
    let out = cmd
        .output()
        .context("cannot run sbatch (is Slurm installed and on PATH?)")?;
    if !out.status.success() {
        bail!(
            "sbatch failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let id = text
        .trim()
        .split(';')
        .next()
        .filter(|id| !id.is_empty() && id.chars().all(|c| c.is_ascii_digit()))
        .with_context(|| format!("sbatch printed {text:?}, not a job id"))?
        .to_string();
    plan.job_ids.push(id.clone());
    plan.write()?;
    Ok(id)
}

/// What became of one chunk.
#[derive(Debug, Clone, PartialEq)]
pub enum ChunkState {
    /// Every frame written.
    Done,
    /// Slurm reports the task pending or running.
    Queued(String),
    /// The task ended with this status before finishing its frames.
    Failed(String),
    /// Started (its log exists) with no exit recorded and no word from Slurm: running,
    /// or killed without a chance to record it.
    Started,
    /// Never started.
    NotStarted,
}

/// One chunk's progress.
#[derive(Debug, Clone)]
pub struct ChunkStatus {
    /// Array index.
    pub index: usize,
    /// Frames A..B.
    pub frames: [u32; 2],
    /// Frames of the chunk whose image is written.
    pub done: Vec<u32>,
    /// Seconds and samples its statistics record.
    pub seconds: f64,
    /// Samples.
    pub samples: u64,
    /// What became of it.
    pub state: ChunkState,
}

fn frame_written(out: &Path, f: u32) -> bool {
    out.join(format!("frame_{f:04}.exr")).is_file()
}

fn chunk_records(out: &Path, [a, b]: [u32; 2]) -> Result<Vec<FrameRecord>> {
    let path = chunk_dir(out, &(a..b)).join(stats::FILE);
    if !path.is_file() {
        return Ok(Vec::new());
    }
    let mut records = stats::read(&path)?;
    records.retain(|r| (a..b).contains(&r.frame));
    Ok(records)
}

/// Slurm's word on the plan's tasks: array index → state, from `squeue --states=all`
/// (pending, running and recently ended tasks) and else `sacct` (ended, where
/// accounting is kept); a later job's word on a task replaces an earlier one's. Empty
/// where Slurm is absent.
fn slurm_states(plan: &Plan) -> Vec<(usize, String)> {
    let mut states: Vec<(usize, String)> = Vec::new();
    for job in &plan.job_ids {
        let mut heard = Vec::new();
        for (program, args) in [
            (
                "squeue",
                vec!["-h", "-r", "-t", "all", "-j", job, "-o", "%i %T"],
            ),
            (
                "sacct",
                vec![
                    "-n",
                    "-X",
                    "-P",
                    "--delimiter= ",
                    "-j",
                    job,
                    "-o",
                    "JobID,State",
                ],
            ),
        ] {
            if let Ok(o) = Command::new(program).args(&args).output()
                && o.status.success()
            {
                for (task, state) in
                    parse_states(&String::from_utf8_lossy(&o.stdout), plan.chunks.len())
                {
                    if !heard.iter().any(|(t, _)| *t == task) {
                        heard.push((task, state));
                    }
                }
            }
        }
        for (task, state) in heard {
            states.retain(|(t, _)| *t != task);
            states.push((task, state));
        }
    }
    states
}

/// Array tasks and states from lines "JOB_TASK STATE": "123_4 RUNNING" is task 4,
/// "123_[5-7,9%2] PENDING" tasks 5, 6, 7 and 9 (indices ≥ `tasks` are dropped).
fn parse_states(text: &str, tasks: usize) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for line in text.lines() {
        let mut parts = line.split_whitespace();
        let (Some(id), Some(state)) = (parts.next(), parts.next()) else {
            continue;
        };
        let Some((_, list)) = id.split_once('_') else {
            continue;
        };
        let list = list.trim_start_matches('[').trim_end_matches(']');
        let list = list.split('%').next().unwrap_or(list);
        for part in list.split(',') {
            let (lo, hi) = part.split_once('-').unwrap_or((part, part));
            if let (Ok(lo), Ok(hi)) = (lo.parse::<usize>(), hi.parse::<usize>()) {
                for t in lo..=hi.min(tasks.saturating_sub(1)) {
                    out.push((t, state.to_string()));
                }
            }
        }
    }
    out
}

/// Every chunk's progress.
pub fn status(plan: &Plan) -> Result<Vec<ChunkStatus>> {
    let slurm = slurm_states(plan);
    let logs = plan.logs();
    let mut out = Vec::with_capacity(plan.chunks.len());
    for (index, &[a, b]) in plan.chunks.iter().enumerate() {
        let records = chunk_records(&plan.out, [a, b])?;
        let done: Vec<u32> = (a..b)
            .filter(|&f| frame_written(&plan.out, f) && records.iter().any(|r| r.frame == f))
            .collect();
        let exit = std::fs::read_to_string(logs.join(format!("chunk_{index}.exit")))
            .ok()
            .map(|s| s.trim().to_string());
        let live = slurm
            .iter()
            .find(|(i, s)| {
                *i == index
                    && matches!(
                        s.as_str(),
                        "PENDING"
                            | "RUNNING"
                            | "REQUEUED"
                            | "CONFIGURING"
                            | "COMPLETING"
                            | "SUSPENDED"
                    )
            })
            .map(|(_, s)| s.clone());
        let ended = slurm
            .iter()
            .find(|(i, _)| *i == index)
            .map(|(_, s)| s.clone());
        let state = if done.len() == (b - a) as usize {
            ChunkState::Done
        } else if let Some(s) = live {
            ChunkState::Queued(s)
        } else if ended.is_some() || exit.is_some() {
            let rc = exit.map(|rc| format!("exit status {rc}"));
            ChunkState::Failed(match (ended, rc) {
                (Some(s), Some(rc)) => format!("{s}, {rc}"),
                (Some(s), None) => s,
                (None, Some(rc)) => rc,
                (None, None) => unreachable!("one of the two is known"),
            })
        } else if logs.join(format!("chunk_{index}.log")).is_file() {
            ChunkState::Started
        } else {
            ChunkState::NotStarted
        };
        out.push(ChunkStatus {
            index,
            frames: [a, b],
            seconds: records.iter().fold(0.0, |t, r| t + r.total_seconds),
            samples: records.iter().map(|r| r.samples).sum(),
            done,
            state,
        });
    }
    Ok(out)
}

/// The array indices to submit again: chunks not done and not queued.
pub fn to_resubmit(chunks: &[ChunkStatus]) -> Vec<usize> {
    chunks
        .iter()
        .filter(|c| !matches!(c.state, ChunkState::Done | ChunkState::Queued(_)))
        .map(|c| c.index)
        .collect()
}

/// `status`'s report.
pub fn describe(plan: &Plan, chunks: &[ChunkStatus]) -> String {
    let mut s = String::new();
    let total: usize = plan.chunks.iter().map(|[a, b]| (b - a) as usize).sum();
    let done: usize = chunks.iter().map(|c| c.done.len()).sum();
    let _ = writeln!(
        s,
        "{}: {done} of {total} frames written, {} chunks{}",
        plan.out.display(),
        chunks.len(),
        plan.job_ids
            .last()
            .map(|j| format!(", job {j}"))
            .unwrap_or_else(|| ", not submitted by attend".into())
    );
    for c in chunks {
        let state = match &c.state {
            ChunkState::Done => "done".to_string(),
            ChunkState::Queued(s) => s.to_lowercase(),
            ChunkState::Failed(why) => format!("failed ({why})"),
            ChunkState::Started => "started, no exit recorded (running, or killed)".into(),
            ChunkState::NotStarted => "not started".into(),
        };
        let _ = writeln!(
            s,
            "  chunk {:>3}  frames {}..{}  {}/{} written  {:.1} s  {} samples  {state}",
            c.index,
            c.frames[0],
            c.frames[1],
            c.done.len(),
            c.frames[1] - c.frames[0],
            c.seconds,
            c.samples
        );
    }
    let again = to_resubmit(chunks);
    if again.is_empty() {
        if done == total {
            let _ = writeln!(
                s,
                "every frame is written: `attend cluster collect {}` merges the statistics",
                plan.out.display()
            );
        }
    } else {
        let list: Vec<String> = again.iter().map(|i| i.to_string()).collect();
        let _ = writeln!(
            s,
            "to render what is missing (each chunk resumes after its last finished frame):\n  sbatch --array={} {}\n  (or `attend cluster status {} --resubmit`)",
            list.join(","),
            plan.script().display(),
            plan.out.display()
        );
    }
    s
}

/// Checks that every frame is written and merges the chunks' statistics into
/// `OUT/stats.jsonl` in frame order; refuses, naming the missing frames, otherwise.
pub fn collect(plan: &Plan) -> Result<String> {
    let mut records = Vec::new();
    let mut missing = Vec::new();
    for &[a, b] in &plan.chunks {
        let mut chunk = chunk_records(&plan.out, [a, b])?;
        for f in a..b {
            // A resumed chunk may hold a frame's record twice; the last is the frame's.
            match chunk.iter().rposition(|r| r.frame == f) {
                Some(k) if frame_written(&plan.out, f) => records.push(chunk.swap_remove(k)),
                _ => missing.push(f),
            }
        }
    }
    if !missing.is_empty() {
        bail!(
            "{}: {} frames missing ({}); `attend cluster status {}` says which chunks to resubmit",
            plan.out.display(),
            missing.len(),
            ranges(&missing),
            plan.out.display()
        );
    }
    records.sort_by_key(|r| r.frame);
    let lines: String = records.iter().map(|r| r.line() + "\n").collect();
    let path = plan.out.join(stats::FILE);
    output::write_atomic(&path, lines.as_bytes())?;
    let seconds = records.iter().fold(0.0, |t, r| t + r.total_seconds);
    let samples: u64 = records.iter().map(|r| r.samples).sum();
    Ok(format!(
        "{}: all {} frames written; {} merged from {} chunks ({samples} samples, {seconds:.1} s of rendering)\n",
        plan.out.display(),
        records.len(),
        path.display(),
        plan.chunks.len()
    ))
}

/// "3..5, 9" for [3, 4, 9].
fn ranges(frames: &[u32]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < frames.len() {
        let mut j = i;
        while j + 1 < frames.len() && frames[j + 1] == frames[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            frames[i].to_string()
        } else {
            format!("{}..{}", frames[i], frames[j] + 1)
        });
        i = j + 1;
    }
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_are_aligned_to_their_size_and_cover_the_frames() {
        assert_eq!(chunks(&(0..10), 4), vec![[0, 4], [4, 8], [8, 10]]);
        assert_eq!(chunks(&(8..17), 8), vec![[8, 16], [16, 17]]);
        assert_eq!(chunks(&(0..1), 4), vec![[0, 1]]);
    }

    #[test]
    fn quoting_survives_quotes_and_spaces() {
        assert_eq!(quote("a b"), "'a b'");
        assert_eq!(quote("it's"), r"'it'\''s'");
        assert!(sbatch_value("mem", "8G").is_ok());
        assert!(sbatch_value("mem", "8G\n#SBATCH --x").is_err());
    }

    #[test]
    fn slurm_task_lists_are_read() {
        let text = "12_3 RUNNING\n12_[4-6,9%2] PENDING\n13 COMPLETED\n12_40 FAILED\n";
        let states = parse_states(text, 10);
        let running: Vec<usize> = states
            .iter()
            .filter(|(_, s)| s == "PENDING")
            .map(|(t, _)| *t)
            .collect();
        assert_eq!(running, vec![4, 5, 6, 9]);
        assert!(states.contains(&(3, "RUNNING".into())));
        assert_eq!(states.len(), 5);
    }

    #[test]
    fn frame_lists_print_as_ranges() {
        assert_eq!(ranges(&[3, 4, 9]), "3..5, 9");
        assert_eq!(ranges(&[0]), "0");
    }
}
