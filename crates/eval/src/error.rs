//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong while judging images.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read as an OpenEXR image.
    #[error("cannot read {path} as an OpenEXR image: {reason}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Two images (or an image and a mask) of different sizes.
    #[error("{what}: {got_w}×{got_h} pixels, expected {want_w}×{want_h}")]
    Size {
        /// Which input.
        what: String,
        /// Its width.
        got_w: usize,
        /// Its height.
        got_h: usize,
        /// The reference's width.
        want_w: usize,
        /// The reference's height.
        want_h: usize,
    },
    /// A pixel that is NaN or infinite.
    #[error("{what}: pixel ({x}, {y}) is not finite")]
    NotFinite {
        /// Which input.
        what: String,
        /// Column.
        x: usize,
        /// Row.
        y: usize,
    },
    /// Viewing conditions a metric cannot use.
    #[error("invalid viewing conditions: {0}")]
    Viewing(String),
    /// FLIP refused its input.
    #[error("FLIP: {0}")]
    Flip(String),
    /// ColorVideoVDP refused its input.
    #[error("ColorVideoVDP: {0}")]
    Cvvdp(String),
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, EvalError>;
