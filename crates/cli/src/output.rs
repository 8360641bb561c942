//! Writing outputs atomically (temporary file in the same folder, then rename), so a
//! killed run never leaves a half-written file under the final name.

use std::path::Path;

use anyhow::{Context, Result};
use attend_pipeline::output as pipeline;
use attend_pipeline::output::folder_of;
use glam::Vec3;

/// Image file formats `attend` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// OpenEXR, 32-bit float RGB, linear.
    Exr,
    /// PNG, 8-bit sRGB.
    Png,
}

impl ImageFormat {
    /// The format named by a path's extension.
    pub fn from_path(path: &Path) -> Result<Self> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("exr") => Ok(Self::Exr),
            Some("png") => Ok(Self::Png),
            _ => anyhow::bail!("{}: expected an .exr or .png output file", path.display()),
        }
    }
}

/// Checks, before any work, that an image can be written to `path`: its extension names
/// a format we write, its folder exists (made if missing) and a file can be created in
/// it. Returns the format.
pub fn check_image_output(path: &Path) -> Result<ImageFormat> {
    let format = ImageFormat::from_path(path)?;
    let dir = folder_of(path);
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create its folder", path.display()))?;
    let name = path
        .file_name()
        .with_context(|| format!("{} is not a file path", path.display()))?;
    let probe = dir.join(format!(".{}.probe", name.to_string_lossy()));
    std::fs::File::create(&probe)
        .with_context(|| format!("{}: cannot create a file in its folder", path.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(format)
}

/// Writes linear RGB `pixels` in `format` (PNG after 2^`exposure_ev`; EXR as it is).
pub fn write_image(
    path: &Path,
    format: ImageFormat,
    pixels: &[Vec3],
    size: [u32; 2],
    exposure_ev: f32,
) -> Result<()> {
    match format {
        ImageFormat::Exr => write_exr(path, pixels, size),
        ImageFormat::Png => write_png(path, pixels, size, exposure_ev),
    }
}

/// Writes `bytes` to `path` atomically ([`pipeline::write_atomic`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Ok(pipeline::write_atomic(path, bytes)?)
}

/// Linear RGB as an OpenEXR file, atomically ([`pipeline::write_exr`]).
pub fn write_exr(path: &Path, pixels: &[Vec3], size: [u32; 2]) -> Result<()> {
    Ok(pipeline::write_exr(path, pixels, size)?)
}

/// Linear RGB as an sRGB PNG after 2^`exposure_ev`, atomically ([`pipeline::write_png`]).
pub fn write_png(path: &Path, pixels: &[Vec3], size: [u32; 2], exposure_ev: f32) -> Result<()> {
    Ok(pipeline::write_png(path, pixels, size, exposure_ev)?)
}

/// A scalar map as false-colour PNG bytes ([`pipeline::false_colour_png`]).
pub fn false_colour_png(values: &[f32], size: [u32; 2], scale: Option<f32>) -> Result<Vec<u8>> {
    Ok(pipeline::false_colour_png(values, size, scale)?)
}

/// `n` and the noun in its number: "1 frame", "2 frames".
pub fn count(n: impl Into<u64>, singular: &str, plural: &str) -> String {
    let n = n.into();
    format!("{n} {}", if n == 1 { singular } else { plural })
}
