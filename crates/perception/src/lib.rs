//! The perceptual model of attend (SPEC §1, §5, §9): viewing geometry, Daly's
//! spatiotemporal contrast sensitivity function, retinal velocity under task-driven eye
//! tracking, and the error-conspicuity map that tells the progressive renderer where
//! remaining error would be seen. Pure math on buffers: it knows nothing of renderers.
//!
//! ```
//! use attend_perception::{Accuracy, Csf, EcParams, FrameBuffers, Viewing, ec_map};
//!
//! // Daly's CSF at 4 cycles/degree for a fixating eye (SPEC §5 reference value).
//! assert!((Csf::default().sensitivity(4.0, 0.15) - 237.28).abs() < 0.01);
//!
//! // A 64×48 frame with 2 noisy samples per pixel, all of it task-relevant.
//! let (w, h) = (64, 48);
//! let n = w * h;
//! let sum = vec![[1.0f32; 3]; n];
//! let sum_sq = vec![[0.8f32; 3]; n]; // mean 0.5, sample variance 0.3
//! let buffers = FrameBuffers {
//!     width: w,
//!     height: h,
//!     sum: &sum,
//!     sum_sq: &sum_sq,
//!     count: &vec![2; n],
//!     accuracy: &vec![Accuracy::Estimated(0.8); n],
//!     motion: &vec![[0.0; 2]; n],
//!     importance: &vec![3.0; n],
//! };
//! let map = ec_map(&buffers, Viewing::paper(640), &EcParams::default()).unwrap();
//! assert!(!map.is_zero());
//! ```
#![deny(missing_docs)]

pub mod colormap;
pub mod csf;
pub mod ec;
pub mod eccentricity;
pub mod mask;
pub mod spectral;
pub mod tracking;
pub mod viewing;
pub mod visibility;

pub use csf::{Csf, CsfVariant};
pub use ec::{
    Accuracy, EcMap, EcParams, FrameBuffers, FrameData, Neighbourhood, PerceptionError, ec_map,
    ec_map_into, ec_map_update, saliency,
};
pub use eccentricity::{Eccentricity, Fixation};
pub use mask::PixelMask;
pub use tracking::{Pursuit, Tracking};
pub use viewing::Viewing;
pub use visibility::{Visibility, VisibilityInputs};

/// Error conspicuity of one region (SPEC §5): `EC = S · max(E · CSF / ND − 1, 0)` for
/// saliency `s`, relative error `e`, contrast sensitivity `csf` and noticeable difference
/// `nd` (in JNDs).
pub fn error_conspicuity(s: f64, e: f64, csf: f64, nd: f64) -> f64 {
    s * (e * csf / nd - 1.0).max(0.0)
}
