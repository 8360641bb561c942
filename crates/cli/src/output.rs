//! Writing outputs atomically (temporary file in the same folder, then rename), so a
//! killed run never leaves a half-written file under the final name.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use attend_scene::texture::linear_to_srgb;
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

/// The folder a file path writes into (`.` for a bare name).
fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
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

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = folder_of(path);
    let name = path
        .file_name()
        .with_context(|| format!("{} is not a file path", path.display()))?;
    // Named by process and call, so that two writers of one file (a cluster task and
    // its requeued successor, two chunks' records) never share a temporary file.
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(
        ".{}.{}-{call}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let written = std::fs::File::create(&tmp)
        .with_context(|| format!("cannot create {}", tmp.display()))
        .and_then(|mut f| {
            f.write_all(bytes)
                .and_then(|_| f.sync_all())
                .with_context(|| format!("cannot write {}", tmp.display()))
        })
        .and_then(|_| {
            std::fs::rename(&tmp, path)
                .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
        });
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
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

/// A `width × height` scalar map as false-colour PNG bytes (the caller writes them,
/// atomically); `scale` as [`attend_perception::colormap::false_colour_rgb`].
pub fn false_colour_png(values: &[f32], w: u32, h: u32, scale: Option<f32>) -> Result<Vec<u8>> {
    let rgb = attend_perception::colormap::false_colour_rgb(values, scale);
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        &rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(png)
}

/// How attend writes EXR: ZIP-compressed scan lines in increasing order, compressed on
/// this thread — parallel compression would store the blocks in completion order and
/// make the bytes of identical images differ between runs.
fn exr_encoding() -> exr::prelude::Encoding {
    use exr::prelude::*;
    Encoding {
        compression: Compression::ZIP16,
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    }
}

/// Encodes an OpenEXR image in memory with `encode` (block order deterministic: not in
/// parallel) and writes it atomically.
fn write_exr_atomic(
    path: &Path,
    encode: impl FnOnce(&mut std::io::Cursor<Vec<u8>>) -> exr::error::UnitResult,
) -> Result<()> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    encode(&mut bytes).with_context(|| format!("cannot encode {}", path.display()))?;
    write_atomic(path, &bytes.into_inner())
}

/// Encodes linear RGB as a 32-bit float OpenEXR file (scene-referred), written atomically.
pub fn write_exr(path: &Path, pixels: &[Vec3], [w, h]: [u32; 2]) -> Result<()> {
    use exr::prelude::*;
    let (w, h) = (w as usize, h as usize);
    let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
        let c = pixels[p.y() * w + p.x()];
        (c.x, c.y, c.z)
    });
    let image = Image::from_encoded_channels((w, h), exr_encoding(), channels);
    write_exr_atomic(path, |bytes| {
        image.write().non_parallel().to_buffered(bytes)
    })
}

/// Writes diagnostic maps as the layers of one OpenEXR file (one float channel `Y` per
/// layer, named after the map, like a renderer's AOVs), atomically.
pub fn write_exr_layers(path: &Path, [w, h]: [u32; 2], layers: &[(&str, &[f32])]) -> Result<()> {
    use exr::prelude::*;
    let size = (w as usize, h as usize);
    let encoding = exr_encoding();
    let layers: Vec<Layer<AnyChannels<FlatSamples>>> = layers
        .iter()
        .map(|(name, values)| {
            let mut channels = SmallVec::new();
            channels.push(AnyChannel::new("Y", FlatSamples::F32(values.to_vec())));
            Layer::new(
                size,
                LayerAttributes::named(*name),
                encoding,
                AnyChannels::sort(channels),
            )
        })
        .collect();
    let image = Image::from_layers(
        ImageAttributes::new(IntegerBounds::from_dimensions(size)),
        layers,
    );
    write_exr_atomic(path, |bytes| {
        image.write().non_parallel().to_buffered(bytes)
    })
}

/// `n` and the noun in its number: "1 frame", "2 frames".
pub fn count(n: impl Into<u64>, singular: &str, plural: &str) -> String {
    let n = n.into();
    format!("{n} {}", if n == 1 { singular } else { plural })
}
