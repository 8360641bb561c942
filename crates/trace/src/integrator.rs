//! Unidirectional path tracing with next-event estimation and multiple importance
//! sampling (power heuristic) for area lights and the environment, punctual lights by
//! next-event estimation, Russian roulette, a maximum depth, an optional clamp.

use attend_scene::luminance;
use attend_scene::{Material, Scene, SceneAt};
use glam::{Mat3, Mat4, Vec2, Vec3};
use rayon::prelude::*;

use crate::accel::{MeshBvhs, SceneBvh};
use crate::bsdf::{Bsdf, Frame};
use crate::lights::{AreaLight, Lights};
use crate::sampler::{Draws, SampleKey, Sampler};
use crate::{Camera, Hit, RayQuery};

/// Longest path, in segments including the camera ray (Mitsuba's `max_depth`); the
/// Cornell-box references use 18.
pub const DEFAULT_MAX_DEPTH: u32 = 18;
/// Russian roulette starts after this many segments.
pub const DEFAULT_RR_DEPTH: u32 = 4;
/// Lowest survival probability of Russian roulette.
pub const MIN_SURVIVAL: f32 = 0.05;
/// Secondary rays start this far (relative to the hit point's magnitude, at least in
/// absolute scene units) off the surface, to avoid re-hitting it; shadow rays also end
/// this far off the light's surface.
pub const RAY_EPSILON: f32 = 1e-4;
/// A shadow ray stops this fraction short of the point it was aimed at, so that
/// rounding cannot put the end of the segment on the far side of the light.
pub const SHADOW_EPSILON: f32 = 1e-4;
/// Dimensions used by each path vertex: light choice, light point (a 2-D draw),
/// environment direction (2-D), BSDF lobe, BSDF direction (2-D), Russian roulette.
const DIMS_PER_VERTEX: u32 = 9;
/// Dimensions used by the camera (subpixel position).
const CAMERA_DIMS: u32 = 2;
/// Dimensions drawn as blue noise under [`Sampler::BlueNoise`]: the camera's and the
/// first four vertices' (direct light where the camera ray lands, the bounce from there,
/// and so on), which make most of a path's variance in a lit interior. Two vertices
/// gave the indirectly lit demo nothing measurable (FovVideoVDP, 8 seeds); four gave it
/// +0.03 JOD at 4 spp (8 seeds) and the directly lit scenes the same as two.
pub const BLUE_NOISE_DIMS: u32 = CAMERA_DIMS + 4 * DIMS_PER_VERTEX;

/// How paths are traced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceSettings {
    /// Seed of the sample streams.
    pub seed: u64,
    /// Longest path in segments (camera ray included).
    pub max_depth: u32,
    /// Russian roulette after this many segments.
    pub rr_depth: u32,
    /// Clamp each sample's radiance to this luminance (fireflies); `None` = no clamp.
    pub clamp: Option<f32>,
    /// How the numbers are drawn.
    pub sampler: Sampler,
}

impl Default for TraceSettings {
    fn default() -> Self {
        Self {
            seed: 0,
            max_depth: DEFAULT_MAX_DEPTH,
            rr_depth: DEFAULT_RR_DEPTH,
            clamp: None,
            sampler: Sampler::default(),
        }
    }
}

/// The first surface a camera ray hits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrimaryHit {
    /// Object (index into the scene's objects).
    pub object: u32,
    /// Instance hit (index into [`SceneAt::instances`]), for motion vectors.
    pub instance: u32,
    /// Distance from the camera along the ray.
    pub depth: f32,
    /// World-space position.
    pub position: Vec3,
}

/// One pixel sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelSample {
    /// Radiance (zero when the sample was not finite).
    pub radiance: Vec3,
    /// The primary hit, `None` when the camera ray escaped.
    pub primary: Option<PrimaryHit>,
    /// Rays traced (closest-hit and shadow).
    pub rays: u32,
    /// Whether the path produced NaN or ∞ (then `radiance` is zero).
    pub invalid: bool,
}

/// A surface point with everything shading needs.
struct Surface {
    p: Vec3,
    /// Geometric normal facing the incoming ray.
    ng: Vec3,
    /// Shading normal on the same side as `ng`.
    ns: Vec3,
    uv: Vec2,
    material: usize,
    /// Whether the ray hit the triangle's front (winding) side.
    front: bool,
    object: u32,
}

/// A path tracer for one frame: the scene at a time, its BVH, its lights and a camera.
pub struct PathTracer<'a> {
    scene: &'a Scene,
    at: SceneAt,
    bvh: SceneBvh<'a>,
    lights: Lights,
    camera: Camera,
    /// Each instance's normal matrix; `None` where its transform is the identity (every
    /// mesh of a file without node transforms), whose points and normals are used as
    /// they are.
    normal_matrices: Vec<Option<Mat3>>,
    /// Each material's BSDF where it has no texture to look up, so that it is built once
    /// rather than at every vertex.
    bsdfs: Vec<Option<Bsdf>>,
    /// Whether any material may choose between two lobes (one with both, or one with
    /// textures, whose lobes are known at a hit only): then every vertex draws the
    /// lobe's number.
    any_lobe_choice: bool,
    settings: TraceSettings,
    frame: u32,
}

fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

impl<'a> PathTracer<'a> {
    /// Prepares frame `frame`: the scene placed at `at`, over the shared mesh BVHs.
    pub fn new(
        scene: &'a Scene,
        meshes: &'a MeshBvhs,
        at: SceneAt,
        camera: Camera,
        settings: TraceSettings,
        frame: u32,
    ) -> Self {
        let bvh = SceneBvh::new(meshes, &at);
        let lights = Lights::new(scene, &at);
        let normal_matrices = at
            .instances
            .iter()
            .map(|i| {
                (i.transform != Mat4::IDENTITY)
                    .then(|| Mat3::from_mat4(i.transform).inverse().transpose())
            })
            .collect();
        let bsdfs: Vec<Option<Bsdf>> = scene
            .materials
            .iter()
            .map(|m| {
                (m.base_color_texture.is_none() && m.metallic_roughness_texture.is_none())
                    .then(|| Self::material_bsdf(scene, m, Vec2::ZERO))
            })
            .collect();
        let any_lobe_choice = bsdfs
            .iter()
            .any(|b| b.as_ref().is_none_or(Bsdf::chooses_lobe));
        Self {
            scene,
            at,
            bvh,
            lights,
            camera,
            normal_matrices,
            bsdfs,
            any_lobe_choice,
            settings,
            frame,
        }
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The same frame seen through another camera (e.g. a coarser image size); the
    /// sample streams are those of the new image's pixels.
    pub fn with_camera(&self, camera: Camera) -> Self {
        Self {
            scene: self.scene,
            at: self.at.clone(),
            bvh: self.bvh.clone(),
            lights: self.lights.clone(),
            camera,
            normal_matrices: self.normal_matrices.clone(),
            bsdfs: self.bsdfs.clone(),
            any_lobe_choice: self.any_lobe_choice,
            settings: self.settings,
            frame: self.frame,
        }
    }

    /// The scene at this frame's time.
    pub fn scene_at(&self) -> &SceneAt {
        &self.at
    }

    /// The ray queries of this frame.
    pub fn rays(&self) -> &SceneBvh<'a> {
        &self.bvh
    }

    /// The instructions the path loop and its ray queries run with: the best the CPU
    /// has, unless set by [`PathTracer::with_isa`]. Every choice gives the same samples,
    /// bit for bit (the same IEEE operations; AVX2 without fused multiply-adds).
    pub fn isa(&self) -> crate::accel::Isa {
        self.bvh.isa()
    }

    /// The same frame traced with `isa`'s instructions, or `None` where the CPU lacks
    /// them.
    pub fn with_isa(mut self, isa: crate::accel::Isa) -> Option<Self> {
        self.bvh = self.bvh.with_isa(isa)?;
        Some(self)
    }

    fn key(&self, pixel: u32, index: u32) -> SampleKey {
        SampleKey {
            seed: self.settings.seed,
            frame: self.frame,
            pixel,
            index,
        }
    }

    // Inlined into each sampler's copy of the path loop: out of line, the call and the
    // returned struct cost 1 % of a path's instructions (Cornell box, valgrind).
    #[inline(always)]
    fn surface(&self, hit: &Hit, dir: Vec3) -> Surface {
        let inst = &self.at.instances[hit.instance as usize];
        let mesh = &self.scene.meshes[inst.mesh];
        let tri = mesh.triangles[hit.triangle as usize];
        let (b1, b2) = (hit.u, hit.v);
        let b0 = 1.0 - b1 - b2;
        let normal_matrix = self.normal_matrices[hit.instance as usize];
        let [a, b, c] = match normal_matrix {
            None => tri.map(|i| mesh.positions[i as usize]),
            Some(_) => tri.map(|i| inst.transform.transform_point3(mesh.positions[i as usize])),
        };
        let p = a * b0 + b * b1 + c * b2;
        let mut ng = (b - a).cross(c - a).normalize_or(Vec3::Z);
        let front = ng.dot(dir) < 0.0;
        if !front {
            ng = -ng;
        }
        let ns = match &mesh.normals {
            Some(n) => {
                let [na, nb, nc] = tri.map(|i| n[i as usize]);
                let n = na * b0 + nb * b1 + nc * b2;
                let n = normal_matrix.map_or(n, |m| m * n).normalize_or(ng);
                let n = if n.dot(ng) < 0.0 { -n } else { n };
                if n.dot(-dir) <= 0.0 { ng } else { n }
            }
            None => ng,
        };
        let uv = match &mesh.uvs {
            Some(uv) => {
                let [ua, ub, uc] = tri.map(|i| uv[i as usize]);
                ua * b0 + ub * b1 + uc * b2
            }
            None => Vec2::ZERO,
        };
        Surface {
            p,
            ng,
            ns,
            uv,
            material: mesh.triangle_materials[hit.triangle as usize],
            front,
            object: inst.object as u32,
        }
    }

    fn texture(scene: &Scene, t: Option<attend_scene::TextureRef>, uv: Vec2) -> glam::Vec4 {
        match t {
            Some(r) => scene.textures[r.texture].sample_bilinear(uv),
            None => glam::Vec4::ONE,
        }
    }

    /// The BSDF of material `index` at texture coordinate `uv`: the material's own where
    /// it has no texture, else built in `local`.
    #[inline(always)]
    fn bsdf<'s>(&'s self, index: usize, uv: Vec2, local: &'s mut Option<Bsdf>) -> &'s Bsdf {
        match &self.bsdfs[index] {
            Some(b) => b,
            None => local.insert(Self::material_bsdf(
                self.scene,
                &self.scene.materials[index],
                uv,
            )),
        }
    }

    fn material_bsdf(scene: &Scene, m: &Material, uv: Vec2) -> Bsdf {
        let base = m.base_color * Self::texture(scene, m.base_color_texture, uv);
        let mr = Self::texture(scene, m.metallic_roughness_texture, uv);
        Bsdf::new(
            base.truncate(),
            m.metallic * mr.z,
            m.roughness * mr.y,
            m.specular_factor,
            m.specular_color,
            m.ior,
        )
    }

    fn emission(&self, m: &Material, uv: Vec2) -> Vec3 {
        if !m.is_emissive() {
            return Vec3::ZERO;
        }
        m.emissive * Self::texture(self.scene, m.emissive_texture, uv).truncate()
    }

    fn area_emission(&self, l: &AreaLight, uv: Vec2) -> Vec3 {
        self.emission(&self.scene.materials[l.material], uv)
    }

    /// How far off a surface at `p` a ray starts or ends ([`RAY_EPSILON`], scaled with
    /// the magnitude of the coordinates, whose rounding it must exceed).
    fn epsilon(p: Vec3) -> f32 {
        RAY_EPSILON * p.abs().max_element().max(1.0)
    }

    /// `p` moved off the surface of normal `n`, to the side `towards` points to.
    fn offset(p: Vec3, n: Vec3, towards: Vec3) -> Vec3 {
        let eps = Self::epsilon(p);
        if n.dot(towards) >= 0.0 {
            p + n * eps
        } else {
            p - n * eps
        }
    }

    /// The primary hit through image position `pos` (pixels): intersection only — no
    /// surface attributes are interpolated (the per-frame maps cast one for every pixel).
    pub fn primary(&self, pos: Vec2) -> Option<PrimaryHit> {
        let (o, d) = self.camera.ray(pos);
        let hit = self.bvh.closest(o, d, 0.0, f32::INFINITY)?;
        Some(PrimaryHit {
            object: self.at.instances[hit.instance as usize].object as u32,
            instance: hit.instance,
            depth: hit.t,
            position: o + d * hit.t,
        })
    }

    /// Sample `index` of pixel (x, y): jittered camera ray, full path.
    pub fn sample(&self, x: u32, y: u32, index: u32) -> PixelSample {
        self.sample_through(x, y, None, index)
    }

    /// Sample `index` of pixel (x, y) along the camera ray through film position `pos`
    /// (pixels from the top-left corner) instead of a jittered one: the light paths of a
    /// fixed primary ray, as a renderer that converges shading per primary hit takes.
    pub fn sample_at(&self, x: u32, y: u32, pos: Vec2, index: u32) -> PixelSample {
        self.sample_through(x, y, Some(pos), index)
    }

    fn sample_through(&self, x: u32, y: u32, pos: Option<Vec2>, index: u32) -> PixelSample {
        #[cfg(target_arch = "x86_64")]
        if self.isa() == crate::accel::Isa::Avx2 {
            // SAFETY: a `SceneBvh` holds `Isa::Avx2` only where the CPU has AVX2.
            return unsafe { self.sample_through_avx2(x, y, pos, index) };
        }
        self.sample_through_in(x, y, pos, index)
    }

    // The path loop, with what it calls inlined into it (`#[inline(always)]` on `trace`,
    // `direct`, the BSDF's and the lights' sampling), compiled a second time for AVX2
    // as the ray queries are: 7.5 % fewer instructions a path on the Cornell box and
    // about 4 % less time (BENCHMARKS.md, session 18). No FMA: the same samples as the
    // baseline's, bit for bit (test `the_avx2_path_loop_gives_the_baselines_samples`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn sample_through_avx2(&self, x: u32, y: u32, pos: Option<Vec2>, index: u32) -> PixelSample {
        self.sample_through_in(x, y, pos, index)
    }

    #[inline(always)]
    fn sample_through_in(&self, x: u32, y: u32, pos: Option<Vec2>, index: u32) -> PixelSample {
        let pixel = y * self.camera.size[0] + x;
        let key = self.key(pixel, index);
        let mut out = match self.settings.sampler {
            Sampler::Owen => self.trace_from(x, y, pos, &mut key.stream()),
            Sampler::BlueNoise => {
                self.trace_from(x, y, pos, &mut key.stream_blue(x, y, BLUE_NOISE_DIMS))
            }
        };
        if !out.radiance.is_finite() {
            out.radiance = Vec3::ZERO;
            out.invalid = true;
        } else if let Some(c) = self.settings.clamp {
            let l = luminance(out.radiance);
            if l > c {
                out.radiance *= c / l;
            }
        }
        out
    }

    /// The path through pixel (x, y): jittered by the sample's first two dimensions, or
    /// through film position `pos` where given.
    #[inline(always)]
    fn trace_from(&self, x: u32, y: u32, pos: Option<Vec2>, s: &mut impl Draws) -> PixelSample {
        let (jx, jy) = s.next_2d();
        let pos = pos.unwrap_or(Vec2::new(x as f32 + jx, y as f32 + jy));
        let (o, d) = self.camera.ray(pos);
        self.trace(o, d, s)
    }

    #[inline(always)]
    fn trace(&self, mut o: Vec3, mut d: Vec3, s: &mut impl Draws) -> PixelSample {
        let max = self.settings.max_depth;
        let mut out = PixelSample {
            radiance: Vec3::ZERO,
            primary: None,
            rays: 0,
            invalid: false,
        };
        let mut beta = Vec3::ONE;
        // Density of the BSDF sample that produced the current ray (0 = delta/camera).
        let mut prev_pdf = 0.0f32;
        let mut prev_n = Vec3::ZERO;
        // The vertex that sampled it: where the light selection is weighed for MIS.
        let (mut prev_p, mut prev_ng) = (Vec3::ZERO, Vec3::ZERO);
        for vertex in 0..max {
            // This ray is segment `vertex + 1`. Its vertex's numbers are drawn before the
            // ray is traced: they do not depend on what it hits, and the hashes' long
            // chains of multiplies then run while the traversal does.
            let draws = VertexDraws::new(
                s.at(CAMERA_DIMS + vertex * DIMS_PER_VERTEX),
                self.lights.chooses_group(),
                self.lights.env.is_some(),
                self.any_lobe_choice,
                vertex + 1 >= self.settings.rr_depth,
            );
            out.rays += 1;
            let Some(hit) = self.bvh.closest(o, d, 0.0, f32::INFINITY) else {
                let le = self.lights.env.radiance(d);
                if le.max_element() > 0.0 {
                    let w = if prev_pdf > 0.0 {
                        power_heuristic(prev_pdf, self.lights.env.pdf(prev_n, d))
                    } else {
                        1.0
                    };
                    out.radiance += beta * le * w;
                }
                break;
            };
            let surf = self.surface(&hit, d);
            if vertex == 0 {
                out.primary = Some(PrimaryHit {
                    object: surf.object,
                    instance: hit.instance,
                    depth: hit.t,
                    position: surf.p,
                });
            }
            let mat = &self.scene.materials[surf.material];
            if mat.is_emissive() && (surf.front || mat.double_sided) {
                let le = self.emission(mat, surf.uv);
                let w = if prev_pdf > 0.0 {
                    power_heuristic(
                        prev_pdf,
                        self.lights
                            .area_pdf(hit.instance, hit.triangle, prev_p, prev_ng, d, hit.t),
                    )
                } else {
                    1.0
                };
                out.radiance += beta * le * w;
            }
            if vertex + 2 > max {
                break;
            }
            let frame = Frame::new(surf.ns);
            let mut textured = None;
            let at = Vertex {
                bsdf: self.bsdf(surf.material, surf.uv, &mut textured),
                frame,
                wo: frame.to_local(-d),
                surf: &surf,
            };
            let (bsdf, wo) = (at.bsdf, at.wo);
            let p = surf.p;
            // Next-event estimation: one area light, every punctual light, the environment.
            let (u, (u1, u2)) = (draws.light_group, draws.light_point);
            if let Some(ls) = self
                .lights
                .sample_area(p, surf.ng, u, u1, u2, |l, uv| self.area_emission(l, uv))
            {
                out.radiance += self.direct(&at, ls, true, &mut out.rays) * beta;
            }
            for l in &self.lights.punctual {
                if let Some(ls) = Lights::punctual_at(l, p) {
                    out.radiance += self.direct(&at, ls, false, &mut out.rays) * beta;
                }
            }
            if self.lights.env.is_some() {
                let (e1, e2) = draws.env;
                if let Some(ls) = self.lights.env.sample(surf.ns, e1, e2) {
                    out.radiance += self.direct(&at, ls, true, &mut out.rays) * beta;
                }
            }
            // Continue the path by sampling the BSDF.
            let (ua, ub) = draws.bsdf;
            let Some(bs) = bsdf.sample(wo, draws.lobe, ua, ub) else {
                break;
            };
            let wi = frame.to_world(bs.wi);
            if wi.dot(surf.ng) <= 0.0 {
                break; // Below the geometric surface: shading-normal artefact.
            }
            beta *= bs.f * bs.wi.z / bs.pdf;
            prev_pdf = bs.pdf;
            prev_n = surf.ns;
            (prev_p, prev_ng) = (p, surf.ng);
            if vertex + 1 >= self.settings.rr_depth {
                let survive = beta.max_element().clamp(MIN_SURVIVAL, 1.0);
                if draws.roulette >= survive {
                    break;
                }
                beta /= survive;
            }
            if !beta.is_finite() || beta == Vec3::ZERO {
                break;
            }
            o = Self::offset(p, surf.ng, wi);
            d = wi;
        }
        out
    }

    /// Whether anything lies between the surface and the light sample. The segment runs
    /// between two offset points: off the surface on the light's side, and off the
    /// light's surface on the surface's side. Aiming from the offset origin along the
    /// direction taken from the unmoved point would, at grazing angles, meet the light's
    /// plane before the shortened end and count the light as its own occluder.
    #[inline(always)]
    fn shadowed(&self, surf: &Surface, ls: &crate::lights::LightSample) -> bool {
        let origin = Self::offset(surf.p, surf.ng, ls.wi);
        if !ls.dist.is_finite() {
            return self.bvh.occluded(origin, ls.wi, 0.0, f32::INFINITY);
        }
        let point = surf.p + ls.wi * ls.dist;
        let target = if ls.normal == Vec3::ZERO {
            point
        } else {
            point + ls.normal * Self::epsilon(point)
        };
        let seg = target - origin;
        let len = seg.length();
        if len.is_nan() || len <= 0.0 {
            return false;
        }
        self.bvh
            .occluded(origin, seg / len, 0.0, len * (1.0 - SHADOW_EPSILON))
    }

    /// Contribution of one light sample (shadow ray included), MIS-weighted against BSDF
    /// sampling when `mis` (area and environment lights).
    #[inline(always)]
    fn direct(
        &self,
        at: &Vertex,
        ls: crate::lights::LightSample,
        mis: bool,
        rays: &mut u32,
    ) -> Vec3 {
        let Vertex {
            bsdf,
            frame,
            wo,
            surf,
        } = *at;
        if ls.value.max_element() <= 0.0 || ls.wi.dot(surf.ng) <= 0.0 {
            return Vec3::ZERO;
        }
        let wi_l = frame.to_local(ls.wi);
        let f = bsdf.eval(wo, wi_l);
        if f.max_element() <= 0.0 {
            return Vec3::ZERO;
        }
        *rays += 1;
        if self.shadowed(surf, &ls) {
            return Vec3::ZERO;
        }
        let cos = wi_l.z.max(0.0);
        if mis {
            let w = power_heuristic(ls.pdf, bsdf.pdf(wo, wi_l));
            f * ls.value * cos * w / ls.pdf
        } else {
            f * ls.value * cos
        }
    }
}

/// The numbers a path vertex draws, in the order of its dimensions; a number the scene
/// never reads is 0, its dimension passed over (so that the others stay where they are).
struct VertexDraws {
    /// The light group (read where there is more than one).
    light_group: f32,
    /// The point on the light (and the triangle within its group).
    light_point: (f32, f32),
    /// The environment's direction.
    env: (f32, f32),
    /// The BSDF lobe, read by a material with both lobes; another ignores it, so that
    /// drawing it for every vertex of a scene with such a material changes nothing.
    lobe: f32,
    /// The BSDF's direction.
    bsdf: (f32, f32),
    /// Russian roulette's number, from its depth on.
    roulette: f32,
}

impl VertexDraws {
    #[inline(always)]
    fn new(s: &mut impl Draws, group: bool, env: bool, lobe: bool, roulette: bool) -> Self {
        let light_group = s.next_1d_if(group);
        let light_point = s.next_2d();
        let env = if env {
            s.next_2d()
        } else {
            s.skip(2);
            (0.0, 0.0)
        };
        let lobe = s.next_1d_if(lobe);
        let bsdf = s.next_2d();
        let roulette = s.next_1d_if(roulette);
        Self {
            light_group,
            light_point,
            env,
            lobe,
            bsdf,
            roulette,
        }
    }
}

/// What next-event estimation needs of a path vertex: its BSDF, its shading frame, the
/// outgoing direction in that frame and the surface (for the shadow ray's origin).
#[derive(Clone, Copy)]
struct Vertex<'a> {
    bsdf: &'a Bsdf,
    frame: Frame,
    wo: Vec3,
    surf: &'a Surface,
}

/// A rendered image with its statistics.
#[derive(Clone, Debug)]
pub struct RenderedImage {
    /// Width and height.
    pub size: [u32; 2],
    /// Mean radiance per pixel, row-major from the top-left.
    pub pixels: Vec<Vec3>,
    /// Samples taken.
    pub samples: u64,
    /// Rays traced.
    pub rays: u64,
    /// Samples that were NaN or ∞ (dropped, counted as zero).
    pub invalid: u64,
}

/// Whether pixel (`x`, `y`) takes one sample more than the others when an image is
/// rendered at a fractional rate whose fraction is `share` ∈ [0, 1): a 2D Kronecker
/// lattice on the plastic number (Roberts' R2 sequence), so that the pixels with the
/// extra sample are evenly spread and make up `share` of any large window.
pub fn takes_extra_sample(x: u32, y: u32, share: f64) -> bool {
    // The plastic number g, the real root of g³ = g + 1; its powers make the lattice's
    // two steps (Roberts 2018, "The unreasonable effectiveness of quasirandom sequences").
    const G: f64 = 1.324_717_957_244_746;
    let t = (0.5 + x as f64 / G + y as f64 / (G * G)).fract();
    t < share
}

/// Samples pixel (`x`, `y`) takes at an average rate of `spp` per pixel (at least 1; a
/// non-finite rate counts as 1): the whole part, and one more where
/// [`takes_extra_sample`] picks the pixel for the fraction.
pub fn samples_at_rate(x: u32, y: u32, spp: f64) -> u32 {
    let spp = if spp.is_finite() { spp.max(1.0) } else { 1.0 };
    spp.floor() as u32 + u32::from(takes_extra_sample(x, y, spp.fract()))
}

impl PathTracer<'_> {
    /// Renders every pixel with `spp` samples (rows in parallel; the result does not
    /// depend on the thread count). `progress` is called with each finished row count.
    pub fn render(&self, spp: u32, progress: &(dyn Fn(u32) + Sync)) -> RenderedImage {
        self.render_counts(&|_, _| spp, progress)
    }

    /// Renders at an average of `spp` samples per pixel, fractional allowed: every pixel
    /// takes ⌊spp⌋ samples and an evenly spread share spp − ⌊spp⌋ of them one more (see
    /// [`takes_extra_sample`]). Rates below 1 are rendered at 1: an image with pixels
    /// left unsampled needs a reconstruction this renderer does not make.
    pub fn render_rate(&self, spp: f64, progress: &(dyn Fn(u32) + Sync)) -> RenderedImage {
        self.render_counts(&|x, y| samples_at_rate(x, y, spp), progress)
    }

    /// Renders pixel (x, y) with `count(x, y)` samples (at least one is taken).
    fn render_counts(
        &self,
        count: &(dyn Fn(u32, u32) -> u32 + Sync),
        progress: &(dyn Fn(u32) + Sync),
    ) -> RenderedImage {
        let [w, h] = self.camera.size;
        let rows: Vec<(Vec<Vec3>, u64, u64, u64)> = (0..h)
            .into_par_iter()
            .map(|y| {
                let mut row = Vec::with_capacity(w as usize);
                let (mut samples, mut rays, mut invalid) = (0u64, 0u64, 0u64);
                for x in 0..w {
                    let n = count(x, y).max(1);
                    let mut sum = Vec3::ZERO;
                    for k in 0..n {
                        let smp = self.sample(x, y, k);
                        sum += smp.radiance;
                        rays += smp.rays as u64;
                        invalid += smp.invalid as u64;
                    }
                    samples += n as u64;
                    row.push(sum / n as f32);
                }
                progress(1);
                (row, samples, rays, invalid)
            })
            .collect();
        let mut img = RenderedImage {
            size: [w, h],
            pixels: Vec::with_capacity(w as usize * h as usize),
            samples: 0,
            rays: 0,
            invalid: 0,
        };
        for (row, samples, rays, invalid) in rows {
            img.pixels.extend(row);
            img.samples += samples;
            img.rays += rays;
            img.invalid += invalid;
        }
        img
    }
}
