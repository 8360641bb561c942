//! Linear RGB images, read from OpenEXR.

use std::path::Path;

use crate::error::{EvalError, Result};

/// A linear, scene-referred RGB image, row-major from the top left.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width · height` pixels.
    pub pixels: Vec<[f32; 3]>,
}

impl Image {
    /// An image from its pixels; `None` unless there are `width · height` of them.
    pub fn new(width: usize, height: usize, pixels: Vec<[f32; 3]>) -> Option<Self> {
        (pixels.len() == width * height && width > 0 && height > 0).then_some(Self {
            width,
            height,
            pixels,
        })
    }

    /// Reads the first RGB(A) layer of an OpenEXR file.
    pub fn read_exr(path: &Path) -> Result<Self> {
        use exr::prelude::*;
        let image = read_first_rgba_layer_from_file(
            path,
            |resolution, _| {
                (
                    vec![[0.0f32; 3]; resolution.width() * resolution.height()],
                    resolution.width(),
                )
            },
            |(pixels, width), position, (r, g, b, _a): (f32, f32, f32, f32)| {
                pixels[position.y() * *width + position.x()] = [r, g, b];
            },
        )
        .map_err(|e| EvalError::Read {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let size = image.layer_data.size;
        let (pixels, _) = image.layer_data.channel_data.pixels;
        Self::new(size.width(), size.height(), pixels).ok_or_else(|| EvalError::Read {
            path: path.to_path_buf(),
            reason: "the image has no pixels".into(),
        })
    }

    /// Reads one named channel of an OpenEXR file (e.g. `task` of `attend render --maps`).
    pub fn read_exr_channel(path: &Path, channel: &str) -> Result<(usize, usize, Vec<f32>)> {
        use exr::prelude::*;
        let read_error = |reason: String| EvalError::Read {
            path: path.to_path_buf(),
            reason,
        };
        let image = read_all_flat_layers_from_file(path).map_err(|e| read_error(e.to_string()))?;
        let layer = image
            .layer_data
            .first()
            .ok_or_else(|| read_error("no layers".into()))?;
        let names: Vec<String> = layer
            .channel_data
            .list
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        let Some(k) = names.iter().position(|n| n == channel) else {
            return Err(read_error(format!(
                "no channel \"{channel}\" (it has {})",
                names.join(", ")
            )));
        };
        let values: Vec<f32> = layer.channel_data.list[k]
            .sample_data
            .values_as_f32()
            .collect();
        Ok((layer.size.width(), layer.size.height(), values))
    }

    /// Checks that `other` has this image's size, naming it `what` otherwise.
    pub fn check_size(&self, what: &str, width: usize, height: usize) -> Result<()> {
        if (width, height) == (self.width, self.height) {
            Ok(())
        } else {
            Err(EvalError::Size {
                what: what.into(),
                got_w: width,
                got_h: height,
                want_w: self.width,
                want_h: self.height,
            })
        }
    }

    /// Checks that every pixel is finite, naming the image `what` otherwise.
    pub fn check_finite(&self, what: &str) -> Result<()> {
        match self
            .pixels
            .iter()
            .position(|p| !p.iter().all(|v| v.is_finite()))
        {
            None => Ok(()),
            Some(i) => Err(EvalError::NotFinite {
                what: what.into(),
                x: i % self.width,
                y: i / self.width,
            }),
        }
    }

    /// The image as a display shows it: sRGB-encoded after clipping to [0, 1] (exposure
    /// 0), as `attend` writes its PNGs.
    pub fn to_srgb(&self) -> Vec<[f32; 3]> {
        self.pixels.iter().map(|p| p.map(srgb_encode)).collect()
    }
}

/// The sRGB transfer function (IEC 61966-2-1) of a linear value clipped to [0, 1].
pub fn srgb_encode(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}
