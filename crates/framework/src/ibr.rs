//! Image-based reuse (SPEC §4): before refining a frame, pixels whose surface point was
//! seen, more accurately, in the previous frame take that colour as one sample.

use attend_perception::Accuracy;

use crate::estimate::Samples;
use crate::maps::Maps;
use crate::renderer::NO_OBJECT;

/// The previous pixel must be better by this share (SPEC §4: 15 %); a reused pixel's
/// error is the old one degraded by the same factor, so reuse fades over frames.
pub const IBR_IMPROVEMENT: f32 = 0.15;
/// Largest relative depth difference at the previous position (SPEC §2: 3 %).
pub const DEPTH_TOLERANCE: f32 = 0.03;
/// Largest relative per-channel difference between the old colour and the nearest
/// current sample on the same object (SPEC §4: 32 %, the shadow/highlight check).
pub const COLOUR_TOLERANCE: f32 = 0.32;
/// How far (pixels) the colour check looks for a current same-object sample.
pub const COLOUR_CHECK_RADIUS: i32 = 3;

/// What image-based reuse keeps of the previous frame (and what a checkpoint stores).
#[derive(Clone, Debug, PartialEq)]
pub struct Previous {
    /// Its maps (object ids and depths are read).
    pub maps: Maps,
    /// Its sample sums (a pixel without samples cannot be reused).
    pub samples: Samples,
    /// Its final relative errors.
    pub accuracy: Vec<Accuracy>,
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
pub fn reuse(prev: &Previous, maps: &Maps, samples: &Samples, accuracy: &[Accuracy]) -> Vec<Reuse> {
    use rayon::prelude::*;
    let (w, h) = (maps.width, maps.height);
    if prev.maps.width != w || prev.maps.height != h || w == 0 {
        return Vec::new();
    }
    let rows: Vec<Vec<Reuse>> = (0..h)
        .into_par_iter()
        .map(|y| {
            (y * w..(y + 1) * w)
                .filter_map(|i| {
                    judge(prev, maps, samples, accuracy, i).map(|(color, error)| Reuse {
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
    if prev.maps.object[q] != o || !prev.samples.is_sampled(q) {
        return None;
    }
    // The point's depth as the previous camera saw it (else the current depth).
    let d = maps.previous_depth[i].unwrap_or(maps.depth[i]);
    let dq = prev.maps.depth[q];
    if (dq - d).abs() > DEPTH_TOLERANCE * d {
        return None;
    }
    // 2. The old pixel is better by 15 % (an unknown current error always is worse).
    let e_prev = error_of(prev.accuracy[q])?;
    if let Some(e) = error_of(accuracy[i])
        && e_prev >= e * (1.0 - IBR_IMPROVEMENT)
    {
        return None;
    }
    // 3. The old colour agrees with the nearest current sample on the same object.
    let old = prev.samples.mean(q);
    let mut nearest: Option<(i32, usize)> = None;
    for dy in -COLOUR_CHECK_RADIUS..=COLOUR_CHECK_RADIUS {
        for dx in -COLOUR_CHECK_RADIUS..=COLOUR_CHECK_RADIUS {
            let (nx, ny) = (x as i32 + dx, y as i32 + dy);
            if nx < 0 || ny < 0 || nx >= w as i32 || ny >= h as i32 {
                continue;
            }
            let j = ny as usize * w + nx as usize;
            let d2 = dx * dx + dy * dy;
            if samples.count[j] > 0 && maps.object[j] == o && nearest.is_none_or(|(b, _)| d2 < b) {
                nearest = Some((d2, j));
            }
        }
    }
    if let Some((_, j)) = nearest {
        let cur = samples.mean(j);
        if !colours_agree(old, cur) {
            return None;
        }
    }
    Some((old, e_prev / (1.0 - IBR_IMPROVEMENT)))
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

    /// The colour check compares with this frame's own samples, never with a pixel that
    /// took an old colour a moment before: in a row whose previous frame was grey, the
    /// current frame's sample at x = 0 is grey and the one at x = 6 dark (a shadow came
    /// in). Pixels 4…9, nearest to the dark sample, keep the old grey out; pixels 0…3
    /// (nearest the grey sample) and 10, 11 (no current sample within reach) take it.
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
        let prev = Previous {
            maps: maps.clone(),
            samples: old,
            accuracy: vec![Accuracy::Estimated(0.01); n],
        };
        let mut samples = Samples::new(n);
        samples.add(0, grey);
        samples.add(6, dark);
        let accuracy: Vec<Accuracy> = (0..n)
            .map(|i| match samples.count[i] {
                0 => Accuracy::Unknown,
                _ => Accuracy::Estimated(0.5),
            })
            .collect();
        let taken = reuse(&prev, &maps, &samples, &accuracy);
        let which: Vec<usize> = taken.iter().map(|r| r.pixel).collect();
        assert_eq!(which, [0, 1, 2, 3, 10, 11]);
        assert!(taken.iter().all(|r| r.color == grey));
        assert_eq!(taken[1].error, 0.01 / (1.0 - IBR_IMPROVEMENT));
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
