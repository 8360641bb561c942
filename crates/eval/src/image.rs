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

    /// Reads one named map of an OpenEXR file: the layer of that name (its first
    /// channel; `attend render --maps` writes each map as a layer with one channel `Y`),
    /// or a channel `NAME` or `NAME.Y` of any layer. Returns width, height and values.
    pub fn read_exr_channel(path: &Path, name: &str) -> Result<(usize, usize, Vec<f32>)> {
        use exr::prelude::*;
        let read_error = |reason: String| EvalError::Read {
            path: path.to_path_buf(),
            reason,
        };
        let image = read_all_flat_layers_from_file(path).map_err(|e| read_error(e.to_string()))?;
        let mut seen = Vec::new();
        for layer in &image.layer_data {
            let layer_name = layer.attributes.layer_name.as_ref().map(|n| n.to_string());
            let channels = &layer.channel_data.list;
            let found = if layer_name.as_deref() == Some(name) {
                channels.first()
            } else {
                channels.iter().find(|c| {
                    let c = c.name.to_string();
                    c == name || c == format!("{name}.Y")
                })
            };
            if let Some(c) = found {
                let values = c.sample_data.values_as_f32().collect();
                return Ok((layer.size.width(), layer.size.height(), values));
            }
            for c in channels {
                seen.push(match &layer_name {
                    Some(l) => format!("{l}.{}", c.name),
                    None => c.name.to_string(),
                });
            }
        }
        Err(read_error(format!(
            "no layer or channel \"{name}\" (it has {})",
            seen.join(", ")
        )))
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
