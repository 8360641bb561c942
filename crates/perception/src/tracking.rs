//! Retinal velocity: image velocity less what smooth-pursuit eye movements follow, with
//! task saliency standing in for tracking efficacy (Daly 1998, Yee et al. 2001; SPEC §5).

/// Drift velocity of the eye during fixation, deg/s (Daly 1998; SPEC §5 v_min).
pub const V_MIN_DEG_S: f64 = 0.15;
/// Fastest smooth pursuit, deg/s (Daly 1998; SPEC §5 v_max).
pub const V_MAX_DEG_S: f64 = 80.0;
/// Eye-tracking efficacy: saliency is normalised by at least 1/0.82 (Daly's 82 %
/// tracking efficiency; paper §4, SPEC §5).
pub const TRACKING_EFFICACY: f64 = 0.82;

/// The eye-tracking model's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracking {
    /// Drift velocity, deg/s.
    pub v_min: f64,
    /// Tracking limit, deg/s.
    pub v_max: f64,
    /// Efficacy; S_max is floored at 1/efficacy.
    pub efficacy: f64,
}

impl Default for Tracking {
    fn default() -> Self {
        Self {
            v_min: V_MIN_DEG_S,
            v_max: V_MAX_DEG_S,
            efficacy: TRACKING_EFFICACY,
        }
    }
}

impl Tracking {
    /// S_max = max(1/efficacy, highest task importance visible in the frame).
    pub fn s_max(&self, highest_visible_importance: f64) -> f64 {
        (1.0 / self.efficacy).max(highest_visible_importance)
    }

    /// v_R = |v_I − min(v_I·S/S_max + v_min, v_max)| for image velocity `v_i` (deg/s) of a
    /// region of saliency `s`.
    pub fn retinal_velocity(&self, v_i: f64, s: f64, s_max: f64) -> f64 {
        let eye = (v_i * s / s_max + self.v_min).min(self.v_max);
        (v_i - eye).abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracked_object_moves_at_drift_speed() {
        let t = Tracking::default();
        let s_max = t.s_max(3.0);
        // Perfectly tracked: S = S_max and v_I ≤ 80 − 0.15 → v_R = v_min.
        for v in [0.0, 1.0, 20.0, 79.0] {
            assert!((t.retinal_velocity(v, s_max, s_max) - V_MIN_DEG_S).abs() < 1e-12);
        }
        // Unimportant (S = 0): nothing is followed, v_R = |v_I − v_min|.
        assert!((t.retinal_velocity(10.0, 0.0, s_max) - 9.85).abs() < 1e-12);
        // Faster than pursuit can follow: the eye lags at v_max.
        assert!((t.retinal_velocity(100.0, s_max, s_max) - 20.0).abs() < 1e-12);
        // The floor on S_max: with nothing above importance 1, S_max = 1/0.82.
        assert!((t.s_max(1.0) - 1.0 / 0.82).abs() < 1e-12);
    }
}
