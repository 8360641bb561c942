//! Perceptual judges for renderers, per task region: what the viewer looks at, and the
//! rest.
//!
//! `attend`'s claim is that at the same cost the task objects a viewer attends to are
//! better, and what the viewer ignores is not made visibly worse. This crate measures
//! both, against a reference image or frame sequence from any renderer, with no
//! dependency on one:
//!
//! * [`metrics`]: relMSE of the linear values, FLIP (NVIDIA FLIP 1.7 through the
//!   pure-Rust `flip-rs`; LDR on what the display shows, HDR on the linear values) and
//!   ColorVideoVDP JOD (model v0.5.7 through the pure-Rust `colorvideovdp`) for images
//!   and sequences, on a display model built from the viewing conditions ([`Display`]);
//! * [`regions`]: the whole frame, the task objects dilated by one degree (the paper's
//!   region of interest) and the rest, and a foveated weighting by cortical
//!   magnification around the nearest task object;
//! * [`compare()`]: all of it for one test against one reference, as a [`Comparison`].
//!
//! ```
//! use attend_eval::{Display, Image, Region, Regions, compare};
//!
//! let (w, h) = (64, 48);
//! let reference = Image::new(w, h, vec![[0.2, 0.3, 0.4]; w * h]).unwrap();
//! let mut test = reference.clone();
//! test.pixels[10 * w + 40][0] = 0.5; // one wrong pixel in the task region
//! // The task object: a 4×4 square around (40, 10); 20 pixels per degree.
//! let task: Vec<bool> = (0..w * h)
//!     .map(|i| (38..42).contains(&(i % w)) && (8..12).contains(&(i / w)))
//!     .collect();
//! let regions = Regions::new(&task, w, h, 20.0)?;
//! let c = compare(&test, &reference, Some(&regions), &Display::office(20.0))?;
//! let (task, rest) = (c.region(Region::Task).unwrap(), c.region(Region::Rest).unwrap());
//! assert!(task.relmse > 0.0 && rest.relmse == 0.0);
//! assert!(task.jod.unwrap() < 10.0);
//! # Ok::<(), attend_eval::EvalError>(())
//! ```
#![deny(missing_docs)]

pub mod compare;
pub mod display;
pub mod error;
pub mod image;
pub mod metrics;
pub mod regions;

pub use compare::{Comparison, RegionScores, compare, compare_sequence};
pub use display::Display;
pub use error::{EvalError, Result};
pub use image::Image;
pub use regions::{Region, Regions};

/// The judges' implementations and versions, as reports should state them (a test holds
/// them to `Cargo.lock`).
pub const JUDGES: &str = "FLIP 1.7 by flip-rs 0.1.2, ColorVideoVDP 0.5.7 by colorvideovdp 0.1.1";
