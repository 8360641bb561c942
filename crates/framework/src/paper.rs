//! The paper-exact estimator (`estimator = "paper"`): each pixel's relative error from
//! its own samples (SPEC §3's literal reading: σ/μ of the pixel, neighbours for one
//! sample) and the quadtree EC map of SPEC §5 pooled over those samples, both kept up to
//! date incrementally round after round. Kept so that the paper's model can be compared
//! with the default one; it reads each pixel's own samples to decide where to sample,
//! which biases the frame (see [`crate::noise`]).

use attend_perception::{
    Accuracy, EcMap, EcParams, FrameBuffers, PixelMask, Viewing, ec_map_update,
};

use crate::estimate::{self, Changes, Samples};
use crate::ibr::Reuse;
use crate::maps::Maps;
use crate::schedule::Priority;

/// The paper-exact estimator's state for one frame.
pub(crate) struct Paper {
    /// Rank by EC (task mode) or by error alone (adaptive).
    task: bool,
    viewing: Viewing,
    params: EcParams,
    accuracy: Vec<Accuracy>,
    ec: EcMap,
    /// Whether `accuracy` and `ec` describe the samples (else they are to be computed
    /// in full).
    estimated: bool,
    changes: Changes,
    /// Per pixel whose one sample was reused, the degraded error it keeps.
    reused: Vec<Option<f32>>,
    background: PixelMask,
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
            accuracy: Vec::new(),
            ec: EcMap::new(),
            estimated: false,
            changes: Changes::new(samples, maps.width, maps.height),
            reused: vec![None; maps.width * maps.height],
            background: maps.background(),
        }
    }

    /// The errors IBR judges by: those of the first-order samples alone.
    pub fn errors_before_reuse(&self, samples: &Samples, maps: &Maps) -> Vec<Accuracy> {
        let mut out = Vec::new();
        estimate::relative_errors(samples, maps, &self.reused, &mut out);
        out
    }

    /// Takes the reused estimates the paper's way: the old colour becomes the pixel's
    /// one sample, which keeps the degraded error until the pixel is refined.
    pub fn reuse(&mut self, samples: &mut Samples, reuses: &[Reuse]) {
        for r in reuses {
            samples.reuse(r.pixel, r.color, 1.0, true);
            self.reused[r.pixel] = Some(r.error);
        }
        self.estimated = false;
    }

    /// Brings the error estimates and the EC map up to date with the samples.
    pub fn evaluate(&mut self, samples: &Samples, maps: &Maps) {
        let full = !self.estimated;
        if full {
            estimate::relative_errors(samples, maps, &self.reused, &mut self.accuracy);
        } else {
            estimate::update_errors(
                samples,
                maps,
                &self.reused,
                &mut self.accuracy,
                &self.changes,
            );
        }
        let buffers = FrameBuffers {
            width: maps.width,
            height: maps.height,
            sum: &samples.sum,
            sum_sq: &samples.sum_sq,
            count: &samples.count,
            accuracy: &self.accuracy,
            motion: &maps.motion,
            importance: &maps.task,
        };
        let result = if full {
            // (A fresh map: the update computes it in full and keeps its trees.)
            self.ec = EcMap::new();
            ec_map_update(
                &buffers,
                self.viewing,
                &self.params,
                &mut self.ec,
                self.changes.pixels(),
            )
        } else if self.changes.pixels().is_empty() {
            Ok(())
        } else {
            ec_map_update(
                &buffers,
                self.viewing,
                &self.params,
                &mut self.ec,
                self.changes.pixels(),
            )
        };
        result.expect("the framework's buffers are consistent");
        if full {
            self.changes = Changes::new(samples, maps.width, maps.height);
        } else {
            self.changes.clear();
        }
        self.estimated = true;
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
        if !self.estimated {
            samples.add_batch(width, batch, in_pixel_order, None);
            for &(i, _) in batch.iter() {
                refined.insert(i);
            }
            return;
        }
        let note = estimate::Note {
            background: &self.background,
            refined,
            accuracy: &mut self.accuracy,
            changes: &mut self.changes,
        };
        samples.add_batch(width, batch, in_pixel_order, Some(note));
        self.changes.spread();
    }

    /// The EC map, or `None` where ranking by error alone.
    pub fn primary(&self) -> Option<&[f32]> {
        self.task.then_some(&self.ec.ec[..])
    }

    /// Pixel `i`'s refinement key (SPEC §6): EC ↓ (task mode), error ↓, count ↑, pixel ↑.
    pub fn key(&self, samples: &Samples, i: usize) -> u128 {
        let ec = if self.task { self.ec.ec[i] } else { 0.0 };
        Priority::new(i, ec, self.accuracy[i], samples.count[i]).packed()
    }

    /// The last accuracy.
    pub fn accuracy(&self) -> &[Accuracy] {
        &self.accuracy
    }

    /// The last EC map.
    pub fn ec_map(&self) -> &EcMap {
        &self.ec
    }
}
