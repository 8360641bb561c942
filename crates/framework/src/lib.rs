//! The perceptual rendering framework of attend: the paper's Figure 9 (Cater, Chalmers &
//! Ward 2003; `../shared/SPEC.md` §1–§8), talking to any renderer through the small
//! [`Renderer`] trait.
//!
//! [`render_frame`] reads as the figure: entity ranking → object, depth and motion maps →
//! task map → sparse first-order render → error estimate → reuse better pixels of the
//! previous frame (IBR) → refine the most conspicuous pixels (error-conspicuity map from
//! Daly's CSF) until the frame's budget is spent or no error is visible → fill unsampled
//! pixels → motion blur.
//!
//! Three [`Mode`]s share one renderer, one error estimate and one scheduler and differ
//! only in what they rank pixels by, so comparing them measures the model: `uniform`
//! (equal samples per pixel, the paper's baseline), `adaptive` (error-driven and
//! task-blind) and `task` (the paper's framework).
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

pub mod attention;
pub mod blur;
pub mod estimate;
pub(crate) mod fill;
mod frame;
pub mod ibr;
pub mod maps;
pub mod noise;
mod paper;
mod pilot;
mod renderer;
pub(crate) mod schedule;

use attend_perception::{Accuracy, EcMap, EcParams, Viewing};

pub use attention::{Attention, Combine, ImportanceError, PixelImportance};
pub use estimate::{Prior, Samples};
pub use ibr::Previous;
pub use maps::Maps;
pub use renderer::{NO_OBJECT, Primary, Quality, Renderer, Request, Shaded};
pub use schedule::{FirstOrderDensity, Priority};

/// Share of the image re-sorted and refined per round after the first full pass
/// (SPEC §6: re-sort after every W·H/8 samples and continue with the top 1/8).
pub const REFINE_FRACTION: usize = 8;

/// Average samples per pixel a frame never exceeds, whatever its budget says: the cap on
/// "until invisible" without another limit.
pub const MAX_SAMPLES_PER_PIXEL: u64 = 1 << 16;

/// Samples each first-order pixel takes: the pilot from which the default estimator
/// learns each region's noise (two samples give each pilot pixel a variance).
pub const PILOT_SAMPLES: u32 = 2;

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

/// How refinement chooses pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Mode {
    /// The paper's framework: the pixels whose error is most conspicuous to a viewer
    /// doing the task first (task map, CSF, eye tracking; eccentricity from the task
    /// objects with the default model).
    #[default]
    Task,
    /// Error-driven and task-blind: each sample goes where it removes the most squared
    /// error relative to the adaptation luminance (what a display shows).
    Adaptive,
    /// Equal samples per pixel, no reuse of the previous frame: plain rendering, the
    /// paper's baseline (the same in expectation as a still at the same samples per
    /// pixel).
    Uniform,
}

/// Which error estimate drives refinement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Estimator {
    /// Noise learnt from the pilot (the first-order samples), never from a pixel's own
    /// samples, and judged against the adaptation luminance ([`noise`]): unbiased.
    #[default]
    Pilot,
    /// The paper's literal estimate: each pixel's σ/μ from its own samples and the
    /// quadtree EC map pooled over them (SPEC §3, §5). Biased (see [`noise`]).
    Paper,
}

/// β of the task mode's pooling of visible error over the frame, Σ EC^β: probability
/// summation, whose exponent detection experiments put at 3.5–4 (Quick 1974; Robson &
/// Graham 1981; Watson 1979). β = 2 would give the samples of a mean-square objective
/// (Neyman allocation), β → ∞ the paper's ranking by EC level.
pub const POOLING_EXPONENT: f64 = 4.0;

/// Share of plain rendering's samples a pixel that the task and adaptive modes' equal
/// passes first bring every pixel to ([`FrameSettings::equal_share`]; at most this share
/// of the budget, and a pixel reused from the previous frame counts what its estimate is
/// worth). The rest of the frame then keeps at least this share of plain rendering's
/// samples whatever the task asks, which bounds what the periphery loses: measured with
/// FovVideoVDP (foveated, fixating the task object), 0.8 keeps animations of the demo
/// and the conference shot within 0.25 JOD of plain rendering at 4 and 16 spp, and single
/// frames of the conference room; a single demo frame at 4 spp falls 0.30 below, and
/// 0.75 puts its 16-spp frame 0.28 below (BENCHMARKS.md). 0 lets the model spend
/// everything after the paper's first full pass.
pub const EQUAL_SHARE: f64 = 0.8;

/// Spatial frequency at which [`FrameSettings::equal_falloff`] reads the eccentricity
/// fall-off, as a share of the display's pixels per degree: ½, the Nyquist frequency of
/// the display, where uncorrelated pixel noise has the most of its contrast.
pub const EQUAL_FALLOFF_FREQUENCY: f64 = 0.5;

/// How the default estimator ranks pixels by their error (task and adaptive modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Ranking {
    /// By how much one more sample reduces the frame's pooled visible error — Σ EC^β in
    /// task mode ([`FrameSettings::pooling`]), the sum of squared relative noise in
    /// adaptive mode: samples go where they remove the most, so a pixel's share grows
    /// with its weight (task importance, sensitivity, noise) to the power 2β/(β + 2), and
    /// a region's pixels share alike.
    #[default]
    Gain,
    /// By the error conspicuity itself, highest first (the paper's SPEC §6): refinement
    /// evens the EC out, so a pixel's share grows with the square of its weight and
    /// regions of low EC starve.
    Level,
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
    /// What refinement ranks by.
    pub mode: Mode,
    /// The error estimate.
    pub estimator: Estimator,
    /// How the default estimator ranks pixels (the paper's estimator ranks by level).
    pub ranking: Ranking,
    /// β of [`Ranking::Gain`]'s pooling in task mode (≥ 1).
    pub pooling: f64,
    /// Share of plain rendering's samples the equal passes bring every pixel to before
    /// the model ranks (0..1; see [`EQUAL_SHARE`]).
    pub equal_share: f64,
    /// Task mode: the equal passes' share falls with eccentricity from where the viewer
    /// looks, as the model's sensitivity does at the frequency of pixel noise
    /// ([`EQUAL_FALLOFF_FREQUENCY`]); off, every pixel is brought to the same share.
    pub equal_falloff: bool,
    /// First-order pattern.
    pub first_order: FirstOrderDensity,
    /// Samples per first-order pixel (at least 2 for the pilot estimator).
    pub pilot_samples: u32,
    /// Viewing conditions (pixels per degree).
    pub viewing: Viewing,
    /// EC-map parameters (fps, CSF …); its `shutter` also sets the motion blur.
    pub ec: EcParams,
    /// How image-based reuse judges an old estimate.
    pub reuse_check: ibr::ReuseCheck,
    /// Weight of bottom-up saliency (the spectral residual of the first-order image) in
    /// task mode's importance map, 0..1 ([`attention`]); 0 leaves the task map as it is.
    pub saliency_weight: f32,
}

impl Default for FrameSettings {
    fn default() -> Self {
        Self {
            samples: 0,
            rays: None,
            seconds: None,
            until_invisible: false,
            mode: Mode::Task,
            estimator: Estimator::Pilot,
            ranking: Ranking::Gain,
            pooling: POOLING_EXPONENT,
            equal_share: EQUAL_SHARE,
            equal_falloff: false,
            first_order: FirstOrderDensity::default(),
            pilot_samples: PILOT_SAMPLES,
            viewing: Viewing::paper(640),
            ec: EcParams::default(),
            reuse_check: ibr::ReuseCheck::Pooled,
            saliency_weight: 0.0,
        }
    }
}

impl FrameSettings {
    /// The paper's model exactly (SPEC §3–§6): its estimate from each pixel's own samples,
    /// ranking by EC level, no equal passes, the paper's CSF tracking and no
    /// eccentricity; one first-order sample a pixel; SPEC §4's reuse check.
    pub fn paper() -> Self {
        Self {
            estimator: Estimator::Paper,
            ranking: Ranking::Level,
            equal_share: 0.0,
            pilot_samples: 1,
            ec: EcParams::paper(),
            reuse_check: ibr::ReuseCheck::Paper,
            ..Self::default()
        }
    }

    /// The most samples the first-order pass of a `width`×`height` frame takes (its
    /// pattern's pixels times the pilot's samples; background pixels stop after one). A
    /// sample or ray budget below it leaves most of the frame unsampled, black after the
    /// fill: callers should refuse it.
    pub fn first_order_samples(&self, width: usize, height: usize) -> u64 {
        let pixels = (0..height)
            .map(|y| {
                (0..width)
                    .filter(|&x| self.first_order.contains(x, y))
                    .count() as u64
            })
            .sum::<u64>();
        let passes = match self.estimator {
            Estimator::Pilot => self.pilot_samples.max(1) as u64,
            Estimator::Paper => 1,
        };
        pixels * passes
    }
}

/// Why a frame stopped refining.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// The sample budget was spent.
    Samples,
    /// The ray budget was spent.
    Rays,
    /// The time budget was spent.
    Time,
    /// No error was conspicuous any more.
    Invisible,
    /// Nothing was left to refine (every pixel exact).
    Exhausted,
}

impl Stop {
    /// The reason as one word (statistics, progress lines).
    pub fn name(self) -> &'static str {
        match self {
            Self::Samples => "samples",
            Self::Rays => "rays",
            Self::Time => "time",
            Self::Invisible => "invisible",
            Self::Exhausted => "exhausted",
        }
    }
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
    /// Largest EC of the last EC map.
    pub ec_max: f32,
    /// Mean EC of the last EC map.
    pub ec_mean: f64,
    /// Why refinement stopped.
    pub stop: Stop,
    /// Refinement rounds after the first full pass (each re-estimates, re-sorts and
    /// refines up to W·H/8 pixels).
    pub rounds: u32,
    /// Share of pixels that took their estimate from the previous frame (IBR).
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
    /// Which pixels took their estimate from the previous frame (the IBR mask).
    pub reused: Vec<bool>,
    /// Statistics.
    pub stats: FrameStats,
}

impl Frame {
    /// What the next frame's image-based reuse needs of this one.
    pub fn into_previous(self) -> ibr::Previous {
        ibr::Previous::new(self.maps, self.samples, self.accuracy)
    }
}

/// How far a frame has got, reported before every refinement round and once the frame
/// is ready (for progress bars).
#[derive(Clone, Copy, Debug)]
pub struct Progress<'a> {
    /// Samples taken so far.
    pub samples: u64,
    /// The frame's sample limit.
    pub budget: u64,
    /// Refinement rounds done (the first full pass counts as round 1).
    pub round: u32,
    /// The current error conspicuity per pixel (empty before the paper estimator's
    /// first estimate).
    pub ec: &'a [f32],
}

impl Progress<'_> {
    /// The largest EC (a pass over the map: only a listener that shows it pays for it).
    pub fn ec_max(&self) -> f32 {
        self.ec.iter().copied().fold(0.0, f32::max)
    }
}

/// Renders one frame as Figure 9: `importance` is the entity ranking (task importance
/// per object id, ids beyond it count as 1).
pub fn render_frame(
    renderer: &dyn Renderer,
    importance: &[f32],
    settings: &FrameSettings,
    previous: Option<&ibr::Previous>,
) -> Frame {
    render_frame_with_progress(
        renderer,
        &Attention::objects(importance),
        settings,
        previous,
        &|_| {},
    )
}

/// [`render_frame`] attending to `attention` (the entity ranking, and importance per
/// pixel from outside the task file), calling `progress` before every refinement round
/// and once the frame is ready.
pub fn render_frame_with_progress(
    renderer: &dyn Renderer,
    attention: &Attention<'_>,
    settings: &FrameSettings,
    previous: Option<&ibr::Previous>,
    progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Frame {
    // On a worker thread of the pool: the frame's many parallel passes are then handed to
    // the other workers directly, not sent from outside the pool and waited for.
    rayon::scope(|_| {
        // Entity ranking → object, depth and motion maps → task map.
        let mapped = frame::FrameState::maps(renderer, attention, settings);
        // Sparse first-order render → error estimate.
        // Bottom-up saliency of the first-order image into the task map, if asked.
        let mut f = mapped.first_order().with_saliency().estimate();
        // Image-based reuse of the previous frame's better pixels.
        if let Some(previous) = previous {
            f.reuse(previous);
        }
        // Every pixel sampled once, then the most conspicuous refined until the frame is
        // ready: error estimate → error conspicuity → order → refine, round after round.
        f.first_full_pass();
        f.equal_passes();
        while f.refine_round(progress) {}
        // Fill unsampled pixels, motion blur.
        f.finish()
    })
}
