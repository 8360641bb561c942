//! Cross-renderer reference: the conference room of ../shared/scenes/reference/conference
//! (the glTF with its own panels and camera) against Blender Cycles at 1024 spp. The
//! README there gives what a correct renderer reaches at 256 spp: channel means within
//! about 1e-3 of the reference's, 8×8-block luminance error under 0.01 (our noise plus
//! the reference's, 0.0035). Here: means within 0.3 %, block error under 0.012.
//!
//! This scene caught shadow rays that hit the light they were aimed at: its floor sees
//! the panels at grazing elevations from coordinates of magnitude 6, and came out 5–18 %
//! too dark near the camera (means 1.2 % low, block error 0.021).

use crate::common;

use attend_scene::load_shot;
use attend_trace::{Camera, MeshBvhs, PathTracer, TraceSettings};
use common::{blocks, mean, read_exr, reference_dir};

#[test]
fn conference_room_matches_cycles() {
    let Some(dir) = reference_dir("conference", "the conference-room reference test") else {
        return;
    };
    let shot = load_shot(&dir.join("conference_gltf.zip")).unwrap();
    let (w, h) = (320usize, 240usize);
    let meshes = MeshBvhs::build(&shot.scene);
    let tracer = PathTracer::new(
        &shot.scene,
        &meshes,
        shot.scene.at(0.0, 0.0),
        Camera::new(shot.camera_at(0.0).unwrap(), [w as u32, h as u32]),
        // Cycles' 16 bounces of every kind are 17 segments; deeper paths add < 1e-4.
        TraceSettings::default(),
        0,
    );
    let ours = tracer.render(256, &|_| {});
    assert_eq!(ours.invalid, 0);
    let (rw, rh, reference) = read_exr(&dir.join("cycles_1024spp.exr"));
    assert_eq!((rw, rh), (w, h));
    let (m, r) = (mean(&ours.pixels), mean(&reference));
    let rel = (m / r - glam::Vec3::ONE).abs();
    println!("channel means: ours {m}, Cycles {r}, relative difference {rel}");
    assert!(rel.max_element() < 0.003, "channel means differ by {rel}");
    let (bo, br) = (blocks(&ours.pixels, w, h), blocks(&reference, w, h));
    let err = bo
        .iter()
        .zip(&br)
        .map(|(o, r)| (o - r).abs() / r.max(1e-3))
        .sum::<f32>()
        / br.len() as f32;
    println!("mean 8×8-block relative error {err:.4}");
    assert!(err < 0.012, "8×8-block relative error {err:.4}");
}
