//! Keyframe animation of node transforms (glTF 2.0 animation semantics).
//!
//! All channels of a clip run on one clock: the clip lasts as long as its longest channel,
//! and a channel whose keys end earlier holds its last value (BoxAnimated's rotation ends
//! at 2.5 s while its translation runs to 3.708 s). Before its first key a channel holds
//! its first value.

use glam::{Quat, Vec3, Vec4};

use crate::model::NodeId;

/// Interpolation between keys (glTF `sampler.interpolation`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    /// Hold the previous key's value.
    Step,
    /// Linear (spherical-linear for rotations).
    Linear,
    /// Cubic Hermite spline with per-key in and out tangents.
    CubicSpline,
}

/// Which part of a node's transform a channel drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Property {
    /// Translation (xyz).
    Translation,
    /// Rotation (unit quaternion xyzw).
    Rotation,
    /// Scale (xyz).
    Scale,
}

/// One animated property of one node.
#[derive(Clone, Debug)]
pub struct Channel {
    /// The node driven.
    pub node: NodeId,
    /// What it drives.
    pub property: Property,
    /// How keys are joined.
    pub interpolation: Interpolation,
    /// Key times in seconds, strictly increasing (checked on load).
    pub times: Vec<f32>,
    /// Key values as xyzw (w unused for translation and scale). For
    /// [`Interpolation::CubicSpline`] three per key: in-tangent, value, out-tangent.
    pub values: Vec<Vec4>,
}

impl Channel {
    /// Checks the invariants [`Channel::sample`] relies on.
    pub fn validate(&self) -> Result<(), String> {
        if self.times.is_empty() {
            return Err("channel has no keys".into());
        }
        if self.times.iter().any(|t| !t.is_finite()) {
            return Err("channel has a non-finite key time".into());
        }
        if self.times.windows(2).any(|w| w[1] <= w[0]) {
            return Err("channel key times are not strictly increasing".into());
        }
        let per_key = if self.interpolation == Interpolation::CubicSpline {
            3
        } else {
            1
        };
        if self.values.len() != self.times.len() * per_key {
            return Err(format!(
                "channel has {} keys but {} values ({} per key expected)",
                self.times.len(),
                self.values.len(),
                per_key
            ));
        }
        if self.values.iter().any(|v| !v.is_finite()) {
            return Err("channel has a non-finite value".into());
        }
        Ok(())
    }

    /// Time of the last key.
    pub fn end(&self) -> f32 {
        self.times.last().copied().unwrap_or(0.0)
    }

    fn key_value(&self, k: usize) -> Vec4 {
        match self.interpolation {
            Interpolation::CubicSpline => self.values[3 * k + 1],
            _ => self.values[k],
        }
    }

    /// The channel's value at time `t` (seconds on the clip's clock), clamped to its keys.
    pub fn sample(&self, t: f32) -> Vec4 {
        let n = self.times.len();
        if t <= self.times[0] || n == 1 {
            return self.normalize(self.key_value(0));
        }
        if t >= self.times[n - 1] {
            return self.normalize(self.key_value(n - 1));
        }
        // Largest k with times[k] <= t; k + 1 < n here.
        let k = self.times.partition_point(|&tk| tk <= t) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let dt = t1 - t0;
        let u = (t - t0) / dt;
        let v = match self.interpolation {
            Interpolation::Step => self.values[k],
            Interpolation::Linear => {
                let (a, b) = (self.values[k], self.values[k + 1]);
                if self.property == Property::Rotation {
                    let qa = Quat::from_vec4(a).normalize();
                    let qb = Quat::from_vec4(b).normalize();
                    Vec4::from(qa.slerp(qb, u))
                } else {
                    a.lerp(b, u)
                }
            }
            Interpolation::CubicSpline => {
                // glTF 2.0 spec, Appendix C: p(u) = (2u³−3u²+1)v_k + (u³−2u²+u)·dt·b_k
                //   + (−2u³+3u²)v_{k+1} + (u³−u²)·dt·a_{k+1}, with b_k the out-tangent of
                //   key k and a_{k+1} the in-tangent of key k+1.
                let v0 = self.values[3 * k + 1];
                let b0 = self.values[3 * k + 2];
                let a1 = self.values[3 * (k + 1)];
                let v1 = self.values[3 * (k + 1) + 1];
                let (u2, u3) = (u * u, u * u * u);
                v0 * (2.0 * u3 - 3.0 * u2 + 1.0)
                    + b0 * (dt * (u3 - 2.0 * u2 + u))
                    + v1 * (-2.0 * u3 + 3.0 * u2)
                    + a1 * (dt * (u3 - u2))
            }
        };
        self.normalize(v)
    }

    fn normalize(&self, v: Vec4) -> Vec4 {
        if self.property == Property::Rotation {
            Vec4::from(Quat::from_vec4(v).normalize())
        } else {
            v
        }
    }
}

/// What a clip does past its end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Wrap {
    /// Hold the final pose.
    #[default]
    Clamp,
    /// Start again from the beginning.
    Loop,
}

/// An animation clip: channels sharing one clock.
#[derive(Clone, Debug)]
pub struct Clip {
    /// Name (glTF animation name, or `animation[i]`).
    pub name: String,
    /// The channels.
    pub channels: Vec<Channel>,
    /// Whether the clip plays (all clips play by default; a shot can choose).
    pub enabled: bool,
    /// Behaviour past the end.
    pub wrap: Wrap,
    /// Scene time at which the clip's time 0 plays, in seconds.
    pub start: f32,
    /// Playback speed multiplier.
    pub speed: f32,
}

impl Clip {
    /// A clip that plays from scene time 0 at normal speed and holds its last pose.
    pub fn new(name: String, channels: Vec<Channel>) -> Self {
        Self {
            name,
            channels,
            enabled: true,
            wrap: Wrap::Clamp,
            start: 0.0,
            speed: 1.0,
        }
    }

    /// Duration in seconds: the end of the longest channel.
    pub fn duration(&self) -> f32 {
        self.channels.iter().map(Channel::end).fold(0.0, f32::max)
    }

    /// Converts scene time to this clip's local time (applying start, speed and wrap).
    pub fn local_time(&self, scene_time: f32) -> f32 {
        let t = (scene_time - self.start) * self.speed;
        let d = self.duration();
        match self.wrap {
            Wrap::Loop if d > 0.0 => t.rem_euclid(d),
            _ => t.clamp(0.0, d.max(0.0)),
        }
    }
}

/// A translation/rotation/scale triple, the animatable state of a node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trs {
    /// Translation.
    pub translation: Vec3,
    /// Rotation.
    pub rotation: Quat,
    /// Scale.
    pub scale: Vec3,
}

impl Trs {
    /// Applies one channel value to this triple.
    pub fn apply(&mut self, property: Property, v: Vec4) {
        match property {
            Property::Translation => self.translation = v.truncate(),
            Property::Rotation => self.rotation = Quat::from_vec4(v),
            Property::Scale => self.scale = v.truncate(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel(interp: Interpolation, times: &[f32], values: &[f32]) -> Channel {
        Channel {
            node: 0,
            property: Property::Translation,
            interpolation: interp,
            times: times.to_vec(),
            values: values
                .iter()
                .map(|&x| Vec4::new(x, 0.0, 0.0, 0.0))
                .collect(),
        }
    }

    #[test]
    fn linear_step_and_clamp() {
        let c = channel(Interpolation::Linear, &[1.0, 3.0], &[10.0, 20.0]);
        assert_eq!(c.sample(0.0).x, 10.0);
        assert_eq!(c.sample(2.0).x, 15.0);
        assert_eq!(c.sample(9.0).x, 20.0);
        let s = channel(Interpolation::Step, &[1.0, 3.0], &[10.0, 20.0]);
        assert_eq!(s.sample(2.9).x, 10.0);
        assert_eq!(s.sample(3.0).x, 20.0);
    }

    #[test]
    fn cubic_spline_uses_tangents() {
        // Keys (0, 0) and (1, 1); out-tangent of key 0 = 3, in-tangent of key 1 = 0.
        // Hermite at u = 0.5: 0.5·v1 + 0.125·b0 − 0.125·a1 = 0.5 + 0.375 = 0.875.
        let c = channel(
            Interpolation::CubicSpline,
            &[0.0, 1.0],
            &[0.0, 0.0, 3.0, 0.0, 1.0, 0.0],
        );
        assert!((c.sample(0.5).x - 0.875).abs() < 1e-6);
        // With zero tangents the same keys give the smoothstep value 0.5.
        let flat = channel(
            Interpolation::CubicSpline,
            &[0.0, 1.0],
            &[0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        );
        assert!((flat.sample(0.5).x - 0.5).abs() < 1e-6);
    }

    #[test]
    fn clip_clock_wraps_and_clamps() {
        let mut clip = Clip::new(
            "c".into(),
            vec![
                channel(Interpolation::Linear, &[0.0, 2.0], &[0.0, 1.0]),
                channel(Interpolation::Linear, &[0.0, 4.0], &[0.0, 1.0]),
            ],
        );
        assert_eq!(clip.duration(), 4.0);
        assert_eq!(clip.local_time(5.0), 4.0);
        clip.wrap = Wrap::Loop;
        assert_eq!(clip.local_time(5.0), 1.0);
    }

    #[test]
    fn validation_rejects_bad_keys() {
        let mut c = channel(Interpolation::Linear, &[0.0, 0.0], &[1.0, 2.0]);
        assert!(c.validate().is_err());
        c.times = vec![0.0, 1.0];
        assert!(c.validate().is_ok());
        c.values.pop();
        assert!(c.validate().is_err());
    }
}
