//! Ray-query and path-tracing throughput: Mrays/s for primary, diffuse-bounce and shadow
//! rays, samples/s of the full integrator, on one and two threads, plus BVH build time
//! and memory — on the conference room (331k triangles), the Cornell box and the
//! built-in office, for each backend in one run (the 8-wide BVH as it chooses, with every
//! instance in the top level, always with its static world, and `obvhs`'s). Run with
//! `cargo bench -p attend-trace --bench trace`; prints a Markdown table (scenes under
//! ../shared/scenes are skipped, with a note, when absent).

use std::path::{Path, PathBuf};
use std::time::Instant;

use attend_scene::{Shot, load_shot};
use attend_trace::accel::Backend;
use attend_trace::bsdf::{Frame, sample_cosine};
use attend_trace::lights::Lights;
use attend_trace::sampler::{Draws, SampleKey};
use attend_trace::{Camera, MeshBvhs, PathTracer, RayQuery, SceneBvh, TraceSettings};
use glam::{Vec2, Vec3};
use rayon::prelude::*;

const SIZE: [u32; 2] = [640, 480];
/// Repetitions of each ray batch (the best time is reported, against noise).
const REPEATS: usize = 3;

fn shared() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes")
}

fn conference() -> Option<Shot> {
    let zip = std::fs::File::open(shared().join("obj/conference/conference.zip")).ok()?;
    let dir = std::env::temp_dir().join("attend-bench-conference");
    zip::ZipArchive::new(zip).ok()?.extract(&dir).ok()?;
    let toml = r#"
        scene = "conference.obj"
        [camera]
        keys = [{ time = 0, eye = [-700, 330, 450], target = [700, 120, -500], yfov = 60 }]
        [[lights]]
        type = "quad"
        corner = [0, 640, -300]
        edge_u = [300, 0, 0]
        edge_v = [0, 0, 300]
        radiance = [20, 20, 20]
    "#;
    Shot::from_toml(toml, &dir.join("bench.toml")).ok()
}

fn best<T>(f: impl Fn() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..REPEATS {
        let t = Instant::now();
        let r = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(r);
    }
    (best, out.expect("REPEATS > 0"))
}

fn bench_scene(name: &str, shot: &Shot, backend: Backend, rows: &mut Vec<String>) {
    let scene = &shot.scene;
    let t0 = Instant::now();
    let meshes = MeshBvhs::build_with(scene, backend);
    let blas_s = t0.elapsed().as_secs_f64();
    let at = scene.at(0.0, 0.0);
    let t1 = Instant::now();
    let bvh = SceneBvh::new(&meshes, &at);
    let tlas_s = t1.elapsed().as_secs_f64();
    let camera = Camera::new(
        shot.camera_at(0.0).expect("bench scenes have cameras"),
        SIZE,
    );
    let lights = Lights::new(scene, &at);
    let n = (SIZE[0] * SIZE[1]) as usize;
    let pos = |i: usize| {
        Vec2::new(
            (i % SIZE[0] as usize) as f32 + 0.5,
            (i / SIZE[0] as usize) as f32 + 0.5,
        )
    };
    let hits: Vec<Option<(Vec3, Vec3)>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let (o, d) = camera.ray(pos(i));
            bvh.closest(o, d, 0.0, f32::INFINITY).map(|h| {
                let p = o + d * h.t;
                let inst = &at.instances[h.instance as usize];
                let mesh = &scene.meshes[inst.mesh];
                let [a, b, c] = mesh.triangles[h.triangle as usize]
                    .map(|k| inst.transform.transform_point3(mesh.positions[k as usize]));
                let mut nrm = (b - a).cross(c - a).normalize_or(Vec3::Y);
                if nrm.dot(d) > 0.0 {
                    nrm = -nrm;
                }
                (p + nrm * 1e-3 * p.abs().max_element().max(1.0), nrm)
            })
        })
        .collect();
    let origins: Vec<(Vec3, Vec3)> = hits.iter().flatten().copied().collect();
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a pool");
        let primary = pool.install(|| {
            best(|| {
                (0..n)
                    .into_par_iter()
                    .filter(|&i| {
                        let (o, d) = camera.ray(pos(i));
                        bvh.closest(o, d, 0.0, f32::INFINITY).is_some()
                    })
                    .count()
            })
        });
        let diffuse = pool.install(|| {
            best(|| {
                origins
                    .par_iter()
                    .enumerate()
                    .filter(|(i, (p, nrm))| {
                        let mut s = SampleKey {
                            seed: 1,
                            frame: 0,
                            pixel: *i as u32,
                            index: 0,
                        }
                        .stream();
                        let (u1, u2) = s.next_2d();
                        let d = Frame::new(*nrm).to_world(sample_cosine(u1, u2));
                        bvh.closest(*p, d, 0.0, f32::INFINITY).is_some()
                    })
                    .count()
            })
        });
        let shadow = pool.install(|| {
            best(|| {
                origins
                    .par_iter()
                    .enumerate()
                    .filter(|(i, (p, nrm))| {
                        let mut s = SampleKey {
                            seed: 2,
                            frame: 0,
                            pixel: *i as u32,
                            index: 0,
                        }
                        .stream();
                        let (u, u1, u2) = (s.next_1d(), s.next_1d(), s.next_1d());
                        match lights.sample_area(*p, *nrm, u, u1, u2, |_, _| Vec3::ONE) {
                            Some(ls) => bvh.occluded(*p, ls.wi, 0.0, ls.dist * 0.999),
                            None => false,
                        }
                    })
                    .count()
            })
        });
        let tracer = PathTracer::new(
            scene,
            &meshes,
            at.clone(),
            Camera::new(camera.view, [320, 240]),
            TraceSettings::default(),
            0,
        );
        let (path_s, img) = pool.install(|| best(|| tracer.render(1, &|_| {})));
        rows.push(format!(
            "| {name} | {backend:?} | {threads} | {:.2} | {:.2} | {:.2} | {:.3} | {:.2} |",
            n as f64 / primary.0 / 1e6,
            origins.len() as f64 / diffuse.0 / 1e6,
            origins.len() as f64 / shadow.0 / 1e6,
            img.samples as f64 / path_s / 1e6,
            img.rays as f64 / path_s / 1e6,
        ));
    }
    let world = if bvh.flattened() {
        format!("used, {} triangles", meshes.static_triangles())
    } else {
        "not used".to_string()
    };
    let probe = meshes
        .static_world_probe()
        .map_or("—".to_string(), |p| format!("{p:.2}"));
    println!(
        "{name}, {backend:?}: {} triangles, {} instances, static world {world} (probe {probe}); BVH build {:.1} ms (meshes) + {:.2} ms (instances); BVH memory {:.1} MiB",
        meshes.triangles(),
        bvh.instances(),
        blas_s * 1e3,
        tlas_s * 1e3,
        meshes.memory_bytes() as f64 / (1 << 20) as f64
    );
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` passes nothing useful: run
    // the full measurement only when benchmarking.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let mut rows = vec![
        "| scene | backend | threads | primary Mrays/s | diffuse Mrays/s | shadow Mrays/s | path Msamples/s | path Mrays/s |".to_string(),
        "|---|---|---|---|---|---|---|---|".to_string(),
    ];
    let all = |name: &str, shot: &Shot, rows: &mut Vec<String>| {
        for backend in [
            Backend::Wide,
            Backend::WideInstanced,
            Backend::WideFlattened,
            Backend::WideStitched,
            Backend::Obvhs,
        ] {
            bench_scene(name, shot, backend, rows);
        }
    };
    match conference() {
        Some(shot) => all("conference (331k tris)", &shot, &mut rows),
        None => println!(
            "skipping the conference room: {} is absent",
            shared().display()
        ),
    }
    let cbox: &Path = &shared().join("reference/cbox/cbox.gltf");
    match load_shot(cbox) {
        Ok(shot) => all("Cornell box", &shot, &mut rows),
        Err(_) => println!("skipping the Cornell box: {} is absent", cbox.display()),
    }
    all("demo office", &attend_scene::demo::demo_shot(), &mut rows);
    println!("\n{}", rows.join("\n"));
}
