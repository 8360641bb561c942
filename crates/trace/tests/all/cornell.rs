//! Cross-renderer reference: the Cornell box of ../shared/scenes/reference/cbox rendered
//! by Mitsuba 3 and Blender Cycles at 2048 spp (README there). Our render must match each
//! reference's per-channel image mean within 1 %, and its 8×8-block relative error must
//! stay within the references' own disagreement (0.21 % mean) plus our own Monte Carlo
//! noise, which is measured from two independent renders.

use crate::common;

use common::{blocks, mean, read_exr, reference_dir};

use attend_scene::load_shot;
use attend_trace::{Camera, MeshBvhs, PathTracer, TraceSettings};
use glam::Vec3;

#[test]
fn cornell_box_matches_mitsuba_and_cycles() {
    let Some(dir) = reference_dir("cbox", "the Cornell-box reference test") else {
        return;
    };
    let shot = load_shot(&dir.join("cbox.gltf")).unwrap();
    let (w, h) = (320usize, 240usize);
    let meshes = MeshBvhs::build(&shot.scene);
    let spp = 48;
    let render = |seed| {
        let tracer = PathTracer::new(
            &shot.scene,
            &meshes,
            shot.scene.at(0.0, 0.0),
            Camera::new(shot.camera_at(0.0).unwrap(), [w as u32, h as u32]),
            TraceSettings {
                seed,
                max_depth: 18,
                ..TraceSettings::default()
            },
            0,
        );
        tracer.render(spp, &|_| {})
    };
    let (a, b) = (render(1), render(2));
    assert_eq!(a.invalid + b.invalid, 0);
    let ours: Vec<Vec3> = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(x, y)| (*x + *y) * 0.5)
        .collect();
    let (ba, bb, bo) = (
        blocks(&a.pixels, w, h),
        blocks(&b.pixels, w, h),
        blocks(&ours, w, h),
    );
    for name in ["mitsuba3_llvm_2048spp.exr", "cycles_2048spp.exr"] {
        let (rw, rh, reference) = read_exr(&dir.join(name));
        assert_eq!((rw, rh), (w, h));
        let (m, r) = (mean(&ours), mean(&reference));
        let rel = (m / r - Vec3::ONE).abs();
        println!("{name}: our mean {m}, reference {r}, relative difference {rel}");
        assert!(
            rel.max_element() < 0.01,
            "{name}: channel means differ by {rel}"
        );
        let br = blocks(&reference, w, h);
        let n = br.len() as f32;
        let d_ref: f32 = bo
            .iter()
            .zip(&br)
            .map(|(o, r)| (o - r).abs() / r)
            .sum::<f32>()
            / n;
        // E|A − B| / 2 estimates E|(A + B)/2 − truth| for independent renders A and B.
        let d_noise: f32 = ba
            .iter()
            .zip(&bb)
            .zip(&br)
            .map(|((x, y), r)| (x - y).abs() / 2.0 / r)
            .sum::<f32>()
            / n;
        println!("{name}: mean 8×8-block relative error {d_ref:.4}, our noise alone {d_noise:.4}");
        assert!(
            d_ref <= d_noise * 1.15 + 0.0021,
            "{name}: block error {d_ref:.4} exceeds noise {d_noise:.4} + the references' disagreement 0.0021"
        );
    }
}
