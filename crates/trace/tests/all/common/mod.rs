//! Helpers shared by the cross-renderer reference tests.

use std::path::{Path, PathBuf};

use glam::Vec3;

/// `../shared/scenes/reference/NAME` beside the repository, or `None` (saying that
/// `test` is skipped) where it is absent, as on a fresh clone.
pub fn reference_dir(name: &str, test: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/scenes/reference")
        .join(name);
    if p.is_dir() {
        Some(p)
    } else {
        println!("skipping {test}: {} is absent", p.display());
        None
    }
}

/// An EXR's width, height and RGB pixels (row-major from the top left).
pub fn read_exr(path: &Path) -> (usize, usize, Vec<Vec3>) {
    use exr::prelude::*;
    type Px = (usize, Vec<Vec3>);
    let img = read_first_rgba_layer_from_file(
        path,
        |res, _| -> Px { (res.width(), vec![Vec3::ZERO; res.width() * res.height()]) },
        |(w, px): &mut Px, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            px[pos.y() * *w + pos.x()] = Vec3::new(r, g, b)
        },
    )
    .unwrap();
    let size = img.layer_data.size;
    (
        size.width(),
        size.height(),
        img.layer_data.channel_data.pixels.1,
    )
}

/// Per-channel mean of an image.
pub fn mean(px: &[Vec3]) -> Vec3 {
    px.iter().copied().sum::<Vec3>() / px.len() as f32
}

/// Mean luminance (Rec. 709) of each 8×8 block, row-major.
pub fn blocks(px: &[Vec3], w: usize, h: usize) -> Vec<f32> {
    let lum = |c: Vec3| c.dot(Vec3::new(0.2126, 0.7152, 0.0722));
    let mut out = Vec::new();
    for by in 0..h / 8 {
        for bx in 0..w / 8 {
            let mut s = 0.0;
            for y in 0..8 {
                for x in 0..8 {
                    s += lum(px[(by * 8 + y) * w + bx * 8 + x]);
                }
            }
            out.push(s / 64.0);
        }
    }
    out
}
