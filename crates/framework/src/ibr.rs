//! Image-based reuse (SPEC §4): before refining a frame, pixels whose surface point was
//! seen, more accurately, in the previous frame take that colour as one sample.
//!
//! Two departures from SPEC §4 ([`ReuseCheck::Pooled`], the default; both measured on
//! the demo in BENCHMARKS.md, session 11): the shading check compares neighbourhoods,
//! not one old pixel with one new sample, and the reused estimate's error counts its
//! misregistration (the previous pixel's centre is up to half a pixel from the point
//! reprojected), not only its noise. [`ReuseCheck::Paper`] is SPEC §4 as written.

use attend_perception::Accuracy;

use crate::estimate::Samples;
use crate::maps::Maps;
use crate::renderer::NO_OBJECT;

/// The previous pixel must be better by this share (SPEC §4: 15 %); a reused pixel's
/// error is the old one degraded by the same factor, so reuse fades over frames.
pub const IBR_IMPROVEMENT: f32 = 0.15;
/// Largest relative depth difference at the previous position (SPEC §2: 3 %).
pub const DEPTH_TOLERANCE: f32 = 0.03;
/// Largest relative per-channel difference between the old colour and the current
/// samples on the same object (SPEC §4: 32 %, the shadow/highlight check).
pub const COLOUR_TOLERANCE: f32 = 0.32;
/// How far (pixels) the colour check looks for current same-object samples.
pub const COLOUR_CHECK_RADIUS: i32 = 3;
/// Half-width (pixels) of the previous frame's neighbourhood whose mean the colour check
/// compares: 1, a 3×3 block. SPEC §4 compares the reused pixel's own old colour with the
/// nearest current sample; a decision that depends on the very values it keeps selects
/// them — under path tracing's skewed noise a one- or two-sample current estimate is
/// mostly below its mean, so darker old estimates passed more often and frames with IBR
/// came out 0.6–0.9 % dark. Pooled on both sides, a shadow or highlight that moved still
/// fails the check, and a pixel's own value weighs a ninth of it.
pub const COLOUR_CHECK_POOL: i32 = 1;

/// How reuse judges an old estimate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ReuseCheck {
    /// Neighbourhoods compared for the shading check ([`COLOUR_CHECK_POOL`]), and the
    /// misregistration counted in the old estimate's error.
    #[default]
    Pooled,
    /// SPEC §4: the old pixel against the nearest current sample; its error its own.
    Paper,
}

/// What image-based reuse reads of the previous frame (and what a checkpoint stores):
/// where each object was and how far, and each pixel's estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct Previous {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Object id per pixel.
    pub object: Vec<u32>,
    /// Depth per pixel.
    pub depth: Vec<f32>,
    /// Its sample sums and reused estimates (a pixel without either cannot be reused).
    pub samples: Samples,
    /// Its final relative errors.
    pub accuracy: Vec<Accuracy>,
}

impl Previous {
    /// What reuse reads of a frame with `maps`, `samples` and final `accuracy`.
    pub fn new(maps: Maps, samples: Samples, accuracy: Vec<Accuracy>) -> Self {
        Self {
            width: maps.width,
            height: maps.height,
            object: maps.object,
            depth: maps.depth,
            samples,
            accuracy,
        }
    }
}

fn error_of(a: Accuracy) -> Option<f32> {
    match a {
        Accuracy::Estimated(e) => Some(e),
        Accuracy::Exact => Some(0.0),
        Accuracy::Unknown => None,
    }
}

/// A pixel that takes its previous pixel's estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reuse {
    /// The pixel.
    pub pixel: usize,
    /// The previous frame's mean colour at its previous position.
    pub color: [f32; 3],
    /// Its error there, degraded by [`IBR_IMPROVEMENT`]: the error the pixel now has.
    pub error: f32,
}

/// The pixels of this frame that take the previous frame's estimate, in pixel order.
/// `accuracy` is the current estimate (before reuse). Every pixel is judged against this
/// frame's own samples — a pixel another reuses is no current sample — so pixels are
/// judged in parallel. The reused estimate *replaces* the pixel's (paper §4, ranimove's
/// `refine_first`): the caller sets it, see [`Samples::reuse`].
pub fn reuse(
    prev: &Previous,
    maps: &Maps,
    samples: &Samples,
    accuracy: &[Accuracy],
    check: ReuseCheck,
) -> Vec<Reuse> {
    use rayon::prelude::*;
    let (w, h) = (maps.width, maps.height);
    if prev.width != w || prev.height != h || w == 0 {
        return Vec::new();
    }
    let rows: Vec<Vec<Reuse>> = (0..h)
        .into_par_iter()
        .map(|y| {
            (y * w..(y + 1) * w)
                .filter_map(|i| {
                    judge(prev, maps, samples, accuracy, i, check).map(|(color, error)| Reuse {
                        pixel: i,
                        color,
                        error,
                    })
                })
                .collect()
        })
        .collect();
    rows.concat()
}

/// Whether pixel `i` takes its previous pixel's colour: that colour and the degraded
/// error it then has.
fn judge(
    prev: &Previous,
    maps: &Maps,
    samples: &Samples,
    accuracy: &[Accuracy],
    i: usize,
    check: ReuseCheck,
) -> Option<([f32; 3], f32)> {
    let (w, h) = (maps.width, maps.height);
    let o = maps.object[i];
    if o == NO_OBJECT || !maps.motion_known[i] || maps.boundary[i] {
        return None;
    }
    let (x, y) = (i % w, i / w);
    let m = maps.motion[i];
    let (qx, qy) = ((x as f32 + m[0]).round(), (y as f32 + m[1]).round());
    if qx < 0.0 || qy < 0.0 || qx >= w as f32 || qy >= h as f32 {
        return None;
    }
    let q = qy as usize * w + qx as usize;
    // 1. The same object, at a consistent depth.
    if prev.object[q] != o || !prev.samples.is_sampled(q) {
        return None;
    }
    // The point's depth as the previous camera saw it (else the current depth).
    let d = maps.previous_depth[i].unwrap_or(maps.depth[i]);
    let dq = prev.depth[q];
    if (dq - d).abs() > DEPTH_TOLERANCE * d {
        return None;
    }
    // 2. The old pixel is better by 15 % (an unknown current error always is worse),
    //    counting the error of taking its centre's value for the reprojected point.
    let old = prev.samples.mean(q);
    let offset = [x as f32 + m[0] - qx, y as f32 + m[1] - qy];
    let e_prev = match check {
        ReuseCheck::Pooled => error_of(prev.accuracy[q])?.hypot(misregistration(prev, q, offset)),
        ReuseCheck::Paper => error_of(prev.accuracy[q])?,
    };
    if let Some(e) = error_of(accuracy[i])
        && e_prev >= e * (1.0 - IBR_IMPROVEMENT)
    {
        return None;
    }
    // 3. The old colour around q agrees with the current samples around i on the same
    //    object (none within reach: nothing to check against).
    let (pool, reach) = match check {
        ReuseCheck::Pooled => (COLOUR_CHECK_POOL, COLOUR_CHECK_RADIUS),
        ReuseCheck::Paper => (0, 0),
    };
    let old_around = pooled(
        (qx as i32, qy as i32),
        pool,
        (w, h),
        |k| (prev.object[k] == o && prev.samples.is_sampled(k)).then_some(1.0),
        |k| prev.samples.mean(k),
    );
    let new_around = match check {
        ReuseCheck::Pooled => pooled(
            (x as i32, y as i32),
            reach,
            (w, h),
            |j| (samples.count[j] > 0 && maps.object[j] == o).then_some(samples.count[j] as f32),
            |j| samples.mean(j),
        ),
        ReuseCheck::Paper => nearest_sample(samples, maps, (x, y), o),
    };
    if let (Some(a), Some(b)) = (old_around, new_around)
        && !colours_agree(a, b)
    {
        return None;
    }
    Some((old, e_prev / (1.0 - IBR_IMPROVEMENT)))
}

/// The mean of the current same-object sample nearest to (`x`, `y`) within
/// [`COLOUR_CHECK_RADIUS`] (SPEC §4).
fn nearest_sample(
    samples: &Samples,
    maps: &Maps,
    (x, y): (usize, usize),
    o: u32,
) -> Option<[f32; 3]> {
    let (w, h) = (maps.width as i32, maps.height as i32);
    let mut nearest: Option<(i32, usize)> = None;
    for dy in -COLOUR_CHECK_RADIUS..=COLOUR_CHECK_RADIUS {
        for dx in -COLOUR_CHECK_RADIUS..=COLOUR_CHECK_RADIUS {
            let (nx, ny) = (x as i32 + dx, y as i32 + dy);
            if nx < 0 || ny < 0 || nx >= w || ny >= h {
                continue;
            }
            let j = (ny * w + nx) as usize;
            let d2 = dx * dx + dy * dy;
            if samples.count[j] > 0 && maps.object[j] == o && nearest.is_none_or(|(b, _)| d2 < b) {
                nearest = Some((d2, j));
            }
        }
    }
    nearest.map(|(_, j)| samples.mean(j))
}

/// The weighted mean of `value` over the pixels within `radius` (a square) of `centre`
/// that `weight` admits; `None` where it admits none.
fn pooled(
    (cx, cy): (i32, i32),
    radius: i32,
    (w, h): (usize, usize),
    weight: impl Fn(usize) -> Option<f32>,
    value: impl Fn(usize) -> [f32; 3],
) -> Option<[f32; 3]> {
    let (mut sum, mut total) = ([0.0f32; 3], 0.0f32);
    for y in (cy - radius).max(0)..=(cy + radius).min(h as i32 - 1) {
        for x in (cx - radius).max(0)..=(cx + radius).min(w as i32 - 1) {
            let k = y as usize * w + x as usize;
            if let Some(wt) = weight(k) {
                let v = value(k);
                for c in 0..3 {
                    sum[c] += wt * v[c];
                }
                total += wt;
            }
        }
    }
    (total > 0.0).then(|| sum.map(|s| s / total))
}

/// The relative error of taking previous pixel `q`'s value for a point `offset` pixels
/// from its centre (each coordinate within ±½ after rounding): the luminance gradient at
/// `q`, by central differences over same-object neighbours (one-sided at an edge, none
/// without a neighbour), along the offset. Where a pixel is known to a few per cent —
/// the task objects after refinement — half a pixel of shading gradient outweighs its
/// noise: reused there without this term, pixels had 2–4 times the error of fresh ones.
fn misregistration(prev: &Previous, q: usize, offset: [f32; 2]) -> f32 {
    let (w, h) = (prev.width, prev.height);
    let (x, y) = ((q % w) as i32, (q / w) as i32);
    let lum = |c: [f32; 3]| attend_perception::ec::luminance(c) as f32;
    let here = lum(prev.samples.mean(q));
    let at = |dx: i32, dy: i32| {
        let (nx, ny) = (x + dx, y + dy);
        if nx < 0 || ny < 0 || nx >= w as i32 || ny >= h as i32 {
            return None;
        }
        let k = ny as usize * w + nx as usize;
        (prev.object[k] == prev.object[q] && prev.samples.is_sampled(k))
            .then(|| lum(prev.samples.mean(k)))
    };
    let slope = |minus: Option<f32>, plus: Option<f32>| match (minus, plus) {
        (Some(a), Some(b)) => 0.5 * (b - a),
        (None, Some(b)) => b - here,
        (Some(a), None) => here - a,
        (None, None) => 0.0,
    };
    let gx = slope(at(-1, 0), at(1, 0));
    let gy = slope(at(0, -1), at(0, 1));
    let change = (gx * offset[0] + gy * offset[1]).abs();
    change / here.abs().max(1e-6)
}

/// Whether two colours differ by at most [`COLOUR_TOLERANCE`] per channel, relative to
/// the smaller of the two (ranimove's `bigdiff`): a shadow that halves a value fails the
/// check from either side.
pub fn colours_agree(a: [f32; 3], b: [f32; 3]) -> bool {
    a.iter()
        .zip(b)
        .all(|(&a, b)| (a - b).abs() <= COLOUR_TOLERANCE * a.abs().min(b.abs()).max(1e-6))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pilot::scatter;

    /// The colour check compares with this frame's own samples, never with a pixel that
    /// took an old colour a moment before: in a row whose previous frame was grey, the
    /// current frame's sample at x = 0 is grey and the one at x = 6 dark (a shadow came
    /// in). Pixels 3…9, with the dark sample among the current samples within reach, keep
    /// the old grey out (at 3 the pooled grey and dark, 0.3, is still 67 % below it);
    /// pixels 0…2 (the grey sample alone) and 10, 11 (no current sample within reach)
    /// take it.
    #[test]
    fn reused_pixels_do_not_vouch_for_their_neighbours() {
        let (w, h) = (12usize, 1usize);
        let n = w * h;
        let maps = Maps::flat(w, h, vec![0; n]);
        let (grey, dark) = ([0.5f32; 3], [0.1f32; 3]);
        let mut old = Samples::new(n);
        for i in 0..n {
            old.add(i, grey);
        }
        let prev = Previous::new(maps.clone(), old, vec![Accuracy::Estimated(0.01); n]);
        let mut samples = Samples::new(n);
        samples.add(0, grey);
        samples.add(6, dark);
        let accuracy = one_sample_errors(&samples);
        let taken = reuse(&prev, &maps, &samples, &accuracy, ReuseCheck::Pooled);
        let which: Vec<usize> = taken.iter().map(|r| r.pixel).collect();
        assert_eq!(which, [0, 1, 2, 10, 11]);
        assert!(taken.iter().all(|r| r.color == grey));
        assert_eq!(taken[1].error, 0.01 / (1.0 - IBR_IMPROVEMENT));
    }

    /// This frame's errors as the tests set them: unknown without a sample, 50 % with.
    fn one_sample_errors(samples: &Samples) -> Vec<Accuracy> {
        samples
            .count
            .iter()
            .map(|&c| match c {
                0 => Accuracy::Unknown,
                _ => Accuracy::Estimated(0.5),
            })
            .collect()
    }

    /// Which old estimates are reused must not depend on their values: a static grey
    /// surface of true value 0.5, old estimates spread ±30 % around it, and this frame's
    /// first-order samples (one pixel in four) skewed as path tracing's are (0.3 nine
    /// times in ten, 2.3 once: mean 0.5). The reused estimates average what all old
    /// estimates average, within 1 %. (Compared one old pixel with its nearest sample,
    /// as SPEC §4 has it, the 573 reused ones averaged 26 % low.)
    #[test]
    fn which_pixels_are_reused_does_not_depend_on_their_values() {
        let (w, h) = (64usize, 64usize);
        let n = w * h;
        let maps = Maps::flat(w, h, vec![0; n]);
        let mut old = Samples::new(n);
        for i in 0..n {
            old.add(i, [0.5 * (0.7 + 0.6 * scatter(i)); 3]);
        }
        let prev = Previous::new(maps.clone(), old, vec![Accuracy::Estimated(0.01); n]);
        let mut samples = Samples::new(n);
        for i in (0..n).filter(|i| (i % w) % 2 == 0 && (i / w) % 2 == 0) {
            let v = if scatter(1 << 40 | i) < 0.9 { 0.3 } else { 2.3 };
            samples.add(i, [v; 3]);
        }
        let accuracy = one_sample_errors(&samples);
        let taken = reuse(&prev, &maps, &samples, &accuracy, ReuseCheck::Pooled);
        assert!(taken.len() > n / 4, "{} reused", taken.len());
        let mean = |v: &mut dyn Iterator<Item = f32>| {
            let (s, k) = v.fold((0.0f64, 0.0f64), |(s, k), x| (s + x as f64, k + 1.0));
            s / k
        };
        let all = mean(&mut (0..n).map(|i| prev.samples.mean(i)[0]));
        let reused = mean(&mut taken.iter().map(|r| r.color[0]));
        assert!(
            (reused / all - 1.0).abs() < 0.01,
            "reused estimates average {reused:.4}, all {all:.4}"
        );
        let taken = reuse(&prev, &maps, &samples, &accuracy, ReuseCheck::Paper);
        let paper = mean(&mut taken.iter().map(|r| r.color[0]));
        assert!(
            paper / all < 0.8,
            "SPEC §4's check: {paper:.4} against {all:.4}"
        );
    }

    /// A shading ramp seen 0.4 px off the previous pixel's centre: its misregistration,
    /// slope · 0.4 / value, joins the old estimate's error. A gentle ramp (5 % a pixel:
    /// 2 %) leaves the old estimate better than the current one (5 %, less 15 %), a steep
    /// one (20 % a pixel: 8 %) does not; the reused error says which it was.
    #[test]
    fn misregistration_counts_in_the_reused_error() {
        let (w, h) = (16usize, 1usize);
        let n = w * h;
        for (slope, reused) in [(0.05f32, true), (0.2, false)] {
            let mut maps = Maps::flat(w, h, vec![0; n]);
            maps.motion = vec![[0.4, 0.0]; n];
            let mut old = Samples::new(n);
            for i in 0..n {
                old.add(i, [0.5 * (1.0 + slope * (i as f32 - 8.0)); 3]);
            }
            let prev = Previous::new(maps.clone(), old, vec![Accuracy::Estimated(0.001); n]);
            let samples = Samples::new(n);
            let accuracy = vec![Accuracy::Estimated(0.05); n];
            let taken = reuse(&prev, &maps, &samples, &accuracy, ReuseCheck::Pooled);
            // Pixel 7 reprojects to 7.4, rounded to 7 (value 0.5 · (1 − slope)).
            let at7 = taken.iter().find(|r| r.pixel == 7);
            assert_eq!(at7.is_some(), reused, "slope {slope}");
            if let Some(r) = at7 {
                let expected =
                    0.001f32.hypot(slope * 0.4 / (1.0 - slope)) / (1.0 - IBR_IMPROVEMENT);
                assert!(
                    (r.error - expected).abs() < 1e-4,
                    "{} vs {expected}",
                    r.error
                );
            }
        }
    }

    /// ranimove's `bigdiff`: the difference relative to the smaller value. 0.5 against
    /// 0.36 differs by 0.14: 28 % of the larger (which would pass at 32 %) but 39 % of the
    /// smaller, so it fails; 0.5 against 0.4 (25 % of the smaller) passes.
    #[test]
    fn the_colour_check_is_relative_to_the_smaller_value() {
        assert!(!colours_agree([0.5; 3], [0.36; 3]));
        assert!(!colours_agree([0.36; 3], [0.5; 3]));
        assert!(colours_agree([0.5; 3], [0.4; 3]));
        assert!(colours_agree([0.0; 3], [0.0; 3]));
    }
}
