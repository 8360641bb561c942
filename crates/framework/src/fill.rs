//! Filling unsampled pixels (SPEC §8): a Gaussian-weighted mean of up to 4 nearest
//! sampled pixels on the same object within the first-order spacing.

use crate::estimate::Samples;
use crate::maps::Maps;

/// How many sampled neighbours a filled pixel averages (SPEC §8).
pub const FILL_NEIGHBOURS: usize = 4;
/// Gaussian weight exp(−r² / FILL_SIGMA2) with r in pixels (SPEC §8: ≈ exp(−r²/3)).
pub const FILL_SIGMA2: f32 = 3.0;

/// The frame's colours: each sampled pixel's mean, each unsampled pixel filled from its
/// neighbours (same object first; any object if none within `spacing`; black if none).
pub fn fill(samples: &Samples, maps: &Maps, spacing: usize) -> Vec<[f32; 3]> {
    use rayon::prelude::*;
    let (w, h) = (maps.width, maps.height);
    let r = spacing as i32;
    let window = ((2 * r + 1) * (2 * r + 1)) as usize;
    (0..w * h)
        .into_par_iter()
        .map_init(
            || Vec::with_capacity(window),
            |near: &mut Vec<(i32, usize)>, i| {
                if samples.is_sampled(i) {
                    return samples.mean(i);
                }
                let (x, y) = ((i % w) as i32, (i / w) as i32);
                for same_object in [true, false] {
                    near.clear();
                    for dy in -r..=r {
                        for dx in -r..=r {
                            let (nx, ny) = (x + dx, y + dy);
                            if nx < 0 || ny < 0 || nx >= w as i32 || ny >= h as i32 {
                                continue;
                            }
                            let j = ny as usize * w + nx as usize;
                            if samples.is_sampled(j)
                                && (!same_object || maps.object[j] == maps.object[i])
                            {
                                near.push((dx * dx + dy * dy, j));
                            }
                        }
                    }
                    if near.is_empty() {
                        continue;
                    }
                    near.sort_unstable();
                    near.truncate(FILL_NEIGHBOURS);
                    let mut acc = [0.0f32; 3];
                    let mut wsum = 0.0;
                    for &(d2, j) in near.iter() {
                        let wgt = (-(d2 as f32) / FILL_SIGMA2).exp();
                        let m = samples.mean(j);
                        for k in 0..3 {
                            acc[k] += wgt * m[k];
                        }
                        wsum += wgt;
                    }
                    return acc.map(|a| a / wsum);
                }
                [0.0; 3]
            },
        )
        .collect()
}
