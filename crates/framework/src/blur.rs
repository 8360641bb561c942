//! Motion blur (SPEC §8): each pixel's colour is smeared along its motion vector scaled
//! by the shutter fraction, from ¼ of the streak ahead of the pixel to ¾ behind it, each
//! pixel spreading a total weight of one; every destination pixel is then divided by
//! the weight it received (ranimove's `filter_frame` divides by its weight buffer), so a
//! streak over a still background neither brightens it nor leaves the pixels it
//! vacated dark, and an image of one colour stays that colour whatever moves.
//!
//! The smear knows nothing of occlusion: a moving object's streak mixes with the pixels
//! it passes over rather than hiding them.

use crate::maps::Maps;

/// Below this shutter fraction no blur is applied (SPEC §8).
pub const MIN_SHUTTER: f32 = 0.02;
/// Share of the streak that lies ahead of the pixel, in the direction of motion.
pub const AHEAD: f32 = 0.25;

/// Calls `spread(j, weight)` for each destination pixel `j` that source pixel `i` gives
/// weight to (the weights sum to one; a pixel may be named more than once).
fn streak(i: usize, maps: &Maps, shutter: f32, mut spread: impl FnMut(usize, f32)) {
    let w = maps.width;
    let m = if maps.motion_known[i] {
        maps.motion[i]
    } else {
        [0.0, 0.0]
    };
    // Motion points to where the point was: the object travels along −m.
    let s = [-m[0] * shutter, -m[1] * shutter];
    let len = s[0].hypot(s[1]);
    if len < 0.5 {
        spread(i, 1.0);
        return;
    }
    let steps = len.ceil() as usize + 1;
    let wgt = 1.0 / steps as f32;
    let (x, y) = ((i % w) as f32, (i / w) as f32);
    let mut kept = 0.0;
    for k in 0..steps {
        let t = AHEAD - k as f32 / (steps - 1) as f32;
        let (px, py) = ((x + s[0] * t).round(), (y + s[1] * t).round());
        if px < 0.0 || py < 0.0 || px >= w as f32 || py >= maps.height as f32 {
            continue;
        }
        spread(py as usize * w + px as usize, wgt);
        kept += wgt;
    }
    // What would be smeared off the image edge stays at the pixel.
    spread(i, 1.0 - kept);
}

/// The blurred image (`pixels` unchanged when `shutter` ≤ [`MIN_SHUTTER`]).
pub fn motion_blur(pixels: &[[f32; 3]], maps: &Maps, shutter: f32) -> Vec<[f32; 3]> {
    if shutter <= MIN_SHUTTER {
        return pixels.to_vec();
    }
    let n = maps.width * maps.height;
    let mut out = vec![[0.0f32; 3]; n];
    let mut weight = vec![0.0f32; n];
    for (i, c) in pixels.iter().enumerate().take(n) {
        streak(i, maps, shutter, |j, wgt| {
            for ch in 0..3 {
                out[j][ch] += c[ch] * wgt;
            }
            weight[j] += wgt;
        });
    }
    for ((o, &wt), &p) in out.iter_mut().zip(&weight).zip(pixels) {
        *o = if wt > 0.0 { o.map(|v| v / wt) } else { p };
    }
    out
}

/// The pixels whose colours the blurred image's pixels in `region` depend on: those
/// pixels themselves and every pixel whose streak reaches one of them. Outside these
/// [`motion_blur`] may be given anything and still gives `region` the same values, bit
/// for bit — so a measurement over `region` need only render them.
pub fn sources(maps: &Maps, shutter: f32, region: &[bool]) -> Vec<bool> {
    let mut needed = region.to_vec();
    if shutter <= MIN_SHUTTER {
        return needed;
    }
    for (i, need) in needed.iter_mut().enumerate() {
        if !*need {
            streak(i, maps, shutter, |j, wgt| *need |= wgt > 0.0 && region[j]);
        }
    }
    needed
}
