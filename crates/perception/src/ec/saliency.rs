//! The saliency map: each pixel's importance spread over the neighbourhood of its object
//! (SPEC §5's check at half a cell), which weights the EC.

use rayon::prelude::*;

/// Which pixels around an object share its importance in the saliency map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Neighbourhood {
    /// Every pixel within `cell_deg/2` of it, in any direction: the task objects
    /// dilated by a disc. A pixel 1° diagonally from a teapot is as close to the gaze on
    /// it as one 1° straight above, which the cross misses (measured on the demo: 27 % of
    /// the teapots' 1° surround, sampled at a quarter of the rest of it).
    #[default]
    Disc,
    /// The paper's 4-neighbour check (SPEC §5, ranimove): the pixel itself and the
    /// pixels exactly `cell_deg/2` up, down, left and right.
    Cross,
}

/// Per-pixel saliency: the largest importance of the pixel and of its neighbourhood of
/// radius `d` pixels (SPEC §5, d = cell_deg/2 in pixels). A pixel of importance 0 stays
/// 0: such regions are removed from the map entirely.
pub fn saliency(
    importance: &[f32],
    width: usize,
    height: usize,
    d: usize,
    shape: Neighbourhood,
) -> Vec<f32> {
    let mut out = vec![0.0; importance.len()];
    shaped_saliency_into(importance, width, height, d, shape, &mut out);
    out
}

/// [`saliency`] into `out`.
pub(super) fn shaped_saliency_into(
    importance: &[f32],
    width: usize,
    height: usize,
    d: usize,
    shape: Neighbourhood,
    out: &mut [f32],
) {
    match shape {
        Neighbourhood::Cross => saliency_into(importance, width, height, d, out),
        Neighbourhood::Disc => disc_saliency_into(importance, width, height, d, out),
    }
}

/// [`Neighbourhood::Disc`]'s saliency: for each importance level above the lowest, in
/// ascending order, the pixels within `d` of one at that level or above (an exact
/// distance transform each; task maps hold a handful of levels).
pub(super) fn disc_saliency_into(
    importance: &[f32],
    width: usize,
    height: usize,
    d: usize,
    out: &mut [f32],
) {
    out.copy_from_slice(importance);
    let mut levels: Vec<f32> = importance.iter().copied().filter(|&v| v > 0.0).collect();
    levels.sort_unstable_by(f32::total_cmp);
    levels.dedup();
    let r2 = (d * d) as f64;
    for &level in levels.iter().skip(1) {
        let seeds: Vec<bool> = importance.iter().map(|&v| v >= level).collect();
        let d2 = crate::eccentricity::squared_distance(&seeds, width, height);
        out.par_iter_mut()
            .zip(&d2)
            .zip(importance)
            .for_each(|((o, &dd), &own)| {
                if own > 0.0 && dd <= r2 && level > *o {
                    *o = level;
                }
            });
    }
}

pub(super) fn saliency_into(
    importance: &[f32],
    width: usize,
    height: usize,
    d: usize,
    out: &mut [f32],
) {
    if width == 0 {
        return;
    }
    out.par_chunks_mut(width).enumerate().for_each(|(y, o)| {
        let row = &importance[y * width..(y + 1) * width];
        let up = (y >= d).then(|| &importance[(y - d) * width..(y - d + 1) * width]);
        let down = (y + d < height).then(|| &importance[(y + d) * width..(y + d + 1) * width]);
        // `if b > a { b } else { a }` rather than f32::max: it compiles to maxss/maxps
        // (importance is never NaN), so the interior loops vectorise.
        #[inline(always)]
        fn mx(a: f32, b: f32) -> f32 {
            if b > a { b } else { a }
        }
        o.copy_from_slice(row);
        if d < width {
            for (o, &v) in o[d..].iter_mut().zip(&row[..width - d]) {
                *o = mx(*o, v);
            }
            for (o, &v) in o[..width - d].iter_mut().zip(&row[d..]) {
                *o = mx(*o, v);
            }
        }
        for v in [up, down].into_iter().flatten() {
            for (o, &v) in o.iter_mut().zip(v) {
                *o = mx(*o, v);
            }
        }
        for (o, &own) in o.iter_mut().zip(row) {
            if own <= 0.0 {
                *o = 0.0;
            }
        }
    });
}
