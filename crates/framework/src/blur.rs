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

/// The blurred image (`pixels` unchanged when `shutter` ≤ [`MIN_SHUTTER`]).
pub fn motion_blur(pixels: &[[f32; 3]], maps: &Maps, shutter: f32) -> Vec<[f32; 3]> {
    if shutter <= MIN_SHUTTER {
        return pixels.to_vec();
    }
    let (w, h) = (maps.width, maps.height);
    let mut out = vec![[0.0f32; 3]; w * h];
    let mut weight = vec![0.0f32; w * h];
    for i in 0..w * h {
        let c = pixels[i];
        let m = if maps.motion_known[i] {
            maps.motion[i]
        } else {
            [0.0, 0.0]
        };
        // Motion points to where the point was: the object travels along −m.
        let s = [-m[0] * shutter, -m[1] * shutter];
        let len = s[0].hypot(s[1]);
        if len < 0.5 {
            for k in 0..3 {
                out[i][k] += c[k];
            }
            weight[i] += 1.0;
            continue;
        }
        let steps = len.ceil() as usize + 1;
        let wgt = 1.0 / steps as f32;
        let (x, y) = ((i % w) as f32, (i / w) as f32);
        let mut kept = 0.0;
        for k in 0..steps {
            let t = AHEAD - k as f32 / (steps - 1) as f32;
            let (px, py) = ((x + s[0] * t).round(), (y + s[1] * t).round());
            if px < 0.0 || py < 0.0 || px >= w as f32 || py >= h as f32 {
                continue;
            }
            let j = py as usize * w + px as usize;
            for ch in 0..3 {
                out[j][ch] += c[ch] * wgt;
            }
            weight[j] += wgt;
            kept += wgt;
        }
        // What would be smeared off the image edge stays at the pixel.
        for ch in 0..3 {
            out[i][ch] += c[ch] * (1.0 - kept);
        }
        weight[i] += 1.0 - kept;
    }
    for ((o, &wt), &p) in out.iter_mut().zip(&weight).zip(pixels) {
        *o = if wt > 0.0 { o.map(|v| v / wt) } else { p };
    }
    out
}
