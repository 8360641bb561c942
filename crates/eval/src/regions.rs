//! Where a score is taken: the whole frame, the task objects dilated by one degree (the
//! paper's region of interest), the rest; and a foveated weighting that falls with
//! eccentricity from the nearest task object, as for a viewer who fixates it.

use attend_perception::eccentricity::squared_distance;
use serde::Serialize;

use crate::error::{EvalError, Result};

/// Dilation of the task objects into the task region, degrees of visual angle: the
/// fovea's radius, within which the paper's viewer resolves a task object's detail.
pub const TASK_DILATION_DEG: f64 = 1.0;
/// Linear term of the cortical magnification factor relative to the fovea's, per degree
/// of eccentricity: M(e)/M₀ = 1 / (1 + a·e + b·e³) (Rovamo & Virsu 1979, "An estimation
/// and application of the human cortical magnification factor", Exp. Brain Res. 37).
pub const MAGNIFICATION_A_PER_DEG: f32 = 0.33;
/// Cubic term of that factor, per degree³ (ibid.).
pub const MAGNIFICATION_B_PER_DEG3: f32 = 0.000_07;

/// One of the regions a comparison reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Region {
    /// Every pixel.
    Whole,
    /// The task objects dilated by [`TASK_DILATION_DEG`].
    Task,
    /// Every pixel outside the task region.
    Rest,
}

impl Region {
    /// The three regions, in report order.
    pub const ALL: [Region; 3] = [Region::Whole, Region::Task, Region::Rest];

    /// The region's name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Region::Whole => "whole",
            Region::Task => "task",
            Region::Rest => "rest",
        }
    }
}

/// The regions of one frame.
#[derive(Clone, Debug)]
pub struct Regions {
    width: usize,
    height: usize,
    task: Vec<bool>,
    /// Eccentricity of each pixel from the nearest task-object pixel, degrees.
    eccentricity_deg: Vec<f32>,
}

impl Regions {
    /// The regions of a frame whose task objects are the pixels marked `true`, seen at
    /// `ppd` pixels per degree. Without any task object the task region is empty and
    /// every pixel is at infinite eccentricity.
    pub fn new(task_objects: &[bool], width: usize, height: usize, ppd: f64) -> Result<Self> {
        if task_objects.len() != width * height {
            return Err(EvalError::Size {
                what: "the task mask".into(),
                got_w: task_objects.len(),
                got_h: 1,
                want_w: width,
                want_h: height,
            });
        }
        if !(ppd.is_finite() && ppd > 0.0) {
            return Err(EvalError::Viewing(format!(
                "{ppd} pixels per degree: expected a positive number"
            )));
        }
        let d2 = squared_distance(task_objects, width, height);
        let radius = TASK_DILATION_DEG * ppd;
        Ok(Self {
            width,
            height,
            task: d2.iter().map(|&d| d <= radius * radius).collect(),
            eccentricity_deg: d2.iter().map(|&d| (d.sqrt() / ppd) as f32).collect(),
        })
    }

    /// The regions of a task map (importance per pixel, as `attend render --maps`
    /// writes it): the task objects are the pixels of importance above 1.
    pub fn from_importance(
        importance: &[f32],
        width: usize,
        height: usize,
        ppd: f64,
    ) -> Result<Self> {
        let objects: Vec<bool> = importance.iter().map(|&i| i > 1.0).collect();
        Self::new(&objects, width, height, ppd)
    }

    /// Width and height.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Whether pixel `i` belongs to `region`.
    pub fn contains(&self, region: Region, i: usize) -> bool {
        match region {
            Region::Whole => true,
            Region::Task => self.task[i],
            Region::Rest => !self.task[i],
        }
    }

    /// The pixels of `region`, as a mask.
    pub fn mask(&self, region: Region) -> Vec<bool> {
        (0..self.task.len())
            .map(|i| self.contains(region, i))
            .collect()
    }

    /// How many pixels `region` has.
    pub fn count(&self, region: Region) -> usize {
        (0..self.task.len())
            .filter(|&i| self.contains(region, i))
            .count()
    }

    /// Eccentricity of each pixel from the nearest task object, degrees (∞ without one).
    pub fn eccentricity_deg(&self) -> &[f32] {
        &self.eccentricity_deg
    }

    /// Foveated pooling weight of each pixel for a viewer fixating the nearest task
    /// object: the cortical magnification factor there relative to the fovea's
    /// (Rovamo & Virsu 1979; [`MAGNIFICATION_A_PER_DEG`], [`MAGNIFICATION_B_PER_DEG3`]),
    /// by which contrast sensitivity falls with eccentricity. Without a task object every
    /// weight is 1 (no fixation known).
    pub fn foveated_weights(&self) -> Vec<f32> {
        let any = self.eccentricity_deg.iter().any(|e| e.is_finite());
        let (a, b) = (MAGNIFICATION_A_PER_DEG, MAGNIFICATION_B_PER_DEG3);
        self.eccentricity_deg
            .iter()
            .map(|&e| {
                if any {
                    1.0 / (1.0 + a * e + b * e * e * e)
                } else {
                    1.0
                }
            })
            .collect()
    }
}
