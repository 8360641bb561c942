//! The 8-wide BVH (the default backend) against `obvhs`'s compressed-wide BVH (the
//! reference), ray for ray: camera rays, rays leaving surfaces in every direction, and
//! occlusion rays of finite length, on the demo (instances, an animated camera and
//! teapots, at two times) and, where ../shared is present, on the conference room
//! (331k triangles).
//!
//! Both backends run the same Möller–Trumbore arithmetic on the same triangles, so a
//! closest hit agrees in distance to rounding (1e-5 relative, as issue #17 asks). The
//! static world's triangles are the same ones placed in world space, whose rounding
//! moves a plane by an ulp of its coordinates: a ray meeting it at a grazing angle
//! (cosine c) then moves its hit by that over c along the ray, so there the distances
//! agree where the two points lie within 1e-5 (relative) of one plane. Which
//! triangle is reported may differ where two are hit at the same distance (a shared
//! edge; the demo's coplanar faces): every hit the wide BVH reports is checked to be a
//! point of its triangle on the ray. An occlusion answer may differ only where the
//! blocker lies at the ray's end: counted, and it must stay rare.
//!
//! The wide BVH is compared as it runs by default (the instances that never move
//! flattened into one world-space BVH where that pays), with every instance in the top
//! level, and always flattened. Its
//! AVX2 version (where the CPU has it) and its baseline version must agree bit for bit.
//!
//! The rays start at `t_min` = 10⁻³: the reference enters no box before t = 10⁻⁴
//! whatever the ray's `t_min` (`obvhs`'s `cwbvh::node::EPSILON`), so it misses surfaces
//! closer than that, which the wide BVH finds (see `wide`'s own tests).

use crate::common::reference_dir;

use attend_scene::{Shot, demo::demo_shot, load_shot};
use attend_trace::accel::{Backend, Isa};
use attend_trace::{Camera, Hit, MeshBvhs, RayQuery, SceneBvh};
use glam::{Vec2, Vec3};

/// A small deterministic generator (xorshift64*).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32) / (1u64 << 24) as f32
    }

    fn direction(&mut self) -> Vec3 {
        let z = 2.0 * self.next() - 1.0;
        let phi = std::f32::consts::TAU * self.next();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

#[derive(Default, Debug)]
struct Tally {
    closest: usize,
    other_triangle: usize,
    occluded: usize,
    other_answer: usize,
}

fn same_t(a: &Hit, b: &Hit) -> bool {
    (a.t - b.t).abs() <= 1e-5 * a.t.abs().max(1.0)
}

/// Whether the points at `ta` and `tb` along a ray (origin `o`, direction `d`) lie within
/// 1e-5 (relative to their coordinates) of one plane of normal `n`.
fn same_plane(o: Vec3, d: Vec3, n: Vec3, ta: f32, tb: f32) -> bool {
    let p = o + d * ta;
    (ta - tb).abs() * d.dot(n.normalize()).abs() <= 1e-5 * p.abs().max_element().max(1.0)
}

/// Compares `backend` with the reference on `shot` at `time`; `all_identity`: whether
/// the scene places every instance by the identity (so that a stitched world exists).
fn compare(
    shot: &Shot,
    backend: Backend,
    time: f32,
    size: [u32; 2],
    all_identity: bool,
    tally: &mut Tally,
) {
    let scene = &shot.scene;
    let at = scene.at(time, 0.0);
    let wide_meshes = MeshBvhs::build_with(scene, backend);
    let reference_meshes = MeshBvhs::build_with(scene, Backend::Obvhs);
    let wide = SceneBvh::new(&wide_meshes, &at);
    let baseline = wide
        .clone()
        .with_isa(Isa::Baseline)
        .expect("every CPU runs the baseline");
    if wide.isa() == Isa::Baseline {
        println!("this CPU has no AVX2: the baseline is compared with itself");
    }
    let reference = SceneBvh::new(&reference_meshes, &at);
    assert_eq!(wide.instances(), reference.instances());
    match backend {
        Backend::WideFlattened => assert!(wide.flattened()),
        Backend::WideInstanced => assert!(!wide.flattened()),
        // Stitched where every instance is placed by the identity.
        Backend::WideStitched => assert_eq!(wide.flattened(), all_identity),
        _ => {}
    }
    let camera = Camera::new(shot.camera_at(time).expect("a camera"), size);
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ u64::from(time.to_bits()));
    const T_MIN: f32 = 1e-3;
    // The hit's point, from its triangle's vertices and barycentrics.
    let point = |h: &Hit| {
        let inst = &at.instances[h.instance as usize];
        let mesh = &scene.meshes[inst.mesh];
        let [p0, p1, p2] = mesh.triangles[h.triangle as usize]
            .map(|i| inst.transform.transform_point3(mesh.positions[i as usize]));
        p0 * (1.0 - h.u - h.v) + p1 * h.u + p2 * h.v
    };
    let normal = |h: &Hit| {
        let inst = &at.instances[h.instance as usize];
        let mesh = &scene.meshes[inst.mesh];
        let [p0, p1, p2] = mesh.triangles[h.triangle as usize]
            .map(|i| inst.transform.transform_point3(mesh.positions[i as usize]));
        (p1 - p0).cross(p2 - p0)
    };
    // It lies on the ray.
    let on_its_triangle = |h: &Hit, o: Vec3, d: Vec3| {
        let p = point(h);
        let q = o + d * h.t;
        let scale = q.abs().max_element().max(1.0);
        assert!(
            (p - q).length() < 1e-4 * scale,
            "hit {h:?} of {o} {d}: {p} vs {q}"
        );
    };
    let mut check = |o: Vec3, d: Vec3, t_max: f32| -> Option<Hit> {
        let (a, b) = (
            wide.closest(o, d, T_MIN, t_max),
            reference.closest(o, d, T_MIN, t_max),
        );
        tally.closest += 1;
        // The instruction sets agree bit for bit (frames must not depend on the machine).
        assert_eq!(a, baseline.closest(o, d, T_MIN, t_max), "ray {o} {d}");
        assert_eq!(
            wide.occluded(o, d, T_MIN, t_max),
            baseline.occluded(o, d, T_MIN, t_max),
            "ray {o} {d}"
        );
        match (a, b) {
            (None, None) => {}
            (Some(a), Some(b)) => {
                assert!(
                    same_t(&a, &b) || wide.flattened() && same_plane(o, d, normal(&a), a.t, b.t),
                    "ray {o} {d}: wide {a:?}, reference {b:?}"
                );
                on_its_triangle(&a, o, d);
                if (a.instance, a.triangle) != (b.instance, b.triangle) {
                    tally.other_triangle += 1;
                } else {
                    // The same point of the triangle (to rounding: the static world
                    // meets world-space triangles, the reference object-space ones).
                    let (pa, pb) = (point(&a), point(&b));
                    assert!(
                        (pa - pb).length() < 1e-4 * pa.abs().max_element().max(1.0),
                        "ray {o} {d}: wide {a:?} at {pa}, reference {b:?} at {pb}"
                    );
                }
            }
            (a, b) => panic!("ray {o} {d}: wide {a:?}, reference {b:?}"),
        }
        tally.occluded += 1;
        if wide.occluded(o, d, T_MIN, t_max) != reference.occluded(o, d, T_MIN, t_max) {
            tally.other_answer += 1;
        }
        b
    };
    for y in 0..size[1] {
        for x in 0..size[0] {
            let (o, d) = camera.ray(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
            let Some(h) = check(o, d, f32::INFINITY) else {
                continue;
            };
            // From the hit, a ray in any direction, and a shorter one (finite t_max).
            let p = o + d * h.t;
            let dir = rng.direction();
            check(p, dir, f32::INFINITY);
            check(p, rng.direction(), 0.5 + 5.0 * rng.next());
        }
    }
}

fn assert_rare(tally: &Tally) {
    println!("{tally:?}");
    assert!(tally.closest > 1000);
    assert!(
        tally.other_answer * 1000 <= tally.occluded,
        "other occlusion answers in more than 0.1 % of the rays: {tally:?}"
    );
}

#[test]
fn wide_bvh_answers_the_demo_as_the_reference_does() {
    let shot = demo_shot();
    for backend in [
        Backend::Wide,
        Backend::WideInstanced,
        Backend::WideFlattened,
        Backend::WideStitched,
    ] {
        let mut tally = Tally::default();
        for time in [0.0, 1.5] {
            compare(&shot, backend, time, [96, 72], false, &mut tally);
        }
        assert_rare(&tally);
    }
}

#[test]
fn wide_bvh_answers_the_conference_room_as_the_reference_does() {
    let Some(dir) = reference_dir("conference", "the conference-room BVH comparison") else {
        return;
    };
    let shot = load_shot(&dir.join("conference_gltf.zip")).unwrap();
    for backend in [
        Backend::Wide,
        Backend::WideInstanced,
        Backend::WideFlattened,
        Backend::WideStitched,
    ] {
        let mut tally = Tally::default();
        compare(&shot, backend, 0.0, [80, 60], true, &mut tally);
        assert_rare(&tally);
    }
}
