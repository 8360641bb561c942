//! Elementary functions the path loop evaluates at every vertex, written out so that they
//! inline into it and give the same bits on every CPU (the C library's `sincosf` is an
//! out-of-line call whose version is chosen by the CPU's features).

use std::f32::consts::FRAC_PI_2;

/// Odd coefficients of the sine's polynomial on [−π/4, π/4]: sin r ≈ r + r³(S₁ + r²(S₂ +
/// r²S₃)). Minimax coefficients of the Cephes library's `sinf` (S. Moshier, 1992), whose
/// relative error on that interval is below 2⁻²³.
const SIN: [f32; 3] = [-1.666_665_5e-1, 8.332_161e-3, -1.951_529_6e-4];

/// Even coefficients of the cosine's polynomial on [−π/4, π/4]: cos r ≈ 1 − r²/2 + r⁴(C₁ +
/// r²(C₂ + r²C₃)) (Cephes' `cosf`, as [`SIN`]).
const COS: [f32; 3] = [4.166_664_6e-2, -1.388_731_6e-3, 2.443_315_7e-5];

/// `(sin 2πu, cos 2πu)` for a fraction of a turn `u` in [0, 1] (a uniform number drawn for
/// an azimuth), with an absolute error below 2·10⁻⁷ (test `sin_cos_turns_is_accurate`).
///
/// The turn is split exactly into its nearest quarter and a remainder of at most an eighth
/// of a turn, whose sine and cosine the polynomials give; the quarter swaps and negates
/// them. No branches, no call; more accurate than `(TAU * u).sin_cos()`, whose product
/// alone rounds by up to 2.4·10⁻⁷ near a full turn.
#[inline(always)]
pub fn sin_cos_turns(u: f32) -> (f32, f32) {
    let quarters = 4.0 * u;
    // Nearest quarter: `as` truncates, which is the floor for the non-negative sum (and
    // maps NaN to 0, whose NaN remainder then propagates).
    let k = (quarters + 0.5) as u32;
    // Exact (Sterbenz): `quarters` and `k` are within a factor of two of each other.
    let r = (quarters - k as f32) * FRAC_PI_2;
    let r2 = r * r;
    let s = r + r * r2 * (SIN[0] + r2 * (SIN[1] + r2 * SIN[2]));
    let c = 1.0 - 0.5 * r2 + r2 * r2 * (COS[0] + r2 * (COS[1] + r2 * COS[2]));
    // sin(kπ/2 + r), cos(kπ/2 + r): quarters 1 and 3 swap the two, 2 and 3 negate the sine,
    // 1 and 2 the cosine.
    let (sin, cos) = if k & 1 == 0 { (s, c) } else { (c, s) };
    let sin = if k & 2 == 0 { sin } else { -sin };
    let cos = if (k + 1) & 2 == 0 { cos } else { -cos };
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the C library's double-precision sine and cosine of 2πu (taken as exact) over
    /// a million evenly spaced turns and the quarter turns' neighbours, where the quadrant
    /// changes.
    #[test]
    fn sin_cos_turns_is_accurate() {
        let mut turns: Vec<f32> = (0..=1_000_000).map(|i| i as f32 / 1e6).collect();
        for q in [0.0f32, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1.0] {
            let mut a = q;
            let mut b = q;
            for _ in 0..64 {
                a = a.next_down();
                b = b.next_up();
                turns.extend([a, b].into_iter().filter(|t| (0.0..=1.0).contains(t)));
            }
        }
        let mut worst = 0.0f64;
        for &u in &turns {
            let (s, c) = sin_cos_turns(u);
            let angle = std::f64::consts::TAU * u as f64;
            worst = worst
                .max((s as f64 - angle.sin()).abs())
                .max((c as f64 - angle.cos()).abs());
        }
        assert!(worst < 2e-7, "worst absolute error {worst:e}");
    }

    #[test]
    fn quarter_turns_are_exact() {
        assert_eq!(sin_cos_turns(0.0), (0.0, 1.0));
        assert_eq!(sin_cos_turns(0.25), (1.0, 0.0));
        assert_eq!(sin_cos_turns(0.5), (0.0, -1.0));
        assert_eq!(sin_cos_turns(0.75), (-1.0, 0.0));
        assert_eq!(sin_cos_turns(1.0), (0.0, 1.0));
    }
}
