//! One frame in progress: the state Figure 9's boxes hand each other, and the boxes as
//! methods. The stages come in a fixed order, so the first ones are types of their own
//! ([`Mapped`] → [`FirstOrder`] → [`FrameState`]): a frame cannot be refined before it
//! has its maps, its first-order samples and its estimates.

use std::time::{Duration, Instant};

use attend_perception::{Accuracy, EcMap, Fixation, PixelMask};

use crate::estimate::{Run, Samples};
use crate::maps::Maps;
use crate::paper::Paper;
use crate::pilot::Pilot;
use crate::renderer::{Quality, Renderer, Request, Shaded};
use crate::{
    Attention, EQUAL_FALLOFF_FREQUENCY, Estimator, Frame, FrameSettings, FrameStats,
    MAX_SAMPLES_PER_PIXEL, Mode, Progress, REFINE_FRACTION, STAGES, Stop, attention, blur, fill,
    ibr, schedule,
};

/// The stages a frame's time is booked to, in the order of [`STAGES`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    Maps,
    FirstOrder,
    Ibr,
    Error,
    Ec,
    Ordering,
    Refinement,
    Filtering,
}

/// Books the time between two laps to a stage.
struct Clock {
    seconds: [f64; STAGES.len()],
    last: Instant,
}

impl Clock {
    fn new() -> Self {
        Self {
            seconds: [0.0; STAGES.len()],
            last: Instant::now(),
        }
    }

    /// Books the time since the last lap to `stage`.
    fn lap(&mut self, stage: Stage) {
        let now = Instant::now();
        self.seconds[stage as usize] += (now - self.last).as_secs_f64();
        self.last = now;
    }
}

/// What a frame may still spend.
struct Budget {
    limit: u64,
    used: u64,
    ray_limit: Option<u64>,
    rays: u64,
    started: Instant,
    deadline: Option<Instant>,
    /// The limit reached, once one is.
    spent: Option<Stop>,
}

impl Budget {
    fn new(settings: &FrameSettings, pixels: usize) -> Self {
        Self {
            limit: settings.samples.min(pixels as u64 * MAX_SAMPLES_PER_PIXEL),
            used: 0,
            ray_limit: settings.rays,
            rays: 0,
            started: Instant::now(),
            deadline: settings
                .seconds
                .map(|s| Instant::now() + Duration::from_secs_f64(s)),
            spent: None,
        }
    }

    /// Whether the budget can run out inside a list of `len` samples — then the list
    /// must be shaded in rank order; else any order gives the same frame.
    fn may_end_within(&mut self, len: usize) -> bool {
        self.ray_limit.is_some() || self.left() < len as u64
    }

    /// How many samples may still go into the equal passes that spend the first `share` of
    /// the budget (`None`: no more): exactly as many as keep the samples within that share
    /// of their limit; for a ray or time limit, any number while less than that share of
    /// it is spent (a pass may then overrun the share, never the budget).
    fn equal_passes_allow(&mut self, share: f64, explicit_samples: bool) -> Option<u64> {
        if self.left() == 0 {
            return None;
        }
        let within = |used: f64, limit: f64| used < share * limit;
        if let Some(d) = self.deadline
            && !within(
                self.started.elapsed().as_secs_f64(),
                (d - self.started).as_secs_f64(),
            )
        {
            return None;
        }
        if let Some(r) = self.ray_limit
            && !within(self.rays as f64, r as f64)
        {
            return None;
        }
        if !explicit_samples {
            return Some(u64::MAX);
        }
        let allowed = (share * self.limit as f64).floor() as u64;
        (allowed > self.used).then(|| allowed - self.used)
    }

    /// Samples that may still be taken (0 once any limit is reached).
    fn left(&mut self) -> u64 {
        if self.spent.is_none() && self.deadline.is_some_and(|d| Instant::now() >= d) {
            self.spent = Some(Stop::Time);
        }
        if self.spent.is_none() && self.used >= self.limit {
            self.spent = Some(Stop::Samples);
        }
        if self.spent.is_some() {
            0
        } else {
            self.limit - self.used
        }
    }
}

/// Samples shaded and not yet added, with the rays each cost: kept from one batch to the
/// next, so a round's batch lands in memory already mapped.
#[derive(Default)]
struct Pending {
    batch: Vec<(usize, [f32; 3])>,
    rays: Vec<u32>,
    /// The batch as the renderer is asked for it, and what it answered.
    requests: Vec<Request>,
    shaded: Vec<Shaded>,
}

/// Shades one sample for each pixel of `pixels` (each at most once) the budget allows, at
/// quality `q`, into `out.batch` — the first ones of `pixels`, cut where the ray budget
/// would be exceeded, so the result is the same whatever thread shaded what.
fn shade(
    r: &dyn Renderer,
    s: &Samples,
    budget: &mut Budget,
    pixels: &[usize],
    q: Quality,
    out: &mut Pending,
) {
    use rayon::prelude::*;
    let w = r.size()[0] as usize;
    let take = pixels.len().min(budget.left() as usize);
    let Pending {
        batch,
        rays,
        requests,
        shaded,
    } = out;
    pixels[..take]
        .par_iter()
        .map(|&i| Request {
            x: (i % w) as u32,
            y: (i / w) as u32,
            index: s.count[i],
        })
        .collect_into_vec(requests);
    shaded.clear();
    shaded.resize(take, Shaded::default());
    r.shade_batch(requests, q, shaded);
    pixels[..take]
        .par_iter()
        .zip(shaded.par_iter())
        .map(|(&i, sh)| ((i, sh.color), sh.rays))
        .unzip_into_vecs(batch, rays);
    let mut kept = batch.len();
    let spent: u64 = match budget.ray_limit {
        None => rays.par_iter().map(|&n| n as u64).sum(),
        Some(limit) => {
            let mut spent = 0u64;
            for (k, &n) in rays.iter().enumerate() {
                if budget.rays + spent + n as u64 > limit {
                    budget.spent = Some(Stop::Rays);
                    kept = k;
                    break;
                }
                spent += n as u64;
            }
            spent
        }
    };
    batch.truncate(kept);
    budget.rays += spent;
    budget.used += kept as u64;
}

/// Samples a refinement round of the default estimator takes, in batches (W·H/8 each):
/// its keys depend on counts alone, so fewer, larger rounds choose the same samples for
/// less ranking work. (Under a time budget, checked between rounds, a round is one
/// batch.)
const ROUND_SAMPLES: usize = 2;

/// Shades runs of samples — pixel `list[k]` takes `runs[k]` consecutive samples — at
/// full quality: for a round the budget covers whole, with no ray limit (the caller
/// checks), so every run is kept.
fn shade_runs(
    r: &dyn Renderer,
    s: &Samples,
    budget: &mut Budget,
    list: &[usize],
    runs: &[u32],
) -> Vec<Run> {
    use rayon::prelude::*;
    let w = r.size()[0] as usize;
    // One list for the renderer: run k's samples at starts[k]..starts[k + 1].
    let mut starts = Vec::with_capacity(list.len() + 1);
    starts.push(0usize);
    for &k in runs {
        starts.push(starts[starts.len() - 1] + k as usize);
    }
    let requests: Vec<Request> = list
        .par_iter()
        .zip(runs)
        .flat_map_iter(|(&i, &k)| {
            let (x, y, first) = ((i % w) as u32, (i / w) as u32, s.count[i]);
            (0..k).map(move |j| Request {
                x,
                y,
                index: first + j,
            })
        })
        .collect();
    let mut shaded = vec![Shaded::default(); requests.len()];
    r.shade_batch(&requests, Quality::Full, &mut shaded);
    let done: Vec<Run> = list
        .par_iter()
        .enumerate()
        .map(|(n, &i)| {
            let mut run = Run {
                pixel: i,
                samples: runs[n],
                ..Run::default()
            };
            for sh in &shaded[starts[n]..starts[n + 1]] {
                for c in 0..3 {
                    run.sum[c] += sh.color[c];
                    run.sum_sq[c] += sh.color[c] * sh.color[c];
                }
            }
            run
        })
        .collect();
    budget.used += requests.len() as u64;
    budget.rays += shaded.par_iter().map(|sh| sh.rays as u64).sum::<u64>();
    done
}

/// The error estimates, whichever estimator keeps them.
enum Estimates {
    Pilot(Box<Pilot>),
    Paper(Box<Paper>),
}

impl Estimates {
    /// Brings the estimates and the EC map up to date with the samples (the paper's
    /// estimator; the pilot's are kept up to date as samples are added).
    fn evaluate(&mut self, samples: &Samples, maps: &Maps, clock: &mut Clock) {
        if let Self::Paper(p) = self {
            clock.lap(Stage::Error);
            p.evaluate(samples, maps);
            clock.lap(Stage::Ec);
        }
    }

    /// Adds a shaded batch (each pixel at most once), noting the refined pixels.
    fn add(
        &mut self,
        samples: &mut Samples,
        w: usize,
        batch: &mut [(usize, [f32; 3])],
        in_pixel_order: bool,
        refined: &mut PixelMask,
    ) {
        match self {
            Self::Pilot(p) => {
                samples.add_batch(w, batch, in_pixel_order);
                let pixels: Vec<usize> = batch.iter().map(|b| b.0).collect();
                for &i in &pixels {
                    refined.insert(i);
                }
                p.update(samples, &pixels);
            }
            Self::Paper(p) => p.add(samples, w, batch, in_pixel_order, refined),
        }
    }

    /// [`Self::add`] for a batch in pixel order whose ranking is not read before the next
    /// [`Self::rerank`] (the pilot estimator then re-evaluates every pixel once).
    fn add_unranked(
        &mut self,
        samples: &mut Samples,
        w: usize,
        batch: &mut [(usize, [f32; 3])],
        refined: &mut PixelMask,
    ) {
        match self {
            Self::Pilot(_) => {
                samples.add_batch(w, batch, true);
                for &(i, _) in batch.iter() {
                    refined.insert(i);
                }
            }
            Self::Paper(p) => p.add(samples, w, batch, true, refined),
        }
    }

    /// Brings the pilot estimator's ranking up to date with every pixel's samples.
    fn rerank(&mut self, samples: &Samples) {
        if let Self::Pilot(p) = self {
            p.update_all(samples);
        }
    }

    /// Per-pixel error conspicuity (empty before the paper estimator's first estimate).
    fn ec(&self) -> &[f32] {
        match self {
            Self::Pilot(p) => p.ec(),
            Self::Paper(p) => &p.ec_map().ec,
        }
    }

    /// The first key of each pixel, where it is the EC-like prefix of [`Self::key`].
    fn primary(&self) -> Option<&[f32]> {
        match self {
            Self::Pilot(p) => Some(p.primary()),
            Self::Paper(p) => p.primary(),
        }
    }

    fn key(&self, samples: &Samples, i: usize) -> u128 {
        match self {
            Self::Pilot(p) => p.key(samples, i),
            Self::Paper(p) => p.key(samples, i),
        }
    }

    fn is_exact(&self, i: usize) -> bool {
        match self {
            Self::Pilot(p) => p.is_exact(i),
            Self::Paper(p) => p.accuracy()[i] == Accuracy::Exact,
        }
    }

    fn into_results(self) -> (Vec<Accuracy>, EcMap) {
        match self {
            Self::Pilot(p) => (p.accuracy(), p.ec_map()),
            Self::Paper(p) => (p.accuracy().to_vec(), p.ec_map().clone()),
        }
    }
}

/// A frame with its maps (object, depth and motion maps; the task map).
pub(crate) struct Mapped<'a> {
    renderer: &'a dyn Renderer,
    settings: &'a FrameSettings,
    maps: Maps,
    /// Where the viewer is known to look, if given ([`Attention::fixations`]).
    fixations: Option<Vec<[f32; 2]>>,
    clock: Clock,
}

/// A frame with its first-order samples.
pub(crate) struct FirstOrder<'a> {
    mapped: Mapped<'a>,
    samples: Samples,
    budget: Budget,
    pending: Pending,
}

/// A frame being refined.
pub(crate) struct FrameState<'a> {
    renderer: &'a dyn Renderer,
    settings: &'a FrameSettings,
    maps: Maps,
    samples: Samples,
    estimates: Estimates,
    budget: Budget,
    clock: Clock,
    pending: Pending,
    /// Pixels that took a refinement sample.
    refined: PixelMask,
    /// Pixels that took the previous frame's estimate.
    reused: Vec<bool>,
    /// Refinement rounds done (the first full pass is the first).
    round: u32,
    stop: Option<Stop>,
    /// The pixels refinement rounds choose from: those not exact (fixed once every pixel
    /// has a sample).
    candidates: Option<PixelMask>,
    pool: schedule::Pool,
    /// Per pixel, the share of the equal passes' level it is brought to
    /// ([`FrameSettings::equal_falloff`]; `None`: all of it).
    equal_falloff: Option<Vec<f32>>,
}

impl FrameState<'_> {
    /// Entity ranking → object, depth and motion maps → task map, with importance from
    /// outside the task file applied. Task-blind modes see importance 1 everywhere.
    pub fn maps<'a>(
        renderer: &'a dyn Renderer,
        attention: &Attention<'_>,
        settings: &'a FrameSettings,
    ) -> Mapped<'a> {
        let mut clock = Clock::new();
        let task = settings.mode == Mode::Task;
        let ranking = if task { attention.objects } else { &[] };
        let mut maps = Maps::build(renderer, ranking);
        if let (true, Some(outside)) = (task, attention.pixels) {
            let map = outside.importance(&maps);
            attention::apply(&mut maps.task, &map, attention.combine);
        }
        clock.lap(Stage::Maps);
        Mapped {
            renderer,
            settings,
            maps,
            fixations: attention.fixations.map(<[_]>::to_vec),
            clock,
        }
    }
}

impl<'a> Mapped<'a> {
    /// The sparse first-order render: each first-order pixel's first samples (the
    /// pilot: [`FrameSettings::pilot_samples`] of them for the pilot estimator, one for
    /// the paper's).
    pub fn first_order(mut self) -> FirstOrder<'a> {
        let s = self.settings;
        let (w, n) = (self.maps.width, self.maps.width * self.maps.height);
        let mut samples = Samples::new(n);
        let mut budget = Budget::new(s, n);
        let mut pending = Pending::default();
        let mut first: Vec<usize> = (0..n)
            .filter(|&i| s.first_order.contains(i % w, i / w))
            .collect();
        let passes = match s.estimator {
            Estimator::Pilot => s.pilot_samples.max(1),
            Estimator::Paper => 1,
        };
        for pass in 0..passes {
            if pass == 1 {
                // The background is exact after one sample.
                first.retain(|&i| self.maps.object[i] != crate::NO_OBJECT);
            }
            shade(
                self.renderer,
                &samples,
                &mut budget,
                &first,
                Quality::First,
                &mut pending,
            );
            samples.add_batch(w, &mut pending.batch, true);
        }
        self.clock.lap(Stage::FirstOrder);
        FirstOrder {
            mapped: self,
            samples,
            budget,
            pending,
        }
    }
}

impl<'a> FirstOrder<'a> {
    /// Bottom-up saliency of the first-order image blended into the task map (task mode,
    /// [`FrameSettings::saliency_weight`] above 0), booked to the maps' stage.
    pub fn with_saliency(mut self) -> Self {
        let s = self.mapped.settings;
        if s.mode != Mode::Task || s.saliency_weight <= 0.0 {
            return self;
        }
        let maps = &mut self.mapped.maps;
        let samples = &self.samples;
        let luminance: Vec<f32> = (0..samples.count.len())
            .map(|i| match samples.count[i] {
                0 => 0.0,
                c => attend_perception::ec::luminance(samples.sum[i]) as f32 / c as f32,
            })
            .collect();
        let known: Vec<bool> = samples.count.iter().map(|&c| c > 0).collect();
        let saliency =
            attend_perception::spectral::saliency_map(&luminance, &known, maps.width, maps.height);
        attention::blend_saliency(&mut maps.task, &saliency, s.saliency_weight);
        self.mapped.clock.lap(Stage::Maps);
        self
    }

    /// The error estimate: the pilot's noise model and the EC curves (the paper's
    /// estimator estimates when it first ranks).
    pub fn estimate(self) -> FrameState<'a> {
        let Mapped {
            renderer,
            settings,
            maps,
            fixations,
            mut clock,
        } = self.mapped;
        let task = settings.mode == Mode::Task;
        let estimates = match settings.estimator {
            Estimator::Paper if settings.mode != Mode::Uniform => Estimates::Paper(Box::new(
                Paper::new(task, &self.samples, &maps, settings.viewing, &settings.ec),
            )),
            _ => Estimates::Pilot(Box::new(Pilot::new(
                (settings.mode, settings.ranking, settings.pooling),
                &self.samples,
                &maps,
                settings.first_order,
                settings.viewing,
                &settings.ec,
                fixations.as_deref(),
            ))),
        };
        let (w, h) = (maps.width, maps.height);
        let ppd = settings.viewing.ppd;
        let equal_falloff = (task && settings.equal_falloff)
            .then(|| Fixation::of_viewer(fixations.as_deref(), &maps.task, w, h, ppd))
            .flatten()
            .map(|f| {
                let rho = EQUAL_FALLOFF_FREQUENCY * ppd;
                let ecc = settings.ec.eccentricity;
                f.eccentricity_deg
                    .iter()
                    .map(|&e| ecc.factor(rho, e as f64) as f32)
                    .collect()
            });
        clock.lap(Stage::Error);
        FrameState {
            renderer,
            settings,
            samples: self.samples,
            estimates,
            budget: self.budget,
            clock,
            pending: self.pending,
            refined: PixelMask::new(w, h),
            reused: vec![false; w * h],
            round: 0,
            stop: None,
            candidates: None,
            pool: schedule::Pool::default(),
            equal_falloff,
            maps,
        }
    }
}

impl FrameState<'_> {
    /// Image-based reuse (SPEC §4): pixels whose surface point the previous frame saw
    /// more accurately take its estimate. Not in uniform mode, the plain baseline.
    pub fn reuse(&mut self, previous: &ibr::Previous) {
        if self.settings.mode == Mode::Uniform {
            return;
        }
        self.clock.lap(Stage::Error);
        let judged = match &self.estimates {
            Estimates::Pilot(p) => p.accuracy(),
            Estimates::Paper(p) => p.errors_before_reuse(&self.samples, &self.maps),
        };
        let reuses = ibr::reuse(
            previous,
            &self.maps,
            &self.samples,
            &judged,
            self.settings.reuse_check,
        );
        match &mut self.estimates {
            Estimates::Pilot(p) => p.reuse(&mut self.samples, &reuses),
            Estimates::Paper(p) => p.reuse(&mut self.samples, &reuses),
        }
        for r in &reuses {
            self.reused[r.pixel] = true;
        }
        self.clock.lap(Stage::Ibr);
    }

    /// Shades `pixels` (in rank order, or in pixel order where the budget covers them
    /// all) at full quality and adds them.
    fn refine(&mut self, pixels: &[usize], in_pixel_order: bool) {
        self.clock.lap(Stage::Ordering);
        shade(
            self.renderer,
            &self.samples,
            &mut self.budget,
            pixels,
            Quality::Full,
            &mut self.pending,
        );
        self.clock.lap(Stage::Refinement);
        let w = self.maps.width;
        self.estimates.add(
            &mut self.samples,
            w,
            &mut self.pending.batch,
            in_pixel_order,
            &mut self.refined,
        );
        self.clock.lap(Stage::Error);
    }

    /// [`Self::refine`] with several samples per pixel (`list` in pixel order).
    fn refine_runs(&mut self, list: &[usize], runs: &[u32]) {
        self.clock.lap(Stage::Ordering);
        let shaded = shade_runs(self.renderer, &self.samples, &mut self.budget, list, runs);
        self.clock.lap(Stage::Refinement);
        self.samples.add_runs(self.maps.width, &shaded);
        for &i in list {
            self.refined.insert(i);
        }
        if let Estimates::Pilot(p) = &mut self.estimates {
            p.update(&self.samples, list);
        }
        self.clock.lap(Stage::Error);
    }

    fn report(&self, progress: &(dyn Fn(Progress<'_>) + Sync)) {
        progress(Progress {
            samples: self.budget.used,
            budget: self.settings.samples,
            round: self.round,
            ec: self.estimates.ec(),
        });
    }

    /// Whether refinement may go on: budget left and, with the invisible-error stop,
    /// some error conspicuous. Sets the reason to stop otherwise.
    fn may_go_on(&mut self) -> bool {
        if self.budget.left() == 0 {
            self.stop = self.budget.spent;
            return false;
        }
        if self.settings.until_invisible && !self.estimates.ec().iter().any(|&e| e > 0.0) {
            self.stop = Some(Stop::Invisible);
            return false;
        }
        true
    }

    /// The first full pass (SPEC §6): one sample for every pixel without an estimate —
    /// in rank order only where the budget may end within it (else the order cannot
    /// change the frame).
    pub fn first_full_pass(&mut self) {
        let n = self.samples.count.len();
        let mut pixels: Vec<usize> = (0..n).filter(|&i| !self.samples.is_sampled(i)).collect();
        let ranked = self.settings.until_invisible || self.budget.may_end_within(pixels.len());
        if ranked {
            self.estimates
                .evaluate(&self.samples, &self.maps, &mut self.clock);
            if !self.may_go_on() {
                return;
            }
            let (e, s) = (&self.estimates, &self.samples);
            pixels = schedule::in_rank_order(&pixels, |i| e.key(s, i));
        }
        self.refine(&pixels, !ranked);
        self.round = 1;
    }

    /// The equal passes (task and adaptive modes): while less than
    /// [`FrameSettings::equal_share`] of the budget is spent, every pixel not yet exact
    /// with the fewest samples gets one more (at most as many as the share allows, chosen
    /// by a fixed scatter), as plain rendering would — the paper's first full pass carried
    /// on, so that the rest of the frame keeps that share of its plain quality whatever
    /// the task asks. Under a sample budget they stop as soon as every such pixel's
    /// estimate is worth that share of plain rendering's samples a pixel: a pixel reused
    /// from the previous frame counts what its prior is worth, so over an animation the
    /// samples reuse makes unneeded go where the task is. With
    /// [`FrameSettings::equal_falloff`] each pixel's share falls with its eccentricity.
    /// Not with the invisible-error stop, which must be free to stop.
    pub fn equal_passes(&mut self) {
        let s = self.settings;
        if s.mode == Mode::Uniform || s.until_invisible || s.equal_share <= 0.0 {
            return;
        }
        let n = self.samples.count.len();
        let explicit = s.samples < n as u64 * MAX_SAMPLES_PER_PIXEL;
        // The worth every open pixel is brought to: the share of what plain rendering
        // gives a pixel.
        let level = s.equal_share * s.samples as f64 / n.max(1) as f64;
        use rayon::prelude::*;
        while let Some(allowed) = self.budget.equal_passes_allow(s.equal_share, explicit) {
            // (The paper's estimator says which pixels are exact once it has estimated.)
            self.estimates
                .evaluate(&self.samples, &self.maps, &mut self.clock);
            let (samples, estimates) = (&self.samples, &self.estimates);
            let falloff = self.equal_falloff.as_deref();
            // With the fall-off a pixel is done at its own share of the level.
            let open = |i: usize| {
                !estimates.is_exact(i)
                    && falloff.is_none_or(|f| f64::from(samples.worth(i)) < level * f64::from(f[i]))
            };
            let Some(least) = (0..n)
                .into_par_iter()
                .filter(|&i| open(i))
                .map(|i| samples.worth(i))
                .min_by(f32::total_cmp)
            else {
                break;
            };
            if explicit && f64::from(least) >= level {
                break;
            }
            let mut list: Vec<usize> = (0..n)
                .into_par_iter()
                .filter(|&i| open(i) && samples.worth(i) < least + 1.0)
                .collect();
            if list.len() as u64 > allowed {
                let mut keyed: Vec<(u32, usize)> = list
                    .par_iter()
                    .map(|&i| (crate::pilot::scatter(i).to_bits(), i))
                    .collect();
                keyed.select_nth_unstable(allowed as usize);
                list = keyed[..allowed as usize].iter().map(|k| k.1).collect();
                list.par_sort_unstable();
            }
            self.clock.lap(Stage::Ordering);
            shade(
                self.renderer,
                &self.samples,
                &mut self.budget,
                &list,
                Quality::Full,
                &mut self.pending,
            );
            self.clock.lap(Stage::Refinement);
            let w = self.maps.width;
            self.estimates.add_unranked(
                &mut self.samples,
                w,
                &mut self.pending.batch,
                &mut self.refined,
            );
            self.clock.lap(Stage::Error);
        }
        // The rounds rank by the counts the passes left.
        self.estimates.rerank(&self.samples);
        self.clock.lap(Stage::Error);
    }

    /// One refinement round (SPEC §6): re-estimate, re-sort, refine the top 1/8 of the
    /// pixels. Returns whether the frame may go on.
    pub fn refine_round(&mut self, progress: &(dyn Fn(Progress<'_>) + Sync)) -> bool {
        if self.stop.is_some() {
            return false;
        }
        self.estimates
            .evaluate(&self.samples, &self.maps, &mut self.clock);
        self.report(progress);
        if !self.may_go_on() {
            return false;
        }
        let (w, h) = (self.maps.width, self.maps.height);
        let n = w * h;
        let batch = (n / REFINE_FRACTION).max(1);
        let exact = self.budget.may_end_within(batch);
        let e = &self.estimates;
        // Every pixel has an estimate once rounds begin and the background is exact once
        // sampled, so the candidates stay the same all rounds long.
        let candidates = self
            .candidates
            .get_or_insert_with(|| PixelMask::from_fn(w, h, |i| !e.is_exact(i)));
        let s = &self.samples;
        let key = |i: usize| e.key(s, i);
        let list = schedule::top_pixels(batch, e.primary(), candidates, key, &mut self.pool);
        if list.is_empty() {
            self.stop = Some(Stop::Exhausted);
            return false;
        }
        // The pilot estimator knows each pixel's keys at any count, so a round takes the
        // best samples of up to twice the batch (keys depend on counts alone: a larger
        // round ranks the same samples, in half the rounds), several a pixel where they
        // are worth it — exactly what is left where a sample budget ends within the
        // round. (A ray budget, which a sample may overrun, refines in rank order one
        // sample at a time.)
        let batches = if self.budget.deadline.is_some() {
            1
        } else {
            ROUND_SAMPLES
        };
        let room = match self.budget.ray_limit {
            None => Some((batches * batch).min(self.budget.left() as usize)),
            Some(_) => None,
        };
        let runs = match (&self.estimates, room) {
            (Estimates::Pilot(p), Some(room)) => p.runs(&self.samples, &list, room),
            _ => None,
        };
        let before = self.budget.used;
        match runs {
            Some((pixels, runs)) => self.refine_runs(&pixels, &runs),
            None if exact => {
                let e = &self.estimates;
                let s = &self.samples;
                let ranked = schedule::in_rank_order(&list, |i| e.key(s, i));
                self.refine(&ranked, false)
            }
            None => self.refine(&list, true),
        }
        self.round += 1;
        self.pool.recycle(list);
        if self.budget.used == before {
            // A round that takes no sample would be followed by the same round forever —
            // unless a limit was reached since the round began (a deadline passing while
            // it chose its samples), which is then why the frame stops.
            if self.budget.left() > 0 {
                self.stop = Some(Stop::Exhausted);
            } else {
                self.stop = self.budget.spent;
            }
            return false;
        }
        true
    }

    /// Fills the unsampled pixels and applies the motion blur: the finished frame.
    pub fn finish(mut self) -> Frame {
        self.clock.lap(Stage::Error);
        let s = self.settings;
        let pixels = fill::fill(&self.samples, &self.maps, s.first_order.spacing());
        let pixels = blur::motion_blur(&pixels, &self.maps, s.ec.shutter as f32);
        self.clock.lap(Stage::Filtering);
        let n = self.samples.count.len().max(1) as f64;
        let (accuracy, ec) = self.estimates.into_results();
        let stats = FrameStats {
            samples: self.budget.used,
            rays: self.budget.rays,
            refined_share: self.refined.len() as f64 / n,
            reused_share: self.reused.iter().filter(|&&r| r).count() as f64 / n,
            ec_max: ec.max(),
            ec_mean: ec.mean(),
            stop: self.stop.unwrap_or(Stop::Samples),
            rounds: self.round.saturating_sub(1),
            seconds: self.clock.seconds,
        };
        Frame {
            pixels,
            maps: self.maps,
            samples: self.samples,
            accuracy,
            ec,
            reused: self.reused,
            stats,
        }
    }
}
