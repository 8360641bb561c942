//! Colour-space helpers and image loading (textures, environment maps).

use std::path::Path;
use std::sync::OnceLock;

use glam::Vec4;

use crate::error::{Result, SceneError};
use crate::model::Texture;

/// sRGB electro-optical transfer function (IEC 61966-2-1): encoded value → linear.
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Inverse of [`srgb_to_linear`]: linear → encoded value.
pub fn linear_to_srgb(v: f32) -> f32 {
    if v <= 0.003_130_8 {
        v * 12.92
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Table of [`srgb_to_linear`] for the 256 8-bit codes.
pub(crate) fn decode_srgb8() -> &'static [f32; 256] {
    static LUT: OnceLock<[f32; 256]> = OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)))
}

/// Loads an image file as a texture. 8- and 16-bit images are treated as sRGB-encoded
/// when `srgb` is set; floating-point images (Radiance `.hdr`, OpenEXR `.exr`) are linear.
pub fn load_image(path: &Path, srgb: bool) -> Result<Texture> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let err = |m: String| SceneError::Image {
        path: path.to_path_buf(),
        message: m,
    };
    if ext == "exr" {
        return load_exr(path).map_err(err);
    }
    let bytes = std::fs::read(path).map_err(|e| SceneError::io(path, e))?;
    let img = image::load_from_memory(&bytes).map_err(|e| err(e.to_string()))?;
    let name = path.display().to_string();
    let (width, height) = (img.width(), img.height());
    let float = matches!(
        img.color(),
        image::ColorType::Rgb32F | image::ColorType::Rgba32F
    );
    let rgba = img.into_rgba32f();
    let lut_needed = srgb && !float;
    let texels = rgba
        .pixels()
        .map(|p| {
            let c = |v: f32| if lut_needed { srgb_to_linear(v) } else { v };
            Vec4::new(c(p[0]), c(p[1]), c(p[2]), p[3])
        })
        .collect();
    Ok(Texture {
        name,
        width,
        height,
        texels,
    })
}

fn load_exr(path: &Path) -> std::result::Result<Texture, String> {
    use exr::prelude::*;
    type Pixels = (usize, Vec<Vec4>);
    let image = read_first_rgba_layer_from_file(
        path,
        |res, _| -> Pixels { (res.width(), vec![Vec4::ZERO; res.width() * res.height()]) },
        |(w, px): &mut Pixels, pos, (r, g, b, a): (f32, f32, f32, f32)| {
            px[pos.y() * *w + pos.x()] = Vec4::new(r, g, b, a);
        },
    )
    .map_err(|e| e.to_string())?;
    let size = image.layer_data.size;
    let (_, texels) = image.layer_data.channel_data.pixels;
    Ok(Texture {
        name: path.display().to_string(),
        width: size.width() as u32,
        height: size.height() as u32,
        texels,
    })
}
