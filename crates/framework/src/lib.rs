//! The perceptual rendering framework of attend: the paper's Figure 9 (Cater, Chalmers &
//! Ward 2003; `../shared/SPEC.md` §1–§8), talking to any renderer through the small
//! [`Renderer`] trait.
//!
//! [`render_frame`] reads as the figure: entity ranking → object, depth and motion maps →
//! task map → sparse first-order render → error estimate → reuse better pixels of the
//! previous frame (IBR) → refine the most conspicuous pixels (error-conspicuity map from
//! Daly's CSF) until the frame's budget is spent or no error is visible → fill unsampled
//! pixels.
//!
//! ```
//! use attend_framework::{FrameSettings, Primary, Quality, Renderer, Shaded, render_frame};
//!
//! /// A grey wall (object 0) with noise of known size.
//! struct Wall;
//! impl Renderer for Wall {
//!     fn size(&self) -> [u32; 2] { [32, 24] }
//!     fn primary(&self, _x: u32, _y: u32) -> Primary {
//!         Primary { object: 0, depth: 1.0, motion: None, previous_depth: None }
//!     }
//!     fn shade(&self, x: u32, y: u32, k: u32, _q: Quality) -> Shaded {
//!         let noise = if (x + y + k) % 2 == 0 { 0.1 } else { -0.1 };
//!         Shaded { color: [0.5 + noise; 3], rays: 1 }
//!     }
//! }
//!
//! let settings = FrameSettings { samples: 32 * 24 * 2, ..FrameSettings::default() };
//! let frame = render_frame(&Wall, &[1.0], &settings, None);
//! assert_eq!(frame.stats.samples, 32 * 24 * 2);
//! assert!((frame.pixels[0][0] - 0.5).abs() <= 0.1);
//! ```
#![deny(missing_docs)]

pub mod awake;
pub mod blur;
pub mod estimate;
pub mod fill;
pub mod ibr;
pub mod maps;
mod renderer;
pub mod schedule;

use std::time::Instant;

use attend_perception::{
    Accuracy, EcMap, EcParams, FrameBuffers, PixelMask, Viewing, ec_map_into, ec_map_update,
};

pub use estimate::Samples;
pub use ibr::Previous;
pub use maps::Maps;
pub use renderer::{NO_OBJECT, Primary, Quality, Renderer, Shaded};
pub use schedule::{FirstOrderDensity, Priority};

/// Share of the image re-sorted and refined per round after the first full pass
/// (SPEC §6: re-sort after every W·H/8 samples and continue with the top 1/8).
pub const REFINE_FRACTION: usize = 8;

/// Average samples per pixel a frame never exceeds, whatever its budget says: the cap on
/// "until invisible" without another limit.
pub const MAX_SAMPLES_PER_PIXEL: u64 = 1 << 16;

/// The stages a frame's time is reported in (SPEC §8), in the order of Figure 9.
pub const STAGES: [&str; 8] = [
    "maps",
    "first_order",
    "ibr",
    "error_map",
    "ec_map",
    "ordering",
    "refinement",
    "filtering",
];
const STAGE_MAPS: usize = 0;
const STAGE_FIRST_ORDER: usize = 1;
const STAGE_IBR: usize = 2;
const STAGE_ERROR: usize = 3;
const STAGE_EC: usize = 4;
const STAGE_ORDER: usize = 5;
const STAGE_REFINE: usize = 6;
const STAGE_FILL: usize = 7;

/// How refinement chooses pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Mode {
    /// The paper's framework: task map and CSF (error conspicuity) first.
    #[default]
    Task,
    /// The honest baseline: the same renderer and budget, every pixel equally important,
    /// refinement by relative error alone.
    Uniform,
}

/// Per-frame settings. A frame stops refining at the first limit it reaches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSettings {
    /// Most samples per frame, first order included (deterministic).
    pub samples: u64,
    /// Most rays per frame (deterministic: never exceeded).
    pub rays: Option<u64>,
    /// Wall-clock seconds per frame, checked between batches of at most W·H/8 samples,
    /// so a frame overruns by at most one batch (for interactive use; not deterministic).
    pub seconds: Option<f64>,
    /// Stop early once no error is conspicuous anywhere (EC map all zero).
    pub until_invisible: bool,
    /// Task or uniform refinement.
    pub mode: Mode,
    /// First-order pattern.
    pub first_order: FirstOrderDensity,
    /// Viewing conditions (pixels per degree).
    pub viewing: Viewing,
    /// EC-map parameters (fps, CSF …); its `shutter` also sets the motion blur.
    pub ec: EcParams,
}

impl Default for FrameSettings {
    fn default() -> Self {
        Self {
            samples: 0,
            rays: None,
            seconds: None,
            until_invisible: false,
            mode: Mode::Task,
            first_order: FirstOrderDensity::default(),
            viewing: Viewing::paper(640),
            ec: EcParams::default(),
        }
    }
}

/// Why a frame stopped refining.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// The sample, ray or time budget was spent.
    Budget,
    /// No error was conspicuous any more.
    Invisible,
}

/// What a frame cost and where its time went.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameStats {
    /// Samples taken.
    pub samples: u64,
    /// Rays those samples cost.
    pub rays: u64,
    /// Share of pixels that received at least one refinement sample.
    pub refined_share: f64,
    /// Largest and mean EC of the last EC map.
    pub ec_max: f32,
    /// Mean EC of the last EC map.
    pub ec_mean: f64,
    /// Why refinement stopped.
    pub stop: Stop,
    /// Refinement rounds after the first full pass (each re-estimates, re-sorts and
    /// refines up to W·H/8 pixels).
    pub rounds: u32,
    /// Share of pixels that took a sample from the previous frame (IBR).
    pub reused_share: f64,
    /// Seconds per stage, named by [`STAGES`].
    pub seconds: [f64; STAGES.len()],
}

/// A finished frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Linear RGB per pixel.
    pub pixels: Vec<[f32; 3]>,
    /// The per-frame maps.
    pub maps: Maps,
    /// The per-pixel sums.
    pub samples: Samples,
    /// The last relative-error estimate.
    pub accuracy: Vec<Accuracy>,
    /// The last EC map.
    pub ec: EcMap,
    /// Which pixels took a sample from the previous frame (the IBR mask).
    pub reused: Vec<bool>,
    /// Statistics.
    pub stats: FrameStats,
}

struct Budget {
    limit: u64,
    used: u64,
    ray_limit: Option<u64>,
    rays: u64,
    deadline: Option<Instant>,
    /// Set once a limit other than the sample count has been reached.
    spent: bool,
}

impl Budget {
    /// Whether the budget can run out inside a list of `len` samples — then the list
    /// must be shaded in rank order; else any order gives the same frame.
    fn may_end_within(&self, len: usize) -> bool {
        self.ray_limit.is_some() || (self.left() as usize) < len
    }

    /// Samples that may still be taken (0 once any limit is reached).
    fn left(&self) -> u64 {
        if self.spent || self.deadline.is_some_and(|d| Instant::now() >= d) {
            0
        } else {
            self.limit.saturating_sub(self.used)
        }
    }
}

/// Samples shaded and not yet added, with the rays each cost: kept from one batch to
/// the next, so that a round's batch lands in memory already mapped (fresh pages, faulted
/// in by both threads at once, made them queue for the kernel).
#[derive(Default)]
struct Pending {
    batch: Vec<(usize, [f32; 3])>,
    rays: Vec<u32>,
}

/// Adds the time since `clock` to stage `k` and restarts the clock.
fn lap(seconds: &mut [f64; STAGES.len()], k: usize, clock: &mut Instant) {
    seconds[k] += clock.elapsed().as_secs_f64();
    *clock = Instant::now();
}

/// Shades one sample for each pixel of `pixels` (each at most once) the budget allows
/// and adds them (see [`Samples::add_batch`] for `in_pixel_order` and `note`); returns the seconds spent
/// adding them (the bookkeeping after the shading) and how many were shaded: the first
/// ones of `pixels`. `out` holds the shaded samples until they are added.
fn shade_into(
    r: &dyn Renderer,
    s: &mut Samples,
    budget: &mut Budget,
    (pixels, in_pixel_order): (&[usize], bool),
    q: Quality,
    note: Option<estimate::Note<'_>>,
    out: &mut Pending,
) -> (f64, usize) {
    use rayon::prelude::*;
    let w = r.size()[0] as usize;
    let take = pixels.len().min(budget.left() as usize);
    let Pending { batch, rays } = out;
    pixels[..take]
        .par_iter()
        .map(|&i| {
            let sh = r.shade((i % w) as u32, (i / w) as u32, s.count[i], q);
            ((i, sh.color), sh.rays)
        })
        .unzip_into_vecs(batch, rays);
    let clock = Instant::now();
    // Samples are kept in list order until the ray budget would be exceeded, so the
    // result is the same whatever thread shaded what.
    let mut kept = batch.len();
    let mut spent = 0u64;
    match budget.ray_limit {
        // (In parallel: the counts lie in the caches of the threads that shaded them.)
        None => spent = rays.par_iter().map(|&n| n as u64).sum(),
        Some(limit) => {
            for (k, &n) in rays.iter().enumerate() {
                if budget.rays + spent + n as u64 > limit {
                    budget.spent = true;
                    kept = k;
                    break;
                }
                spent += n as u64;
            }
        }
    }
    batch.truncate(kept);
    budget.rays += spent;
    budget.used += kept as u64;
    s.add_batch(w, batch, in_pixel_order, note);
    (clock.elapsed().as_secs_f64(), kept)
}

impl Frame {
    /// What the next frame's image-based reuse needs of this one.
    pub fn into_previous(self) -> ibr::Previous {
        ibr::Previous {
            maps: self.maps,
            samples: self.samples,
            accuracy: self.accuracy,
        }
    }
}

/// How far a frame has got, reported after its first-order pass and after every
/// refinement round (for progress bars).
#[derive(Clone, Copy, Debug)]
pub struct Progress<'a> {
    /// Samples taken so far.
    pub samples: u64,
    /// The frame's sample limit.
    pub budget: u64,
    /// Refinement rounds done (the first full pass counts as round 1).
    pub round: u32,
    /// The latest EC map (its [`EcMap::max`] costs a pass: only a listener that shows it
    /// pays for it). After the first-order pass it is empty when the first full pass
    /// needs no estimates (see [`render_frame`]).
    pub ec: &'a EcMap,
}

/// Renders one frame as Figure 9: `importance` is the entity ranking (task importance
/// per object id, ids beyond it count as 1).
///
/// The first full pass gives every pixel without samples one; when the budget covers it
/// whole and the frame does not stop on invisibility, its order cannot matter, so no
/// estimate is made before it (the EC map of the first [`Progress`] is then empty).
pub fn render_frame(
    renderer: &dyn Renderer,
    importance: &[f32],
    settings: &FrameSettings,
    previous: Option<&ibr::Previous>,
) -> Frame {
    render_frame_with_progress(renderer, importance, settings, previous, &|_| {})
}

/// [`render_frame`], calling `progress` after the first-order pass and after every
/// refinement round.
pub fn render_frame_with_progress(
    renderer: &dyn Renderer,
    importance: &[f32],
    settings: &FrameSettings,
    previous: Option<&ibr::Previous>,
    progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Frame {
    // On a worker thread of the pool: the frame's many parallel passes are then handed to
    // the other workers directly, not sent from outside the pool and waited for.
    rayon::scope(|_| frame_on_worker(renderer, importance, settings, previous, progress))
}

fn frame_on_worker(
    renderer: &dyn Renderer,
    importance: &[f32],
    settings: &FrameSettings,
    previous: Option<&ibr::Previous>,
    progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Frame {
    let mut seconds = [0.0; STAGES.len()];
    let mut clock = Instant::now();
    // Entity ranking → object, depth and motion maps → task map.
    let ranking: Vec<f32> = match settings.mode {
        Mode::Task => importance.to_vec(),
        Mode::Uniform => Vec::new(),
    };
    let maps = Maps::build(renderer, &ranking);
    let (w, h) = (maps.width, maps.height);
    let n = w * h;
    lap(&mut seconds, STAGE_MAPS, &mut clock);
    // Sparse first-order render.
    let mut samples = Samples::new(n);
    let mut budget = Budget {
        limit: settings.samples.min(n as u64 * MAX_SAMPLES_PER_PIXEL),
        used: 0,
        ray_limit: settings.rays,
        rays: 0,
        deadline: settings
            .seconds
            .map(|s| Instant::now() + std::time::Duration::from_secs_f64(s)),
        spent: false,
    };
    let first: Vec<usize> = (0..n)
        .filter(|&i| settings.first_order.contains(i % w, i / w))
        .collect();
    let mut pending = Pending::default();
    shade_into(
        renderer,
        &mut samples,
        &mut budget,
        (&first, true),
        Quality::First,
        None,
        &mut pending,
    );
    lap(&mut seconds, STAGE_FIRST_ORDER, &mut clock);
    // Error estimate and error conspicuity.
    let mut accuracy = Vec::new();
    let mut ec = EcMap::new();
    let mut refined = PixelMask::new(w, h);
    let mut reused: Vec<Option<f32>> = vec![None; n];
    // The refinement order (SPEC §6). Without `top`: the first full pass, every pixel
    // without samples. With `top` (k, part, working memory): the first
    // k of the pixels of `part`. With `exact`, in that order; else (a batch the budget
    // lets be shaded in full, where the order cannot change the frame) in pixel order.
    let order = |samples: &Samples,
                 accuracy: &[Accuracy],
                 ec: &EcMap,
                 top: Option<(usize, &PixelMask, &mut schedule::Pool)>,
                 exact: bool|
     -> Vec<usize> {
        use rayon::prelude::*;
        let task = settings.mode == Mode::Task;
        let key = |i: usize| {
            let c = if task { ec.ec[i] } else { 0.0 };
            Priority::new(i, c, accuracy[i], samples.count[i]).packed()
        };
        let pixels = match top {
            None => (0..n)
                .into_par_iter()
                // (A pixel without samples is never exact.)
                .filter(|&i| samples.count[i] == 0)
                .collect(),
            Some((k, part, pool)) => {
                schedule::top_pixels(k, task.then_some(&ec.ec[..]), part, key, pool)
            }
        };
        if exact {
            schedule::in_rank_order(&pixels, key)
        } else {
            pixels
        }
    };
    // Image-based reuse: take better pixels from the previous frame.
    let mut reused_pixels = 0;
    if let Some(prev) = previous {
        clock = Instant::now();
        // IBR judges by estimates of the first-order samples alone: they predate the
        // pixels it reuses, so they are not the frame's.
        let mut judged = Vec::new();
        estimate::relative_errors(&samples, &maps, &reused, &mut judged);
        reused_pixels = ibr::reuse(prev, &maps, &mut samples, &judged, &mut reused);
        lap(&mut seconds, STAGE_IBR, &mut clock);
    }
    // `changes`: the pixels whose samples or error estimates may have changed since the
    // last evaluation (None: evaluate everything). Both the error estimate and the EC
    // map are then updated only there, with results equal to a full recomputation —
    // computed in full where there is none yet (the EC map's first update keeps its
    // trees for the next).
    let reused = &reused;
    let evaluate = |samples: &Samples,
                    accuracy: &mut Vec<Accuracy>,
                    ec: &mut EcMap,
                    seconds: &mut [f64; STAGES.len()],
                    changes: Option<&mut estimate::Changes>| {
        let t = Instant::now();
        match &changes {
            Some(c) if accuracy.len() == n => {
                estimate::update_errors(samples, &maps, reused, accuracy, c)
            }
            _ => estimate::relative_errors(samples, &maps, reused, accuracy),
        }
        seconds[STAGE_ERROR] += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let buffers = FrameBuffers {
            width: w,
            height: h,
            sum: &samples.sum,
            sum_sq: &samples.sum_sq,
            count: &samples.count,
            accuracy,
            motion: &maps.motion,
            importance: &maps.task,
        };
        let result = match changes {
            Some(c) => {
                let r = ec_map_update(&buffers, settings.viewing, &settings.ec, ec, c.pixels());
                c.clear();
                r
            }
            None => ec_map_into(&buffers, settings.viewing, &settings.ec, ec),
        };
        result.expect("the framework's buffers are consistent");
        seconds[STAGE_EC] += t.elapsed().as_secs_f64();
    };
    // The first full pass needs no estimates before it when the budget covers it whole
    // and no stop on invisibility asks for the map: it then shades every pixel without
    // samples (such a pixel is never exact), in any order. The estimates start after it.
    let whole_first_pass = !budget.may_end_within(n) && !settings.until_invisible;
    if !whole_first_pass {
        evaluate(&samples, &mut accuracy, &mut ec, &mut seconds, None);
    }
    clock = Instant::now();
    // One full-quality sample for each pixel of `list` the budget allows. The shading is
    // timed as refinement; adding the samples — with remembering which pixels were
    // refined, re-estimating those whose estimate rests on their own samples and marking
    // whose estimates the new samples may change — is timed with the error estimate.
    // Before any estimate (a whole first pass), the samples are only added and the
    // refined pixels remembered: the next estimate is a full one.
    let mut changes = estimate::Changes::new(&samples, w, h);
    let background = maps.background();
    let pending = &mut pending;
    let mut refine = |samples: &mut Samples,
                      accuracy: &mut [Accuracy],
                      budget: &mut Budget,
                      refined: &mut PixelMask,
                      changes: &mut estimate::Changes,
                      list: &[usize],
                      in_pixel_order: bool,
                      seconds: &mut [f64; STAGES.len()],
                      clock: &mut Instant| {
        let estimated = !accuracy.is_empty();
        let note = estimated.then_some(estimate::Note {
            background: &background,
            refined: &mut *refined,
            accuracy,
            changes: &mut *changes,
        });
        let (noting, shaded) = shade_into(
            renderer,
            samples,
            budget,
            (list, in_pixel_order),
            Quality::Full,
            note,
            pending,
        );
        lap(seconds, STAGE_REFINE, clock);
        seconds[STAGE_REFINE] -= noting;
        seconds[STAGE_ERROR] += noting;
        if estimated {
            changes.spread();
        } else {
            for &i in &list[..shaded] {
                refined.insert(i);
            }
            *changes = estimate::Changes::new(samples, w, h);
        }
        lap(seconds, STAGE_ERROR, clock);
    };
    let mut stop = Stop::Budget;
    let mut round = 0u32;
    let report = |samples: u64, round: u32, ec: &EcMap| {
        progress(Progress {
            samples,
            budget: settings.samples,
            round,
            ec,
        })
    };
    report(budget.used, round, &ec);
    // The first full pass: every pixel sampled once if the budget allows.
    if settings.until_invisible && ec.is_zero() {
        stop = Stop::Invisible;
    } else {
        let exact = budget.may_end_within(n);
        let list = order(&samples, &accuracy, &ec, None, exact);
        lap(&mut seconds, STAGE_ORDER, &mut clock);
        refine(
            &mut samples,
            &mut accuracy,
            &mut budget,
            &mut refined,
            &mut changes,
            &list,
            !exact,
            &mut seconds,
            &mut clock,
        );
        // Refinement rounds: re-estimate, re-sort, refine the top 1/8 — until the budget
        // is spent (the last estimate then describes the finished frame).
        let batch = (n / REFINE_FRACTION).max(1);
        // The pixels refinement rounds choose from: those not exact. Background pixels
        // are exact once sampled, and the first full pass has sampled every pixel when
        // rounds follow it, so the set stays the same all rounds long.
        let mut part: Option<PixelMask> = None;
        let mut pool = schedule::Pool::default();
        loop {
            evaluate(
                &samples,
                &mut accuracy,
                &mut ec,
                &mut seconds,
                Some(&mut changes),
            );
            round += 1;
            report(budget.used, round, &ec);
            clock = Instant::now();
            if budget.left() == 0 {
                break;
            }
            if settings.until_invisible && ec.is_zero() {
                stop = Stop::Invisible;
                break;
            }
            let exact = budget.may_end_within(batch);
            let not_exact = |i: usize| accuracy[i] != Accuracy::Exact;
            let part = part.get_or_insert_with(|| PixelMask::from_fn(w, h, not_exact));
            debug_assert_eq!(*part, PixelMask::from_fn(w, h, not_exact));
            let top = Some((batch, &*part, &mut pool));
            let list = order(&samples, &accuracy, &ec, top, exact);
            lap(&mut seconds, STAGE_ORDER, &mut clock);
            if list.is_empty() {
                break;
            }
            refine(
                &mut samples,
                &mut accuracy,
                &mut budget,
                &mut refined,
                &mut changes,
                &list,
                !exact,
                &mut seconds,
                &mut clock,
            );
            pool.recycle(list);
        }
    }
    clock = Instant::now();
    // Fill unsampled pixels.
    let pixels = fill::fill(&samples, &maps, settings.first_order.spacing());
    let pixels = blur::motion_blur(&pixels, &maps, settings.ec.shutter as f32);
    lap(&mut seconds, STAGE_FILL, &mut clock);
    let stats = FrameStats {
        samples: budget.used,
        rays: budget.rays,
        refined_share: refined.len() as f64 / n.max(1) as f64,
        reused_share: reused_pixels as f64 / n.max(1) as f64,
        ec_max: ec.max(),
        ec_mean: ec.mean(),
        stop,
        rounds: round.saturating_sub(1),
        seconds,
    };
    Frame {
        pixels,
        maps,
        samples,
        accuracy,
        ec,
        reused: reused.iter().map(Option::is_some).collect(),
        stats,
    }
}
