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
                    let phi = TAU * u2;
                    Vec3::new(r * phi.cos(), z, r * phi.sin())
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
                dist: EnvDistribution::new(&m.texture).map(Box::new),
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
            normal: if cos_l >= 0.0 { l.n } else { -l.n },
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
