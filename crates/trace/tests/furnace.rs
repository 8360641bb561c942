//! Analytic scenes with known answers, and determinism across thread counts.

use attend_scene::shapes::{cuboid, lathe};
use attend_scene::{CameraView, Environment, LocalTransform, Material, Scene};
use attend_trace::{Camera, MeshBvhs, PathTracer, RenderedImage, TraceSettings};
use glam::{Vec2, Vec3};

fn render(scene: &Scene, view: CameraView, size: [u32; 2], spp: u32, settings: TraceSettings) -> RenderedImage {
    let meshes = MeshBvhs::build(scene);
    let tracer = PathTracer::new(scene, &meshes, scene.at(0.0, 0.0), Camera::new(view, size), settings, 0);
    tracer.render(spp, &|_| {})
}

/// Mean and standard error of the mean over pixels.
fn stats(px: &[f32]) -> (f64, f64) {
    let n = px.len() as f64;
    let m = px.iter().map(|&v| v as f64).sum::<f64>() / n;
    let v = px.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (v / n).sqrt())
}

fn sphere(scene: &mut Scene, albedo: f32) {
    let m = scene.add_material(Material::diffuse("grey", Vec3::splat(albedo)));
    let profile: Vec<Vec2> = (0..=48)
        .map(|i| {
            let a = -std::f32::consts::FRAC_PI_2 + std::f32::consts::PI * i as f32 / 48.0;
            Vec2::new(a.cos().max(0.0), a.sin())
        })
        .collect();
    let mesh = scene.add_mesh(lathe("sphere", &profile, 96, m));
    scene.add_object("sphere", mesh, LocalTransform::default());
}

/// A convex diffuse object of albedo a under a uniform environment of radiance L sees
/// only the environment, so its radiance is exactly a·L — whatever the path depth ≥ 2.
#[test]
fn diffuse_sphere_in_uniform_environment() {
    let mut s = Scene::default();
    sphere(&mut s, 0.5);
    s.environment = Environment::Constant(Vec3::splat(2.0));
    // yfov 1.2 rad: the sphere (angular radius 27°) covers about 15 px of the 20-px half-height.
    let view = CameraView::look_at(Vec3::new(0.0, 0.0, 2.2), Vec3::ZERO, Vec3::Y, 1.2).unwrap();
    let size = [40, 40];
    let img = render(&s, view, size, 16, TraceSettings::default());
    // Pixels well inside the sphere's silhouette (radius 1 at distance 2.2).
    let inner: Vec<f32> = (0..size[1])
        .flat_map(|y| (0..size[0]).map(move |x| (x, y)))
        .filter(|&(x, y)| ((x as f32 - 19.5).powi(2) + (y as f32 - 19.5).powi(2)).sqrt() < 10.0)
        .map(|(x, y)| img.pixels[(y * size[0] + x) as usize].x)
        .collect();
    let (m, se) = stats(&inner);
    assert!((m - 1.0).abs() < 4.0 * se + 0.005, "sphere radiance {m} ± {se}, expected a·L = 1");
    // The background is the environment itself.
    assert!((img.pixels[0].x - 2.0).abs() < 1e-6);
}

/// Inside a closed box whose walls all emit Le and reflect with albedo a, radiance is
/// Le·(1 + a + a² + …) = Le / (1 − a) everywhere (truncated at the path depth).
#[test]
fn closed_emitting_enclosure() {
    let (le, a) = (0.5f32, 0.6f32);
    let mut s = Scene::default();
    let m = s.add_material(Material {
        emissive: Vec3::splat(le),
        ..Material::diffuse("wall", Vec3::splat(a))
    });
    // An outward-facing box seen from inside: the walls emit from both sides.
    let mesh = s.add_mesh(cuboid("room", Vec3::splat(4.0), m));
    s.add_object("room", mesh, LocalTransform::default());
    let view = CameraView::look_at(Vec3::new(0.3, -0.2, 0.5), Vec3::new(1.0, 0.4, -1.0), Vec3::Y, 1.2).unwrap();
    let max_depth = 64;
    let img = render(&s, view, [24, 16], 64, TraceSettings { max_depth, ..TraceSettings::default() });
    let expected = le * (1.0 - a.powi(max_depth as i32)) / (1.0 - a);
    let lum: Vec<f32> = img.pixels.iter().map(|c| c.x).collect();
    let (m, se) = stats(&lum);
    assert!(
        (m - expected as f64).abs() < 4.0 * se + 0.002 * expected as f64,
        "enclosure radiance {m} ± {se}, expected {expected}"
    );
}

#[test]
fn bit_identical_for_one_and_two_threads() {
    let shot = attend_scene::demo::demo_shot();
    let view = shot.camera_at(0.5).unwrap();
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| render(&shot.scene, view, [32, 24], 3, TraceSettings { seed: 9, ..TraceSettings::default() }))
    };
    let (one, two) = (run(1), run(2));
    let bits = |img: &RenderedImage| img.pixels.iter().flat_map(|c| c.to_array().map(f32::to_bits)).collect::<Vec<u32>>();
    assert_eq!(bits(&one), bits(&two));
    assert_eq!(one.rays, two.rays);
    assert!(one.pixels.iter().any(|c| c.max_element() > 0.0));
}
