//! The paper-exact estimator (`estimator = "paper"`): each pixel's relative error from
//! its own samples (SPEC §3's literal reading: σ/μ of the pixel, neighbours for one
//! sample) and the quadtree EC map of SPEC §5 pooled over those samples, both kept up to
//! date incrementally round after round. Kept so that the paper's model can be compared
//! with the default one; it reads each pixel's own samples to decide where to sample,
//! which biases the frame (see [`crate::noise`]).

use attend_perception::{
    Accuracy, EcMap, EcParams, FrameBuffers, PixelMask, Viewing, ec_map_update,
};

use crate::estimate::{PixelErrors, Samples, Updated};
use crate::ibr::Reuse;
use crate::maps::Maps;
use crate::schedule::Priority;

/// The paper-exact estimator's state for one frame.
pub(crate) struct Paper {
    /// Rank by EC (task mode) or by error alone (adaptive).
    task: bool,
    viewing: Viewing,
    params: EcParams,
    errors: PixelErrors,
    ec: EcMap,
}

impl Paper {
    /// No estimate yet.
    pub fn new(
        task: bool,
        samples: &Samples,
        maps: &Maps,
        viewing: Viewing,
        params: &EcParams,
    ) -> Self {
        Self {
            task,
            viewing,
            params: *params,
            errors: PixelErrors::new(samples, maps),
            ec: EcMap::new(),
        }
    }

    /// The errors IBR judges by: those of the first-order samples alone.
    pub fn errors_before_reuse(&self, samples: &Samples, maps: &Maps) -> Vec<Accuracy> {
        self.errors.estimate(samples, maps)
    }

    /// Takes the reused estimates the paper's way: the old colour becomes the pixel's
    /// one sample, which keeps the degraded error until the pixel is refined.
    pub fn reuse(&mut self, samples: &mut Samples, reuses: &[Reuse]) {
        for r in reuses {
            self.errors.reuse(samples, r.pixel, r.color, r.error);
        }
    }

    /// Brings the error estimates and the EC map up to date with the samples.
    pub fn evaluate(&mut self, samples: &Samples, maps: &Maps) {
        self.errors.update(samples, maps);
        let buffers = FrameBuffers {
            width: maps.width,
            height: maps.height,
            sum: &samples.sum,
            sum_sq: &samples.sum_sq,
            count: &samples.count,
            accuracy: self.errors.accuracy(),
            motion: &maps.motion,
            importance: &maps.task,
        };
        let result = match self.errors.updated() {
            // A fresh map: the update computes it in full and keeps its trees.
            Updated::All => {
                self.ec = EcMap::new();
                let none = PixelMask::new(maps.width, maps.height);
                ec_map_update(&buffers, self.viewing, &self.params, &mut self.ec, &none)
            }
            Updated::Pixels(changed) if changed.is_empty() => Ok(()),
            Updated::Pixels(changed) => {
                ec_map_update(&buffers, self.viewing, &self.params, &mut self.ec, changed)
            }
        };
        result.expect("the framework's buffers are consistent");
    }

    /// Adds a batch of samples (each pixel at most once), noting what they change.
    pub fn add(
        &mut self,
        samples: &mut Samples,
        width: usize,
        batch: &mut [(usize, [f32; 3])],
        in_pixel_order: bool,
        refined: &mut PixelMask,
    ) {
        self.errors
            .add(samples, width, batch, in_pixel_order, refined);
    }

    /// The EC map, or `None` where ranking by error alone.
    pub fn primary(&self) -> Option<&[f32]> {
        self.task.then_some(&self.ec.ec[..])
    }

    /// Pixel `i`'s refinement key (SPEC §6): EC ↓ (task mode), error ↓, count ↑, pixel ↑.
    pub fn key(&self, samples: &Samples, i: usize) -> u128 {
        let ec = if self.task { self.ec.ec[i] } else { 0.0 };
        Priority::new(i, ec, self.errors.accuracy()[i], samples.count[i]).packed()
    }

    /// The last accuracy.
    pub fn accuracy(&self) -> &[Accuracy] {
        self.errors.accuracy()
    }

    /// The last EC map.
    pub fn ec_map(&self) -> &EcMap {
        &self.ec
    }
}
