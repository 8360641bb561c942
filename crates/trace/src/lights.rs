//! Light sources for next-event estimation: emissive triangles (chosen in proportion to
//! their power), punctual lights, and the environment.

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
}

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
}

/// The environment as a light.
#[derive(Clone, Debug)]
pub enum EnvLight {
    /// No light from infinity.
    None,
    /// Constant radiance.
    Constant(Vec3),
    /// An equirectangular map (sampled uniformly over the sphere for next-event
    /// estimation; importance sampling the map is future work).
    Map {
        /// Texels, row 0 at the top (+Y).
        texture: attend_scene::Texture,
        /// Multiplier.
        intensity: f32,
        /// Rotation about +Y, radians.
        rotation: f32,
    },
}

impl EnvLight {
    /// Radiance arriving from direction `d` (unit, pointing away from the scene).
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        match self {
            Self::None => Vec3::ZERO,
            Self::Constant(c) => *c,
            Self::Map {
                texture,
                intensity,
                rotation,
            } => {
                let phi = d.x.atan2(-d.z) + rotation;
                let u = (phi / TAU + 0.5).rem_euclid(1.0);
                let v = d.y.clamp(-1.0, 1.0).acos() * FRAC_1_PI;
                texture.sample_bilinear(Vec2::new(u, v)).truncate() * *intensity
            }
        }
    }

    /// Whether any light comes from the environment.
    pub fn is_some(&self) -> bool {
        match self {
            Self::None => false,
            Self::Constant(c) => c.max_element() > 0.0,
            Self::Map { intensity, .. } => *intensity > 0.0,
        }
    }

    /// Density of [`EnvLight::sample`] choosing `wi` at a point with normal `n`.
    pub fn pdf(&self, n: Vec3, wi: Vec3) -> f32 {
        match self {
            Self::None => 0.0,
            Self::Constant(_) => (n.dot(wi)).max(0.0) * FRAC_1_PI,
            Self::Map { .. } => 1.0 / (4.0 * PI),
        }
    }

    /// Samples a direction: cosine-weighted about `n` for a constant environment,
    /// uniform over the sphere for a map.
    pub fn sample(&self, n: Vec3, u1: f32, u2: f32) -> Option<LightSample> {
        let wi = match self {
            Self::None => return None,
            Self::Constant(_) => Frame::new(n).to_world(sample_cosine(u1, u2)),
            Self::Map { .. } => {
                let z = 1.0 - 2.0 * u1;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = TAU * u2;
                Vec3::new(r * phi.cos(), z, r * phi.sin())
            }
        };
        let pdf = self.pdf(n, wi);
        (pdf > 0.0).then(|| LightSample {
            wi,
            dist: f32::INFINITY,
            value: self.radiance(wi),
            pdf,
        })
    }
}

/// All lights of a scene at one time.
pub struct Lights {
    /// Emissive triangles.
    pub area: Vec<AreaLight>,
    /// Cumulative power of `area`, normalised to end at 1.
    cdf: Vec<f32>,
    /// Selection probability of each area light.
    prob: Vec<f32>,
    /// (instance, triangle) → index into `area`.
    index: HashMap<(u32, u32), usize>,
    /// Punctual lights.
    pub punctual: Vec<PlacedLight>,
    /// The environment.
    pub env: EnvLight,
}

impl Lights {
    /// Collects the lights of `scene` at `at`.
    pub fn new(scene: &Scene, at: &SceneAt) -> Self {
        let emitters: Vec<Emitter> = scene.emitters(at);
        let total: f32 = emitters.iter().map(|e| e.power).sum();
        let mut area = Vec::with_capacity(emitters.len());
        let mut cdf = Vec::with_capacity(emitters.len());
        let mut prob = Vec::with_capacity(emitters.len());
        let mut index = HashMap::with_capacity(emitters.len());
        let mut acc = 0.0f64;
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
            acc += e.power as f64;
            cdf.push((acc / total as f64) as f32);
            prob.push(e.power / total);
            index.insert((e.instance as u32, e.triangle as u32), k);
            area.push(AreaLight {
                p,
                uv,
                n: (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero(),
                area: e.area,
                material,
                two_sided: scene.materials[material].double_sided,
            });
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        let env = match &scene.environment {
            Environment::None => EnvLight::None,
            Environment::Constant(c) => EnvLight::Constant(*c),
            Environment::Map(m) => EnvLight::Map {
                texture: m.texture.clone(),
                intensity: m.intensity,
                rotation: m.rotation,
            },
        };
        Self {
            area,
            cdf,
            prob,
            index,
            punctual: at.lights.clone(),
            env,
        }
    }

    /// The area light of (instance, triangle), with its selection probability.
    pub fn area_light(&self, instance: u32, triangle: u32) -> Option<(&AreaLight, f32)> {
        self.index
            .get(&(instance, triangle))
            .map(|&k| (&self.area[k], self.prob[k]))
    }

    /// Picks an area light by power and a point on it, seen from `p`. `emission`
    /// evaluates a light's emitted radiance at a texture coordinate.
    pub fn sample_area(
        &self,
        p: Vec3,
        u: f32,
        u1: f32,
        u2: f32,
        emission: impl Fn(&AreaLight, Vec2) -> Vec3,
    ) -> Option<LightSample> {
        if self.area.is_empty() {
            return None;
        }
        let k = self
            .cdf
            .partition_point(|&c| c <= u)
            .min(self.area.len() - 1);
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
        let pdf = self.prob[k] * dist2 / (facing * l.area);
        let uv = l.uv[0] * b0 + l.uv[1] * b1 + l.uv[2] * b2;
        Some(LightSample {
            wi,
            dist,
            value: emission(l, uv),
            pdf,
        })
    }

    /// Solid-angle density with which [`Lights::sample_area`] would pick the point at
    /// distance `dist` along `wi` on area light (instance, triangle).
    pub fn area_pdf(&self, instance: u32, triangle: u32, wi: Vec3, dist: f32) -> f32 {
        match self.area_light(instance, triangle) {
            Some((l, prob)) => {
                let cos_l = l.n.dot(wi).abs();
                if cos_l <= 0.0 {
                    0.0
                } else {
                    prob * dist * dist / (cos_l * l.area)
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
                })
            }
        }
    }
}
