//! False-colour rendering of scalar maps (EC, error, samples per pixel, …) for the
//! diagnostic output: a perceptually ordered ramp from black through blue, magenta and
//! orange to near-white ("inferno"-like, piecewise linear through five anchors).

/// Anchors of the ramp at t = 0, 0.25, 0.5, 0.75, 1 (sRGB bytes), approximating
/// matplotlib's "inferno" colour map (van der Walt & Smith, 2015).
pub const RAMP: [[u8; 3]; 5] = [
    [0, 0, 4],
    [87, 16, 110],
    [188, 55, 84],
    [249, 142, 9],
    [252, 255, 164],
];

/// Maps `v / scale` (clamped to [0, 1]) onto the ramp. Non-finite values map to the top.
pub fn false_colour(v: f32, scale: f32) -> [u8; 3] {
    let t = if v.is_finite() && scale > 0.0 {
        (v / scale).clamp(0.0, 1.0)
    } else if v.is_finite() {
        0.0
    } else {
        1.0
    };
    let x = t * (RAMP.len() - 1) as f32;
    let i = (x.floor() as usize).min(RAMP.len() - 2);
    let f = x - i as f32;
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    std::array::from_fn(|c| (a[c] as f32 + (b[c] as f32 - a[c] as f32) * f).round() as u8)
}

/// The RGB bytes (3 per value, row by row as `values`) of a map in false colour.
/// `scale` = the value shown at the top of the ramp; `None` uses the map's largest
/// finite value.
pub fn false_colour_rgb(values: &[f32], scale: Option<f32>) -> Vec<u8> {
    let scale = scale.unwrap_or_else(|| {
        values
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0, f32::max)
    });
    values
        .iter()
        .flat_map(|&v| false_colour(v, scale))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_ends_and_monotone_brightness() {
        assert_eq!(false_colour(0.0, 1.0), RAMP[0]);
        assert_eq!(false_colour(1.0, 1.0), RAMP[4]);
        assert_eq!(false_colour(5.0, 1.0), RAMP[4]);
        assert_eq!(false_colour(f32::NAN, 1.0), RAMP[4]);
        let lum = |c: [u8; 3]| 0.2126 * c[0] as f32 + 0.7152 * c[1] as f32 + 0.0722 * c[2] as f32;
        let mut prev = -1.0;
        for k in 0..=100 {
            let l = lum(false_colour(k as f32 / 100.0, 1.0));
            assert!(l >= prev - 0.5, "brightness must not fall along the ramp");
            prev = l;
        }
        // Without a scale the largest value is the top of the ramp.
        let rgb = false_colour_rgb(&[0.0, 0.5, 1.0, 2.0], None);
        assert_eq!(rgb.len(), 12);
        assert_eq!(rgb[..3], RAMP[0]);
        assert_eq!(rgb[9..], RAMP[4]);
        assert_eq!(rgb[6..9], false_colour(0.5, 1.0));
    }
}
