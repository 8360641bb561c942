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

/// Reuses previous pixels into `samples`; returns for each reused pixel its degraded
/// error in `reused`. `accuracy` is the current estimate (before reuse).
pub fn reuse(
    prev: &Previous,
    maps: &Maps,
    samples: &mut Samples,
    accuracy: &[Accuracy],
    reused: &mut [Option<f32>],
) -> usize {
    let (w, h) = (maps.width, maps.height);
    if prev.maps.width != w || prev.maps.height != h {
        return 0;
    }
    let mut count = 0;
    for i in 0..w * h {
        let o = maps.object[i];
        if o == NO_OBJECT || !maps.motion_known[i] || maps.boundary[i] {
            continue;
        }
        let (x, y) = (i % w, i / w);
        let m = maps.motion[i];
        let (qx, qy) = ((x as f32 + m[0]).round(), (y as f32 + m[1]).round());
        if qx < 0.0 || qy < 0.0 || qx >= w as f32 || qy >= h as f32 {
            continue;
        }
        let q = qy as usize * w + qx as usize;
        // 1. The same object, at a consistent depth.
        if prev.maps.object[q] != o || prev.samples.count[q] == 0 {
            continue;
        }
        // The point's depth as the previous camera saw it (else the current depth).
        let d = maps.previous_depth[i].unwrap_or(maps.depth[i]);
        let dq = prev.maps.depth[q];
        if (dq - d).abs() > DEPTH_TOLERANCE * d {
            continue;
        }
        // 2. The old pixel is better by 15 % (an unknown current error always is worse).
        let Some(e_prev) = error_of(prev.accuracy[q]) else {
            continue;
        };
        if let Some(e) = error_of(accuracy[i]) {
            if e_prev >= e * (1.0 - IBR_IMPROVEMENT) {
                continue;
            }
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
                if samples.count[j] > 0
                    && maps.object[j] == o
                    && nearest.is_none_or(|(b, _)| d2 < b)
                {
                    nearest = Some((d2, j));
                }
            }
        }
        if let Some((_, j)) = nearest {
            let cur = samples.mean(j);
            let agrees = old
                .iter()
                .zip(cur)
                .all(|(&a, b)| (a - b).abs() <= COLOUR_TOLERANCE * b.abs().max(a.abs()).max(1e-6));
            if !agrees {
                continue;
            }
        }
        samples.add(i, old);
        reused[i] = Some(e_prev / (1.0 - IBR_IMPROVEMENT));
        count += 1;
    }
    count
}
