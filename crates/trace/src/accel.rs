//! Two-level ray acceleration: one BVH per mesh (BLAS), built once, in object space; a
//! small top-level BVH over the instances (TLAS), rebuilt whenever instances move (every
//! frame of an animation: it holds only instances).
//!
//! The *static world*: the instances no animation clip moves (each of a mesh placed
//! only once) can be placed in world space once and their triangles put in one BVH,
//! which then stands in the top level for all of them — no transform into object space
//! and no second traversal where their boxes overlap (a room's shell contains every
//! ray's origin, so each ray entered it and every piece of furniture it passed). Where
//! their boxes barely overlap (the Cornell box's thin walls) the instances are as fast,
//! so [`Backend::Wide`] rebuilds the static world only where [`PROBE_RAYS`] counted
//! probe rays find it under [`FLATTEN_BELOW`] of the instances' work. Elsewhere, where
//! every instance is placed by the identity (a file without node transforms: the Cornell
//! box), the static world is *stitched* from the meshes' own BVHs under one top level
//! ([`crate::wide::MeshBvh::stitch`]): the hits of the instances, bit for bit, without
//! an instance to enter. A query whose top level holds the static world alone goes
//! straight into its tree. A frame whose instances are not where they were flattened
//! answers from its instances.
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

use crate::sampler::{Draws, SampleKey};
pub use crate::wide::Isa;
use crate::wide::{BoxBvh, BoxRay, MeshBvh, Work};
use crate::{Hit, RayQuery};

/// Which BVH answers the ray queries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Backend {
    /// The 8-wide BVH of [`crate::wide`], the instances that never move flattened into
    /// one world-space BVH where probe rays find that it pays (see the module
    /// documentation).
    #[default]
    Wide,
    /// The same with every instance in the top level (what the static world is
    /// measured and tested against).
    WideInstanced,
    /// The same with the static world wherever there is one, whatever the probe rays
    /// find.
    WideFlattened,
    /// The same with the static world, wherever there is one, stitched from its meshes'
    /// own BVHs (never rebuilt over their triangles), whatever the probe rays find.
    WideStitched,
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

/// Most placements of one mesh copied into the static world ([`MeshBvhs`]): a mesh
/// placed by more instances that never move stays instanced, since its copies would
/// multiply the memory its triangles take (the demo's office, whose chairs and books
/// are one mesh each placed many times, took 5 MiB more at 8 copies and ran no faster).
pub const MAX_FLATTENED_COPIES: usize = 1;

/// The instances that never move, with their triangles in world space in one BVH: a ray
/// among them crosses no instance boundary (no transform into object space, no second
/// traversal where instance boxes overlap, as a room's furniture overlaps its floor).
struct StaticWorld {
    bvh: MeshBvh,
    /// Per world triangle: its instance (index into `SceneAt::instances`) and its index
    /// in the instance's mesh.
    ids: Vec<(u32, u32)>,
    /// The instances flattened, each with the mesh and transform it was placed with: a
    /// frame uses the static world only where its instances match these bit for bit.
    placements: Vec<(usize, usize, glam::Mat4)>,
    bounds: Aabb,
}

impl StaticWorld {
    /// The world of `scene`'s objects that no enabled clip moves, or `None` if there
    /// are fewer than two (one instance gains nothing from flattening).
    fn build(scene: &Scene, meshes: &[(Aabb, usize)]) -> Option<Self> {
        let placements = Self::placements(scene, meshes);
        if placements.len() < 2 {
            return None;
        }
        let mut tris = Vec::new();
        let mut ids = Vec::new();
        for &(i, mesh, transform) in &placements {
            let m = &scene.meshes[mesh];
            for (k, t) in m.triangles.iter().enumerate() {
                // The same arithmetic as the tracer's surface points, so that a hit's
                // barycentrics place it where the ray met the triangle.
                let [v0, v1, v2] =
                    t.map(|v| Vec3A::from(transform.transform_point3(m.positions[v as usize])));
                tris.push(Triangle { v0, v1, v2 });
                ids.push((i as u32, k as u32));
            }
        }
        let bounds = tris.iter().fold(Aabb::empty(), |b, t| b.union(&t.aabb()));
        Some(Self {
            bvh: MeshBvh::build(&tris),
            ids,
            placements,
            bounds,
        })
    }

    /// The static world of those of `scene`'s never-moving instances that its file
    /// places by the identity (every mesh of a file without node transforms), stitched
    /// from their meshes' BVHs `blas` ([`MeshBvh::stitch`]): the instances' own trees
    /// under a top level over their boxes, without an instance to enter. It finds the
    /// hits their instances find, bit for bit, with less work a ray (BENCHMARKS.md,
    /// session 18). `None` unless it would hold every instance with triangles, and at
    /// least two: what it saves is the top level (a ray goes straight into the world's
    /// tree), and beside other instances it would add a level instead (the demo's two
    /// identity-placed lamps among 114 instances: 2.5 % more instructions a path).
    fn stitched(scene: &Scene, meshes: &[(Aabb, usize)], blas: &[MeshBvh]) -> Option<Self> {
        let placements: Vec<_> = Self::placements(scene, meshes)
            .into_iter()
            .filter(|&(_, _, transform)| transform == glam::Mat4::IDENTITY)
            .collect();
        let at = scene.at(0.0, 0.0);
        let visible = at.instances.iter().filter(|i| visible(i, meshes)).count();
        if placements.len() < 2 || placements.len() < visible {
            return None;
        }
        let mut ids = Vec::new();
        let mut parts = Vec::with_capacity(placements.len());
        let mut bounds = Aabb::empty();
        for &(i, mesh, _) in &placements {
            let (b, count) = meshes[mesh];
            parts.push((&blas[mesh], b, ids.len() as u32));
            ids.extend((0..count as u32).map(|k| (i as u32, k)));
            bounds = bounds.union(&b);
        }
        Some(Self {
            bvh: MeshBvh::stitch(&parts),
            ids,
            placements,
            bounds,
        })
    }

    /// The instances a static world may hold: those of `scene`'s meshes with triangles
    /// that no enabled clip moves, placed by an invertible transform, of meshes placed
    /// at most [`MAX_FLATTENED_COPIES`] times so; each with its mesh and transform.
    fn placements(scene: &Scene, meshes: &[(Aabb, usize)]) -> Vec<(usize, usize, glam::Mat4)> {
        let animated = scene.animated_nodes();
        let at = scene.at(0.0, 0.0);
        let mut copies = vec![0usize; scene.meshes.len()];
        let still: Vec<usize> = (0..at.instances.len())
            .filter(|&i| {
                let inst = &at.instances[i];
                !animated[scene.objects[inst.object].node] && visible(inst, meshes)
            })
            .collect();
        for &i in &still {
            copies[at.instances[i].mesh] += 1;
        }
        still
            .into_iter()
            .filter(|&i| copies[at.instances[i].mesh] <= MAX_FLATTENED_COPIES)
            .map(|i| (i, at.instances[i].mesh, at.instances[i].transform))
            .collect()
    }

    /// The work of [`PROBE_RAYS`] closest-hit queries through the static world over
    /// their work through its instances (a top level over them and their mesh BVHs),
    /// each weighed by [`NODE_COST`], [`PACK_COST`] and [`INSTANCE_COST`]. Counted, not
    /// timed, so the choice is the same on every run and machine. The rays leave
    /// surface points in directions spread over the sphere, as a path's bounces do;
    /// the points are where rays from points spread through the world's box (a
    /// Kronecker lattice) first meet a surface.
    fn probe_cost(&self, meshes: &[(Aabb, usize)], blas: &[MeshBvh]) -> f64 {
        // Every placement was checked by `placement` when the world was built.
        let (placed, boxes): (Vec<PlacedInstance>, Vec<Aabb>) = self
            .placements
            .iter()
            .filter_map(|&(_, mesh, transform)| {
                let (m, inv) = placement(transform)?;
                Some((
                    PlacedInstance::new(mesh, transform, inv),
                    placed_box(meshes[mesh].0, m),
                ))
            })
            .unzip();
        let top = BoxBvh::build(&boxes);
        let (mut flat, mut top_work, mut below, mut entered) =
            (Work::default(), Work::default(), Work::default(), 0u64);
        let (lo, size) = (self.bounds.min, self.bounds.max - self.bounds.min);
        for k in 0..PROBE_RAYS {
            let mut s = SampleKey {
                seed: PROBE_SEED,
                frame: 0,
                pixel: k,
                index: 0,
            }
            .stream();
            let mut direction = || {
                let (u1, u2) = s.next_2d();
                let z = 1.0 - 2.0 * u1;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let (sin, cos) = (std::f32::consts::TAU * u2).sin_cos();
                Vec3A::new(r * cos, r * sin, z)
            };
            // A surface point, found from a point of the box, and a ray leaving it. The
            // box's points: k/N on one axis, the fractional parts of k/φ and k/ψ (the
            // golden and plastic ratios' reciprocals) on the others.
            let (a, b) = (k as f32 / PROBE_RAYS as f32, (k as f32 * 0.618_034).fract());
            let start = lo + size * Vec3A::new(a, b, (k as f32 * 0.754_877_7).fract());
            let towards = direction();
            let Some(h) = self
                .bvh
                .closest(&BoxRay::new(start, towards, 0.0), &mut { f32::INFINITY })
            else {
                continue;
            };
            let o = start + towards * (h.t * (1.0 - 1e-3));
            let d = direction();
            let ray = BoxRay::new(o, d, 0.0);
            self.bvh
                .closest_tallied(&ray, &mut { f32::INFINITY }, &mut flat);
            let mut t_max = f32::INFINITY;
            top.traverse_tallied(&ray, &mut t_max, &mut top_work, |i, t_max| {
                let inst = &placed[i];
                entered += 1;
                blas[inst.mesh].closest_tallied(
                    &inst.local_ray(&ray, o, d, 0.0),
                    t_max,
                    &mut below,
                );
                false
            });
        }
        let cost = |w: Work| w.nodes as f64 * NODE_COST + w.packs as f64 * PACK_COST;
        let instanced = cost(top_work) + cost(below) + entered as f64 * INSTANCE_COST;
        cost(flat) / instanced.max(f64::MIN_POSITIVE)
    }

    /// Whether `at` places the flattened instances as they were flattened.
    fn matches(&self, at: &SceneAt) -> bool {
        self.placements.iter().all(|&(i, mesh, transform)| {
            at.instances
                .get(i)
                .is_some_and(|inst| inst.mesh == mesh && inst.transform == transform)
        })
    }
}

/// Whether `inst` places a surface: a mesh with triangles, by an invertible transform.
fn visible(inst: &attend_scene::Instance, meshes: &[(Aabb, usize)]) -> bool {
    meshes[inst.mesh].1 > 0 && placement(inst.transform).is_some()
}

/// The world-space box around object-space box `b` placed by `m`.
fn placed_box(b: Aabb, m: Affine3A) -> Aabb {
    let (lo, hi) = (b.min, b.max);
    let mut out = Aabb::empty();
    for c in 0..8 {
        let p = Vec3A::new(
            if c & 1 == 0 { lo.x } else { hi.x },
            if c & 2 == 0 { lo.y } else { hi.y },
            if c & 4 == 0 { lo.z } else { hi.z },
        );
        out.extend(m.transform_point3a(p));
    }
    out
}

/// The static world (see the module documentation) is used where its probe cost — the
/// work of [`PROBE_RAYS`] closest-hit queries through it — is below this share of their
/// work through its instances: the cost model is rough, and close to 1 it is wrong
/// as often as right. Measured in instructions per path (BENCHMARKS.md, sessions 15 and
/// 18, with a mesh's subtrees of up to eight triangles merged into one leaf): the
/// Cornell box, probed at 0.76, ran 8 % more with the rebuilt world (it is stitched
/// instead); the demo's office, at 0.60, the same either way; the office of
/// `shots/example.toml`, at 0.55, 4 % fewer; the conference rooms, at 0.33, 40 % fewer.
pub const FLATTEN_BELOW: f64 = 0.6;

/// Probe rays traced through both the static world and its instances to choose between
/// them (their work: nodes tested × [`NODE_COST`] + triangle packs tested ×
/// [`PACK_COST`] + instances entered × [`INSTANCE_COST`]; counted, not timed).
pub const PROBE_RAYS: u32 = 4096;
/// Seed of the probe rays.
const PROBE_SEED: u64 = 0x0005_EED0_FA11;
/// The probe's cost of testing a ray against one node's boxes: its unit.
pub const NODE_COST: f64 = 1.0;
/// The probe's cost of testing a ray against one triangle pack: the same eight-lane
/// arithmetic as a node's boxes, and about as many operations.
pub const PACK_COST: f64 = 1.0;
/// The probe's cost of entering an instance: the ray's transform into object space and
/// the reciprocals of its direction, about the operations of one node test.
pub const INSTANCE_COST: f64 = 1.0;

/// An instance's object-to-world transform and its inverse, or `None` for a collapsed
/// instance (scale 0, or not finite), which holds no visible surface.
fn placement(transform: glam::Mat4) -> Option<(Affine3A, Affine3A)> {
    let m = Affine3A::from_mat4(transform);
    let inv = m.inverse();
    (m.is_finite() && inv.is_finite() && m.matrix3.determinant().abs() >= 1e-30).then_some((m, inv))
}

/// The per-mesh BVHs of a scene, built once and shared by every frame; with the wide
/// backend, also one BVH of the instances that never move (the static world, see the
/// module documentation).
pub struct MeshBvhs {
    blas: Blases,
    /// Per mesh: its box in object space and its triangle count.
    meshes: Vec<(Aabb, usize)>,
    world: Option<StaticWorld>,
    /// What [`MeshBvhs::static_world_probe`] reports.
    probe: Option<f64>,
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
        let meshes: Vec<(Aabb, usize)> = tris
            .iter()
            .map(|t| {
                let bounds = t.iter().fold(Aabb::empty(), |b, t| b.union(&t.aabb()));
                (bounds, t.len())
            })
            .collect();
        let (blas, world, probe) = if backend == Backend::Obvhs {
            let blas = tris.par_iter().map(|t| CwMesh::build(t)).collect();
            (Blases::Obvhs(blas), None, None)
        } else {
            let blas: Vec<MeshBvh> = tris.par_iter().map(|t| MeshBvh::build(t)).collect();
            let rebuilt = match backend {
                Backend::Wide | Backend::WideFlattened => StaticWorld::build(scene, &meshes),
                _ => None,
            };
            let probe = rebuilt.as_ref().map(|w| w.probe_cost(&meshes, &blas));
            let world = match backend {
                Backend::WideFlattened => rebuilt,
                Backend::Wide if probe.is_some_and(|p| p < FLATTEN_BELOW) => rebuilt,
                Backend::Wide | Backend::WideStitched => {
                    StaticWorld::stitched(scene, &meshes, &blas)
                }
                _ => None,
            };
            (Blases::Wide(blas), world, probe)
        };
        Self {
            blas,
            meshes,
            world,
            probe,
        }
    }

    /// The probe's cost of the static world over its instances' (used below
    /// [`FLATTEN_BELOW`]), where the scene has a static world to probe.
    pub fn static_world_probe(&self) -> Option<f64> {
        self.probe
    }

    /// Triangles in the BVH of the instances that never move (0 where there is none).
    pub fn static_triangles(&self) -> usize {
        self.world.as_ref().map_or(0, |w| w.ids.len())
    }

    /// Total triangles.
    pub fn triangles(&self) -> usize {
        self.meshes.iter().map(|m| m.1).sum()
    }

    /// Approximate memory held, in bytes.
    pub fn memory_bytes(&self) -> usize {
        let world = self
            .world
            .as_ref()
            .map_or(0, |w| w.bvh.memory_bytes() + w.ids.len() * 8);
        world
            + match &self.blas {
                Blases::Wide(b) => b.iter().map(MeshBvh::memory_bytes).sum::<usize>(),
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
    /// `None` where the instance's object space is the world's (its transform the
    /// identity: every mesh of a file without node transforms).
    world_to_object: Option<Affine3A>,
}

impl PlacedInstance {
    fn new(mesh: usize, transform: glam::Mat4, world_to_object: Affine3A) -> Self {
        Self {
            mesh,
            world_to_object: (transform != glam::Mat4::IDENTITY).then_some(world_to_object),
        }
    }

    /// A world-space ray's origin and direction in the instance's object space (the
    /// direction not renormalised: distances along it stay the world's).
    #[inline(always)]
    fn to_object(&self, o: Vec3A, d: Vec3A) -> (Vec3A, Vec3A) {
        match &self.world_to_object {
            Some(m) => (m.transform_point3a(o), m.transform_vector3a(d)),
            None => (o, d),
        }
    }

    /// `world` (the ray `o + t·d`, `t ≥ t_min`) in the instance's object space: itself,
    /// reciprocals and all, where that is the world's.
    #[inline(always)]
    fn local_ray(&self, world: &BoxRay, o: Vec3A, d: Vec3A, t_min: f32) -> BoxRay {
        match &self.world_to_object {
            Some(m) => BoxRay::new(m.transform_point3a(o), m.transform_vector3a(d), t_min),
            None => *world,
        }
    }
}

/// What the top level's entry `STATIC_WORLD` stands for: the static world's BVH, in
/// world space, in place of an instance.
const STATIC_WORLD: u32 = u32::MAX;

/// The top level of one backend over its meshes' BVHs (and the wide backend's static
/// world, where this frame uses it).
#[derive(Clone)]
enum Levels<'a> {
    Wide(BoxBvh, &'a [MeshBvh], Option<&'a StaticWorld>),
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
    /// Places the instances of `at` over `meshes` (builds the top level). Instances of
    /// the static world that `at` places as it was built are answered by its BVH.
    pub fn new(meshes: &'a MeshBvhs, at: &SceneAt) -> Self {
        let world = match &meshes.blas {
            Blases::Wide(_) => meshes.world.as_ref().filter(|w| w.matches(at)),
            Blases::Obvhs(_) => None,
        };
        let mut flattened = vec![false; at.instances.len()];
        for &(i, _, _) in world.iter().flat_map(|w| &w.placements) {
            flattened[i] = true;
        }
        let mut boxes = Vec::new();
        let mut placed = Vec::new();
        if let Some(w) = world {
            boxes.push(w.bounds);
            // Its instance part is never read: `Wide::entry` answers it from the world.
            placed.push((
                STATIC_WORLD,
                PlacedInstance {
                    mesh: usize::MAX,
                    world_to_object: None,
                },
            ));
        }
        for (i, inst) in at.instances.iter().enumerate() {
            let (bounds, count) = meshes.meshes[inst.mesh];
            if count == 0 || flattened[i] {
                continue;
            }
            let Some((m, inv)) = placement(inst.transform) else {
                continue;
            };
            boxes.push(placed_box(bounds, m));
            placed.push((
                i as u32,
                PlacedInstance::new(inst.mesh, inst.transform, inv),
            ));
        }
        let levels = match &meshes.blas {
            Blases::Wide(blas) => Levels::Wide(BoxBvh::build(&boxes), blas, world),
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

    /// Number of instances the queries answer for (those of the static world among
    /// them; collapsed and empty ones are left out).
    pub fn instances(&self) -> usize {
        match self.levels {
            Levels::Wide(_, _, Some(w)) => self.placed.len() - 1 + w.placements.len(),
            _ => self.placed.len(),
        }
    }

    /// The instructions the wide BVH's queries run with (the best the CPU has, unless
    /// set by [`SceneBvh::with_isa`]).
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Whether this frame's static instances are answered by the static world's BVH.
    pub fn flattened(&self) -> bool {
        matches!(self.levels, Levels::Wide(_, _, Some(_)))
    }

    /// The wide queries over this scene's instances.
    fn wide<'s>(
        &'s self,
        tlas: &'s BoxBvh,
        blas: &'s [MeshBvh],
        world: Option<&'s StaticWorld>,
    ) -> Wide<'s> {
        Wide {
            placed: &self.placed,
            tlas,
            blas,
            world,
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

    // Out of line: the reference backend, kept out of the path loop the wide queries
    // inline into.
    #[inline(never)]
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

    #[inline(never)]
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

impl Hit {
    /// The hit `h` of a wide BVH, on `triangle` of `instance`.
    #[inline(always)]
    fn on(h: crate::wide::MeshHit, instance: u32, triangle: u32) -> Self {
        Self {
            t: h.t,
            instance,
            triangle,
            u: h.u,
            v: h.v,
        }
    }
}

/// A ray: origin, direction, `t_min`, `t_max`.
type RaySpan = (Vec3A, Vec3A, f32, f32);

/// What the wide queries read: the instances in box order, the top level, the meshes,
/// and the instructions to run them with.
struct Wide<'s> {
    placed: &'s [(u32, PlacedInstance)],
    tlas: &'s BoxBvh,
    blas: &'s [MeshBvh],
    world: Option<&'s StaticWorld>,
    isa: Isa,
}

/// The closest hit, inlined into each instruction set's version.
macro_rules! closest_wide {
    ($w:expr, $ray:expr) => {{
        let (w, (o, d, t_min, t_max)): (&Wide, RaySpan) = ($w, $ray);
        let ray = BoxRay::new(o, d, t_min);
        let mut t_max = t_max;
        let mut best = None;
        if let (true, Some(world)) = (w.placed.len() == 1, w.world) {
            // The static world alone: no top level to pass through.
            let h = world.bvh.closest_with(&ray, &mut t_max, &mut (), w.isa);
            return h.map(|h| {
                let (instance, triangle) = world.ids[h.triangle as usize];
                Hit::on(h, instance, triangle)
            });
        }
        w.tlas.traverse(&ray, &mut t_max, |i, t_max| {
            let (index, inst) = &w.placed[i];
            // The static world and an instance each get their own copy of the traversal:
            // one shared copy behind a choice of BVH and ray ran 1 % more instructions.
            if let (STATIC_WORLD, Some(world)) = (*index, w.world) {
                if let Some(h) = world.bvh.closest_with(&ray, t_max, &mut (), w.isa) {
                    let (instance, triangle) = world.ids[h.triangle as usize];
                    best = Some(Hit::on(h, instance, triangle));
                }
                return false;
            }
            let local = inst.local_ray(&ray, o, d, t_min);
            if let Some(h) = w.blas[inst.mesh].closest_with(&local, t_max, &mut (), w.isa) {
                best = Some(Hit::on(h, *index, h.triangle));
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
        if let (true, Some(world)) = (w.placed.len() == 1, w.world) {
            return world.bvh.occluded_with(&ray, t_max, w.isa);
        }
        let mut t_max = t_max;
        let mut blocked = false;
        w.tlas.traverse(&ray, &mut t_max, |i, t_max| {
            let (index, inst) = &w.placed[i];
            if let (STATIC_WORLD, Some(world)) = (*index, w.world) {
                blocked = world.bvh.occluded_with(&ray, *t_max, w.isa);
                return blocked;
            }
            let local = inst.local_ray(&ray, o, d, t_min);
            blocked = w.blas[inst.mesh].occluded_with(&local, *t_max, w.isa);
            blocked
        });
        blocked
    }};
}

impl Wide<'_> {
    #[inline]
    fn closest(&self, ray: RaySpan) -> Option<Hit> {
        match self.isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: a `SceneBvh` holds `Isa::Avx2` only where the CPU has AVX2 (`new`
            // detects it, `with_isa` checks it).
            Isa::Avx2 => unsafe { self.closest_avx2(ray) },
            _ => closest_wide!(self, ray),
        }
    }

    #[inline]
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
    #[inline(always)]
    fn closest(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        if self.placed.is_empty() {
            return None;
        }
        match &self.levels {
            Levels::Wide(tlas, blas, world) => {
                self.wide(tlas, blas, *world)
                    .closest((origin.into(), dir.into(), t_min, t_max))
            }
            Levels::Obvhs(t, b) => self.closest_obvhs(t, b, origin, dir, t_min, t_max),
        }
    }

    #[inline(always)]
    fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        if self.placed.is_empty() {
            return false;
        }
        match &self.levels {
            Levels::Wide(tlas, blas, world) => {
                self.wide(tlas, blas, *world)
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
        for backend in [
            Backend::Wide,
            Backend::WideInstanced,
            Backend::WideFlattened,
            Backend::WideStitched,
            Backend::Obvhs,
        ] {
            let meshes = MeshBvhs::build_with(&s, backend);
            let at = s.at(0.0, 0.0);
            let bvh = SceneBvh::new(&meshes, &at);
            // The stitched world needs two instances placed by the identity; this
            // scene has one.
            if backend != Backend::Wide {
                assert_eq!(bvh.flattened(), backend == Backend::WideFlattened);
            }
            hits_through_instances(&s, &at, &bvh);
        }
        // The static world holds the wall's 2 triangles and the box's 12, not the
        // collapsed instance's.
        let meshes = MeshBvhs::build_with(&s, Backend::WideFlattened);
        assert_eq!(meshes.static_triangles(), 14);
        let probe = meshes
            .static_world_probe()
            .expect("a static world was probed");
        assert!(probe > 0.0 && probe.is_finite(), "{probe}");
        let instanced = MeshBvhs::build_with(&s, Backend::WideInstanced);
        assert_eq!(instanced.static_world_probe(), None);
    }

    /// The stitched static world (meshes placed by the identity, under one top level)
    /// finds what their instances find, bit for bit: the same trees, the same ray.
    #[test]
    fn the_stitched_world_answers_as_its_instances_do() {
        let mut s = Scene::default();
        let m = s.add_material(Material::diffuse("g", Vec3::ONE));
        let pot = s.add_mesh(attend_scene::shapes::teapot("pot", 6, m));
        let floor = s.add_mesh(quad(
            "floor",
            Vec3::new(-6.0, 0.0, -6.0),
            Vec3::Z * 12.0,
            Vec3::X * 12.0,
            m,
        ));
        let wall = s.add_mesh(quad(
            "wall",
            Vec3::new(-6.0, 0.0, -6.0),
            Vec3::X * 12.0,
            Vec3::Y * 8.0,
            m,
        ));
        let cube = s.add_mesh(cuboid("cube", Vec3::splat(1.5), m));
        for (name, mesh) in [
            ("pot", pot),
            ("floor", floor),
            ("wall", wall),
            ("cube", cube),
        ] {
            s.add_object(name, mesh, LocalTransform::default());
        }
        let at = s.at(0.0, 0.0);
        let stitched = MeshBvhs::build_with(&s, Backend::WideStitched);
        let instanced = MeshBvhs::build_with(&s, Backend::WideInstanced);
        let triangles = s.meshes.iter().map(|m| m.triangles.len()).sum::<usize>();
        assert_eq!(stitched.static_triangles(), triangles);
        let (a, b) = (
            SceneBvh::new(&stitched, &at),
            SceneBvh::new(&instanced, &at),
        );
        assert!(a.flattened() && !b.flattened());
        assert_eq!(a.instances(), 4);
        let mut st = SampleKey {
            seed: 7,
            frame: 0,
            pixel: 0,
            index: 0,
        }
        .stream();
        let (mut hits, mut blocked) = (0, 0);
        for _ in 0..20_000 {
            let (u1, u2) = st.next_2d();
            let (u3, u4) = st.next_2d();
            let o = Vec3::new(8.0 * u1 - 4.0, 5.0 * u2 + 0.1, 8.0 * u3 - 4.0);
            let z = 1.0 - 2.0 * u4;
            let phi = std::f32::consts::TAU * st.next_1d();
            let r = (1.0 - z * z).sqrt();
            let d = Vec3::new(r * phi.cos(), r * phi.sin(), z);
            let h = a.closest(o, d, 1e-3, f32::INFINITY);
            assert_eq!(
                h,
                b.closest(o, d, 1e-3, f32::INFINITY),
                "from {o} along {d}"
            );
            hits += usize::from(h.is_some());
            for t_max in [0.5, 2.0, 20.0] {
                let o1 = a.occluded(o, d, 1e-3, t_max);
                assert_eq!(o1, b.occluded(o, d, 1e-3, t_max), "from {o} along {d}");
                blocked += usize::from(o1);
            }
        }
        // Both outcomes were exercised, on every mesh.
        assert!(
            hits > 5_000 && blocked > 5_000 && blocked < 55_000,
            "{hits} {blocked}"
        );
    }

    /// A static instance placed elsewhere than it was flattened with: the frame answers
    /// from the instances, where they are now.
    #[test]
    fn moved_static_instances_are_found_where_they_are() {
        let mut s = scene();
        s.objects.pop();
        let meshes = MeshBvhs::build_with(&s, Backend::WideFlattened);
        let mut at = s.at(0.0, 0.0);
        assert!(SceneBvh::new(&meshes, &at).flattened());
        // The box moved from z = −2 to z = −3.
        at.instances[1].transform =
            glam::Mat4::from_translation(Vec3::new(0.0, 0.0, -1.0)) * at.instances[1].transform;
        let bvh = SceneBvh::new(&meshes, &at);
        assert!(!bvh.flattened());
        let h = bvh
            .closest(Vec3::ZERO, Vec3::NEG_Z, 0.0, f32::INFINITY)
            .unwrap();
        assert_eq!(h.instance, 1);
        assert!((h.t - (3.0 - 0.25 * 2f32.sqrt())).abs() < 1e-4, "{}", h.t);
        // The wall moved by one ulp is not where it was flattened either.
        let mut at = s.at(0.0, 0.0);
        let w = &mut at.instances[0].transform.w_axis.z;
        *w = f32::from_bits(w.to_bits() + 1);
        assert!(!SceneBvh::new(&meshes, &at).flattened());
    }

    /// The queries of `closest_hit_through_instances` on one backend.
    fn hits_through_instances(s: &Scene, at: &SceneAt, bvh: &SceneBvh) {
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
