//! Writing outputs atomically (temporary file in the same folder, then rename), so a
//! killed run never leaves a half-written file under the final name.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use attend_scene::texture::linear_to_srgb;
use glam::Vec3;

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .with_context(|| format!("{} is not a file path", path.display()))?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
}

/// Encodes linear RGB as an 8-bit sRGB PNG after scaling by 2^`exposure_ev`.
pub fn write_png(path: &Path, pixels: &[Vec3], [w, h]: [u32; 2], exposure_ev: f32) -> Result<()> {
    let scale = exposure_ev.exp2();
    let bytes: Vec<u8> = pixels
        .iter()
        .flat_map(|c| {
            (*c * scale)
                .to_array()
                .map(|v| (linear_to_srgb(v.clamp(0.0, 1.0)) * 255.0 + 0.5) as u8)
        })
        .collect();
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        &bytes,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )
    .with_context(|| format!("cannot encode {}", path.display()))?;
    write_atomic(path, &png)
}
