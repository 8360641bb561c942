//! Analytic scenes with known answers, and determinism across thread counts.

use attend_scene::shapes::{cuboid, lathe, quad};
use attend_scene::{CameraView, Environment, LocalTransform, Material, Scene};
use attend_trace::accel::Isa;
use attend_trace::{Camera, MeshBvhs, PathTracer, RenderedImage, Sampler, TraceSettings};
use glam::{Vec2, Vec3};

fn render(
    scene: &Scene,
    view: CameraView,
    size: [u32; 2],
    spp: u32,
    settings: TraceSettings,
) -> RenderedImage {
    let meshes = MeshBvhs::build(scene);
    let tracer = PathTracer::new(
        scene,
        &meshes,
        scene.at(0.0, 0.0),
        Camera::new(view, size),
        settings,
        0,
    );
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
    assert!(
        (m - 1.0).abs() < 4.0 * se + 0.005,
        "sphere radiance {m} ± {se}, expected a·L = 1"
    );
    // The background is the environment itself.
    assert!((img.pixels[0].x - 2.0).abs() < 1e-6);
}

/// A fractional rate: 2.3 samples per pixel on average is 2 everywhere and one more on
/// an evenly spread 30 % of the pixels. The image stays the furnace's answer, the sample
/// count is the rate's within the lattice's discrepancy, and every 16×16 window holds
/// 30 % ± 3 % extra samples (white noise would stray by ±8 % in some windows).
#[test]
fn fractional_rate_spreads_its_extra_samples() {
    use attend_trace::integrator::takes_extra_sample;
    let mut s = Scene::default();
    sphere(&mut s, 0.5);
    s.environment = Environment::Constant(Vec3::splat(2.0));
    let view = CameraView::look_at(Vec3::new(0.0, 0.0, 2.2), Vec3::ZERO, Vec3::Y, 1.2).unwrap();
    let size = [40, 40];
    let meshes = MeshBvhs::build(&s);
    let tracer = PathTracer::new(
        &s,
        &meshes,
        s.at(0.0, 0.0),
        Camera::new(view, size),
        TraceSettings::default(),
        0,
    );
    let img = tracer.render_rate(2.3, &|_| {});
    let expected = 2.3 * 1600.0;
    assert!(
        (img.samples as f64 - expected).abs() <= 0.01 * expected,
        "{} samples at 2.3 spp on 1600 pixels",
        img.samples
    );
    let inner: Vec<f32> = (0..size[1])
        .flat_map(|y| (0..size[0]).map(move |x| (x, y)))
        .filter(|&(x, y)| ((x as f32 - 19.5).powi(2) + (y as f32 - 19.5).powi(2)).sqrt() < 10.0)
        .map(|(x, y)| img.pixels[(y * size[0] + x) as usize].x)
        .collect();
    let (m, se) = stats(&inner);
    assert!(
        (m - 1.0).abs() < 4.0 * se + 0.005,
        "sphere radiance {m} ± {se}"
    );
    // A whole rate is the plain render, bit for bit.
    assert_eq!(
        tracer.render_rate(2.0, &|_| {}).pixels,
        tracer.render(2, &|_| {}).pixels
    );
    for share in [0.1, 0.3, 0.5, 0.9] {
        for (ox, oy) in [(0, 0), (13, 57), (200, 31), (1000, 999)] {
            let n = (ox..ox + 16)
                .flat_map(|x| (oy..oy + 16).map(move |y| (x, y)))
                .filter(|&(x, y)| takes_extra_sample(x, y, share))
                .count() as f64;
            assert!(
                (n - share * 256.0).abs() <= 8.0,
                "share {share}: {n} of 256 at ({ox}, {oy})"
            );
        }
    }
}

/// Direct light from five panels of different radiance, size, distance and tilt, plus
/// one facing away and one under the floor: the pixel's radiance is albedo/π · Σ Lᵢ Eᵢ
/// over the panels that face the point, each Eᵢ from Lambert's formula. Lights are
/// chosen per shading point by how much they can give there; this checks that the
/// choice, its probabilities and their MIS weights leave the sum unbiased.
#[test]
fn many_lights_chosen_by_place() {
    let albedo = 0.5f32;
    let mut s = Scene::default();
    let floor = s.add_material(Material::diffuse("floor", Vec3::splat(albedo)));
    let mesh = s.add_mesh(quad(
        "floor",
        Vec3::new(-20.0, 0.0, -20.0),
        Vec3::new(0.0, 0.0, 40.0),
        Vec3::new(40.0, 0.0, 0.0),
        floor,
    ));
    s.add_object("floor", mesh, LocalTransform::default());
    // (corner, u, v, radiance, lit): u × v is the emitting side.
    let panels = [
        (Vec3::new(-0.5, 2.0, -0.5), Vec3::X, Vec3::Z, 4.0, true),
        (
            Vec3::new(3.0, 1.0, 0.0),
            Vec3::X * 0.4,
            Vec3::Z * 0.4,
            30.0,
            true,
        ),
        (
            Vec3::new(-6.0, 3.0, 4.0),
            Vec3::X * 3.0,
            Vec3::new(0.0, 1.0, 3.0),
            1.0,
            true,
        ),
        (
            Vec3::new(0.0, 0.5, -8.0),
            Vec3::new(0.0, 0.0, 0.2),
            Vec3::X * 0.2,
            200.0,
            true,
        ),
        (
            Vec3::new(1.0, 8.0, 6.0),
            Vec3::X * 2.0,
            Vec3::Z * 2.0,
            2.0,
            true,
        ),
        // Facing up, above the floor but beside the point: emits away from it.
        (Vec3::new(-3.0, 1.5, -3.0), Vec3::Z, Vec3::X, 50.0, false),
        // Under the floor, facing up: the floor hides it.
        (Vec3::new(-0.5, -1.0, -0.5), Vec3::Z, Vec3::X, 50.0, false),
    ];
    let mut expected = 0.0f64;
    for (i, &(corner, u, v, le, lit)) in panels.iter().enumerate() {
        let m = s.add_material(Material::emitter("panel", Vec3::splat(le)));
        let mesh = s.add_mesh(quad(&format!("panel{i}"), corner, u, v, m));
        s.add_object(&format!("panel{i}"), mesh, LocalTransform::default());
        if lit {
            let e = polygon_irradiance(
                Vec3::ZERO,
                Vec3::Y,
                &[corner, corner + u, corner + u + v, corner + v],
            );
            expected += albedo as f64 * std::f64::consts::FRAC_1_PI * le as f64 * e;
        }
    }
    // Straight down at the origin with a 1-cm footprint.
    let view = CameraView::look_at(Vec3::Y * 0.5, Vec3::ZERO, Vec3::Z, 0.02).unwrap();
    // Both samplers: the blue-noise one moves where the error lies, not the mean.
    for sampler in [Sampler::Owen, Sampler::BlueNoise] {
        let img = render(
            &s,
            view,
            [8, 8],
            256,
            TraceSettings {
                max_depth: 2,
                sampler,
                ..TraceSettings::default()
            },
        );
        let lum: Vec<f32> = img.pixels.iter().map(|c| c.x).collect();
        let (m, se) = stats(&lum);
        assert!(
            (m - expected).abs() < 4.0 * se + 0.005 * expected,
            "{sampler:?}: radiance {m} ± {se}, expected {expected}"
        );
    }
}

/// Inside a closed box whose walls all emit Le and reflect with albedo a, radiance is
/// Le·(1 + a + a² + …) = Le / (1 − a) everywhere (truncated at the path depth).
/// Irradiance at `p` (normal `n`) from a polygon of unit radiance, by Lambert's polygon
/// formula: E = ½ Σᵢ Θᵢ (n · γ̂ᵢ), Θᵢ the angle the edge i subtends at `p` and γ̂ᵢ the
/// unit normal of the plane through `p` and that edge (Arvo 1995, "Applications of
/// irradiance tensors to the simulation of non-Lambertian phenomena", eq. 1).
fn polygon_irradiance(p: Vec3, n: Vec3, polygon: &[Vec3]) -> f64 {
    let mut e = 0.0f64;
    for (i, a) in polygon.iter().enumerate() {
        let b = polygon[(i + 1) % polygon.len()];
        let (a, b) = ((*a - p).normalize(), (b - p).normalize());
        let theta = a.dot(b).clamp(-1.0, 1.0).acos() as f64;
        e += theta * n.dot(a.cross(b).normalize()) as f64;
    }
    (e / 2.0).abs()
}

/// Direct light from a one-sided panel seen at a grazing elevation (6.7°), far from the
/// origin, where ray offsets grow with the coordinates: the pixel's radiance is
/// albedo/π · L · E with E from Lambert's formula. Shadow rays aimed at the panel from
/// an origin lifted off the floor used to meet the panel's plane before their shortened
/// end and count it as its own occluder: this scene rendered black.
#[test]
fn grazing_light_far_from_the_origin() {
    let (albedo, le) = (0.5f32, 10.0f32);
    let mut s = Scene::default();
    let floor = s.add_material(Material::diffuse("floor", Vec3::splat(albedo)));
    let light = s.add_material(Material::emitter("panel", Vec3::splat(le)));
    let mesh = s.add_mesh(quad(
        "floor",
        Vec3::new(4.0, 0.0, -3.0),
        Vec3::new(0.0, 0.0, 6.0),
        Vec3::new(12.0, 0.0, 0.0),
        floor,
    ));
    s.add_object("floor", mesh, LocalTransform::default());
    // Facing −Y: (1, 0, 0) × (0, 0, 1).
    let corner = Vec3::new(14.0, 1.0, -0.5);
    let (u, v) = (Vec3::X, Vec3::Z);
    let mesh = s.add_mesh(quad("panel", corner, u, v, light));
    s.add_object("panel", mesh, LocalTransform::default());
    // Straight down at (6, 0, 0) with a 1-cm footprint, over which E varies by < 0.1 %.
    let target = Vec3::new(6.0, 0.0, 0.0);
    let view = CameraView::look_at(target + Vec3::Y * 0.5, target, Vec3::Z, 0.02).unwrap();
    let img = render(
        &s,
        view,
        [4, 4],
        256,
        TraceSettings {
            max_depth: 2,
            ..TraceSettings::default()
        },
    );
    let e = polygon_irradiance(
        target,
        Vec3::Y,
        &[corner, corner + u, corner + u + v, corner + v],
    );
    let expected = albedo as f64 * std::f64::consts::FRAC_1_PI * le as f64 * e;
    let lum: Vec<f32> = img.pixels.iter().map(|c| c.x).collect();
    let (m, se) = stats(&lum);
    assert!(
        (m - expected).abs() < 4.0 * se + 0.01 * expected,
        "radiance {m} ± {se}, expected {expected} (E = {e})"
    );
}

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
    let view = CameraView::look_at(
        Vec3::new(0.3, -0.2, 0.5),
        Vec3::new(1.0, 0.4, -1.0),
        Vec3::Y,
        1.2,
    )
    .unwrap();
    let max_depth = 64;
    let img = render(
        &s,
        view,
        [24, 16],
        64,
        TraceSettings {
            max_depth,
            ..TraceSettings::default()
        },
    );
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
    let run = |threads, sampler| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                render(
                    &shot.scene,
                    view,
                    [32, 24],
                    3,
                    TraceSettings {
                        seed: 9,
                        sampler,
                        ..TraceSettings::default()
                    },
                )
            })
    };
    let bits = |img: &RenderedImage| {
        img.pixels
            .iter()
            .flat_map(|c| c.to_array().map(f32::to_bits))
            .collect::<Vec<u32>>()
    };
    for sampler in [Sampler::Owen, Sampler::BlueNoise] {
        let (one, two) = (run(1, sampler), run(2, sampler));
        assert_eq!(bits(&one), bits(&two), "{sampler:?}");
        assert_eq!(one.rays, two.rays);
        assert!(one.pixels.iter().any(|c| c.max_element() > 0.0));
    }
    assert_ne!(
        bits(&run(2, Sampler::Owen)),
        bits(&run(2, Sampler::BlueNoise))
    );
}

/// The path loop compiled for AVX2 (chosen at run time) and for the baseline give the
/// same samples bit for bit, under both samplers: frames do not depend on the machine.
#[test]
fn the_avx2_path_loop_gives_the_baselines_samples() {
    let shot = attend_scene::demo::demo_shot();
    let meshes = MeshBvhs::build(&shot.scene);
    for sampler in [Sampler::Owen, Sampler::BlueNoise] {
        let tracer = |isa| {
            PathTracer::new(
                &shot.scene,
                &meshes,
                shot.scene.at(0.5, 0.0),
                Camera::new(shot.camera_at(0.5).unwrap(), [40, 30]),
                TraceSettings {
                    seed: 5,
                    sampler,
                    ..TraceSettings::default()
                },
                12,
            )
            .with_isa(isa)
        };
        let baseline = tracer(Isa::Baseline).expect("every CPU runs the baseline");
        let Some(avx2) = tracer(Isa::Avx2) else {
            println!("this CPU has no AVX2: nothing to compare the baseline with");
            return;
        };
        let (a, b) = (baseline.render(2, &|_| {}), avx2.render(2, &|_| {}));
        let bits = |img: &RenderedImage| -> Vec<u32> {
            img.pixels
                .iter()
                .flat_map(|c| c.to_array().map(f32::to_bits))
                .collect()
        };
        assert_eq!(bits(&a), bits(&b), "{sampler:?}");
        assert_eq!(a.rays, b.rays);
    }
}

/// A diffuse sphere under a non-uniform environment map: at the point facing the camera
/// (normal +Z) the radiance is (a/π)·∫ L(ω) cos θ dω over the hemisphere, evaluated here
/// by quadrature of the same bilinear map lookup. Exercises map importance sampling and
/// its MIS with BSDF sampling.
#[test]
fn diffuse_sphere_under_environment_map() {
    use attend_scene::{EnvironmentMap, Texture};
    use glam::Vec4;
    let (w, h) = (32u32, 16u32);
    let texels: Vec<Vec4> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let v = if (10..14).contains(&x) && (4..7).contains(&y) {
                30.0
            } else {
                0.2 + 0.05 * x as f32
            };
            Vec4::new(v, v, v, 1.0)
        })
        .collect();
    let texture = Texture {
        name: "env".into(),
        width: w,
        height: h,
        texels,
    };
    let mut s = Scene::default();
    sphere(&mut s, 0.5);
    s.environment = Environment::Map(Box::new(EnvironmentMap {
        path: "env".into(),
        texture: texture.clone(),
        intensity: 1.0,
        rotation: 0.3,
    }));
    // A 1-pixel camera with a tiny field of view looking at the sphere's +Z pole.
    let view = CameraView::look_at(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 0.002).unwrap();
    let img = render(&s, view, [1, 1], 20_000, TraceSettings::default());
    let got = img.pixels[0].x as f64;
    // Quadrature: L(ω) for ω = (sin θ cos φ, sin θ sin φ, cos θ) around +Z.
    let lookup = |d: Vec3| {
        let phi = d.x.atan2(-d.z) + 0.3;
        let uv = Vec2::new(
            (phi / std::f32::consts::TAU + 0.5).rem_euclid(1.0),
            d.y.clamp(-1.0, 1.0).acos() / std::f32::consts::PI,
        );
        texture.sample_bilinear(uv).x as f64
    };
    let (nt, np) = (300, 600);
    let mut e = 0.0f64;
    for i in 0..nt {
        let theta = std::f64::consts::FRAC_PI_2 * (i as f64 + 0.5) / nt as f64;
        for j in 0..np {
            let phi = std::f64::consts::TAU * (j as f64 + 0.5) / np as f64;
            let d = Vec3::new(
                (theta.sin() * phi.cos()) as f32,
                (theta.sin() * phi.sin()) as f32,
                theta.cos() as f32,
            );
            e += lookup(d) * theta.cos() * theta.sin();
        }
    }
    e *= (std::f64::consts::FRAC_PI_2 / nt as f64) * (std::f64::consts::TAU / np as f64);
    let expected = 0.5 / std::f64::consts::PI * e;
    assert!(
        (got / expected - 1.0).abs() < 0.02,
        "radiance {got}, expected {expected}"
    );
}
