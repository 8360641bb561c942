//! Light sources for next-event estimation: emissive triangles, punctual lights, and the
//! environment.
//!
//! Emissive triangles are gathered into groups (a panel's two triangles, the flat faces
//! of a lamp), and at each shading point a group is chosen in proportion to a
//! conservative bound on what it can contribute there — its power over the squared
//! distance, times the largest cosines its bounding sphere and normals allow at the light
//! and at the surface (Conty Estevez & Kulla 2018, "Importance sampling of many lights
//! with adaptive tree splitting", their importance of one cluster) — then a triangle
//! within it by area. A group that cannot reach the point (behind it, or below its
//! horizon) gets no samples; every other one keeps a positive probability, so the
//! estimate stays unbiased. Scenes with more than [`MAX_WEIGHED_GROUPS`] groups choose by
//! power alone.

use std::collections::HashMap;
use std::f32::consts::{FRAC_1_PI, PI, TAU};

use attend_scene::{Emitter, Environment, LightKind, PlacedLight, Scene, SceneAt};
use glam::{Vec2, Vec3};

use crate::bsdf::{Frame, sample_cosine};

/// An emissive triangle in world space.
#[derive(Clone, Copy, Debug)]
pub struct AreaLight {
    /// Vertices.
    pub p: [Vec3; 3],
    /// Texture coordinates of the vertices (zero without UVs).
    pub uv: [Vec2; 3],
    /// Unit geometric normal (front side, from the winding).
    pub n: Vec3,
    /// Area.
    pub area: f32,
    /// Material index.
    pub material: usize,
    /// Whether both sides emit.
    pub two_sided: bool,
    /// The [`LightGroup`] it belongs to.
    pub group: usize,
    /// Its share of the group's power (its share of the group's area: a group has one
    /// material).
    pub share: f32,
}

/// Emissive triangles of one instance and material that touch and face one way (a
/// panel's two triangles, a tessellated lamp's face): the unit the light choice weighs,
/// so that a quad costs one weight, not two. Within a group a triangle is chosen by area.
#[derive(Clone, Copy, Debug)]
pub struct LightGroup {
    /// Its triangles: `Lights::area[first..first + count]`.
    pub first: usize,
    /// How many triangles.
    pub count: usize,
    /// Emitted power (W), both sides counted.
    pub power: f32,
    /// Centre of the bounding sphere.
    pub centre: Vec3,
    /// Radius of the bounding sphere about `centre`.
    pub radius: f32,
    /// Mean emitting direction (unit, area-weighted front normals).
    pub axis: Vec3,
    /// Cosine of the widest angle between `axis` and a triangle's normal.
    pub cos_spread: f32,
    /// Whether both sides emit.
    pub two_sided: bool,
}

/// Largest angle between a triangle's normal and its group's axis (radians, 1°):
/// triangles further apart start a new group. A panel's triangles are coplanar, so any
/// small angle joins them; a curved lamp splits into faces this flat.
pub const GROUP_NORMAL_SPREAD: f32 = 0.017_453_3;

/// Most triangles in one light group: bounds how far a run of touching triangles (a
/// tessellated emissive plane) spreads before the bound on its contribution turns loose.
pub const MAX_GROUP_TRIANGLES: usize = 16;

impl LightGroup {
    /// The group of `members` (`Lights::area[first..]`, at least one) emitting `power`.
    pub fn bounding(members: &[AreaLight], first: usize, power: f32) -> Self {
        let (lo, hi) = members.iter().flat_map(|l| l.p).fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), v| (lo.min(v), hi.max(v)),
        );
        let centre = (lo + hi) * 0.5;
        let radius = members
            .iter()
            .flat_map(|l| l.p)
            .map(|v| v.distance(centre))
            .fold(0.0f32, f32::max);
        let axis = members
            .iter()
            .map(|l| l.n * l.area)
            .sum::<Vec3>()
            .normalize_or(members[0].n);
        let cos_spread = members.iter().map(|l| axis.dot(l.n)).fold(1.0f32, f32::min);
        Self {
            first,
            count: members.len(),
            power,
            centre,
            radius,
            axis,
            // Slack for rounding in the normals.
            cos_spread: (cos_spread - 1e-4).clamp(-1.0, 1.0),
            two_sided: members[0].two_sided,
        }
    }

    /// A conservative bound on what this group can contribute at `p`, whose surface
    /// faces `n` (unit): power / d² × the largest cosine at the light and at the surface
    /// that any point of the bounding sphere and any normal of the group allow (Conty
    /// Estevez & Kulla 2018, "Importance sampling of many lights with adaptive tree
    /// splitting", their importance of one cluster, evaluated without trigonometry); 0
    /// only where no point of the group can reach `p` from above its horizon.
    pub fn importance(&self, p: Vec3, n: Vec3) -> f32 {
        let to_light = self.centre - p;
        let d2 = to_light.length_squared();
        let r2 = self.radius * self.radius;
        if d2 <= r2 {
            // Inside the bounding sphere: no direction can be ruled out.
            return self.power / r2.max(f32::MIN_POSITIVE);
        }
        let d = d2.sqrt();
        let w = to_light / d;
        // The sphere subtends a half-angle β: sin β = r/d. Slack for rounding.
        let sin_b = (self.radius / d * (1.0 + 1e-3) + 1e-4).min(1.0);
        let cos_b = (1.0 - sin_b * sin_b).max(0.0).sqrt();
        // cos(max(0, θ − α)) for a direction at angle θ from an axis (cos θ = c), where
        // the widening α has cosine ca and sine sa.
        let widened = |c: f32, ca: f32, sa: f32| {
            if c >= ca {
                1.0
            } else {
                let sin = (1.0 - c * c).max(0.0).sqrt();
                (c * ca + sin * sa).max(0.0)
            }
        };
        let at_surface = widened(n.dot(w), cos_b, sin_b);
        // At the light the normals' spread θₒ adds to β.
        let (cos_o, sin_o) = (
            self.cos_spread,
            (1.0 - self.cos_spread * self.cos_spread).max(0.0).sqrt(),
        );
        let (ca, sa) = (cos_o * cos_b - sin_o * sin_b, sin_o * cos_b + cos_o * sin_b);
        let cos_l = -self.axis.dot(w);
        let at_light = if sa <= 0.0 && ca < 0.0 {
            // θₒ + β ≥ π: every direction is possible.
            1.0
        } else {
            widened(if self.two_sided { cos_l.abs() } else { cos_l }, ca, sa)
        };
        self.power * at_surface * at_light / d2
    }
}

/// The largest `f32` below 1: keeps a rescaled random number inside [0, 1).
const ONE_BELOW: f32 = 1.0 - f32::EPSILON / 2.0;

/// Most light groups weighed one by one at every shading point; beyond this a scene
/// chooses its groups by power alone (a light hierarchy would be needed to do better).
pub const MAX_WEIGHED_GROUPS: usize = 64;

/// A sampled point on a light, seen from a shading point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction from the shading point to the light.
    pub wi: Vec3,
    /// Distance to the light (∞ for the environment and directional lights).
    pub dist: f32,
    /// Radiance arriving along `wi` (for punctual lights: the irradiance factor I/d²).
    pub value: Vec3,
    /// Solid-angle density (0 for delta lights, which MIS leaves alone).
    pub pdf: f32,
    /// Unit normal of the light's surface at the sampled point, on the side that faces
    /// the shading point (zero for punctual lights and the environment): the shadow ray
    /// must end off that surface, or it hits the light it was aimed at.
    pub normal: Vec3,
}

/// Share of environment-map samples drawn uniformly over the sphere rather than from the
/// map's luminance: keeps the density positive wherever bilinear filtering makes the
/// radiance positive, so importance sampling stays unbiased.
pub const ENV_UNIFORM_SHARE: f32 = 0.1;

/// Piecewise-constant 2-D distribution over an equirectangular map's texels, in
/// proportion to luminance × sin θ (the solid angle a texel covers).
#[derive(Clone, Debug)]
pub struct EnvDistribution {
    w: usize,
    h: usize,
    /// Per-row conditional CDFs (w + 1 entries a row).
    conditional: Vec<f32>,
    /// Marginal CDF over rows (h + 1 entries).
    marginal: Vec<f32>,
    /// Normalised density over (u, v) ∈ [0, 1)² of each texel.
    density: Vec<f32>,
}

/// Longest CDF that [`count_at_most`] scans rather than searches.
const SCANNED_CDF: usize = 16;

/// How many entries of the non-decreasing `cdf` are at most `u`, i.e.
/// `cdf.partition_point(|&c| c <= u)`: counted lane by lane where the slice is short (a
/// group's few triangles, the few groups of a room), where a binary search's branches
/// would go whichever way the number falls and so mispredict half the time.
#[inline(always)]
fn count_at_most(cdf: &[f32], u: f32) -> usize {
    if cdf.len() <= SCANNED_CDF {
        cdf.iter().map(|&c| usize::from(c <= u)).sum()
    } else {
        cdf.partition_point(|&c| c <= u)
    }
}

fn sample_cdf(cdf: &[f32], u: f32) -> (usize, f32) {
    // cdf[0] = 0, cdf[n] = 1; find k with cdf[k] <= u < cdf[k + 1].
    let n = cdf.len() - 1;
    let k = cdf
        .partition_point(|&c| c <= u)
        .saturating_sub(1)
        .min(n - 1);
    let width = cdf[k + 1] - cdf[k];
    let t = if width > 0.0 {
        (u - cdf[k]) / width
    } else {
        0.5
    };
    (k, t.clamp(0.0, 1.0 - 1e-6))
}

impl EnvDistribution {
    /// Builds the distribution of a map, `None` if it is black.
    pub fn new(texture: &attend_scene::Texture) -> Option<Self> {
        let (w, h) = (texture.width as usize, texture.height as usize);
        if w == 0 || h == 0 || texture.texels.len() < w * h {
            return None;
        }
        let mut f = vec![0f64; w * h];
        for y in 0..h {
            let sin = (PI * (y as f32 + 0.5) / h as f32).sin() as f64;
            for x in 0..w {
                let t = texture.texels[y * w + x];
                let lum = 0.2126 * t.x + 0.7152 * t.y + 0.0722 * t.z;
                f[y * w + x] = (lum.max(0.0) as f64) * sin;
            }
        }
        let total: f64 = f.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        let mut conditional = Vec::with_capacity(h * (w + 1));
        let mut marginal = Vec::with_capacity(h + 1);
        marginal.push(0.0);
        let mut acc_rows = 0.0f64;
        for y in 0..h {
            let row = &f[y * w..(y + 1) * w];
            let row_sum: f64 = row.iter().sum();
            let mut acc = 0.0f64;
            conditional.push(0.0);
            for &v in row {
                acc += v;
                conditional.push(if row_sum > 0.0 {
                    (acc / row_sum) as f32
                } else {
                    0.0
                });
            }
            if row_sum > 0.0 {
                *conditional.last_mut().expect("the row has entries") = 1.0;
            }
            acc_rows += row_sum;
            marginal.push((acc_rows / total) as f32);
        }
        *marginal.last_mut().expect("rows exist") = 1.0;
        let scale = (w * h) as f64 / total;
        let density = f.iter().map(|&v| (v * scale) as f32).collect();
        Some(Self {
            w,
            h,
            conditional,
            marginal,
            density,
        })
    }

    /// A (u, v) in [0, 1)² drawn in proportion to the map, with its density over (u, v).
    pub fn sample(&self, u1: f32, u2: f32) -> (Vec2, f32) {
        let (y, ty) = sample_cdf(&self.marginal, u1);
        let row = &self.conditional[y * (self.w + 1)..(y + 1) * (self.w + 1)];
        let (x, tx) = sample_cdf(row, u2);
        let uv = Vec2::new(
            (x as f32 + tx) / self.w as f32,
            (y as f32 + ty) / self.h as f32,
        );
        (uv, self.density[y * self.w + x])
    }

    /// Density over (u, v) at `uv`.
    pub fn density(&self, uv: Vec2) -> f32 {
        let x = ((uv.x * self.w as f32) as usize).min(self.w - 1);
        let y = ((uv.y * self.h as f32) as usize).min(self.h - 1);
        self.density[y * self.w + x]
    }
}

/// The environment as a light.
#[derive(Clone, Debug)]
pub enum EnvLight {
    /// No light from infinity.
    None,
    /// Constant radiance.
    Constant(Vec3),
    /// An equirectangular map, importance-sampled by luminance (mixed with
    /// [`ENV_UNIFORM_SHARE`] of uniform sphere sampling).
    Map {
        /// Texels, row 0 at the top (+Y).
        texture: attend_scene::Texture,
        /// Multiplier.
        intensity: f32,
        /// Rotation about +Y, radians.
        rotation: f32,
        /// Sampling distribution (`None` for a black map).
        dist: Option<Box<EnvDistribution>>,
    },
}

impl EnvLight {
    /// Map coordinates of direction `d` (unit): u along the azimuth, v = θ / π from +Y.
    fn uv(d: Vec3, rotation: f32) -> Vec2 {
        let phi = d.x.atan2(-d.z) + rotation;
        Vec2::new(
            (phi / TAU + 0.5).rem_euclid(1.0),
            d.y.clamp(-1.0, 1.0).acos() * FRAC_1_PI,
        )
    }

    /// Direction of map coordinates `uv` (inverse of [`EnvLight::uv`]).
    fn direction(uv: Vec2, rotation: f32) -> Vec3 {
        let phi = (uv.x - 0.5) * TAU - rotation;
        let theta = uv.y * PI;
        let st = theta.sin();
        Vec3::new(st * phi.sin(), theta.cos(), -st * phi.cos())
    }

    /// Radiance arriving from direction `d` (unit, pointing away from the scene).
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        match self {
            Self::None => Vec3::ZERO,
            Self::Constant(c) => *c,
            Self::Map {
                texture,
                intensity,
                rotation,
                ..
            } => texture.sample_bilinear(Self::uv(d, *rotation)).truncate() * *intensity,
        }
    }

    /// Whether any light comes from the environment.
    pub fn is_some(&self) -> bool {
        match self {
            Self::None => false,
            Self::Constant(c) => c.max_element() > 0.0,
            Self::Map {
                intensity, dist, ..
            } => *intensity > 0.0 && dist.is_some(),
        }
    }

    /// Density of [`EnvLight::sample`] choosing `wi` at a point with normal `n`.
    pub fn pdf(&self, n: Vec3, wi: Vec3) -> f32 {
        match self {
            Self::None => 0.0,
            Self::Constant(_) => (n.dot(wi)).max(0.0) * FRAC_1_PI,
            Self::Map { rotation, dist, .. } => {
                let uniform = 1.0 / (4.0 * PI);
                let Some(dist) = dist else { return uniform };
                let uv = Self::uv(wi, *rotation);
                let sin = (uv.y * PI).sin();
                let map = if sin > 0.0 {
                    dist.density(uv) / (2.0 * PI * PI * sin)
                } else {
                    0.0
                };
                ENV_UNIFORM_SHARE * uniform + (1.0 - ENV_UNIFORM_SHARE) * map
            }
        }
    }

    /// Samples a direction: cosine-weighted about `n` for a constant environment, by the
    /// map's luminance (or, with probability [`ENV_UNIFORM_SHARE`], uniformly) for a map.
    pub fn sample(&self, n: Vec3, u1: f32, u2: f32) -> Option<LightSample> {
        let wi = match self {
            Self::None => return None,
            Self::Constant(_) => Frame::new(n).to_world(sample_cosine(u1, u2)),
            Self::Map { rotation, dist, .. } => match dist {
                Some(dist) if u1 >= ENV_UNIFORM_SHARE => {
                    let u1 = (u1 - ENV_UNIFORM_SHARE) / (1.0 - ENV_UNIFORM_SHARE);
                    Self::direction(dist.sample(u1, u2).0, *rotation)
                }
                _ => {
                    let u1 = if dist.is_some() {
                        u1 / ENV_UNIFORM_SHARE
                    } else {
                        u1
                    };
                    let z = 1.0 - 2.0 * u1.min(1.0);
                    let r = (1.0 - z * z).max(0.0).sqrt();
                    let (sin, cos) = crate::math::sin_cos_turns(u2);
                    Vec3::new(r * cos, z, r * sin)
                }
            },
        };
        let pdf = self.pdf(n, wi);
        (pdf > 0.0).then(|| LightSample {
            wi,
            dist: f32::INFINITY,
            value: self.radiance(wi),
            pdf,
            normal: Vec3::ZERO,
        })
    }
}

/// All lights of a scene at one time.
#[derive(Clone)]
pub struct Lights {
    /// Emissive triangles, group by group.
    pub area: Vec<AreaLight>,
    /// Groups of `area`.
    pub groups: Vec<LightGroup>,
    /// Cumulative power of `groups`, normalised to end at 1 (the choice by power).
    group_cdf: Vec<f32>,
    /// Cumulative `share` of each triangle within its group, ending at 1.
    share_cdf: Vec<f32>,
    /// (instance, triangle) → index into `area`.
    index: HashMap<(u32, u32), usize>,
    /// Punctual lights.
    pub punctual: Vec<PlacedLight>,
    /// The environment.
    pub env: EnvLight,
}

/// Running bounds of a group being built.
struct GroupBuild {
    instance: usize,
    material: usize,
    last: [u32; 3],
    normal_sum: Vec3,
    first_normal: Vec3,
}

impl Lights {
    /// Collects the lights of `scene` at `at`.
    pub fn new(scene: &Scene, at: &SceneAt) -> Self {
        let emitters: Vec<Emitter> = scene.emitters(at);
        let mut area: Vec<AreaLight> = Vec::with_capacity(emitters.len());
        let mut powers = Vec::with_capacity(emitters.len());
        let mut index = HashMap::with_capacity(emitters.len());
        // Group boundaries as (first, count).
        let mut spans: Vec<(usize, usize)> = Vec::new();
        let mut building: Option<GroupBuild> = None;
        for (k, e) in emitters.iter().enumerate() {
            let inst = &at.instances[e.instance];
            let mesh = &scene.meshes[inst.mesh];
            let tri = mesh.triangles[e.triangle];
            let p = tri.map(|i| inst.transform.transform_point3(mesh.positions[i as usize]));
            let uv = match &mesh.uvs {
                Some(uv) => tri.map(|i| uv[i as usize]),
                None => [Vec2::ZERO; 3],
            };
            let material = mesh.triangle_materials[e.triangle];
            let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
            let joins = building.as_ref().is_some_and(|g| {
                g.instance == e.instance
                    && g.material == material
                    && tri.iter().any(|v| g.last.contains(v))
                    && g.first_normal.dot(n) >= GROUP_NORMAL_SPREAD.cos()
                    && spans.last().is_some_and(|s| s.1 < MAX_GROUP_TRIANGLES)
            });
            match (&mut building, joins) {
                (Some(g), true) => {
                    g.last = tri;
                    g.normal_sum += n * e.area;
                    if let Some(s) = spans.last_mut() {
                        s.1 += 1;
                    }
                }
                _ => {
                    building = Some(GroupBuild {
                        instance: e.instance,
                        material,
                        last: tri,
                        normal_sum: n * e.area,
                        first_normal: n,
                    });
                    spans.push((k, 1));
                }
            }
            index.insert((e.instance as u32, e.triangle as u32), k);
            powers.push(e.power);
            area.push(AreaLight {
                p,
                uv,
                n,
                area: e.area,
                material,
                two_sided: scene.materials[material].double_sided,
                group: spans.len() - 1,
                share: 0.0,
            });
        }
        let mut groups = Vec::with_capacity(spans.len());
        let mut share_cdf = vec![0.0f32; area.len()];
        for (g, &(first, count)) in spans.iter().enumerate() {
            let tris = first..first + count;
            let power: f32 = powers[tris.clone()].iter().sum();
            let mut acc = 0.0f32;
            for k in tris.clone() {
                area[k].share = powers[k] / power;
                acc += area[k].share;
                share_cdf[k] = acc;
            }
            share_cdf[first + count - 1] = 1.0;
            debug_assert!(area[tris.clone()].iter().all(|l| l.group == g));
            groups.push(LightGroup::bounding(&area[tris], first, power));
        }
        let total: f64 = groups.iter().map(|g| g.power as f64).sum();
        let mut acc = 0.0f64;
        let mut group_cdf: Vec<f32> = groups
            .iter()
            .map(|g| {
                acc += g.power as f64;
                (acc / total) as f32
            })
            .collect();
        if let Some(last) = group_cdf.last_mut() {
            *last = 1.0;
        }
        let env = match &scene.environment {
            Environment::None => EnvLight::None,
            Environment::Constant(c) => EnvLight::Constant(*c),
            Environment::Map(m) => EnvLight::Map {
                dist: EnvDistribution::new(&m.texture).map(Box::new),
                texture: m.texture.clone(),
                intensity: m.intensity,
                rotation: m.rotation,
            },
        };
        Self {
            area,
            groups,
            group_cdf,
            share_cdf,
            index,
            punctual: at.lights.clone(),
            env,
        }
    }

    /// The area light of (instance, triangle) and its index.
    pub fn area_light(&self, instance: u32, triangle: u32) -> Option<(&AreaLight, usize)> {
        self.index
            .get(&(instance, triangle))
            .map(|&k| (&self.area[k], k))
    }

    /// Whether choosing an area light reads its group-choice number (more than one
    /// group; the triangle within a group is chosen by the light point's first number).
    pub fn chooses_group(&self) -> bool {
        self.groups.len() > 1
    }

    /// Whether groups are weighed at each shading point (else chosen by power). One
    /// group needs no weighing.
    fn weighed(&self) -> bool {
        (2..=MAX_WEIGHED_GROUPS).contains(&self.groups.len())
    }

    /// Probability of choosing group `g` at `p` (surface normal `n`).
    pub fn group_probability(&self, g: usize, p: Vec3, n: Vec3) -> f32 {
        if !self.weighed() {
            let below = if g == 0 { 0.0 } else { self.group_cdf[g - 1] };
            return self.group_cdf[g] - below;
        }
        let total: f32 = self.groups.iter().map(|l| l.importance(p, n)).sum();
        if total > 0.0 {
            self.groups[g].importance(p, n) / total
        } else {
            0.0
        }
    }

    /// Chooses a group for `p` (surface normal `n`) with `u`: its index, probability and
    /// `u` rescaled to [0, 1) within the choice; `None` where no light can reach `p`.
    #[inline(always)]
    fn choose_group(&self, p: Vec3, n: Vec3, u: f32) -> Option<(usize, f32, f32)> {
        if self.groups.is_empty() {
            return None;
        }
        if !self.weighed() {
            let g = count_at_most(&self.group_cdf, u).min(self.groups.len() - 1);
            let below = if g == 0 { 0.0 } else { self.group_cdf[g - 1] };
            let prob = self.group_cdf[g] - below;
            return Some((g, prob, ((u - below) / prob).clamp(0.0, ONE_BELOW)));
        }
        let mut w = [0.0f32; MAX_WEIGHED_GROUPS];
        let mut total = 0.0f32;
        for (wg, l) in w.iter_mut().zip(&self.groups) {
            *wg = l.importance(p, n);
            total += *wg;
        }
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        let target = u * total;
        let mut acc = 0.0f32;
        let mut last = None;
        for (g, &wg) in w[..self.groups.len()].iter().enumerate() {
            if wg <= 0.0 {
                continue;
            }
            last = Some((g, acc));
            acc += wg;
            if target < acc {
                break;
            }
        }
        last.map(|(g, below)| {
            let rescaled = ((target - below) / w[g]).clamp(0.0, ONE_BELOW);
            (g, w[g] / total, rescaled)
        })
    }

    /// Chooses an area light for `p` (surface normal `n`): its group with `u`, the
    /// triangle within it with `u1`. Returns its index, probability and `u1` rescaled to
    /// [0, 1) within the triangle's share, so that (u1, u2) stays one stratified 2-D
    /// point over the whole group (a panel's two triangles as one quad).
    #[inline(always)]
    fn choose(&self, p: Vec3, n: Vec3, u: f32, u1: f32) -> Option<(usize, f32, f32)> {
        let (g, prob, _) = self.choose_group(p, n, u)?;
        let group = &self.groups[g];
        let cdf = &self.share_cdf[group.first..group.first + group.count];
        let j = count_at_most(cdf, u1).min(group.count - 1);
        let below = if j == 0 { 0.0 } else { cdf[j - 1] };
        let k = group.first + j;
        let share = self.area[k].share;
        let rescaled = ((u1 - below) / share).clamp(0.0, ONE_BELOW);
        Some((k, prob * share, rescaled))
    }

    /// Probability of choosing area light `k` at `p` (surface normal `n`).
    pub fn selection_probability(&self, k: usize, p: Vec3, n: Vec3) -> f32 {
        let l = &self.area[k];
        self.group_probability(l.group, p, n) * l.share
    }

    /// Picks an area light for `p` (whose surface faces `n`, unit) and a point on it.
    /// `emission` evaluates a light's emitted radiance at a texture coordinate.
    #[inline(always)]
    pub fn sample_area(
        &self,
        p: Vec3,
        n: Vec3,
        u: f32,
        u1: f32,
        u2: f32,
        emission: impl Fn(&AreaLight, Vec2) -> Vec3,
    ) -> Option<LightSample> {
        let (k, prob, u1) = self.choose(p, n, u, u1)?;
        let l = &self.area[k];
        // Uniform point on the triangle (square-root parametrisation).
        let su = u1.sqrt();
        let (b1, b2) = (su * (1.0 - u2), su * u2);
        let b0 = 1.0 - b1 - b2;
        let q = l.p[0] * b0 + l.p[1] * b1 + l.p[2] * b2;
        let d = q - p;
        let dist2 = d.length_squared();
        if dist2 <= 0.0 {
            return None;
        }
        let dist = dist2.sqrt();
        let wi = d / dist;
        let cos_l = -l.n.dot(wi);
        let facing = if l.two_sided { cos_l.abs() } else { cos_l };
        if facing <= 0.0 {
            return None;
        }
        let pdf = prob * dist2 / (facing * l.area);
        let uv = l.uv[0] * b0 + l.uv[1] * b1 + l.uv[2] * b2;
        Some(LightSample {
            wi,
            dist,
            value: emission(l, uv),
            pdf,
            normal: if cos_l >= 0.0 { l.n } else { -l.n },
        })
    }

    /// Solid-angle density with which [`Lights::sample_area`] at `p` (surface normal `n`)
    /// would pick the point at distance `dist` along `wi` on area light (instance,
    /// triangle).
    pub fn area_pdf(
        &self,
        instance: u32,
        triangle: u32,
        p: Vec3,
        n: Vec3,
        wi: Vec3,
        dist: f32,
    ) -> f32 {
        match self.area_light(instance, triangle) {
            Some((l, k)) => {
                let cos_l = l.n.dot(wi).abs();
                if cos_l <= 0.0 {
                    0.0
                } else {
                    self.selection_probability(k, p, n) * dist * dist / (cos_l * l.area)
                }
            }
            None => 0.0,
        }
    }

    /// The contribution factor of punctual light `l` at `p`: direction, distance and
    /// the radiance-equivalent value (intensity / d², spot falloff; illuminance for
    /// directional lights), with pdf 0 (a delta light).
    pub fn punctual_at(l: &PlacedLight, p: Vec3) -> Option<LightSample> {
        match l.kind {
            LightKind::Directional => Some(LightSample {
                wi: -l.direction,
                dist: f32::INFINITY,
                value: l.intensity,
                pdf: 0.0,
                normal: Vec3::ZERO,
            }),
            LightKind::Point | LightKind::Spot { .. } => {
                let d = l.position - p;
                let dist2 = d.length_squared();
                if dist2 <= 0.0 {
                    return None;
                }
                let dist = dist2.sqrt();
                if l.range.is_some_and(|r| dist > r) {
                    return None;
                }
                let wi = d / dist;
                let mut value = l.intensity / dist2;
                if let LightKind::Spot {
                    inner_cone,
                    outer_cone,
                } = l.kind
                {
                    // glTF KHR_lights_punctual's smooth angular attenuation.
                    let cos = l.direction.dot(-wi);
                    let (co, ci) = (outer_cone.cos(), inner_cone.cos());
                    let t = ((cos - co) / (ci - co).max(1e-4)).clamp(0.0, 1.0);
                    value *= t * t;
                }
                (value.max_element() > 0.0).then_some(LightSample {
                    wi,
                    dist,
                    value,
                    pdf: 0.0,
                    normal: Vec3::ZERO,
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec4;

    /// The scan answers as the binary search does, at and between the entries of CDFs
    /// either side of the scanned length, with ties (zero-share entries).
    #[test]
    fn counting_a_short_cdf_is_its_partition_point() {
        for n in 1..=SCANNED_CDF + 3 {
            let cdf: Vec<f32> = (1..=n)
                .map(|i| ((i / 2 * 2) as f32 / n as f32).min(1.0))
                .collect();
            let mut probes: Vec<f32> = vec![-1.0, 0.0, 1.0, 2.0, f32::NAN];
            for &c in &cdf {
                probes.extend([c, c.next_down(), c.next_up()]);
            }
            for u in probes {
                assert_eq!(
                    count_at_most(&cdf, u),
                    cdf.partition_point(|&c| c <= u),
                    "n {n}, u {u}"
                );
            }
        }
    }

    fn map() -> EnvLight {
        let (w, h) = (16u32, 8u32);
        let texels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let v = if (3..6).contains(&x) && (1..3).contains(&y) {
                    40.0
                } else {
                    0.5 + 0.1 * y as f32
                };
                Vec4::new(v, v * 0.8, v * 0.6, 1.0)
            })
            .collect();
        let texture = attend_scene::Texture {
            name: "t".into(),
            width: w,
            height: h,
            texels,
        };
        EnvLight::Map {
            dist: EnvDistribution::new(&texture).map(Box::new),
            texture,
            intensity: 1.0,
            rotation: 0.7,
        }
    }

    /// Panels of several powers, places and orientations (ten triangles): one-sided ones
    /// facing down, a two-sided one standing upright, one facing up.
    fn panels() -> Lights {
        use attend_scene::shapes::quad;
        use attend_scene::{LocalTransform, Material, Scene};
        let mut s = Scene::default();
        let quads = [
            (Vec3::new(-1.0, 2.0, -1.0), Vec3::Z, Vec3::X, 10.0, false),
            (
                Vec3::new(3.0, 1.0, 0.0),
                Vec3::Z * 0.5,
                Vec3::X * 0.5,
                40.0,
                false,
            ),
            (Vec3::new(-4.0, 0.5, 2.0), Vec3::Y, Vec3::X * 0.3, 5.0, true),
            (
                Vec3::new(0.0, 6.0, 5.0),
                Vec3::Z * 2.0,
                Vec3::X * 2.0,
                1.0,
                false,
            ),
            (Vec3::new(1.0, -1.0, 1.0), Vec3::X, Vec3::Z, 8.0, false),
        ];
        for (i, (corner, u, v, le, two_sided)) in quads.into_iter().enumerate() {
            let mut m = Material::emitter("panel", Vec3::splat(le));
            m.double_sided = two_sided;
            let m = s.add_material(m);
            let mesh = s.add_mesh(quad(&format!("panel{i}"), corner, u, v, m));
            s.add_object(&format!("panel{i}"), mesh, LocalTransform::default());
        }
        let at = s.at(0.0, 0.0);
        Lights::new(&s, &at)
    }

    /// Shading points and normals spread around the panels, some facing away from all.
    fn shading_points() -> Vec<(Vec3, Vec3)> {
        (0..200)
            .map(|i| {
                let f = |k: u32| ((i * k + 7) % 101) as f32 / 101.0;
                let p = Vec3::new(f(13) * 10.0 - 5.0, f(29) * 4.0 - 1.5, f(53) * 10.0 - 5.0);
                let n = Vec3::new(f(31) - 0.5, f(17) - 0.5, f(71) - 0.5).normalize_or(Vec3::Y);
                (p, n)
            })
            .collect()
    }

    /// Asserts that no point of `members` reaches `p` (normal `n`) from its emitting side
    /// above the horizon: what a group's importance of 0 claims.
    fn assert_unreachable(members: &[AreaLight], p: Vec3, n: Vec3) {
        for l in members {
            for a in 0..=20 {
                for b in 0..=(20 - a) {
                    let (b1, b2) = (a as f32 / 20.0, b as f32 / 20.0);
                    let q = l.p[0] * (1.0 - b1 - b2) + l.p[1] * b1 + l.p[2] * b2;
                    let w = q - p;
                    let emits = l.two_sided || l.n.dot(-w) > 0.0;
                    assert!(
                        !(n.dot(w) > 1e-4 * w.length() && emits),
                        "{q} reaches {p} (n {n}) but its group was ruled out"
                    );
                }
            }
        }
    }

    /// The importance is a bound, so it may rule a group out only where none of its
    /// points lies above the surface's horizon on the light's emitting side.
    #[test]
    fn importance_rules_out_only_lights_that_cannot_reach() {
        let lights = panels();
        assert_eq!(lights.area.len(), 10);
        // Each quad's two triangles form one group.
        assert_eq!(lights.groups.len(), 5);
        assert!(lights.groups.iter().all(|g| g.count == 2));
        let mut ruled_out = 0;
        for (p, n) in shading_points() {
            for g in &lights.groups {
                if g.importance(p, n) == 0.0 {
                    ruled_out += 1;
                    assert_unreachable(&lights.area[g.first..g.first + g.count], p, n);
                }
            }
        }
        assert!(
            ruled_out > 50,
            "the test should rule groups out ({ruled_out})"
        );
    }

    /// The same for groups whose normals spread: two triangles folded along an edge at
    /// angles from 20° to 180° (a tent, a fold, a back-to-back pair), one- or two-sided.
    #[test]
    fn importance_bounds_groups_whose_normals_spread() {
        let mut ruled_out = 0;
        for fold in [20.0f32, 60.0, 90.0, 135.0, 180.0] {
            for two_sided in [false, true] {
                let half = fold.to_radians() / 2.0;
                let (a, b) = (Vec3::new(0.0, 1.0, -1.0), Vec3::new(0.0, 1.0, 1.0));
                let tri = |side: f32| {
                    let apex = Vec3::new(side * half.cos(), 1.0 - half.sin(), 0.0);
                    let p = if side > 0.0 {
                        [a, b, apex]
                    } else {
                        [b, a, apex]
                    };
                    let n = (p[1] - p[0]).cross(p[2] - p[0]);
                    AreaLight {
                        p,
                        uv: [Vec2::ZERO; 3],
                        n: n.normalize(),
                        area: n.length() / 2.0,
                        material: 0,
                        two_sided,
                        group: 0,
                        share: 0.5,
                    }
                };
                let members = [tri(1.0), tri(-1.0)];
                let group = LightGroup::bounding(&members, 0, 1.0);
                for (p, n) in shading_points() {
                    if group.importance(p, n) == 0.0 {
                        ruled_out += 1;
                        assert_unreachable(&members, p, n);
                    }
                }
            }
        }
        assert!(
            ruled_out > 50,
            "the test should rule groups out ({ruled_out})"
        );
    }

    /// The lights are chosen with the probabilities `selection_probability` reports, and
    /// those sum to one wherever any light can reach.
    #[test]
    fn choice_follows_the_reported_probabilities() {
        let lights = panels();
        let n_u = 4000;
        for (p, n) in shading_points().into_iter().take(40) {
            let probs: Vec<f32> = (0..lights.area.len())
                .map(|k| lights.selection_probability(k, p, n))
                .collect();
            let sum: f32 = probs.iter().sum();
            let mut counts = vec![0u32; lights.area.len()];
            // The group by u, the triangle by u1: a grid over both.
            let (n_g, n_t) = (n_u / 10, 10);
            for a in 0..n_g {
                for b in 0..n_t {
                    let (u, u1) = ((a as f32 + 0.5) / n_g as f32, (b as f32 + 0.5) / n_t as f32);
                    if let Some((k, prob, rescaled)) = lights.choose(p, n, u, u1) {
                        assert!((prob - probs[k]).abs() <= 1e-6, "{prob} vs {}", probs[k]);
                        assert!((0.0..1.0).contains(&rescaled));
                        counts[k] += 1;
                    }
                }
            }
            if sum == 0.0 {
                assert!(counts.iter().all(|&c| c == 0));
                continue;
            }
            assert!((sum - 1.0).abs() < 1e-5, "Σ p = {sum}");
            for (k, &c) in counts.iter().enumerate() {
                // Stratified u: each group's frequency is within one of its 400 strata
                // of its probability, and a quad's two triangles split it evenly.
                let f = c as f32 / n_u as f32;
                assert!(
                    (f - probs[k]).abs() <= 1.5 / (n_u / 10) as f32,
                    "light {k}: {f} vs {}",
                    probs[k]
                );
            }
        }
    }

    #[test]
    fn map_pdf_integrates_to_one_and_uv_round_trips() {
        let env = map();
        let (nt, np) = (400, 800);
        let mut total = 0.0f64;
        for i in 0..nt {
            let theta = PI * (i as f32 + 0.5) / nt as f32;
            for j in 0..np {
                let phi = TAU * (j as f32 + 0.5) / np as f32;
                let d = Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.cos(),
                    theta.sin() * phi.sin(),
                );
                total += (env.pdf(Vec3::Y, d) * theta.sin()) as f64;
            }
        }
        total *= (PI as f64 / nt as f64) * (TAU as f64 / np as f64);
        assert!((total - 1.0).abs() < 2e-3, "∫ pdf dω = {total}");
        for uv in [
            Vec2::new(0.1, 0.2),
            Vec2::new(0.7, 0.9),
            Vec2::new(0.5, 0.5),
        ] {
            let back = EnvLight::uv(EnvLight::direction(uv, 0.7), 0.7);
            assert!((back - uv).abs().max_element() < 1e-5, "{uv} → {back}");
        }
        // Sampled directions carry the density the pdf reports.
        for k in 0..200 {
            let (u1, u2) = ((k as f32 + 0.5) / 200.0, ((k * 37) % 200) as f32 / 200.0);
            let ls = env.sample(Vec3::Y, u1, u2).unwrap();
            assert!((ls.pdf - env.pdf(Vec3::Y, ls.wi)).abs() <= 1e-4 * ls.pdf.max(1.0));
        }
    }
}
