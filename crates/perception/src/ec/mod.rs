//! The error-conspicuity (EC) map of a frame (SPEC §5): how visible each pixel's
//! remaining rendering error is to a viewer doing the task.
//!
//! The image is cut into cells of `cell_deg` degrees; inside each cell a quadtree runs
//! down to single pixels. Every node pools its pixels' samples and evaluates
//! `EC = S · max(E · CSF(ρ, v_R) / ND − 1, 0)` with ρ from the node's size, E the
//! relative standard error of its pooled mean, v_R from its mean motion and saliency S.
//! A pixel's EC is the largest over the nodes that cover it.

mod evaluate;
mod quadtree;
mod saliency;
mod update;

pub use saliency::{Neighbourhood, saliency};

use crate::csf::Csf;
use crate::eccentricity::Eccentricity;
use crate::mask::PixelMask;
use crate::tracking::Tracking;
use crate::viewing::Viewing;
use quadtree::Tree;
use update::compute;

/// Cell size, degrees of visual angle (SPEC §5: the 2° fovea; ranimove uses 1°).
pub const CELL_DEG: f64 = 2.0;
/// Noticeable difference: EC counts error beyond ND just-noticeable differences
/// (SPEC §5: ND = 2 JND).
pub const ND_JND: f64 = 2.0;
/// Nodes whose spatial frequency exceeds this are skipped, cycles/degree (SPEC §5).
pub const MAX_CPD: f64 = 30.0;
/// EC values below this count as zero (SPEC §5).
pub const EC_FLOOR: f64 = 0.01;
/// A node with fewer samples than this takes its pixels' own error estimates instead of
/// the pooled standard error (SPEC §5, the neighbour rule of §3).
pub const MIN_POOLED_SAMPLES: u64 = 5;
/// Mean luminance below which a relative error is taken as 1 (SPEC §3: floor 1e-14).
pub const LUMINANCE_FLOOR: f64 = 1e-14;
/// Smallest retinal velocity fed to the CSF, deg/s: k(v) has log(v) in it, so v_R = 0
/// (possible when pursuit exactly cancels image motion less drift) would give NaN.
pub const MIN_RETINAL_VELOCITY: f64 = 1e-6;
/// Relative error assumed for a pixel whose error is unknown: 100 %, which keeps it
/// conspicuous until it is sampled.
pub const UNKNOWN_RELATIVE_ERROR: f64 = 1.0;

/// Rec. 709 luminance weights, used to turn a colour's error into a relative one.
pub const LUMINANCE_WEIGHTS: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// Rec. 709 luminance of a linear RGB colour, by [`LUMINANCE_WEIGHTS`].
pub fn luminance(c: [f32; 3]) -> f64 {
    c.iter()
        .zip(LUMINANCE_WEIGHTS)
        .map(|(&v, w)| v as f64 * w)
        .sum()
}

/// How well a pixel's value is known.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Accuracy {
    /// No estimate yet (no samples, no same-object neighbours).
    #[default]
    Unknown,
    /// Relative error estimated (from own samples or same-object neighbours).
    Estimated(f32),
    /// Known exactly (e.g. a ray that escaped to a constant background).
    Exact,
}

/// Per-pixel buffers of a frame, all `width × height` long, row-major from the top-left.
#[derive(Clone, Copy, Debug)]
pub struct FrameBuffers<'a> {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Σc per pixel (linear RGB).
    pub sum: &'a [[f32; 3]],
    /// Σc² per pixel, per channel.
    pub sum_sq: &'a [[f32; 3]],
    /// Number of samples per pixel.
    pub count: &'a [u32],
    /// Per-pixel accuracy (the framework's estimate, SPEC §3).
    pub accuracy: &'a [Accuracy],
    /// Image motion in pixels per frame (zero where unknown).
    pub motion: &'a [[f32; 2]],
    /// Task importance S(x) (SPEC §2: the task map).
    pub importance: &'a [f32],
}

/// The per-pixel inputs of an EC map, owned: for a caller that assembles a frame itself
/// (another renderer's output, a test, a benchmark). [`FrameData::buffers`] lends them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameData {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Σc per pixel (linear RGB).
    pub sum: Vec<[f32; 3]>,
    /// Σc² per pixel, per channel.
    pub sum_sq: Vec<[f32; 3]>,
    /// Number of samples per pixel.
    pub count: Vec<u32>,
    /// Per-pixel accuracy.
    pub accuracy: Vec<Accuracy>,
    /// Image motion in pixels per frame.
    pub motion: Vec<[f32; 2]>,
    /// Task importance.
    pub importance: Vec<f32>,
}

impl FrameData {
    /// A `width × height` frame without samples: errors unknown, no motion, importance 1.
    pub fn new(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            sum: vec![[0.0; 3]; n],
            sum_sq: vec![[0.0; 3]; n],
            count: vec![0; n],
            accuracy: vec![Accuracy::Unknown; n],
            motion: vec![[0.0; 2]; n],
            importance: vec![1.0; n],
        }
    }

    /// The frame as the EC map's input.
    pub fn buffers(&self) -> FrameBuffers<'_> {
        FrameBuffers {
            width: self.width,
            height: self.height,
            sum: &self.sum,
            sum_sq: &self.sum_sq,
            count: &self.count,
            accuracy: &self.accuracy,
            motion: &self.motion,
            importance: &self.importance,
        }
    }
}

/// Parameters of the EC map; `Default` gives SPEC §5's values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EcParams {
    /// Cell size in degrees.
    pub cell_deg: f64,
    /// ND in JNDs.
    pub nd: f64,
    /// Spatial-frequency cut-off, cycles/degree.
    pub max_cpd: f64,
    /// EC below this is zero.
    pub ec_floor: f64,
    /// Fewest samples for the pooled error.
    pub min_pooled_samples: u64,
    /// Motion-blur shutter fraction in [0, 1] (0: no blur masking).
    pub shutter: f64,
    /// Frame rate, frames per second (image velocity = motion · fps / ppd).
    pub fps: f64,
    /// The CSF.
    pub csf: Csf,
    /// The eye-tracking model.
    pub tracking: Tracking,
    /// How sensitivity falls with eccentricity from the task objects (applied by
    /// [`crate::visibility::Visibility`]; the paper's quadtree map, [`ec_map`], is
    /// foveal everywhere).
    pub eccentricity: Eccentricity,
    /// Which pixels around a task object share its importance.
    pub saliency: Neighbourhood,
}

impl Default for EcParams {
    fn default() -> Self {
        Self {
            cell_deg: CELL_DEG,
            nd: ND_JND,
            max_cpd: MAX_CPD,
            ec_floor: EC_FLOOR,
            min_pooled_samples: MIN_POOLED_SAMPLES,
            shutter: 0.0,
            fps: 24.0,
            csf: Csf::default(),
            tracking: Tracking::default(),
            eccentricity: Eccentricity::magnification(),
            saliency: Neighbourhood::Disc,
        }
    }
}

/// Why an EC map cannot be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PerceptionError {
    /// A buffer's length is not width × height.
    #[error("buffer {name} has {len} entries, expected {expected} (width × height)")]
    BufferSize {
        /// Which buffer.
        name: &'static str,
        /// Its length.
        len: usize,
        /// width × height.
        expected: usize,
    },
    /// A parameter is out of range.
    #[error("parameter {name} = {value} is out of range: {expected}")]
    Parameter {
        /// Which parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
}

/// Error conspicuity per pixel.
///
/// Two maps are equal when their sizes, ECs and saliencies are; the quadtrees a map keeps
/// for [`ec_map_update`] take no part.
#[derive(Clone, Debug, Default)]
pub struct EcMap {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// EC per pixel (0 where invisible).
    pub ec: Vec<f32>,
    /// Saliency per pixel: the importance dilated by the 4-neighbour check (a
    /// diagnostic; see [`saliency`]).
    pub saliency: Vec<f32>,
    /// The quadtrees behind `ec`, for updates.
    tree: Tree,
}

impl PartialEq for EcMap {
    fn eq(&self, o: &Self) -> bool {
        self.width == o.width
            && self.height == o.height
            && self.ec == o.ec
            && self.saliency == o.saliency
    }
}

impl EcMap {
    /// An empty map, to be filled by [`ec_map_into`] (which reuses its buffers).
    pub fn new() -> Self {
        Self::default()
    }

    /// A map of per-pixel ECs and saliencies computed elsewhere (such as from
    /// [`crate::Visibility`]); it keeps no quadtrees, so [`ec_map_update`] recomputes it.
    pub fn from_parts(width: usize, height: usize, ec: Vec<f32>, saliency: Vec<f32>) -> Self {
        Self {
            width,
            height,
            ec,
            saliency,
            tree: Tree::default(),
        }
    }

    /// Whether no error is conspicuous anywhere (the "until invisible" stop rule).
    pub fn is_zero(&self) -> bool {
        self.ec.iter().all(|&e| e == 0.0)
    }

    /// Largest EC.
    pub fn max(&self) -> f32 {
        self.ec.iter().copied().fold(0.0, f32::max)
    }

    /// Mean EC over all pixels.
    pub fn mean(&self) -> f64 {
        if self.ec.is_empty() {
            return 0.0;
        }
        self.ec.iter().map(|&e| e as f64).sum::<f64>() / self.ec.len() as f64
    }
}

impl FrameBuffers<'_> {
    fn check(&self) -> Result<(), PerceptionError> {
        let expected = self.width * self.height;
        let lens = [
            ("sum", self.sum.len()),
            ("sum_sq", self.sum_sq.len()),
            ("count", self.count.len()),
            ("accuracy", self.accuracy.len()),
            ("motion", self.motion.len()),
            ("importance", self.importance.len()),
        ];
        for (name, len) in lens {
            if len != expected {
                return Err(PerceptionError::BufferSize {
                    name,
                    len,
                    expected,
                });
            }
        }
        Ok(())
    }
}

impl EcParams {
    /// The paper's model exactly: SPEC §5's constants, the paper's tracking (no drift
    /// floor), no eccentricity.
    pub fn paper() -> Self {
        Self {
            tracking: Tracking::paper(),
            eccentricity: Eccentricity::None,
            saliency: Neighbourhood::Cross,
            ..Self::default()
        }
    }

    pub(crate) fn check(&self, viewing: &Viewing) -> Result<(), PerceptionError> {
        let checks: [(&'static str, f64, bool, &'static str); 6] = [
            (
                "ppd",
                viewing.ppd,
                viewing.ppd > 0.0 && viewing.ppd.is_finite(),
                "> 0",
            ),
            (
                "cell_deg",
                self.cell_deg,
                self.cell_deg > 0.0 && self.cell_deg.is_finite(),
                "> 0",
            ),
            ("nd", self.nd, self.nd > 0.0 && self.nd.is_finite(), "> 0"),
            (
                "fps",
                self.fps,
                self.fps > 0.0 && self.fps.is_finite(),
                "> 0",
            ),
            (
                "shutter",
                self.shutter,
                (0.0..=1.0).contains(&self.shutter),
                "[0, 1]",
            ),
            ("max_cpd", self.max_cpd, self.max_cpd > 0.0, "> 0"),
        ];
        for (name, value, ok, expected) in checks {
            if !ok {
                return Err(PerceptionError::Parameter {
                    name,
                    value,
                    expected,
                });
            }
        }
        Ok(())
    }
}

/// Computes the EC map of a frame. Runs in parallel over bands of cells; the result does
/// not depend on the thread count.
pub fn ec_map(
    buffers: &FrameBuffers,
    viewing: Viewing,
    params: &EcParams,
) -> Result<EcMap, PerceptionError> {
    let mut map = EcMap::new();
    ec_map_into(buffers, viewing, params, &mut map)?;
    Ok(map)
}

/// [`ec_map`] writing into `map`, reusing its buffers (the progressive renderer computes
/// a map after every refinement round).
pub fn ec_map_into(
    buffers: &FrameBuffers,
    viewing: Viewing,
    params: &EcParams,
    map: &mut EcMap,
) -> Result<(), PerceptionError> {
    compute(buffers, viewing, params, map, None, false)
}

/// Updates `map` — an earlier result of [`ec_map_into`] or of this function for the same
/// frame, with the same importance, motion, viewing and parameters — after the samples or
/// error estimates of the pixels in `changed` changed. The result equals a full
/// recomputation. The first update after [`ec_map_into`] — or of a map of another size,
/// such as a new one — computes the map in full and keeps its quadtrees (with what is
/// constant within the frame: each node's CSF, the highest importance); later ones
/// re-pool only the nodes holding a changed pixel and their ancestors.
pub fn ec_map_update(
    buffers: &FrameBuffers,
    viewing: Viewing,
    params: &EcParams,
    map: &mut EcMap,
    changed: &PixelMask,
) -> Result<(), PerceptionError> {
    let same_frame = map.width == buffers.width
        && map.height == buffers.height
        && map.ec.len() == buffers.width * buffers.height
        && changed.width() == buffers.width
        && changed.height() == buffers.height;
    compute(
        buffers,
        viewing,
        params,
        map,
        same_frame.then_some(changed),
        true,
    )
}
