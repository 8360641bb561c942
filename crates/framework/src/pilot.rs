//! The default estimator: the noise model of [`crate::noise`] (from the pilot, never from
//! a pixel's own samples) and the per-pixel EC curves of
//! [`attend_perception::Visibility`]. A pixel's error, EC and rank depend only on its
//! own sample count and on what is fixed for the frame, so after a batch only the
//! pixels it sampled are re-evaluated — no neighbours, no quadtree to re-pool.

use attend_perception::{
    Accuracy, EcMap, EcParams, Eccentricity, Fixation, Pursuit, Viewing, Visibility,
    VisibilityInputs,
};

use crate::estimate::Samples;
use crate::ibr::Reuse;
use crate::maps::Maps;
use crate::noise::NoiseModel;
use crate::renderer::NO_OBJECT;
use crate::schedule::{FirstOrderDensity, Priority};
use crate::{Mode, Ranking};

/// Most samples a reused estimate is taken to be worth (a still pixel refined frame after
/// frame would otherwise grow without bound; its error is degraded every frame anyway).
pub const MAX_PRIOR_WEIGHT: f32 = 65536.0;

/// Most samples a pixel takes in one refinement round (see [`Pilot::runs`]).
pub const MAX_RUN: u32 = 64;

/// Rows per parallel task when re-evaluating a batch's pixels.
const BAND_ROWS: usize = 8;

/// A pixel's evaluation, from its sample count and what is fixed for the frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Eval {
    /// First refinement key, descending.
    primary: f32,
    /// Second refinement key, descending.
    secondary: f32,
    /// Relative noise of the estimate (∞: no sample yet; 0: exact).
    x: f32,
    /// Error conspicuity.
    ec: f32,
}

/// What stays the same all frame long.
struct Model {
    mode: Mode,
    ranking: Ranking,
    /// β of the task mode's pooling.
    pooling: f32,
    /// β where it is a whole number (up to 16).
    pooling_int: Option<i32>,
    noise: NoiseModel,
    vis: Visibility,
    background: Vec<bool>,
    width: usize,
}

/// The default estimator's state for one frame.
pub(crate) struct Pilot {
    model: Model,
    /// First refinement key per pixel, descending (task: the EC² a sample removes, or the
    /// EC itself with [`Ranking::Level`]; adaptive: the squared error a sample removes, or
    /// the error; uniform: minus the sample count).
    primary: Vec<f32>,
    /// Second key per pixel, descending (task: how close the error is to visible;
    /// uniform: a fixed scatter).
    secondary: Vec<f32>,
    /// Relative noise per pixel.
    x: Vec<f32>,
    /// Error conspicuity per pixel.
    ec: Vec<f32>,
}

/// A fixed pseudo-random number in [0, 1) per pixel: uniform mode's tie-break, spreading
/// a fractional budget's extra samples evenly over the frame.
pub(crate) fn scatter(i: usize) -> f32 {
    let mut z = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
}

impl Pilot {
    /// The model of a frame whose first-order pass (`pattern`, the pilot) is in
    /// `samples`. Task mode sees the task map and the eccentricity from the task
    /// objects; the other modes see every pixel at importance 1, foveally.
    pub fn new(
        (mode, ranking, pooling): (Mode, Ranking, f64),
        samples: &Samples,
        maps: &Maps,
        pattern: FirstOrderDensity,
        viewing: Viewing,
        params: &EcParams,
        fixations: Option<&[[f32; 2]]>,
    ) -> Self {
        use rayon::prelude::*;
        let (w, h) = (maps.width, maps.height);
        let half = ((params.cell_deg * 0.5 * viewing.ppd).round() as usize).max(1);
        let noise = NoiseModel::estimate(samples, maps, pattern, half);
        let blind = vec![1.0; w * h];
        let task = mode == Mode::Task;
        let importance = if task { &maps.task } else { &blind };
        // The viewer looks where recorded gaze says, else at the nearest task object, and
        // follows what is there.
        let fixation = task
            .then(|| Fixation::of_viewer(fixations, &maps.task, w, h, viewing.ppd))
            .flatten();
        let pursuit: Option<Vec<[f32; 2]>> = fixation
            .as_ref()
            .filter(|_| params.tracking.pursuit == Pursuit::TaskObject)
            .map(|f| f.nearest.iter().map(|&j| maps.motion[j as usize]).collect());
        let inputs = VisibilityInputs {
            width: w,
            height: h,
            motion: &maps.motion,
            importance,
            eccentricity: fixation.as_ref().map(|f| &f.eccentricity_deg[..]),
            pursuit: pursuit.as_deref(),
        };
        let params = if task {
            *params
        } else {
            EcParams {
                eccentricity: Eccentricity::None,
                ..*params
            }
        };
        let vis =
            Visibility::new(&inputs, viewing, &params).expect("the maps match the frame's size");
        let model = Model {
            mode,
            ranking,
            pooling: pooling as f32,
            pooling_int: (pooling.fract() == 0.0 && pooling <= 16.0).then_some(pooling as i32),
            noise,
            vis,
            background: maps.object.iter().map(|&o| o == NO_OBJECT).collect(),
            width: w,
        };
        let evals: Vec<Eval> = (0..w * h)
            .into_par_iter()
            .map(|i| model.evaluate(samples, i))
            .collect();
        Self {
            model,
            primary: evals.iter().map(|e| e.primary).collect(),
            secondary: evals.iter().map(|e| e.secondary).collect(),
            x: evals.iter().map(|e| e.x).collect(),
            ec: evals.iter().map(|e| e.ec).collect(),
        }
    }

    /// Re-evaluates every pixel.
    pub fn update_all(&mut self, samples: &Samples) {
        use rayon::prelude::*;
        let model = &self.model;
        self.primary
            .par_iter_mut()
            .zip(self.secondary.par_iter_mut())
            .zip(self.x.par_iter_mut())
            .zip(self.ec.par_iter_mut())
            .enumerate()
            .for_each(|(i, (((primary, secondary), x), ec))| {
                let e = model.evaluate(samples, i);
                (*primary, *secondary, *x, *ec) = (e.primary, e.secondary, e.x, e.ec);
            });
    }

    /// Re-evaluates the pixels of `list` (in pixel order), whose samples changed.
    pub fn update(&mut self, samples: &Samples, list: &[usize]) {
        use rayon::prelude::*;
        debug_assert!(list.is_sorted());
        let band = BAND_ROWS * self.model.width.max(1);
        let model = &self.model;
        self.primary
            .par_chunks_mut(band)
            .zip(self.secondary.par_chunks_mut(band))
            .zip(self.x.par_chunks_mut(band))
            .zip(self.ec.par_chunks_mut(band))
            .enumerate()
            .for_each(|(b, (((primary, secondary), x), ec))| {
                let at = |p: usize| list.partition_point(|&i| i < p);
                for &i in &list[at(b * band)..at((b + 1) * band)] {
                    let e = model.evaluate(samples, i);
                    let j = i - b * band;
                    (primary[j], secondary[j], x[j], ec[j]) = (e.primary, e.secondary, e.x, e.ec);
                }
            });
    }

    /// A round's greedy allocation: the `most` samples, among those the pixels of `list`
    /// (a round's top pixels by first key, in pixel order) could take next, whose first
    /// keys are highest — each pixel's keys fall with its count (see [`Model::further`]),
    /// so a pixel takes its best few at once and a pixel whose next sample is worth less
    /// than another's third takes none. Returns the pixels that take samples (in pixel
    /// order) and how many each. Choosing samples, not pixels, keeps a small region
    /// whose error dominates from being held to one sample a round while the rest of the
    /// round's pixels, however little they gain, take one each (rounds of W·H/8 pixels
    /// would give a region of a share f of the frame at most 8f of the refinement).
    /// `None`: one each (uniform mode, which evens counts out anyway).
    pub fn runs(
        &self,
        samples: &Samples,
        list: &[usize],
        most: usize,
    ) -> Option<(Vec<usize>, Vec<u32>)> {
        use rayon::prelude::*;
        if self.model.mode == Mode::Uniform || list.is_empty() || most == 0 {
            return None;
        }
        // Further samples only count while above the lowest first key of the list: below
        // it, a pixel left out of the list would be worth more.
        let floor = list
            .iter()
            .map(|&i| self.primary[i])
            .fold(f32::INFINITY, f32::min);
        let further: Vec<(u32, f32)> = list
            .par_iter()
            .enumerate()
            .flat_map_iter(|(k, &i)| {
                // A pixel's further sample is taken only after the ones before it, so
                // it counts at no more than their keys: a key that rises with the count
                // (a gain growing as the error nears its threshold) would otherwise set
                // the cut above every key that can be taken, and take nothing.
                let mut chain = self.primary[i];
                self.model
                    .further(samples, i, floor, MAX_RUN - 1)
                    .map(move |key| {
                        chain = chain.min(key);
                        (k as u32, chain)
                    })
            })
            .collect();
        let mut runs = vec![0u32; list.len()];
        if list.len() + further.len() <= most {
            runs.iter_mut().for_each(|r| *r = 1);
            for &(k, _) in &further {
                runs[k as usize] += 1;
            }
        } else {
            // The `most`-th highest key; ties at it are taken in pixel order, each
            // pixel's in its own order (its keys fall), until `most` are taken.
            let mut all: Vec<f32> = list.iter().map(|&i| self.primary[i]).collect();
            all.extend(further.iter().map(|f| f.1));
            let cut = *all
                .select_nth_unstable_by(most - 1, |a, b| b.total_cmp(a))
                .1;
            let above = |key: f32| key.total_cmp(&cut).is_gt();
            let mut ties = most
                - list.iter().filter(|&&i| above(self.primary[i])).count()
                - further.iter().filter(|f| above(f.1)).count();
            let mut take = |key: f32| {
                if above(key) {
                    true
                } else if key.total_cmp(&cut).is_eq() && ties > 0 {
                    ties -= 1;
                    true
                } else {
                    false
                }
            };
            let mut next = 0;
            for (k, &i) in list.iter().enumerate() {
                if !take(self.primary[i]) {
                    while next < further.len() && further[next].0 as usize == k {
                        next += 1;
                    }
                    continue;
                }
                runs[k] = 1;
                while next < further.len() && further[next].0 as usize == k {
                    if take(further[next].1) {
                        runs[k] += 1;
                    }
                    next += 1;
                }
            }
        }
        let (pixels, runs): (Vec<usize>, Vec<u32>) = list
            .iter()
            .zip(runs)
            .filter(|&(_, r)| r > 0)
            .map(|(&i, r)| (i, r))
            .unzip();
        Some((pixels, runs))
    }

    /// The current accuracy of every pixel.
    pub fn accuracy(&self) -> Vec<Accuracy> {
        self.x
            .iter()
            .map(|&x| match x {
                0.0 => Accuracy::Exact,
                x if x.is_finite() => Accuracy::Estimated(x),
                _ => Accuracy::Unknown,
            })
            .collect()
    }

    /// Takes the reused estimates: each replaces its pixel's, worth as many samples as
    /// its degraded error says.
    pub fn reuse(&mut self, samples: &mut Samples, reuses: &[Reuse]) {
        for r in reuses {
            let worth = self.model.noise.worth(r.pixel, r.error);
            let weight = if worth.is_finite() {
                worth.clamp(f32::MIN_POSITIVE, MAX_PRIOR_WEIGHT)
            } else {
                1.0
            };
            samples.reuse(r.pixel, r.color, weight, false);
        }
        let list: Vec<usize> = reuses.iter().map(|r| r.pixel).collect();
        self.update(samples, &list);
    }

    /// The first key of each pixel (see [`Pilot::key`]).
    pub fn primary(&self) -> &[f32] {
        &self.primary
    }

    /// Pixel `i`'s refinement key: first key ↓, second key ↓, sample count ↑, pixel ↑.
    pub fn key(&self, samples: &Samples, i: usize) -> u128 {
        Priority {
            ec: self.primary[i],
            error: self.secondary[i],
            count: samples.count[i],
            pixel: i as u32,
        }
        .packed()
    }

    /// Error conspicuity per pixel.
    pub fn ec(&self) -> &[f32] {
        &self.ec
    }

    /// Whether pixel `i` is known exactly (the background once sampled, a noiseless
    /// object): refinement passes it over.
    pub fn is_exact(&self, i: usize) -> bool {
        self.x[i] == 0.0
    }

    /// The EC map (per-pixel EC and saliency).
    pub fn ec_map(&self) -> EcMap {
        let vis = &self.model.vis;
        EcMap::from_parts(
            vis.width(),
            vis.height(),
            self.ec.clone(),
            vis.saliency.clone(),
        )
    }
}

impl Model {
    /// x^β of the task mode's pooling (an integer power where β is whole: `powf` cost a
    /// tenth of a render's time).
    fn pool(&self, x: f32) -> f32 {
        match self.pooling_int {
            Some(b) => x.powi(b),
            None => x.powf(self.pooling),
        }
    }

    /// Pixel `i`'s evaluation, from its sample count alone.
    fn evaluate(&self, samples: &Samples, i: usize) -> Eval {
        let n = samples.worth(i);
        let x = if self.background[i] {
            if n > 0.0 { 0.0 } else { f32::INFINITY }
        } else {
            self.noise.relative(i, n)
        };
        let (primary, secondary) = self.keys(i, n);
        Eval {
            primary,
            secondary,
            x,
            ec: self.vis.ec(i, self.ranked(i, n)),
        }
    }

    /// The relative noise pixel `i` is ranked by with `n` samples: a pixel without any is
    /// filled from its neighbours, about as good as one sample, and ranked as such.
    fn ranked(&self, i: usize, n: f32) -> f32 {
        if self.background[i] {
            0.0
        } else {
            self.noise.relative(i, n.max(1.0))
        }
    }

    /// Pixel `i`'s two refinement keys with `n` samples. Where the first would be 0 (an
    /// error below threshold), it is −1/(1 + second) instead: below every positive one
    /// and still ordered by the second, so that pixels rarely tie on the first key — the
    /// selection then reads it alone (see [`crate::schedule::top_pixels`]).
    fn keys(&self, i: usize, n: f32) -> (f32, f32) {
        let (first, second) = self.raw_keys(i, n);
        if first > 0.0 || self.mode == Mode::Uniform {
            (first, second)
        } else {
            (-1.0 / (1.0 + second.max(0.0)), second)
        }
    }

    fn raw_keys(&self, i: usize, n: f32) -> (f32, f32) {
        let bg = self.background[i];
        let (now, next) = (n.max(1.0), n.max(1.0) + 1.0);
        match (self.mode, self.ranking) {
            (Mode::Task, Ranking::Level) => {
                let x = self.ranked(i, n);
                (self.vis.ec(i, x), self.vis.visibility(i, x))
            }
            (Mode::Task, Ranking::Gain) => {
                // What one more sample removes of Σ f(x)^β.
                let (a, b) = (self.ranked(i, n), self.ranked(i, next));
                let gain = |f: &dyn Fn(f32) -> f32| self.pool(f(a)) - self.pool(f(b));
                (
                    gain(&|x| self.vis.ec(i, x)),
                    gain(&|x| self.vis.visibility(i, x)),
                )
            }
            // Greedy relMSE minimisation: the error against the pixel's own value.
            (Mode::Adaptive, _) if bg => (0.0, 0.0),
            (Mode::Adaptive, Ranking::Level) => (self.noise.relative_to_value(i, now), 0.0),
            (Mode::Adaptive, Ranking::Gain) => {
                let (a, b) = (
                    self.noise.relative_to_value(i, now),
                    self.noise.relative_to_value(i, next),
                );
                (a * a - b * b, 0.0)
            }
            // (Counts are whole in uniform mode, which reuses nothing: the scatter breaks
            // their ties and keeps them apart.)
            (Mode::Uniform, _) => (-n - 1.0 + 0.5 * scatter(i), scatter(i)),
        }
    }

    /// The first keys of pixel `i`'s further samples while they stay above `floor`: at
    /// most `cap`, descending. (Keys fall with the count, so the greedy allocation of a
    /// round reads them in order.)
    fn further(
        &self,
        samples: &Samples,
        i: usize,
        floor: f32,
        cap: u32,
    ) -> impl Iterator<Item = f32> + '_ {
        let n = samples.worth(i);
        (1..=cap)
            .map(move |j| self.keys(i, n + j as f32).0)
            .take_while(move |&k| k > floor)
    }
}
