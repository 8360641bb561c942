//! The `attend` command line.

mod bench;
mod checkpoint;
mod cluster;
mod eval;
mod experiment;
mod info;
mod output;
mod render;
mod report;
mod stills;
mod sweep;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use attend_pipeline::budget::{FrameBudget, MAX_SPP, Naming, SampleBudget};
use attend_pipeline::stats;
use attend_scene::{Shot, demo::demo_shot, load_shot, shot::check_resolution};
use attend_study::config::Level;
use attend_trace::{Camera, MeshBvhs, PathTracer, SceneBvh, TraceSettings, preview};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "attend",
    version,
    about = "Selective rendering driven by the viewer's task (Cater, Chalmers & Ward 2003)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render the built-in demo (an office with five teapots, "count the teapots") with the
    /// perceptual framework: 2 s at 24 fps, 320×240, frames, maps and statistics.
    Demo {
        /// Output folder.
        #[arg(long, visible_alias = "output", default_value = "out/demo")]
        out: PathBuf,
        /// Samples per frame, as an average per pixel (the framework puts them where the
        /// teapot-counting viewer looks).
        #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=MAX_SPP as i64))]
        spp: u32,
        /// Frames A..B (default: all 48).
        #[arg(long, value_parser = parse_range)]
        frames: Option<std::ops::Range<u32>>,
        /// Render again even where the output folder holds another render's checkpoint.
        #[arg(long)]
        restart: bool,
    },
    /// Print what a scene or shot file holds: objects (the names a task refers to),
    /// triangles, materials, lights, cameras, animation clips and warnings.
    Info {
        /// A .gltf, .glb or .obj file (or a .zip holding one), a shot .toml file, or
        /// `builtin:demo` (the demo shot), `builtin:office`, `builtin:teapot`.
        file: String,
    },
    /// Render one frame by path tracing, to linear EXR or exposure-adjusted sRGB PNG.
    Still {
        /// A .gltf, .glb or .obj file (or a .zip holding one), a shot .toml file, or
        /// `builtin:demo` (the demo shot), `builtin:office`, `builtin:teapot`.
        file: String,
        /// A camera of the scene, by name (default: the shot's or scene's first camera).
        #[arg(long)]
        camera: Option<String>,
        /// Scene time in seconds (default: the shot's first frame).
        #[arg(long)]
        time: Option<f32>,
        /// Image size as WIDTHxHEIGHT (default: the shot's resolution).
        #[arg(long, value_parser = parse_size)]
        size: Option<[u32; 2]>,
        /// Samples per pixel, as an average (required unless --quality is given). A
        /// fractional rate of at least 1 gives an evenly spread share of the pixels one
        /// sample more; below 1, one sample per pixel of a coarser image, reconstructed
        /// (as `--quality lq --lq-spp`).
        #[arg(long, allow_hyphen_values = true, required_unless_present = "quality")]
        spp: Option<f64>,
        /// The experiment's stills: hq (--hq-spp everywhere), lq (--lq-spp everywhere) or
        /// sq (lq, but hq within a --foveal-deg circle around each task object).
        #[arg(long, conflicts_with = "spp")]
        quality: Option<String>,
        /// HQ sampling rate, samples per display pixel (the paper's 3072² on 1024² = 9).
        #[arg(long, default_value_t = 9.0)]
        hq_spp: f64,
        /// LQ sampling rate (1024² = 1; 768² = 0.5625 and 512² = 0.25 render a coarser
        /// image and reconstruct it).
        #[arg(long, default_value_t = 1.0)]
        lq_spp: f64,
        /// Diameter of the SQ circles, degrees of visual angle (the fovea).
        #[arg(long, default_value_t = 2.0)]
        foveal_deg: f64,
        /// What --quality's rates buy: resolution (the paper's: primary rays per pixel,
        /// each one's shading converged) or noise (path samples per pixel).
        #[arg(long, value_enum, default_value_t = StimuliArg::Resolution)]
        stimuli: StimuliArg,
        /// With --stimuli resolution: light paths per display pixel, shared among its
        /// primary rays (the same for every level, so that they differ in resolution only).
        #[arg(long, default_value_t = stills::PATHS_PER_PIXEL, value_parser = clap::value_parser!(u32).range(1..=stills::MAX_PATHS_PER_PIXEL as i64))]
        paths_per_pixel: u32,
        /// With --quality sq: also write the SQ mask as OUT_sq_mask.png.
        #[arg(long)]
        maps: bool,
        /// Seed of the sample streams (same seed, same image, whatever the thread count).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output file: .exr (linear, scene-referred) or .png (sRGB after exposure).
        #[arg(long, visible_alias = "output")]
        out: PathBuf,
        /// Exposure in stops applied to the PNG.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        exposure: f32,
        /// Longest path in segments, camera ray included.
        #[arg(long, default_value_t = attend_trace::integrator::DEFAULT_MAX_DEPTH, value_parser = clap::value_parser!(u32).range(1..=1024))]
        max_depth: u32,
        /// Clamp each sample's luminance (fireflies); off by default.
        #[arg(long, allow_hyphen_values = true)]
        clamp: Option<f32>,
        /// How the path's numbers are drawn: owen (every pixel independent, white-noise
        /// error) or blue-noise (neighbouring pixels' samples apart: a finer grain);
        /// replaces the shot's `sampler` (default: owen).
        #[arg(long, value_enum)]
        sampler: Option<SamplerArg>,
    },
    /// Render a shot's frames with the perceptual framework (task map + CSF driving the
    /// path tracer's refinement), or with `--mode uniform` as the baseline.
    Render {
        /// A shot .toml (or .gltf/.glb/.obj with its own camera); omit with --demo.
        file: Option<String>,
        /// Render the built-in demo shot.
        #[arg(long)]
        demo: bool,
        /// Frames A..B (A included, B not; default: all).
        #[arg(long, value_parser = parse_range)]
        frames: Option<std::ops::Range<u32>>,
        /// Average samples per pixel and frame, first order included (deterministic; may
        /// be fractional, e.g. 0.5). Any budget given here replaces the shot's
        /// `[budget]`; with none, the shot's applies, else 4 per pixel.
        #[arg(long, conflicts_with = "samples_per_frame", allow_hyphen_values = true)]
        spp: Option<f64>,
        /// Samples per frame, first order included (deterministic budget).
        #[arg(long, allow_hyphen_values = true)]
        samples_per_frame: Option<i64>,
        /// Rays per frame (deterministic, never exceeded).
        #[arg(long, allow_hyphen_values = true)]
        rays_per_frame: Option<i64>,
        /// Wall-clock seconds per frame (checked between refinement batches).
        #[arg(long, allow_hyphen_values = true)]
        seconds_per_frame: Option<f64>,
        /// Shutter fraction for motion blur and its masking in the EC map (0 = none).
        #[arg(long, allow_hyphen_values = true)]
        shutter: Option<f32>,
        /// Stop a frame as soon as no error is conspicuous (within the budget).
        #[arg(long, overrides_with = "no_until_invisible")]
        until_invisible: bool,
        /// Do not stop early, even where the shot's `[budget]` says `until_invisible`.
        #[arg(long, overrides_with = "until_invisible")]
        no_until_invisible: bool,
        /// Carry each frame's unspent budget (samples, rays or seconds) to the next frame,
        /// up to 4 frames' worth.
        #[arg(long, overrides_with = "no_carry_over")]
        carry_over: bool,
        /// Do not carry budget over, even where the shot's `[budget]` says `carry_over`.
        #[arg(long, overrides_with = "carry_over")]
        no_carry_over: bool,
        /// A key frame every N frames (frames 0, N, 2N, …): it starts afresh, without
        /// pixels reused from the frame before or budget carried into it (replaces the
        /// shot's `[budget] keyframe_every`).
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        keyframe_every: Option<u32>,
        /// task (the paper's framework), adaptive (error-driven, task-blind) or uniform
        /// (equal samples per pixel: the baseline).
        #[arg(long, value_enum, default_value_t = ModeArg::Task)]
        mode: ModeArg,
        /// Also write false-colour maps (task, objects, depth, motion, error, EC, spp,
        /// IBR reuse).
        #[arg(long)]
        maps: bool,
        /// Output folder.
        #[arg(long, visible_alias = "output", default_value = "out/render")]
        out: PathBuf,
        /// Seed of the sample streams.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Image size as WIDTHxHEIGHT (default: the shot's resolution).
        #[arg(long, value_parser = parse_size)]
        size: Option<[u32; 2]>,
        /// Render from the first frame asked for even where the output folder holds a
        /// checkpoint of another render (a changed shot, scene or setting), replacing it.
        #[arg(long)]
        restart: bool,
        /// This run is one chunk of a render cut at key frames (`[budget]
        /// keyframe_every`) into the same --out folder, as `attend cluster` runs it: its
        /// checkpoint and statistics go to OUT/chunks/AAAA-BBBB/, so that chunks running
        /// at once never write the same file; --frames must start at a key frame.
        #[arg(long)]
        chunk: bool,
        /// Also write OUT/report.html: the frames as a flipbook with a frame slider, the
        /// maps (with --maps) switchable, and per-frame plots of the stage times,
        /// samples, reused share and EC.
        #[arg(long)]
        report: bool,
        /// Importance per pixel from outside the task file: a folder of
        /// `frame_NNNN.exr` maps (a layer or channel `importance` or `Y`, one channel, or
        /// RGB), or a `.csv` gaze trace of `time,x,y` (seconds, pixels from the top left)
        /// turned into a Gaussian of the fovea's angle around each gaze sample.
        #[arg(long, value_name = "DIR|CSV")]
        importance: Option<PathBuf>,
        /// How --importance combines with the task map: multiply it, or replace it.
        #[arg(long, value_enum, default_value = "multiply", requires = "importance")]
        importance_combine: CombineArg,
        /// How the path's numbers are drawn (replaces the shot's `sampler`): owen or
        /// blue-noise.
        #[arg(long, value_enum)]
        sampler: Option<SamplerArg>,
    },
    /// Benchmarks. `speedup`: the samples and seconds plain equal-spp rendering needs to
    /// match the task objects' error the task mode reaches, with the uniform, adaptive
    /// and task modes' errors on the task region, the rest and the whole frame.
    Bench {
        /// Which benchmark.
        #[arg(value_enum)]
        which: BenchArg,
        /// A shot .toml with a `[task]` section (default: the built-in demo).
        #[arg(long)]
        shot: Option<String>,
        /// Frame to measure (default: the middle one).
        #[arg(long, conflicts_with = "frames")]
        frame: Option<u32>,
        /// Budgets, average samples per pixel, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "4,16")]
        spp: Vec<f64>,
        /// Samples per pixel of the converged reference rendered here.
        #[arg(long, default_value_t = bench::MIN_REFERENCE_SPP)]
        reference_spp: u32,
        /// A converged reference image (linear EXR of the shot's size), instead of
        /// rendering one: another renderer's, or one saved with --save-reference.
        #[arg(long, conflicts_with = "reference_spp")]
        reference: Option<PathBuf>,
        /// Save the reference rendered here as a linear EXR.
        #[arg(long)]
        save_reference: Option<PathBuf>,
        /// Seeds per measurement (mean ± sd over them).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
        seeds: u32,
        /// Image size as WIDTHxHEIGHT (default: the shot's resolution).
        #[arg(long, value_parser = parse_size)]
        size: Option<[u32; 2]>,
        /// frame-time: the time budget per frame [default: 1].
        #[arg(long)]
        seconds_per_frame: Option<f64>,
        /// speedup: a sequence A..B instead of one --frame, rendered with reuse from
        /// frame to frame (--reference and --save-reference are then folders of
        /// frame_NNNN.exr). frame-time: frames A..B (default 0..12).
        #[arg(long, value_parser = parse_range)]
        frames: Option<std::ops::Range<u32>>,
        /// speedup: rows to leave out, comma-separated (plain rendering and the task
        /// mode are always measured: the saving is between them).
        #[arg(long, value_enum, value_delimiter = ',')]
        skip: Vec<SkipArg>,
        /// How the path's numbers are drawn, in every mode and the reference (replaces
        /// the shot's `sampler`): owen or blue-noise.
        #[arg(long, value_enum)]
        sampler: Option<SamplerArg>,
    },
    /// Perceptual judges against a reference from any renderer: relMSE, FLIP and
    /// ColorVideoVDP on the whole frame, the task objects dilated by 1° and the rest.
    Eval {
        #[command(subcommand)]
        action: EvalAction,
    },
    /// Render a shot's frames on a cluster: a Slurm job array with one chunk of frames
    /// per task, chunks cut at the shot's key frames so that the frames are those one
    /// machine renders.
    Cluster {
        #[command(subcommand)]
        action: ClusterAction,
    },
    /// The paper's inattentional-blindness study, run in a browser: prepare its images,
    /// serve it to participants, analyse their answers.
    Experiment {
        #[command(subcommand)]
        action: ExperimentAction,
    },
    /// A quick eye-light preview of one frame (no shadows, no indirect light).
    Preview {
        /// A .gltf, .glb or .obj file (or a .zip holding one), a shot .toml file, or
        /// `builtin:demo` (the demo shot), `builtin:office`, `builtin:teapot`.
        file: String,
        /// Scene time in seconds (default: the shot's first frame).
        #[arg(long)]
        time: Option<f32>,
        /// Image size as WIDTHxHEIGHT (default: the shot's resolution).
        #[arg(long, value_parser = parse_size)]
        size: Option<[u32; 2]>,
        /// Output image: .png (sRGB) or .exr (linear).
        #[arg(long, visible_alias = "output", default_value = "preview.png")]
        out: PathBuf,
    },
}

/// `still --sampler`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum SamplerArg {
    /// Blue-noise error across pixels.
    BlueNoise,
    /// Independent pixels (the default).
    Owen,
}

impl From<SamplerArg> for attend_scene::SamplerSpec {
    fn from(s: SamplerArg) -> Self {
        match s {
            SamplerArg::BlueNoise => Self::BlueNoise,
            SamplerArg::Owen => Self::Owen,
        }
    }
}

/// `still --stimuli`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum StimuliArg {
    /// Primary rays per pixel, each one's shading converged (the paper's).
    Resolution,
    /// Path samples per pixel.
    Noise,
}

impl From<StimuliArg> for attend_study::config::Stimuli {
    fn from(s: StimuliArg) -> Self {
        match s {
            StimuliArg::Resolution => Self::Resolution,
            StimuliArg::Noise => Self::Noise,
        }
    }
}

/// `render --importance-combine`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum CombineArg {
    /// Task map × importance: the task still decides.
    Multiply,
    /// Importance alone: the task file's ranking is ignored.
    Replace,
}

impl From<CombineArg> for attend_framework::Combine {
    fn from(c: CombineArg) -> Self {
        match c {
            CombineArg::Multiply => Self::Multiply,
            CombineArg::Replace => Self::Replace,
        }
    }
}

/// `bench WHICH`.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum BenchArg {
    /// The samples and seconds plain rendering needs to match the task mode's task
    /// objects.
    Speedup,
    /// The spread of frame times under --seconds-per-frame over --frames.
    FrameTime,
}

/// `bench speedup --skip`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum SkipArg {
    /// Error-driven adaptive sampling.
    Adaptive,
    /// The task mode without reuse from frame to frame (measured over --frames only).
    NoReuse,
}

/// `--mode`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ModeArg {
    /// The paper's framework: the task map, the CSF and eye tracking.
    Task,
    /// Error-driven and task-blind.
    Adaptive,
    /// Equal samples per pixel, no reuse: the baseline.
    Uniform,
}

impl From<ModeArg> for attend_framework::Mode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Task => Self::Task,
            ModeArg::Adaptive => Self::Adaptive,
            ModeArg::Uniform => Self::Uniform,
        }
    }
}

/// Refuses a per-pixel sample budget outside (0, [`MAX_SPP`]], the same way for every
/// command.
fn check_spp(spp: f64) -> Result<()> {
    Ok(attend_pipeline::budget::check_spp(spp, Naming::Flags)?)
}

fn parse_range(s: &str) -> Result<std::ops::Range<u32>, String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("\"{s}\": expected A..B, e.g. 0..24 (A included, B not)"))?;
    let a: u32 = a
        .trim()
        .parse()
        .map_err(|e| format!("start \"{a}\": {e}"))?;
    let b: u32 = b.trim().parse().map_err(|e| format!("end \"{b}\": {e}"))?;
    if a >= b {
        return Err(format!("{a}..{b} is empty"));
    }
    Ok(a..b)
}

fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("\"{s}\": expected WIDTHxHEIGHT, e.g. 640x480"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|e| format!("width \"{w}\": {e}"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|e| format!("height \"{h}\": {e}"))?;
    check_resolution([w, h])?;
    Ok([w, h])
}

#[derive(Subcommand)]
enum ClusterAction {
    /// Write OUT/cluster/render.sbatch (a job array, one `attend render --chunk` per
    /// task) and OUT/cluster/plan.json; print the sbatch command, or submit it.
    Slurm {
        /// A shot .toml whose `[budget]` sets `keyframe_every` (or give --keyframe-every).
        shot: PathBuf,
        /// Output folder: the frames, the chunks' state, cluster/ (script, plan, logs).
        #[arg(long, visible_alias = "output")]
        out: PathBuf,
        /// Frames A..B (default: all); A must be a key frame.
        #[arg(long, value_parser = parse_range)]
        frames: Option<std::ops::Range<u32>>,
        /// A key frame every N frames, replacing the shot's `[budget] keyframe_every`.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        keyframe_every: Option<u32>,
        /// Frames per task, a multiple of keyframe_every (default: keyframe_every). A
        /// chunk should run minutes, so that scheduling costs little beside it.
        #[arg(long)]
        chunk: Option<u32>,
        /// Slurm partition.
        #[arg(long)]
        partition: Option<String>,
        /// Time limit per task (HH:MM:SS).
        #[arg(long)]
        time: Option<String>,
        /// CPUs per task (attend's threads).
        #[arg(long)]
        cpus_per_task: Option<u32>,
        /// Memory per task (e.g. 8G).
        #[arg(long)]
        mem: Option<String>,
        /// Most tasks running at once.
        #[arg(long)]
        max_parallel: Option<u32>,
        /// Submit with sbatch and print the job id.
        #[arg(long)]
        submit: bool,
        /// Further `attend render` options for every chunk, after `--` (e.g. `-- --spp 8
        /// --maps`).
        #[arg(last = true, allow_hyphen_values = true)]
        render_args: Vec<String>,
    },
    /// Frames written, missing and running per chunk, each chunk's time and samples,
    /// failed tasks, and the command that resubmits only what is missing.
    Status {
        /// The --out folder of `cluster slurm`.
        out: PathBuf,
        /// Submit the missing chunks again (sbatch --array=…).
        #[arg(long)]
        resubmit: bool,
    },
    /// Check that every frame is written and merge the chunks' statistics into
    /// OUT/stats.jsonl in frame order.
    Collect {
        /// The --out folder of `cluster slurm`.
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum EvalAction {
    /// A test image against a reference (linear EXRs of the same size), or two folders
    /// of frames matched by file name: per region relMSE, LDR-FLIP (what the display
    /// shows), HDR-FLIP, ColorVideoVDP JOD (a sequence as a video), foveated FLIP and the
    /// channel means; for sequences also the frame-to-frame change of each.
    Compare {
        /// The reference: an .exr, or a folder of .exr frames.
        reference: PathBuf,
        /// The test: an .exr, or a folder with the reference's file names.
        test: PathBuf,
        /// A shot whose task marks the task objects (its viewing conditions and fps are
        /// used too); frames named frame_NNNN.exr take that frame's task.
        #[arg(long, conflicts_with = "mask")]
        shot: Option<String>,
        /// The frame of the shot a single image shows [default: 0].
        #[arg(long, requires = "shot")]
        frame: Option<u32>,
        /// The task objects from the `task` channel of `attend render --maps` EXRs: a
        /// file, or a folder of them named like the frames.
        #[arg(long)]
        mask: Option<PathBuf>,
        /// Pixels per degree [default: the shot's viewing, else the paper's 34.5 cm
        /// screen at 45 cm].
        #[arg(long)]
        ppd: Option<f64>,
        /// Frames per second of a sequence [default: the shot's, else 24].
        #[arg(long)]
        fps: Option<f32>,
        /// Print the scores as JSON.
        #[arg(long)]
        json: bool,
        /// Write the FLIP and ColorVideoVDP heat maps (flip.png, jod.png), the images
        /// compared (of the last frame) and report.html to look at them into this folder.
        #[arg(long)]
        maps: Option<PathBuf>,
    },
    /// Quality against cost: one frame rendered in each mode at each budget with
    /// several seeds, every render judged on each region (relMSE, FLIP, ColorVideoVDP)
    /// against a converged reference. Writes results.csv, savings.csv (the uniform
    /// budget matching each mode's quality), curves/*.svg|png, the first seed's images
    /// and maps, and report.html.
    Sweep {
        /// A shot .toml with a `[task]` section, or `builtin:demo`.
        shot: String,
        /// Frame to render (default: the middle one).
        #[arg(long)]
        frame: Option<u32>,
        /// Modes, comma-separated.
        #[arg(
            long,
            value_enum,
            value_delimiter = ',',
            default_value = "task,adaptive,uniform"
        )]
        modes: Vec<ModeArg>,
        /// Budgets, average samples per pixel, comma-separated.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "1,2,4,8,16,32,64",
            allow_negative_numbers = true
        )]
        spp: Vec<f64>,
        /// Further budgets for the uniform mode alone, so that its curve reaches what the
        /// task mode reaches (savings beyond its largest budget are only bounds).
        #[arg(
            long,
            value_delimiter = ',',
            conflicts_with = "seconds",
            allow_negative_numbers = true
        )]
        uniform_spp: Vec<f64>,
        /// Time budgets instead, seconds per frame, comma-separated (what a user waits;
        /// unlike sample budgets not repeatable to the sample).
        #[arg(
            long,
            value_delimiter = ',',
            conflicts_with = "spp",
            allow_negative_numbers = true
        )]
        seconds: Vec<f64>,
        /// Further time budgets for the uniform mode alone.
        #[arg(
            long,
            value_delimiter = ',',
            requires = "seconds",
            allow_negative_numbers = true
        )]
        uniform_seconds: Vec<f64>,
        /// Seeds per render (mean ± sd over them).
        #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
        seeds: u32,
        /// Samples per pixel of the converged reference rendered here.
        #[arg(long, default_value_t = bench::MIN_REFERENCE_SPP)]
        reference_spp: u32,
        /// A converged reference image (linear EXR of the shot's size): another
        /// renderer's, or one saved with --save-reference.
        #[arg(long, conflicts_with = "reference_spp")]
        reference: Option<PathBuf>,
        /// Save the reference rendered here as a linear EXR.
        #[arg(long)]
        save_reference: Option<PathBuf>,
        /// Image size as WIDTHxHEIGHT (default: the shot's resolution).
        #[arg(long, value_parser = parse_size)]
        size: Option<[u32; 2]>,
        /// Output folder.
        #[arg(long, visible_alias = "output", default_value = "out/sweep")]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum ExperimentAction {
    /// Render every image a study file needs (HQ, LQ, SQ, ... of each scene) into a
    /// study folder with its manifest.
    Prepare {
        /// The study file (.toml).
        study: PathBuf,
        /// The study folder to write.
        #[arg(long, visible_alias = "output", default_value = "study")]
        out: PathBuf,
    },
    /// Serve a prepared study to participants' browsers; answers go to
    /// DIR/responses.sqlite as they are given.
    Serve {
        /// The study folder.
        dir: PathBuf,
        /// Address to listen on (loopback by default; port 0 picks a free one).
        #[arg(long, default_value = "127.0.0.1:8080")]
        bind: std::net::SocketAddr,
    },
    /// The study's statistics: per condition N, noticed, counts, forced choice, t-tests
    /// against HQ/HQ; writes the bar chart.
    Analyze {
        /// The study folder.
        dir: PathBuf,
        /// The report's format.
        #[arg(long, value_enum, default_value = "md")]
        format: experiment::Format,
        /// Where to write the bar chart (default DIR/results.png).
        #[arg(long)]
        chart: Option<PathBuf>,
    },
    /// Every participant's raw answers as CSV on standard output (one line each).
    Export {
        /// The study folder.
        dir: PathBuf,
    },
}

fn open(file: &str) -> Result<Shot> {
    Ok(attend_pipeline::open_shot(file)?)
}

fn render_preview(shot: &Shot, time: f32, size: [u32; 2], out: &Path) -> Result<()> {
    let format = output::check_image_output(out)?;
    let view = shot.camera_at(time)?;
    let at = shot.scene.at(time, 0.0);
    let meshes = MeshBvhs::build(&shot.scene);
    let bvh = SceneBvh::new(&meshes, &at);
    let camera = Camera::new(view, size);
    let img = preview(&shot.scene, &at, &bvh, &camera);
    output::write_image(out, format, &img, size, 0.0)
}

/// The whole cause chain on one line, without a backtrace; a cause whose text the
/// message already holds (library errors that name their source) is not repeated.
fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

/// A reader of standard output that goes away (`attend info FILE | head -1`) ends the
/// process quietly, as it ends other Unix tools, instead of the next print panicking:
/// Rust ignores SIGPIPE, so writes fail and `println!` panics. Files already written are
/// whole, since outputs are written atomically.
#[cfg(unix)]
fn end_quietly_on_closed_output() {
    // SAFETY: restores a signal's default action, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> std::process::ExitCode {
    #[cfg(unix)]
    end_quietly_on_closed_output();
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Info { file } => {
            let shot = open(&file)?;
            print!("{}", info::describe(&shot));
        }
        Command::Preview {
            file,
            time,
            size,
            out,
        } => {
            let shot = open(&file)?;
            let t = time.unwrap_or(shot.frames.start);
            if !t.is_finite() {
                bail!("--time must be a finite number of seconds");
            }
            let size = size.unwrap_or(shot.resolution);
            let start = Instant::now();
            render_preview(&shot, t, size, &out)?;
            println!(
                "wrote {} ({}×{}, t = {t} s) in {:.2} s",
                out.display(),
                size[0],
                size[1],
                start.elapsed().as_secs_f64()
            );
        }
        Command::Still {
            file,
            camera,
            time,
            size,
            spp,
            quality,
            hq_spp,
            lq_spp,
            foveal_deg,
            stimuli,
            paths_per_pixel,
            maps,
            seed,
            out,
            exposure,
            max_depth,
            clamp,
            sampler,
        } => {
            if maps && quality.as_deref() != Some("sq") {
                bail!("--maps writes the SQ mask: it needs --quality sq");
            }
            if let Some(spp) = spp {
                check_spp(spp)?;
            }
            let shot = open(&file)?;
            let t = time.unwrap_or(shot.frames.start);
            if !t.is_finite() || !exposure.is_finite() {
                bail!("--time and --exposure must be finite numbers");
            }
            if clamp.is_some_and(|c| !(c > 0.0 && c.is_finite())) {
                bail!("--clamp must be a positive luminance");
            }
            let format = output::check_image_output(&out)?;
            let view = match &camera {
                Some(name) => {
                    let i = shot
                        .scene
                        .cameras
                        .iter()
                        .position(|c| &c.name == name)
                        .with_context(|| {
                            let names: Vec<&str> =
                                shot.scene.cameras.iter().map(|c| c.name.as_str()).collect();
                            format!(
                                "--camera {name}: no such camera (the scene has: {})",
                                if names.is_empty() {
                                    "none".to_string()
                                } else {
                                    names.join(", ")
                                }
                            )
                        })?;
                    shot.scene.at(t, 0.0).cameras[i]
                }
                None => shot.camera_at(t)?,
            };
            let size = size.unwrap_or(shot.resolution);
            let settings = TraceSettings {
                seed,
                max_depth,
                clamp,
                sampler: sampler.map_or(shot.sampler, Into::into),
                ..TraceSettings::default()
            };
            let start = Instant::now();
            let meshes = MeshBvhs::build(&shot.scene);
            let tracer = PathTracer::new(
                &shot.scene,
                &meshes,
                shot.scene.at(t, 0.0),
                Camera::new(view, size),
                settings,
                0,
            );
            let bar = indicatif::ProgressBar::new(size[1] as u64).with_message("rows");
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} {msg} [{elapsed_precise} < {eta_precise}]",
                )
                .expect("the template is valid"),
            );
            if let Some(q) = &quality {
                let render_start = Instant::now();
                let level = match q.as_str() {
                    "hq" => Level::Uniform { spp: hq_spp },
                    "lq" => Level::Uniform { spp: lq_spp },
                    "sq" => Level::Selective {
                        spp: lq_spp,
                        foveal_spp: hq_spp,
                        foveal_deg,
                    },
                    other => bail!("--quality {other}: expected hq, lq or sq"),
                };
                let rendered = stills::render_level(
                    &tracer,
                    &shot,
                    &level,
                    shot.frames.nearest(t),
                    stills::Kind {
                        stimuli: stimuli.into(),
                        paths: paths_per_pixel,
                    },
                )?;
                if let (true, Some(mask)) = (maps, &rendered.mask) {
                    let stem = out.with_extension("");
                    stills::write_mask(
                        &PathBuf::from(format!("{}_sq_mask.png", stem.display())),
                        mask,
                        size,
                    )?;
                }
                let still = rendered.still;
                let render_s = render_start.elapsed().as_secs_f64();
                bar.finish_and_clear();
                output::write_image(&out, format, &still.pixels, size, exposure)?;
                println!(
                    "wrote {}: {} still, {}×{}, {} samples ({:.3} per pixel), {:.2} s",
                    out.display(),
                    q.to_uppercase(),
                    size[0],
                    size[1],
                    still.samples,
                    still.samples as f64 / (size[0] as f64 * size[1] as f64),
                    render_s
                );
                return Ok(());
            }
            let spp = spp.expect("clap requires --spp without --quality");
            let render_start = Instant::now();
            let img = if spp < 1.0 {
                // Below a sample a pixel: the LQ still's coarser image, reconstructed.
                let noise = stills::Kind {
                    stimuli: attend_study::config::Stimuli::Noise,
                    paths: 1,
                };
                stills::uniform(&tracer, spp, noise)?
            } else {
                tracer.render_rate(spp, &|n| bar.inc(n as u64))
            };
            let render_s = render_start.elapsed().as_secs_f64();
            bar.finish_and_clear();
            output::write_image(&out, format, &img.pixels, size, exposure)?;
            println!(
                "wrote {}: {}×{}, {} spp, {:.2} s ({:.2} s rendering), {} samples, {:.2} M rays/s{}",
                out.display(),
                size[0],
                size[1],
                spp,
                start.elapsed().as_secs_f64(),
                render_s,
                img.samples,
                img.rays as f64 / render_s / 1e6,
                if img.invalid > 0 {
                    format!(", {} NaN/Inf samples dropped", img.invalid)
                } else {
                    String::new()
                }
            );
        }
        Command::Render {
            file,
            demo,
            frames,
            spp,
            samples_per_frame,
            rays_per_frame,
            seconds_per_frame,
            shutter,
            until_invisible,
            no_until_invisible,
            carry_over,
            no_carry_over,
            keyframe_every,
            mode,
            maps,
            out,
            seed,
            size,
            restart,
            chunk,
            report,
            importance,
            importance_combine,
            sampler,
        } => {
            let importance = match importance {
                Some(path) => Some((
                    attend_pipeline::ImportanceSource::open(&path)?,
                    importance_combine.into(),
                )),
                None => None,
            };
            let mut shot = match (file, demo) {
                (Some(f), false) => open(&f)?,
                (None, true) => demo_shot(),
                (Some(_), true) => bail!("give a shot file or --demo, not both"),
                (None, false) => bail!("give a shot file, or --demo for the built-in shot"),
            };
            if let Some(size) = size {
                shot.resolution = size;
            }
            if let Some(s) = sampler {
                shot.sampler = s.into();
            }
            if keyframe_every.is_some() {
                shot.budget.keyframe_every = keyframe_every;
            }
            let mode = mode.into();
            let b = &shot.budget;
            let given = FrameBudget {
                samples: match (spp, samples_per_frame) {
                    (Some(s), _) => Some(SampleBudget::PerPixel(s)),
                    (None, Some(n)) => Some(SampleBudget::PerFrame(n)),
                    (None, None) => None,
                },
                rays: rays_per_frame,
                seconds: seconds_per_frame,
            };
            let (budget, naming) = given.or_shot(&shot, Naming::Flags);
            let settings = render::frame_settings(&shot, 0.0, b.jnd);
            let (samples, rays, seconds) = budget.resolve(shot.resolution, &settings, naming)?;
            let shutter = shutter.unwrap_or(shot.frames.shutter);
            if !(0.0..=1.0).contains(&shutter) {
                bail!("--shutter {shutter}: expected a fraction in [0, 1]");
            }
            let job = render::RenderJob {
                shot: &shot,
                frames: frames.unwrap_or(0..shot.frames.count),
                samples,
                rays,
                seconds,
                shutter,
                jnd: b.jnd,
                until_invisible: !no_until_invisible && (until_invisible || b.until_invisible),
                carry_over: !no_carry_over && (carry_over || b.carry_over),
                mode,
                maps,
                out: &out,
                seed,
                restart,
                chunk,
                report,
                importance,
            };
            print!("{}", render::render(&job)?);
        }
        Command::Eval {
            action:
                EvalAction::Compare {
                    reference,
                    test,
                    shot,
                    frame,
                    mask,
                    ppd,
                    fps,
                    json,
                    maps,
                },
        } => {
            let mask = match (shot, mask) {
                (Some(s), _) => eval::Mask::Shot {
                    shot: Box::new(open(&s)?),
                    frame: frame.unwrap_or(0),
                },
                (None, Some(m)) => eval::Mask::Maps(m),
                (None, None) => eval::Mask::None,
            };
            print!(
                "{}",
                eval::compare(&eval::CompareJob {
                    reference,
                    test,
                    mask,
                    ppd,
                    fps,
                    json,
                    maps,
                })?
            );
        }
        Command::Eval {
            action:
                EvalAction::Sweep {
                    shot,
                    frame,
                    modes,
                    spp,
                    uniform_spp,
                    seconds,
                    uniform_seconds,
                    seeds,
                    reference_spp,
                    reference,
                    save_reference,
                    size,
                    out,
                },
        } => {
            for &s in spp.iter().chain(&uniform_spp) {
                check_spp(s)?;
            }
            if let Some(t) = seconds
                .iter()
                .chain(&uniform_seconds)
                .find(|&&t| !(t > 0.0 && t.is_finite()))
            {
                bail!("--seconds {t}: expected a positive number of seconds per frame");
            }
            let (unit, budgets, uniform_budgets) = if seconds.is_empty() {
                (sweep::BudgetUnit::Spp, spp, uniform_spp)
            } else {
                (sweep::BudgetUnit::Seconds, seconds, uniform_seconds)
            };
            if reference_spp == 0 {
                bail!("--reference-spp must be positive");
            }
            let mut shot = open(&shot)?;
            if let Some(size) = size {
                shot.resolution = size;
            }
            let frame = frame.unwrap_or(shot.frames.count / 2);
            let settings = render::frame_settings(&shot, shot.frames.shutter, shot.budget.jnd);
            let mut unique: Vec<attend_framework::Mode> = Vec::new();
            for m in modes.into_iter().map(attend_framework::Mode::from) {
                if !unique.contains(&m) {
                    unique.push(m);
                }
            }
            let job = sweep::SweepJob {
                shot: &shot,
                frame,
                modes: unique,
                budgets,
                unit,
                uniform_budgets,
                seeds,
                reference: match reference {
                    Some(path) => bench::Reference::File(path),
                    None => bench::Reference::Spp(reference_spp),
                },
                save_reference,
                settings,
                out,
                command: std::env::args().collect::<Vec<_>>().join(" "),
            };
            print!("{}", sweep::sweep(&job, &mut std::io::stderr())?);
        }
        Command::Cluster { action } => match action {
            ClusterAction::Slurm {
                shot: shot_path,
                out,
                frames,
                keyframe_every,
                chunk,
                partition,
                time,
                cpus_per_task,
                mem,
                max_parallel,
                submit,
                render_args,
            } => {
                let shot = load_shot(&shot_path)?;
                let frames = frames.unwrap_or(0..shot.frames.count);
                render::check_frames(&frames, &shot)?;
                // Every chunk's command must parse as `attend render` would parse it.
                cluster::check_render_args(&render_args)?;
                let probe = [
                    "attend", "render", "SHOT", "--frames", "0..1", "--out", "OUT", "--chunk",
                ]
                .into_iter()
                .map(String::from)
                .chain(render_args.iter().cloned());
                if let Err(e) = Cli::try_parse_from(probe) {
                    let text = e.to_string();
                    bail!(
                        "the render options after --: {}",
                        text.lines()
                            .next()
                            .unwrap_or(&text)
                            .trim_start_matches("error: ")
                    );
                }
                let (mut plan, _) = cluster::plan(&cluster::SlurmRequest {
                    shot: shot_path,
                    frames,
                    keyframe_every: keyframe_every.or(shot.budget.keyframe_every),
                    out,
                    chunk,
                    partition,
                    time,
                    cpus_per_task,
                    mem,
                    max_parallel,
                    render_args,
                })?;
                let script = plan.out.join(cluster::CLUSTER_DIR).join(cluster::SCRIPT);
                println!(
                    "wrote {} ({} tasks of up to {} frames, frames {}..{})",
                    script.display(),
                    plan.chunks.len(),
                    plan.chunks.iter().map(|[a, b]| b - a).max().unwrap_or(0),
                    plan.chunks[0][0],
                    plan.chunks[plan.chunks.len() - 1][1]
                );
                if submit {
                    let id = cluster::submit(&mut plan, None)?;
                    println!(
                        "submitted job {id}; `attend cluster status {}` follows it",
                        plan.out.display()
                    );
                } else {
                    println!(
                        "submit it with:\n  sbatch {}\n(or run this again with --submit, which records the job id for `attend cluster status`)",
                        script.display()
                    );
                }
            }
            ClusterAction::Status { out, resubmit } => {
                let mut plan = cluster::Plan::read(&out)?;
                let chunks = cluster::status(&plan)?;
                print!("{}", cluster::describe(&plan, &chunks));
                let again = cluster::to_resubmit(&chunks);
                if resubmit && !again.is_empty() {
                    let list: Vec<String> = again.iter().map(|i| i.to_string()).collect();
                    let id = cluster::submit(&mut plan, Some(&list.join(",")))?;
                    println!("resubmitted chunks {} as job {id}", list.join(","));
                }
            }
            ClusterAction::Collect { out } => {
                let plan = cluster::Plan::read(&out)?;
                print!("{}", cluster::collect(&plan)?);
            }
        },
        Command::Experiment { action } => match action {
            ExperimentAction::Prepare { study, out } => {
                print!("{}", experiment::prepare(&study, &out)?)
            }
            ExperimentAction::Serve { dir, bind } => experiment::serve(&dir, bind)?,
            ExperimentAction::Analyze { dir, format, chart } => {
                print!("{}", experiment::analyze(&dir, format, chart)?)
            }
            ExperimentAction::Export { dir } => print!("{}", experiment::export(&dir)?),
        },
        Command::Bench {
            which,
            shot,
            frame,
            spp,
            reference_spp,
            reference,
            save_reference,
            seeds,
            size,
            seconds_per_frame,
            frames,
            skip,
            sampler,
        } => {
            if which == BenchArg::FrameTime {
                if !skip.is_empty() {
                    bail!("--skip is speedup's: frame-time measures one mode");
                }
                let mut shot = match shot {
                    Some(f) => open(&f)?,
                    None => demo_shot(),
                };
                if let Some(s) = sampler {
                    shot.sampler = s.into();
                }
                let job = bench::FrameTimeJob {
                    shot: &shot,
                    frames: frames.unwrap_or(0..12.min(shot.frames.count)),
                    seconds: seconds_per_frame.unwrap_or(1.0),
                };
                print!("{}", bench::frame_time(&job)?);
                return Ok(());
            }
            if seconds_per_frame.is_some() {
                bail!(
                    "--seconds-per-frame is frame-time's: speedup compares frames at sample budgets (--spp)"
                );
            }
            for &s in spp.iter() {
                check_spp(s)?;
            }
            if reference_spp == 0 {
                bail!("--reference-spp must be positive");
            }
            let mut shot = match shot {
                Some(f) => open(&f)?,
                None => demo_shot(),
            };
            if let Some(size) = size {
                shot.resolution = size;
            }
            if let Some(s) = sampler {
                shot.sampler = s.into();
            }
            let frames = match (frame, frames) {
                (_, Some(frames)) => frames,
                (Some(f), None) => f..f.saturating_add(1),
                (None, None) => shot.frames.count / 2..shot.frames.count / 2 + 1,
            };
            let settings = render::frame_settings(&shot, shot.frames.shutter, shot.budget.jnd);
            let job = bench::SpeedupJob {
                shot: &shot,
                frames,
                budgets: spp,
                reference: match reference {
                    Some(path) => bench::Reference::File(path),
                    None => bench::Reference::Spp(reference_spp),
                },
                save_reference,
                seeds,
                settings,
                adaptive: !skip.contains(&SkipArg::Adaptive),
                no_reuse: !skip.contains(&SkipArg::NoReuse),
            };
            bench::speedup(&job, &mut std::io::stdout())?;
        }
        Command::Demo {
            out,
            spp,
            frames,
            restart,
        } => {
            let start = Instant::now();
            let shot = demo_shot();
            let frames = frames.unwrap_or(0..shot.frames.count);
            render::check_frames(&frames, &shot)?;
            std::fs::create_dir_all(&out)
                .with_context(|| format!("cannot create output folder {}", out.display()))?;
            let summary = info::describe(&shot);
            output::write_atomic(&out.join("scene.txt"), summary.as_bytes())?;
            print!("{}", info::brief(&shot));
            render_preview(
                &shot,
                shot.frames.start,
                shot.resolution,
                &out.join("preview.png"),
            )?;
            let pixels = shot.resolution[0] as u64 * shot.resolution[1] as u64;
            let job = render::RenderJob {
                shot: &shot,
                frames,
                samples: spp as u64 * pixels,
                rays: None,
                seconds: None,
                shutter: shot.frames.shutter,
                jnd: shot.budget.jnd,
                until_invisible: false,
                carry_over: false,
                mode: attend_framework::Mode::Task,
                maps: true,
                out: &out,
                seed: 0,
                restart,
                chunk: false,
                report: true,
                importance: None,
            };
            print!("\n{}", render::render(&job)?);
            println!(
                "frames: {0}/frame_NNNN.exr (linear) and .png; maps (task, objects, depth, motion, error, EC, spp, IBR): {0}/maps/; statistics: {0}/stats.jsonl; scene summary: {0}/scene.txt; all of it to look at: {0}/report.html ({1:.1} s in all)",
                out.display(),
                start.elapsed().as_secs_f64()
            );
        }
    }
    Ok(())
}
