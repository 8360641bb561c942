//! Writing a frame's files atomically (a temporary file in the same folder, then a
//! rename), so a killed run never leaves a half-written file under the final name.

use std::io::Write;
use std::path::{Path, PathBuf};

use attend_framework::{Frame, NO_OBJECT};
use attend_perception::Accuracy;
use attend_scene::texture::linear_to_srgb;
use glam::Vec3;

/// Why a file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The path names no file.
    #[error("{} is not a file path", .0.display())]
    NotAFile(PathBuf),
    /// Creating, writing or renaming a file failed.
    #[error("cannot {action} {}", path.display())]
    Io {
        /// What was being done ("create", "write", "rename … to").
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A PNG could not be encoded.
    #[error("cannot encode a PNG: {0}")]
    Png(String),
    /// An image could not be encoded.
    #[error("cannot encode {}: {reason}", path.display())]
    Encode {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// What writing returns.
pub type Result<T> = std::result::Result<T, OutputError>;

/// The folder a file path writes into (`.` for a bare name).
pub fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = folder_of(path);
    let name = path
        .file_name()
        .ok_or_else(|| OutputError::NotAFile(path.to_path_buf()))?;
    // Named by process and call, so that two writers of one file (a cluster task and
    // its requeued successor, two chunks' records) never share a temporary file.
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(
        ".{}.{}-{call}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let io = |action, path: &Path| {
        let path = path.to_path_buf();
        move |source| OutputError::Io {
            action,
            path,
            source,
        }
    };
    let written = std::fs::File::create(&tmp)
        .map_err(io("create", &tmp))
        .and_then(|mut f| {
            f.write_all(bytes)
                .and_then(|_| f.sync_all())
                .map_err(io("write", &tmp))
        })
        .and_then(|_| std::fs::rename(&tmp, path).map_err(io("rename a temporary file to", path)));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// PNG bytes of 8-bit RGB `rgb`.
fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    let mut png = Vec::new();
    image::ImageEncoder::write_image(
        image::codecs::png::PngEncoder::new(&mut png),
        rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|e| OutputError::Png(e.to_string()))?;
    Ok(png)
}

/// Encodes linear RGB as an 8-bit sRGB PNG after scaling by 2^`exposure_ev`, written
/// atomically.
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
    write_atomic(path, &encode_png(&bytes, w, h)?)
}

/// A `w × h` scalar map as false-colour PNG bytes; `scale` as
/// [`attend_perception::colormap::false_colour_rgb`].
pub fn false_colour_png(values: &[f32], [w, h]: [u32; 2], scale: Option<f32>) -> Result<Vec<u8>> {
    encode_png(
        &attend_perception::colormap::false_colour_rgb(values, scale),
        w,
        h,
    )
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
    encode(&mut bytes).map_err(|e| OutputError::Encode {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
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

/// A frame's image as `frame_NNNN.exr` (linear) and `frame_NNNN.png` (sRGB) in `dir`.
pub fn write_frame(dir: &Path, f: u32, frame: &Frame, size: [u32; 2]) -> Result<()> {
    let pixels: Vec<Vec3> = frame.pixels.iter().map(|&c| Vec3::from(c)).collect();
    write_exr(&dir.join(format!("frame_{f:04}.exr")), &pixels, size)?;
    write_png(&dir.join(format!("frame_{f:04}.png")), &pixels, size, 0.0)
}

/// The per-pixel error of a frame's last estimate, as the maps show it: the relative
/// error, 0 where exact, ∞ where unknown.
pub fn error_map(frame: &Frame) -> Vec<f32> {
    frame
        .accuracy
        .iter()
        .map(|a| match a {
            Accuracy::Unknown => f32::INFINITY,
            Accuracy::Estimated(e) => *e,
            Accuracy::Exact => 0.0,
        })
        .collect()
}

/// A frame's diagnostic maps in `dir`: `frame_NNNN.exr` with one layer per map (task, object,
/// depth, motion.x, motion.y, error, ec, spp, ibr) and a false-colour PNG of each.
pub fn write_maps(dir: &Path, f: u32, frame: &Frame, size: [u32; 2]) -> Result<()> {
    let m = &frame.maps;
    let n = m.width * m.height;
    let depth: Vec<f32> = m
        .depth
        .iter()
        .map(|&d| if d.is_finite() { d } else { 0.0 })
        .collect();
    let objects: Vec<f32> = m
        .object
        .iter()
        .map(|&o| {
            if o == NO_OBJECT {
                0.0
            } else {
                1.0 + (o.wrapping_mul(2_654_435_761) % 97) as f32
            }
        })
        .collect();
    let motion: Vec<f32> = m.motion.iter().map(|v| v[0].hypot(v[1])).collect();
    let error = error_map(frame);
    let spp: Vec<f32> = frame.samples.count.iter().map(|&c| c as f32).collect();
    let ibr: Vec<f32> = frame.reused.iter().map(|&r| r as u8 as f32).collect();
    let layers: [(&str, &[f32], Option<f32>); 8] = [
        ("task", &m.task, Some(3.0)),
        ("objects", &objects, Some(98.0)),
        ("depth", &depth, None),
        ("motion", &motion, None),
        ("error", &error, Some(1.0)),
        ("ec", &frame.ec.ec, None),
        ("spp", &spp, None),
        ("ibr", &ibr, Some(1.0)),
    ];
    // Unknown errors are stored as −1 in the EXR (∞ would break viewers' auto-exposure).
    let error_exr: Vec<f32> = error
        .iter()
        .map(|&e| if e.is_finite() { e } else { -1.0 })
        .collect();
    let raw_objects: Vec<f32> = m
        .object
        .iter()
        .map(|&o| if o == NO_OBJECT { -1.0 } else { o as f32 })
        .collect();
    let motion_x: Vec<f32> = m.motion.iter().map(|v| v[0]).collect();
    let motion_y: Vec<f32> = m.motion.iter().map(|v| v[1]).collect();
    write_exr_layers(
        &dir.join(format!("frame_{f:04}.exr")),
        size,
        &[
            ("task", &m.task),
            ("object", &raw_objects),
            ("depth", &depth),
            ("motion.x", &motion_x),
            ("motion.y", &motion_y),
            ("error", &error_exr),
            ("ec", &frame.ec.ec),
            ("spp", &spp),
            ("ibr", &ibr),
        ],
    )?;
    for (name, values, scale) in layers {
        debug_assert_eq!(values.len(), n);
        write_atomic(
            &dir.join(format!("frame_{f:04}_{name}.png")),
            &false_colour_png(values, size, scale)?,
        )?;
    }
    Ok(())
}
