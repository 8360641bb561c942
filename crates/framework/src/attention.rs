//! What a frame attends to: the entity ranking of the task file, importance per pixel
//! from outside it (recorded gaze, a saliency model, a model of one's own), and the
//! built-in bottom-up saliency term. All of it shapes task mode's task map S(x) only; the
//! task-blind modes see importance 1 everywhere.
//!
//! ```
//! use attend_framework::{Attention, Combine, Maps};
//!
//! // A gaze-contingent frame: importance falls off from the pixel (8, 6).
//! let gaze = |m: &Maps| -> Vec<f32> {
//!     (0..m.width * m.height)
//!         .map(|i| {
//!             let (dx, dy) = ((i % m.width) as f32 - 8.0, (i / m.width) as f32 - 6.0);
//!             (-(dx * dx + dy * dy) / 32.0).exp()
//!         })
//!         .collect()
//! };
//! let attention = Attention { pixels: Some(&gaze), combine: Combine::Replace, ..Attention::objects(&[3.0]) };
//! assert_eq!(attention.objects, &[3.0]);
//! ```

use crate::maps::Maps;

/// Importance per pixel from outside the task file, computed once per frame from the
/// frame's maps (object ids, depth, motion, and the task map of the entity ranking).
pub trait PixelImportance: Sync {
    /// Non-negative importance per pixel, `maps.width · maps.height` values, row-major
    /// from the top-left. A result of another length, or a value that is negative or not
    /// finite, is a caller's error: front ends check it first ([`check`]); the framework
    /// treats such a value as 0 and a map of the wrong length as absent.
    fn importance(&self, maps: &Maps) -> Vec<f32>;
}

impl<F: Fn(&Maps) -> Vec<f32> + Sync> PixelImportance for F {
    fn importance(&self, maps: &Maps) -> Vec<f32> {
        self(maps)
    }
}

/// How importance from outside combines with the task map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Combine {
    /// S(x) · I(x): the task still decides, outside importance modulates it (gaze on a
    /// task object counts most).
    #[default]
    Multiply,
    /// I(x) alone: the task file's ranking is ignored (gaze-contingent rendering).
    Replace,
}

/// What one frame attends to.
#[derive(Clone, Copy)]
pub struct Attention<'a> {
    /// The entity ranking: task importance per object id (ids beyond it count as 1).
    pub objects: &'a [f32],
    /// Importance per pixel from outside the task file, if any.
    pub pixels: Option<&'a dyn PixelImportance>,
    /// How `pixels` combines with the task map.
    pub combine: Combine,
    /// Where the viewer is known to look in this frame (pixels from the top left, e.g.
    /// recorded gaze): the eccentricity of the error-conspicuity model is then measured
    /// from these points, and the eye pursues what lies under them, instead of the
    /// nearest task object (the default estimator, task mode; points outside the frame
    /// are ignored, and none inside falls back to the task objects).
    pub fixations: Option<&'a [[f32; 2]]>,
}

impl<'a> Attention<'a> {
    /// The entity ranking alone.
    pub fn objects(objects: &'a [f32]) -> Self {
        Self {
            objects,
            pixels: None,
            combine: Combine::Multiply,
            fixations: None,
        }
    }
}

/// Why an importance map cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ImportanceError {
    /// The map has the wrong number of pixels.
    #[error("an importance map of {found} values for a {width}×{height} frame ({} expected)", width * height)]
    Size {
        /// Values found.
        found: usize,
        /// Frame width.
        width: usize,
        /// Frame height.
        height: usize,
    },
    /// A value is negative or not finite.
    #[error("importance {value} at pixel ({x}, {y}): expected a finite value ≥ 0")]
    Value {
        /// The value.
        value: f32,
        /// Its column.
        x: usize,
        /// Its row.
        y: usize,
    },
}

/// Checks that `map` is a usable importance map for a `width`×`height` frame.
pub fn check(map: &[f32], width: usize, height: usize) -> Result<(), ImportanceError> {
    if map.len() != width * height {
        return Err(ImportanceError::Size {
            found: map.len(),
            width,
            height,
        });
    }
    match map.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
        Some(i) => Err(ImportanceError::Value {
            value: map[i],
            x: i % width,
            y: i / width,
        }),
        None => Ok(()),
    }
}

/// The task map with outside importance applied.
pub(crate) fn apply(task: &mut [f32], outside: &[f32], combine: Combine) {
    if outside.len() != task.len() {
        return;
    }
    for (t, &o) in task.iter_mut().zip(outside) {
        let o = if o.is_finite() && o >= 0.0 { o } else { 0.0 };
        *t = match combine {
            Combine::Multiply => *t * o,
            Combine::Replace => o,
        };
    }
}

/// The task map blended with bottom-up saliency (0..1) as Sundstedt et al. 2005 combine
/// task and saliency maps, a weighted sum of the two normalised maps: S'(x) = S_max ·
/// ((1 − w) · S(x) / S_max + w · saliency(x)), so the frame's most important pixel keeps
/// its importance and a weight of 0 leaves the map as it is.
pub(crate) fn blend_saliency(task: &mut [f32], saliency: &[f32], weight: f32) {
    let weight = weight.clamp(0.0, 1.0);
    let most = task.iter().copied().fold(0.0f32, f32::max);
    if weight == 0.0 || most <= 0.0 || saliency.len() != task.len() {
        return;
    }
    for (t, &s) in task.iter_mut().zip(saliency) {
        *t = most * ((1.0 - weight) * *t / most + weight * s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outside_importance_multiplies_or_replaces() {
        let mut task = vec![3.0, 1.0, 1.0];
        apply(&mut task, &[0.5, 2.0, f32::NAN], Combine::Multiply);
        assert_eq!(task, [1.5, 2.0, 0.0]);
        let mut task = vec![3.0, 1.0];
        apply(&mut task, &[0.25, 4.0], Combine::Replace);
        assert_eq!(task, [0.25, 4.0]);
        // A map of another size is not applied.
        let mut task = vec![3.0, 1.0];
        apply(&mut task, &[0.0], Combine::Replace);
        assert_eq!(task, [3.0, 1.0]);
    }

    #[test]
    fn saliency_blends_as_a_weighted_sum_of_normalised_maps() {
        let mut task = vec![3.0, 1.0, 1.0];
        blend_saliency(&mut task, &[0.0, 1.0, 0.5], 0.5);
        // 3 · (0.5 · [1, 1/3, 1/3] + 0.5 · [0, 1, 0.5])
        let expected = [1.5, 2.0, 1.25];
        for (t, e) in task.iter().zip(expected) {
            assert!((t - e).abs() < 1e-6, "{task:?}");
        }
        let mut task = vec![3.0, 1.0];
        blend_saliency(&mut task, &[1.0, 1.0], 0.0);
        assert_eq!(task, [3.0, 1.0]);
    }

    #[test]
    fn check_names_the_size_and_the_bad_pixel() {
        assert!(check(&[1.0; 6], 3, 2).is_ok());
        let e = check(&[1.0; 5], 3, 2).unwrap_err();
        assert_eq!(
            e.to_string(),
            "an importance map of 5 values for a 3×2 frame (6 expected)"
        );
        let e = check(&[1.0, 1.0, 1.0, 1.0, -2.0, 1.0], 3, 2).unwrap_err();
        assert_eq!(
            e.to_string(),
            "importance -2 at pixel (1, 1): expected a finite value ≥ 0"
        );
    }
}
