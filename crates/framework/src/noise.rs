//! The noise model of the default estimator: how noisy one sample of each pixel is and
//! what luminance the eye is adapted to there, estimated once a frame from the pilot —
//! the first-order pixels' samples — and never from the pixel's own samples.
//!
//! Why not from its own samples: choosing which pixels get more samples from those
//! same samples' values skews every mean. A pixel whose samples happen to be bright
//! looks accurate relative to its own mean and is left alone (too bright); one whose
//! samples happen to spread gets more (and regresses to the truth) while a calm one
//! keeps its luck (too dark). Measured on heavy-tailed noise, every estimate that reads
//! the pixel's own samples — even pooled over a 17×17 window — shifts the frame's mean
//! by a per cent or more. Here the decision for pixel p depends only on other pixels'
//! pilot samples, whose number is fixed in advance, so p's mean stays unbiased
//! (the test `adaptive_refinement_is_unbiased` checks it on heavy-tailed noise).
//!
//! * Per-sample noise σ(p): from the sample variances (largest channel) of up to
//!   [`NOISE_NEIGHBOURS`] nearest pilot pixels on p's object within half a cell (or
//!   [`MIN_NOISE_RADIUS`]), p itself left out: their mean with the largest
//!   [`WINSORISED_SHARE`] clamped to the largest of the rest, shrunk towards the frame's
//!   typical relative variance at p's adaptation luminance with the weight of
//!   [`NOISE_PRIOR_WEIGHT`] pilot pixels. A pixel outside the pilot takes the pool of
//!   its nearest pilot pixel on the object, that pixel included (its own samples are in
//!   no pool, so it may): an eighth of the pools to take. Path-traced noise is heavy-tailed: one pilot pixel that
//!   met a firefly would make the plain mean of every pixel around it many times its
//!   neighbours', refinement drawing discs of samples around it; the median is robust
//!   but 0 in dark regions where most paths find nothing, which would take their noise
//!   for none (measured on the demo: 15 % of the pixels left at one sample).
//! * Adaptation luminance L(p): the mean luminance of the pilot pixels within half a
//!   cell (1° for the 2° cell) of p, p left out, floored at the display's black level
//!   [`BLACK_LEVEL`] of a white at [`ADAPTATION_KEY`]'s inverse times the frame's mean.
//!   Noise is judged as contrast against it: what a display shows, not against the
//!   pixel's own value (which sends samples into the dark, where nothing shows).
//!
//! A pixel's estimate from n samples then has relative noise x = σ/(√n·L).

use attend_perception::ec::luminance;

use crate::estimate::Samples;
use crate::maps::Maps;
use crate::renderer::NO_OBJECT;
use crate::schedule::FirstOrderDensity;

/// Most pilot pixels pooled into a pixel's noise estimate. Path-traced noise is heavy-
/// tailed (a pilot pixel that met a firefly has a variance many times its
/// neighbours'), and refinement follows the estimate, so an estimate from few pilot
/// pixels spreads samples unevenly where the noise is even: measured on the demo, 8
/// pilot pixels left the task region with the error of a third of its samples. 32 pilot
/// pixels of 2 samples give 32 degrees of freedom (our choice).
pub const NOISE_NEIGHBOURS: usize = 32;
/// Share of the pooled pilot variances clamped to the largest of the rest before their
/// mean is taken (a winsorised mean; see [`NoiseModel`]): one pilot pixel in ten.
pub const WINSORISED_SHARE: f64 = 0.1;

/// Share of display white below which the adaptive mode weighs a pixel's relative error
/// as if its value were that: relMSE's ε = 0.01 for a white of 1 (the usual convention;
/// Rousselle et al. 2011 minimise the same error).
pub const RELATIVE_ERROR_FLOOR: f32 = 0.1;

/// Weight, in pilot pixels, of the prior that each pixel's pooled noise is shrunk
/// towards (empirical Bayes): the frame's typical relative variance times the pixel's
/// adaptation luminance squared. Where every pilot pixel within reach happened to
/// return the same value (a dark corner whose paths mostly find nothing), the pooled
/// variance is 0, which would take the pixel for noiseless and never refine it;
/// measured on the conference room, a fifth of the frame. The prior weighs as much as a
/// full pool (32 pilot pixels): a pool of 2-sample pilot pixels spreads far more than the
/// noise it estimates (the winner's curse). Measured with a weight of 2 on the conference
/// room at 4 spp: the pixels adaptive mode gave a fifth sample had only 1.64× the relMSE
/// of those it left at three, below the 1.67× that trade needs, and adaptive lost 2 % to
/// plain sampling; with 32 it gains 0.9 % there and 0.4 % on the demo, and the task mode
/// saves 6.2× instead of 5.7× (BENCHMARKS.md).
pub const NOISE_PRIOR_WEIGHT: f64 = 32.0;

/// Least reach (pixels) of the noise estimate; it reaches the adaptation window's half
/// width (1° for the 2° cell) where that is more: the 1-in-8 pattern has 32 pilot pixels
/// within about 9 pixels.
pub const MIN_NOISE_RADIUS: usize = 9;
/// Scene luminance of middle grey as a share of display white: the frame's mean
/// luminance is taken to be middle grey (Reinhard et al. 2002's key value 0.18).
pub const ADAPTATION_KEY: f64 = 0.18;
/// The display's black level as a share of its white: ambient light reflected by an
/// office monitor and its flare (our choice, 1 %: about what a 100 cd/m² LCD shows under
/// office lighting). Adaptation never falls below it.
pub const BLACK_LEVEL: f64 = 0.01;

/// Per-pixel noise and adaptation (see the module docs).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NoiseModel {
    /// Standard deviation of one sample (largest channel) per pixel; 0 where exact
    /// (the background) or noiseless.
    pub sigma: Vec<f32>,
    /// Adaptation luminance per pixel (> 0).
    pub adaptation: Vec<f32>,
    /// Luminance of the pixel's object around it (from the same pilot pixels as its
    /// noise, itself left out): what its value is expected to be.
    pub level: Vec<f32>,
    /// Display white: the frame's mean luminance over [`ADAPTATION_KEY`].
    pub white: f32,
}

/// The sample variance of a pixel's own samples, largest channel (needs 2 or more).
fn sample_variance(s: &Samples, i: usize) -> Option<f64> {
    let n = s.count[i];
    (n >= 2).then(|| {
        let n = n as f64;
        (0..3)
            .map(|c| {
                let (sum, sq) = (s.sum[i][c] as f64, s.sum_sq[i][c] as f64);
                ((sq - sum * sum / n) / (n - 1.0)).max(0.0)
            })
            .fold(0.0, f64::max)
    })
}

/// What a pilot pixel's neighbourhood pools: the winsorised means of its pilot pixels'
/// variances and luminances, and how many pilot pixels there were.
#[derive(Clone, Copy, Debug, Default)]
struct Pooled {
    variance: f64,
    level: f64,
    pilots: f64,
}

/// The pilot pattern's offsets within reach, nearest first, for each position of a
/// pixel within the pattern's period.
struct Reach {
    period: usize,
    /// Per class (x mod period, y mod period): (dx, dy) of pilot pixels within the
    /// radius, nearest first (ties by row, then column), the pixel itself left out.
    offsets: Vec<Vec<(i32, i32)>>,
}

impl Reach {
    fn new(pattern: FirstOrderDensity, radius: usize) -> Self {
        let period = pattern.period();
        let r = radius as i32;
        // Far from the origin, so that the pattern is tested at non-negative positions.
        let base = (period * 64) as i32;
        let offsets = (0..period * period)
            .map(|c| {
                let (cx, cy) = ((c % period) as i32, (c / period) as i32);
                let mut v: Vec<(i32, i32, i32)> = (-r..=r)
                    .flat_map(|dy| (-r..=r).map(move |dx| (dx * dx + dy * dy, dx, dy)))
                    .filter(|&(d2, dx, dy)| {
                        d2 > 0
                            && d2 <= r * r
                            && pattern
                                .contains((base + cx + dx) as usize, (base + cy + dy) as usize)
                    })
                    .collect();
                v.sort_by_key(|&(d2, dx, dy)| (d2, dy, dx));
                v.into_iter().map(|(_, dx, dy)| (dx, dy)).collect()
            })
            .collect();
        Self { period, offsets }
    }
}

impl NoiseModel {
    /// The model of a frame whose pilot — the `pattern`'s pixels — has been shaded into
    /// `samples`. `half_window` is the adaptation window's half width in pixels.
    pub fn estimate(
        samples: &Samples,
        maps: &Maps,
        pattern: FirstOrderDensity,
        half_window: usize,
    ) -> Self {
        use rayon::prelude::*;
        let (w, h) = (maps.width, maps.height);
        let n = w * h;
        if n == 0 {
            return Self::default();
        }
        let is_pilot = |i: usize| pattern.contains(i % w, i / w);
        let variance: Vec<Option<f64>> = (0..n)
            .into_par_iter()
            .map(|i| {
                (is_pilot(i) && maps.object[i] != NO_OBJECT)
                    .then(|| sample_variance(samples, i))
                    .flatten()
            })
            .collect();
        let (lum_sum, lum_n) = (0..n)
            .filter(|&i| is_pilot(i) && samples.count[i] > 0)
            .fold((0.0f64, 0u32), |(s, k), i| {
                (s + luminance(samples.mean(i)), k + 1)
            });
        let frame_mean_lum = if lum_n > 0 {
            lum_sum / lum_n as f64
        } else {
            0.0
        };
        let floor = (BLACK_LEVEL * frame_mean_lum / ADAPTATION_KEY).max(f64::MIN_POSITIVE);
        let adaptation = adaptation(samples, w, h, &is_pilot, half_window, frame_mean_lum, floor);
        // The prior: the frame's typical variance relative to the adaptation luminance.
        let mut relative: Vec<f64> = (0..n)
            .filter_map(|i| variance[i].map(|v| v / (adaptation[i] as f64).powi(2)))
            .collect();
        let prior = (!relative.is_empty()).then(|| winsorised_mean(&mut relative));
        let reach = Reach::new(pattern, half_window.max(MIN_NOISE_RADIUS));
        let pilot_lum: Vec<f64> = (0..n)
            .into_par_iter()
            .map(|i| {
                if variance[i].is_some() {
                    luminance(samples.mean(i))
                } else {
                    0.0
                }
            })
            .collect();
        // Each pilot pixel pools its neighbourhood twice: with itself, for the pixels that
        // borrow its pool, and without, for itself.
        let pool_at = |i: usize, with_self: bool| -> Pooled {
            let o = maps.object[i];
            let (x, y) = ((i % w) as i32, (i / w) as i32);
            let class = (x as usize % reach.period) + (y as usize % reach.period) * reach.period;
            let mut near = [0.0f64; NOISE_NEIGHBOURS];
            let mut lum = [0.0f64; NOISE_NEIGHBOURS];
            let mut k = 0;
            let own = with_self.then_some((0, 0));
            for &(dx, dy) in own.iter().chain(&reach.offsets[class]) {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w as i32 || ny >= h as i32 {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if maps.object[j] == o
                    && let Some(v) = variance[j]
                {
                    near[k] = v;
                    lum[k] = pilot_lum[j];
                    k += 1;
                    if k == NOISE_NEIGHBOURS {
                        break;
                    }
                }
            }
            if k == 0 {
                return Pooled::default();
            }
            Pooled {
                variance: winsorised_mean(&mut near[..k]),
                level: winsorised_mean(&mut lum[..k]),
                pilots: k as f64,
            }
        };
        let pools: Vec<Option<[Pooled; 2]>> = (0..n)
            .into_par_iter()
            .map(|i| variance[i].map(|_| [pool_at(i, true), pool_at(i, false)]))
            .collect();
        let (sigma, level): (Vec<f32>, Vec<f32>) = (0..n)
            .into_par_iter()
            .map(|i| {
                let o = maps.object[i];
                let a = adaptation[i] as f64;
                if o == NO_OBJECT {
                    return (0.0, a as f32);
                }
                let Some(prior) = prior else {
                    return (f32::INFINITY, a as f32);
                };
                // A pilot pixel pools its neighbours; any other pixel borrows the pool of its
                // nearest pilot pixel on the object, that pixel included.
                let pooled = match &pools[i] {
                    Some([_, without]) => *without,
                    None => {
                        let (x, y) = ((i % w) as i32, (i / w) as i32);
                        let class = (x as usize % reach.period)
                            + (y as usize % reach.period) * reach.period;
                        reach.offsets[class]
                            .iter()
                            .map(|&(dx, dy)| (x + dx, y + dy))
                            .filter(|&(nx, ny)| {
                                nx >= 0 && ny >= 0 && nx < w as i32 && ny < h as i32
                            })
                            .map(|(nx, ny)| ny as usize * w + nx as usize)
                            .find(|&j| maps.object[j] == o && pools[j].is_some())
                            .and_then(|j| pools[j].map(|p| p[0]))
                            .unwrap_or_default()
                    }
                };
                let k = pooled.pilots;
                let (weight, prior) = (NOISE_PRIOR_WEIGHT, prior * a * a);
                let sigma = ((pooled.variance * k + weight * prior) / (k + weight)).sqrt();
                // The object's own level there, shrunk towards the adaptation alike.
                let level = (pooled.level * k + weight * a) / (k + weight);
                (sigma as f32, level as f32)
            })
            .unzip();
        let white = (frame_mean_lum / ADAPTATION_KEY) as f32;
        Self {
            sigma,
            adaptation,
            level,
            white,
        }
    }

    /// Relative noise x = σ/(√n·L) of pixel `i`'s estimate from `n` samples (∞ for none).
    pub fn relative(&self, i: usize, n: f32) -> f32 {
        self.relative_to(i, n, self.adaptation[i])
    }

    /// Pixel `i`'s noise relative to its own expected value: σ/(√n·√(level² + (f·white)²))
    /// with f = [`RELATIVE_ERROR_FLOOR`] — the error relMSE measures, without reading the
    /// pixel's samples (∞ for none).
    pub fn relative_to_value(&self, i: usize, n: f32) -> f32 {
        let floor = RELATIVE_ERROR_FLOOR * self.white;
        self.relative_to(i, n, self.level[i].hypot(floor))
    }

    /// σ/(√n·`reference`) of pixel `i`: 0 where it is noiseless, ∞ without samples.
    fn relative_to(&self, i: usize, n: f32, reference: f32) -> f32 {
        let s = self.sigma[i];
        if s == 0.0 {
            0.0
        } else if n <= 0.0 {
            f32::INFINITY
        } else {
            s / (n.sqrt() * reference)
        }
    }

    /// How many samples an estimate of pixel `i` with relative noise `x` is worth.
    pub fn worth(&self, i: usize, x: f32) -> f32 {
        let s = self.sigma[i] / self.adaptation[i];
        if x <= 0.0 || !s.is_finite() {
            f32::INFINITY
        } else {
            (s / x) * (s / x)
        }
    }
}

/// The mean of `v` (not empty) with its largest [`WINSORISED_SHARE`] clamped to the
/// largest of the rest; reorders `v`.
fn winsorised_mean(v: &mut [f64]) -> f64 {
    let clamped = (v.len() as f64 * WINSORISED_SHARE).floor() as usize;
    let keep = v.len() - clamped;
    let cap = *v.select_nth_unstable_by(keep - 1, f64::total_cmp).1;
    v.iter().map(|&x| x.min(cap)).sum::<f64>() / v.len() as f64
}

/// The adaptation luminance (see the module docs) from summed-area tables of the pilot
/// pixels' mean luminance and count.
fn adaptation(
    samples: &Samples,
    w: usize,
    h: usize,
    is_pilot: &(impl Fn(usize) -> bool + Sync),
    half: usize,
    frame_mean: f64,
    floor: f64,
) -> Vec<f32> {
    use rayon::prelude::*;
    let own = |i: usize| -> (f64, f64) {
        if is_pilot(i) && samples.count[i] > 0 {
            (luminance(samples.mean(i)), 1.0)
        } else {
            (0.0, 0.0)
        }
    };
    // table[(y + 1) * (w + 1) + x + 1] = Σ over [0, x] × [0, y].
    let stride = w + 1;
    let mut table = vec![(0.0f64, 0.0f64); stride * (h + 1)];
    for y in 0..h {
        let mut row = (0.0, 0.0);
        for x in 0..w {
            let (l, c) = own(y * w + x);
            row.0 += l;
            row.1 += c;
            let above = table[y * stride + x + 1];
            table[(y + 1) * stride + x + 1] = (above.0 + row.0, above.1 + row.1);
        }
    }
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let (x0, x1) = (x.saturating_sub(half), (x + half + 1).min(w));
            let (y0, y1) = (y.saturating_sub(half), (y + half + 1).min(h));
            let at = |x: usize, y: usize| table[y * stride + x];
            let (a, b, c, d) = (at(x1, y1), at(x0, y1), at(x1, y0), at(x0, y0));
            let (o, oc) = own(i);
            let sum = a.0 - b.0 - c.0 + d.0 - o;
            let count = a.1 - b.1 - c.1 + d.1 - oc;
            let local = if count > 0.5 { sum / count } else { frame_mean };
            local.max(floor) as f32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a flat object with known noise, σ comes from the neighbours, robustly: a pilot
    /// pixel that met a firefly changes neither its own estimate (it is left out) nor its
    /// neighbours' (clamped with the top tenth), a region whose pilot pixels are all
    /// noisier is seen as noisier (shrunk towards the frame's typical noise), and a
    /// region whose pilot pixels all agree still has the prior's noise.
    #[test]
    fn noise_comes_from_the_neighbours_only() {
        let (w, h) = (64usize, 32usize);
        let maps = Maps::flat(w, h, vec![0; w * h]);
        let pattern = FirstOrderDensity::OneInEight;
        let outlier = 16 * w + 16;
        assert!(pattern.contains(16, 16));
        let mut s = Samples::new(w * h);
        for i in 0..w * h {
            if pattern.contains(i % w, i / w) {
                // Samples 0.4 and 0.6 (sample variance 0.02), the outlier 0 and 10; the
                // right quarter 0.2 and 0.8 (0.18), columns 32–47 0.5 twice (0).
                let (a, b) = match i % w {
                    _ if i == outlier => (0.0, 10.0),
                    48.. => (0.2, 0.8),
                    32..48 => (0.5, 0.5),
                    _ => (0.4, 0.6),
                };
                s.add(i, [a; 3]);
                s.add(i, [b; 3]);
            }
        }
        let m = NoiseModel::estimate(&s, &maps, pattern, 8);
        // Each pool is shrunk towards the frame's typical noise with the weight of a full
        // pool (NOISE_PRIOR_WEIGHT), so a region's σ lies between its own and the
        // frame's, in its own order.
        let calm = 0.02f64.sqrt() as f32;
        let (firefly, beside) = (m.sigma[outlier], m.sigma[16 * w + 18]);
        let calm_got = m.sigma[4 * w + 4];
        let noisy = m.sigma[16 * w + 60];
        let quiet = m.sigma[16 * w + 40];
        // The firefly (sample variance 50) leaves both within a fifth of the calm region
        // (its neighbours' adaptation, a plain mean, rises with it, and the prior with
        // that).
        assert!(
            firefly < 1.2 * calm_got && beside < 1.2 * calm_got,
            "{firefly} {beside} {calm_got}"
        );
        assert!(calm_got >= calm, "{calm_got}");
        assert!(
            noisy > 1.5 * calm_got && noisy < 0.18f32.sqrt(),
            "{noisy} {calm_got}"
        );
        assert!(quiet > 0.0 && quiet < calm_got, "{quiet} {calm_got}");
        // Adaptation: the pilot's mean 0.5 (the outlier's own mean 5 left out of its own).
        assert!((m.adaptation[outlier] - 0.5).abs() < 1e-6);
        assert!(m.adaptation[16 * w + 17] > 0.5);
        // x = σ/(√n L); worth inverts it.
        let x = m.relative(3, 4.0);
        assert!((x - m.sigma[3] / (2.0 * m.adaptation[3])).abs() < 1e-6);
        assert!((m.worth(3, x) - 4.0).abs() < 1e-3);
    }

    /// A noiseless frame is known exactly after one sample per pixel; a frame without a
    /// pilot has no estimate.
    #[test]
    fn noiseless_and_unknown() {
        let (w, h) = (16usize, 16usize);
        let maps = Maps::flat(w, h, vec![0; w * h]);
        let pattern = FirstOrderDensity::OneInEight;
        let mut s = Samples::new(w * h);
        let m = NoiseModel::estimate(&s, &maps, pattern, 4);
        assert!(m.sigma.iter().all(|&v| v == f32::INFINITY));
        for i in 0..w * h {
            if pattern.contains(i % w, i / w) {
                s.add(i, [0.3; 3]);
                s.add(i, [0.3; 3]);
            }
        }
        let m = NoiseModel::estimate(&s, &maps, pattern, 4);
        assert!(m.sigma.iter().all(|&v| v == 0.0));
    }

    /// Background pixels are exact. Where every pilot pixel within reach is black,
    /// adaptation stops at the display's black level: 1 % of a white at the frame's mean
    /// luminance / 0.18.
    #[test]
    fn background_and_black_level() {
        let (w, h) = (32usize, 8usize);
        let object = (0..w * h)
            .map(|i| if i % w < 16 { 0 } else { NO_OBJECT })
            .collect();
        let maps = Maps::flat(w, h, object);
        let pattern = FirstOrderDensity::OneInEight;
        let mut s = Samples::new(w * h);
        let (mut sum, mut k) = (0.0f64, 0.0f64);
        for i in 0..w * h {
            if pattern.contains(i % w, i / w) {
                let v = if i % w < 16 { 0.0 } else { 1.0 };
                s.add(i, [v; 3]);
                s.add(i, [v; 3]);
                sum += v as f64;
                k += 1.0;
            }
        }
        let m = NoiseModel::estimate(&s, &maps, pattern, 2);
        assert_eq!(m.sigma[20], 0.0);
        assert_eq!(m.relative(20, 1.0), 0.0);
        let floor = (BLACK_LEVEL * (sum / k) / ADAPTATION_KEY) as f32;
        assert!(
            (m.adaptation[w + 1] - floor).abs() < 1e-7,
            "{} vs {floor}",
            m.adaptation[w + 1]
        );
        assert_eq!(m.adaptation[w + 30], 1.0);
    }
}
