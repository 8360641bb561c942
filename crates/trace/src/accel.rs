//! Two-level ray acceleration: one BVH per mesh (BLAS), built once, in object space; a
//! small top-level BVH over the instances (TLAS), rebuilt whenever instances move (every
//! frame of an animation: it holds only instances).
//!
//! Two backends: [`Backend::Wide`], our 8-wide BVH ([`crate::wide`]), the default; and
//! [`Backend::Obvhs`], `obvhs`'s compressed-wide BVH, kept as the reference the wide one
//! is tested against ray for ray.

use std::time::Duration;

use attend_scene::{Scene, SceneAt};
use glam::{Affine3A, Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::{build_cwbvh, build_cwbvh_from_tris};
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;

use crate::wide::{BoxBvh, BoxRay, MeshBvh};
use crate::{Hit, RayQuery};

/// Which BVH answers the ray queries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Backend {
    /// The 8-wide BVH of [`crate::wide`].
    #[default]
    Wide,
    /// `obvhs`'s compressed-wide BVH (the reference).
    Obvhs,
}

/// Möller–Trumbore: distance and barycentrics (weights of v1 and v2) of a ray-triangle
/// hit within the ray's `[tmin, tmax]`, `None` on a miss.
#[inline(always)]
fn intersect(t: &Triangle, ray: &Ray) -> Option<(f32, f32, f32)> {
    let e1 = t.v1 - t.v0;
    let e2 = t.v2 - t.v0;
    let p = ray.direction.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-30 {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - t.v0;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.direction.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let d = e2.dot(q) * inv;
    (d >= ray.tmin && d <= ray.tmax).then_some((d, u, v))
}

/// A mesh's `obvhs` BVH with its triangles in BVH order.
struct CwMesh {
    bvh: CwBvh,
    tris: Vec<Triangle>,
    /// Original triangle index of each BVH-ordered triangle.
    ids: Vec<u32>,
}

impl CwMesh {
    fn build(tris: &[Triangle]) -> Self {
        if tris.is_empty() {
            return Self {
                bvh: CwBvh::default(),
                tris: Vec::new(),
                ids: Vec::new(),
            };
        }
        let bvh =
            build_cwbvh_from_tris(tris, BvhBuildParams::fast_build(), &mut Duration::default());
        let ordered = bvh
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        let ids = bvh.primitive_indices.clone();
        Self {
            bvh,
            tris: ordered,
            ids,
        }
    }

    fn memory_bytes(&self) -> usize {
        self.tris.len() * std::mem::size_of::<Triangle>()
            + self.ids.len() * 4
            + self.bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
            + self.bvh.primitive_indices.len() * 4
    }
}

/// The per-mesh BVHs of one backend.
enum Blases {
    Wide(Vec<MeshBvh>),
    Obvhs(Vec<CwMesh>),
}

/// The per-mesh BVHs of a scene, built once and shared by every frame.
pub struct MeshBvhs {
    blas: Blases,
    /// Per mesh: its box in object space and its triangle count.
    meshes: Vec<(Aabb, usize)>,
}

impl MeshBvhs {
    /// Builds every mesh's BVH (in parallel) with the default backend.
    pub fn build(scene: &Scene) -> Self {
        Self::build_with(scene, Backend::default())
    }

    /// Builds every mesh's BVH (in parallel) with `backend`.
    pub fn build_with(scene: &Scene, backend: Backend) -> Self {
        use rayon::prelude::*;
        let tris: Vec<Vec<Triangle>> = scene.meshes.par_iter().map(triangles).collect();
        let meshes = tris
            .iter()
            .map(|t| {
                let bounds = t.iter().fold(Aabb::empty(), |b, t| b.union(&t.aabb()));
                (bounds, t.len())
            })
            .collect();
        let blas = match backend {
            Backend::Wide => Blases::Wide(tris.par_iter().map(|t| MeshBvh::build(t)).collect()),
            Backend::Obvhs => Blases::Obvhs(tris.par_iter().map(|t| CwMesh::build(t)).collect()),
        };
        Self { blas, meshes }
    }

    /// Total triangles.
    pub fn triangles(&self) -> usize {
        self.meshes.iter().map(|m| m.1).sum()
    }

    /// Approximate memory held, in bytes.
    pub fn memory_bytes(&self) -> usize {
        match &self.blas {
            Blases::Wide(b) => b.iter().map(MeshBvh::memory_bytes).sum(),
            Blases::Obvhs(b) => b.iter().map(CwMesh::memory_bytes).sum(),
        }
    }
}

/// A mesh's triangles in object space.
fn triangles(mesh: &attend_scene::Mesh) -> Vec<Triangle> {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| Vec3A::from(mesh.positions[i as usize]));
            Triangle {
                v0: a,
                v1: b,
                v2: c,
            }
        })
        .collect()
}

#[derive(Clone)]
struct PlacedInstance {
    mesh: usize,
    world_to_object: Affine3A,
}

impl PlacedInstance {
    /// A world-space ray's origin and direction in the instance's object space (the
    /// direction not renormalised: distances along it stay the world's).
    #[inline(always)]
    fn to_object(&self, o: Vec3A, d: Vec3A) -> (Vec3A, Vec3A) {
        let m = &self.world_to_object;
        (m.transform_point3a(o), m.transform_vector3a(d))
    }
}

/// The top level of one backend over its meshes' BVHs.
#[derive(Clone)]
enum Levels<'a> {
    Wide(BoxBvh, &'a [MeshBvh]),
    Obvhs(CwBvh, &'a [CwMesh]),
}

/// The scene's instances at one time over shared mesh BVHs: answers ray queries.
#[derive(Clone)]
pub struct SceneBvh<'a> {
    levels: Levels<'a>,
    /// Instances in the top level's leaf order (`Levels::Obvhs`) or box order
    /// (`Levels::Wide`), with the index into `SceneAt::instances`.
    placed: Vec<(u32, PlacedInstance)>,
    /// The instructions the wide queries run with.
    isa: Isa,
}

impl<'a> SceneBvh<'a> {
    /// Places the instances of `at` over `meshes` (builds the top level).
    pub fn new(meshes: &'a MeshBvhs, at: &SceneAt) -> Self {
        let mut boxes = Vec::new();
        let mut placed = Vec::new();
        for (i, inst) in at.instances.iter().enumerate() {
            let (bounds, count) = meshes.meshes[inst.mesh];
            if count == 0 {
                continue;
            }
            let m = Affine3A::from_mat4(inst.transform);
            let inv = m.inverse();
            if !m.is_finite() || !inv.is_finite() || m.matrix3.determinant().abs() < 1e-30 {
                continue; // A collapsed instance (scale 0) holds no visible surface.
            }
            let (lo, hi) = (bounds.min, bounds.max);
            let mut b = Aabb::empty();
            for c in 0..8 {
                let p = Vec3A::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                );
                b.extend(m.transform_point3a(p));
            }
            boxes.push(b);
            placed.push((
                i as u32,
                PlacedInstance {
                    mesh: inst.mesh,
                    world_to_object: inv,
                },
            ));
        }
        let levels = match &meshes.blas {
            Blases::Wide(blas) => Levels::Wide(BoxBvh::build(&boxes), blas),
            Blases::Obvhs(blas) => {
                let tlas = if boxes.is_empty() {
                    CwBvh::default()
                } else {
                    build_cwbvh(
                        &boxes,
                        BvhBuildParams::fast_build(),
                        &mut Duration::default(),
                    )
                };
                let mut order: Vec<Option<(u32, PlacedInstance)>> =
                    placed.into_iter().map(Some).collect();
                placed = tlas
                    .primitive_indices
                    .iter()
                    .map(|&i| {
                        order[i as usize]
                            .take()
                            .expect("each instance appears once in the TLAS")
                    })
                    .collect();
                Levels::Obvhs(tlas, blas)
            }
        };
        Self {
            levels,
            placed,
            isa: Isa::detect(),
        }
    }

    /// Number of instances in the top level.
    pub fn instances(&self) -> usize {
        self.placed.len()
    }

    /// The instructions the wide BVH's queries run with (the best the CPU has, unless
    /// set by [`SceneBvh::with_isa`]).
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// The wide queries over this scene's instances.
    fn wide<'s>(&'s self, tlas: &'s BoxBvh, blas: &'s [MeshBvh]) -> Wide<'s> {
        Wide {
            placed: &self.placed,
            tlas,
            blas,
            isa: self.isa,
        }
    }

    /// The same queries run with `isa`, or `None` where the CPU lacks it.
    pub fn with_isa(mut self, isa: Isa) -> Option<Self> {
        isa.supported().then(|| {
            self.isa = isa;
            self
        })
    }

    fn closest_obvhs(
        &self,
        tlas: &CwBvh,
        blas: &[CwMesh],
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
    ) -> Option<Hit> {
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), t_min, t_max);
        let mut best: Option<Hit> = None;
        let mut best_t = t_max;
        let mut top = RayHit::none();
        tlas.ray_traverse(ray, &mut top, |r, id| {
            let (index, inst) = &self.placed[id];
            let blas = &blas[inst.mesh];
            let (o, d) = inst.to_object(r.origin, r.direction);
            let local = Ray::new(o, d, r.tmin, best_t.min(r.tmax));
            let mut found = f32::INFINITY;
            let mut bottom = RayHit::none();
            blas.bvh.ray_traverse(local, &mut bottom, |lr, tid| {
                match intersect(&blas.tris[tid], lr) {
                    Some((t, u, v)) if t < best_t => {
                        best_t = t;
                        found = t;
                        best = Some(Hit {
                            t,
                            instance: *index,
                            triangle: blas.ids[tid],
                            u,
                            v,
                        });
                        t
                    }
                    _ => f32::INFINITY,
                }
            });
            found
        });
        best
    }

    fn occluded_obvhs(
        &self,
        tlas: &CwBvh,
        blas: &[CwMesh],
        origin: Vec3,
        dir: Vec3,
        t_min: f32,
        t_max: f32,
    ) -> bool {
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), t_min, t_max);
        let mut blocked = false;
        tlas.ray_traverse_anyhit(ray, |r, id| {
            if blocked {
                return;
            }
            let (_, inst) = &self.placed[id];
            let blas = &blas[inst.mesh];
            let (o, d) = inst.to_object(r.origin, r.direction);
            let local = Ray::new(o, d, r.tmin, r.tmax);
            blocked = !blas.bvh.ray_traverse_miss(local, |lr, tid| {
                intersect(&blas.tris[tid], lr).map_or(f32::INFINITY, |h| h.0)
            });
        });
        blocked
    }
}

/// A ray: origin, direction, `t_min`, `t_max`.
type RaySpan = (Vec3A, Vec3A, f32, f32);

/// Which instructions the wide BVH's queries run with. Both give the same answers, bit
/// for bit (the same IEEE operations, lane by lane; tested in `tests/all/backends.rs`),
/// so frames do not depend on the machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// The target's baseline (SSE2 on x86-64): a node's eight boxes in two registers.
    Baseline,
    /// AVX2 (x86-64): eight lanes in one instruction (what it gains: BENCHMARKS.md,
    /// session 14).
    Avx2,
}

impl Isa {
    /// The best this CPU runs.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Self::Avx2;
        }
        Self::Baseline
    }

    /// Whether this CPU runs it.
    pub fn supported(self) -> bool {
        self == Self::Baseline || Self::detect() == Self::Avx2
    }
}

/// What the wide queries read: the instances in box order, the top level, the meshes,
/// and the instructions to run them with.
struct Wide<'s> {
    placed: &'s [(u32, PlacedInstance)],
    tlas: &'s BoxBvh,
    blas: &'s [MeshBvh],
    isa: Isa,
}

/// The closest hit, inlined into each instruction set's version.
macro_rules! closest_wide {
    ($w:expr, $ray:expr) => {{
        let (w, (o, d, t_min, t_max)): (&Wide, RaySpan) = ($w, $ray);
        let ray = BoxRay::new(o, d, t_min);
        let mut t_max = t_max;
        let mut best = None;
        w.tlas.traverse(&ray, &mut t_max, |i, t_max| {
            let (index, inst) = &w.placed[i];
            let (lo, ld) = inst.to_object(o, d);
            let local = BoxRay::new(lo, ld, t_min);
            if let Some(h) = w.blas[inst.mesh].closest(&local, t_max) {
                best = Some(Hit {
                    t: h.t,
                    instance: *index,
                    triangle: h.triangle,
                    u: h.u,
                    v: h.v,
                });
            }
            false
        });
        best
    }};
}

/// Whether anything blocks the ray, inlined into each instruction set's version.
macro_rules! occluded_wide {
    ($w:expr, $ray:expr) => {{
        let (w, (o, d, t_min, t_max)): (&Wide, RaySpan) = ($w, $ray);
        let ray = BoxRay::new(o, d, t_min);
        let mut t_max = t_max;
        let mut blocked = false;
        w.tlas.traverse(&ray, &mut t_max, |i, t_max| {
            let inst = &w.placed[i].1;
            let (lo, ld) = inst.to_object(o, d);
            let local = BoxRay::new(lo, ld, t_min);
            blocked = w.blas[inst.mesh].occluded(&local, *t_max);
            blocked
        });
        blocked
    }};
}

impl Wide<'_> {
    fn closest(&self, ray: RaySpan) -> Option<Hit> {
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: a `SceneBvh` holds `Isa::Avx2` only where the CPU has AVX2 (`new`
            // detects it, `with_isa` checks it).
            Isa::Avx2 => unsafe { self.closest_avx2(ray) },
            _ => closest_wide!(self, ray),
        }
    }

    fn occluded(&self, ray: RaySpan) -> bool {
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `closest`.
            Isa::Avx2 => unsafe { self.occluded_avx2(ray) },
            _ => occluded_wide!(self, ray),
        }
    }

    // (The bodies are macros rather than `#[inline(always)]` functions so that their
    // closures are compiled with the version's instructions too.)
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn closest_avx2(&self, ray: RaySpan) -> Option<Hit> {
        closest_wide!(self, ray)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn occluded_avx2(&self, ray: RaySpan) -> bool {
        occluded_wide!(self, ray)
    }
}

impl RayQuery for SceneBvh<'_> {
    fn closest(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        if self.placed.is_empty() {
            return None;
        }
        match &self.levels {
            Levels::Wide(tlas, blas) => {
                self.wide(tlas, blas)
                    .closest((origin.into(), dir.into(), t_min, t_max))
            }
            Levels::Obvhs(t, b) => self.closest_obvhs(t, b, origin, dir, t_min, t_max),
        }
    }

    fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        if self.placed.is_empty() {
            return false;
        }
        match &self.levels {
            Levels::Wide(tlas, blas) => {
                self.wide(tlas, blas)
                    .occluded((origin.into(), dir.into(), t_min, t_max))
            }
            Levels::Obvhs(t, b) => self.occluded_obvhs(t, b, origin, dir, t_min, t_max),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use attend_scene::build::trs;
    use attend_scene::shapes::{cuboid, quad};
    use attend_scene::{LocalTransform, Material};

    fn scene() -> Scene {
        let mut s = Scene::default();
        let m = s.add_material(Material::diffuse("g", Vec3::ONE));
        let q = s.add_mesh(quad(
            "q",
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::X * 2.0,
            Vec3::Y * 2.0,
            m,
        ));
        let b = s.add_mesh(cuboid("b", Vec3::ONE, m));
        s.add_object(
            "wall",
            q,
            trs(Vec3::new(0.0, 0.0, -5.0), Vec3::ZERO, Vec3::ONE),
        );
        s.add_object(
            "box",
            b,
            trs(
                Vec3::new(0.0, 0.0, -2.0),
                Vec3::new(0.0, 45.0, 0.0),
                Vec3::splat(0.5),
            ),
        );
        s.add_object(
            "gone",
            b,
            trs(Vec3::new(0.0, 0.0, -1.0), Vec3::ZERO, Vec3::ZERO),
        );
        s.add_object("far", b, LocalTransform::default());
        s
    }

    #[test]
    fn closest_hit_through_instances() {
        let mut s = scene();
        s.objects.pop();
        let meshes = MeshBvhs::build(&s);
        let at = s.at(0.0, 0.0);
        let bvh = SceneBvh::new(&meshes, &at);
        assert_eq!(bvh.instances(), 2, "the zero-scale instance is skipped");
        // Box of half-size 0.25 rotated 45° about Y at z = −2: its front edge at
        // z = −2 + 0.25·√2.
        let h = bvh
            .closest(Vec3::ZERO, Vec3::NEG_Z, 0.0, f32::INFINITY)
            .unwrap();
        assert_eq!(h.instance, 1);
        assert!((h.t - (2.0 - 0.25 * 2f32.sqrt())).abs() < 1e-4, "{}", h.t);
        // Beside the box, the wall at z = −5.
        let h = bvh
            .closest(Vec3::new(0.6, 0.0, 0.0), Vec3::NEG_Z, 0.0, f32::INFINITY)
            .unwrap();
        assert_eq!(h.instance, 0);
        assert!((h.t - 5.0).abs() < 1e-4);
        assert!(bvh.occluded(Vec3::ZERO, Vec3::NEG_Z, 0.0, 10.0));
        assert!(!bvh.occluded(Vec3::ZERO, Vec3::NEG_Z, 0.0, 1.0));
        assert!(
            bvh.closest(Vec3::ZERO, Vec3::Z, 0.0, f32::INFINITY)
                .is_none()
        );
        // Barycentrics reconstruct the hit point.
        let inst = &at.instances[h.instance as usize];
        let mesh = &s.meshes[inst.mesh];
        let [a, b, c] = mesh.triangles[h.triangle as usize]
            .map(|i| inst.transform.transform_point3(mesh.positions[i as usize]));
        let p = a * (1.0 - h.u - h.v) + b * h.u + c * h.v;
        assert!((p - Vec3::new(0.6, 0.0, -5.0)).length() < 1e-4, "{p}");
    }
}
