//! Retinal velocity: image velocity less what smooth-pursuit eye movements follow. The
//! paper (eq. 3, after Daly 1998 and Yee et al. 2001) lets each region's task saliency
//! stand in for how closely the eye tracks it; a viewer doing a task, though, follows
//! one thing at a time, the task object it is looking at, and sees everything else move
//! relative to it — [`Pursuit::TaskObject`].

/// Drift velocity of the eye during fixation, deg/s (Daly 1998; SPEC §5 v_min).
pub const V_MIN_DEG_S: f64 = 0.15;
/// Fastest smooth pursuit, deg/s (Daly 1998; SPEC §5 v_max).
pub const V_MAX_DEG_S: f64 = 80.0;
/// Eye-tracking efficacy: saliency is normalised by at least 1/0.82 (Daly's 82 %
/// tracking efficiency; paper §4, SPEC §5).
pub const TRACKING_EFFICACY: f64 = 0.82;

/// What the eye follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Pursuit {
    /// Each region, in proportion to its saliency (the paper's eq. 3).
    Saliency,
    /// The nearest task object, at the efficacy's share of its speed (Daly 1998's
    /// smooth-pursuit gain): a region's retinal velocity is its image motion less the
    /// eye's, as vectors. Regions of a frame without a task object in view fall back to
    /// [`Pursuit::Saliency`].
    #[default]
    TaskObject,
}

/// The eye-tracking model's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracking {
    /// Drift velocity, deg/s.
    pub v_min: f64,
    /// Tracking limit, deg/s.
    pub v_max: f64,
    /// Efficacy; S_max is floored at 1/efficacy.
    pub efficacy: f64,
    /// Floor the retinal velocity at `v_min`: the eye never holds an image still on the
    /// retina, since drift moves it by at least v_min whatever pursuit does (Daly 1998,
    /// who adds drift to the retinal velocity). The paper's formula (`false`) lets pursuit
    /// cancel the image motion exactly where v_I = v_min / (1 − S/S_max), which gives
    /// v_R = 0, a CSF of 0 and arcs of "invisible" error in the EC map of a moving camera.
    pub drift_floor: bool,
    /// What the eye follows.
    pub pursuit: Pursuit,
}

impl Default for Tracking {
    fn default() -> Self {
        Self {
            v_min: V_MIN_DEG_S,
            v_max: V_MAX_DEG_S,
            efficacy: TRACKING_EFFICACY,
            drift_floor: true,
            pursuit: Pursuit::TaskObject,
        }
    }
}

impl Tracking {
    /// S_max = max(1/efficacy, highest task importance visible in the frame).
    pub fn s_max(&self, highest_visible_importance: f64) -> f64 {
        (1.0 / self.efficacy).max(highest_visible_importance)
    }

    /// The paper's tracking model (eq. 3): saliency-driven pursuit, no drift floor.
    pub fn paper() -> Self {
        Self {
            drift_floor: false,
            pursuit: Pursuit::Saliency,
            ..Self::default()
        }
    }

    /// The eye's motion in pixels per frame when it follows a target moving `target`
    /// pixels per frame: the efficacy's share of it, no faster than `v_max`
    /// (`px_per_deg_s` converts: pixels per frame of one degree per second).
    pub fn eye_motion(&self, target: [f32; 2], px_per_deg_s: f64) -> [f64; 2] {
        let (x, y) = (
            target[0] as f64 * self.efficacy,
            target[1] as f64 * self.efficacy,
        );
        let speed = x.hypot(y);
        let cap = self.v_max * px_per_deg_s;
        let k = if speed > cap { cap / speed } else { 1.0 };
        [x * k, y * k]
    }

    /// The retinal velocity (deg/s) of a region whose motion relative to the eye is
    /// `speed_deg_s`: at least `v_min` with [`Tracking::drift_floor`].
    pub fn relative_velocity(&self, speed_deg_s: f64) -> f64 {
        if self.drift_floor {
            speed_deg_s.max(self.v_min)
        } else {
            speed_deg_s
        }
    }

    /// v_R = |v_I − min(v_I·S/S_max + v_min, v_max)| for image velocity `v_i` (deg/s) of a
    /// region of saliency `s`, at least `v_min` with [`Tracking::drift_floor`].
    pub fn retinal_velocity(&self, v_i: f64, s: f64, s_max: f64) -> f64 {
        let eye = (v_i * s / s_max + self.v_min).min(self.v_max);
        self.relative_velocity((v_i - eye).abs())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Without the floor, pursuit cancels the motion exactly at v_I = v_min / (1 − S/S_max)
    /// (S/S_max = 0.5: v_I = 0.3 deg/s, eye 0.15 + 0.15 = 0.3); with it, drift remains.
    #[test]
    fn drift_floors_the_retinal_velocity() {
        let (paper, floored) = (Tracking::paper(), Tracking::default());
        assert!(paper.retinal_velocity(0.3, 1.0, 2.0).abs() < 1e-12);
        assert_eq!(floored.retinal_velocity(0.3, 1.0, 2.0), V_MIN_DEG_S);
        // Far from the cancellation point the two agree.
        assert_eq!(
            paper.retinal_velocity(10.0, 0.0, 2.0),
            floored.retinal_velocity(10.0, 0.0, 2.0)
        );
    }

    /// Following a target at 0.82 of its speed, capped at 80 deg/s: at 10 ppd and 24 fps
    /// one deg/s is 10/24 px a frame, so the cap is 33.3 px a frame.
    #[test]
    fn the_eye_follows_at_the_efficacy_up_to_the_limit() {
        let t = Tracking::default();
        let px = 10.0 / 24.0;
        let e = t.eye_motion([10.0, 0.0], px);
        assert!((e[0] - 8.2).abs() < 1e-6 && e[1] == 0.0);
        let fast = t.eye_motion([0.0, -100.0], px);
        assert!((fast[1] + 80.0 * px).abs() < 1e-9);
        assert_eq!(t.relative_velocity(0.0), V_MIN_DEG_S);
        assert_eq!(Tracking::paper().relative_velocity(0.0), 0.0);
    }

    #[test]
    fn tracked_object_moves_at_drift_speed() {
        let t = Tracking::paper();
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
