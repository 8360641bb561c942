//! The glTF 2.0 metallic-roughness BSDF: a Lambertian base under a GGX microfacet
//! specular lobe (separable Smith shadowing, Schlick Fresnel), blended by metalness and
//! scaled by `KHR_materials_specular`, sampled by visible normals (Heitz 2018).
//!
//! Directions are in a local shading frame with the normal along +Z; `wo` points to the
//! viewer, `wi` to the light, both away from the surface.

use std::f32::consts::{FRAC_1_PI, PI};

use attend_scene::luminance;
use glam::Vec3;

use crate::math::sin_cos_turns;

/// Smallest GGX α (= roughness²) used, so a perfectly smooth surface stays a narrow
/// lobe that sampling and evaluation agree on (no delta distributions).
pub const MIN_ALPHA: f32 = 1e-3;

/// Lobe-selection probabilities are kept within [ε, 1 − ε] when both lobes exist, so
/// neither is starved of samples.
pub const MIN_LOBE_PROBABILITY: f32 = 0.05;

/// An orthonormal basis around a unit normal (Duff et al. 2017, branchless).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    /// Tangent.
    pub t: Vec3,
    /// Bitangent.
    pub b: Vec3,
    /// Normal.
    pub n: Vec3,
}

impl Frame {
    /// The frame of unit normal `n`.
    pub fn new(n: Vec3) -> Self {
        let sign = 1f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        Self {
            t: Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
            b: Vec3::new(b, sign + n.y * n.y * a, -n.y),
            n,
        }
    }

    /// World → local.
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.t), v.dot(self.b), v.dot(self.n))
    }

    /// Local → world.
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.t * v.x + self.b * v.y + self.n * v.z
    }
}

/// Material parameters at a surface point, with which of the two lobes they have.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bsdf {
    /// Linear base colour.
    base: Vec3,
    /// Metalness in [0, 1].
    metallic: f32,
    /// GGX α.
    alpha: f32,
    /// Dielectric reflectance at normal incidence (F0), per channel.
    f0: Vec3,
    /// Dielectric reflectance at grazing incidence (F90 = specular factor).
    f90: f32,
    /// Whether the Lambertian base reflects anything (decided once: every evaluation,
    /// density and sample asks).
    diffuse: bool,
    /// Whether the specular lobe reflects anything.
    specular: bool,
}

/// What [`Bsdf::sample`] returns.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    /// Sampled direction to the light (local frame).
    pub wi: Vec3,
    /// BSDF value for (wo, wi).
    pub f: Vec3,
    /// Solid-angle density of `wi` under the combined lobe mixture.
    pub pdf: f32,
}

fn schlick(f0: Vec3, f90: f32, cos: f32) -> Vec3 {
    let m = (1.0 - cos).clamp(0.0, 1.0);
    let m5 = m * m * m * m * m;
    f0 + (Vec3::splat(f90) - f0) * m5
}

/// GGX normal distribution D(h) for cos θ_h = `nh`.
pub fn ggx_d(nh: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    let d = nh * nh * (a2 - 1.0) + 1.0;
    a2 / (PI * d * d)
}

/// Smith's masking G1 for GGX.
pub fn smith_g1(cos: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    let c = cos.abs();
    2.0 * c / (c + (a2 + (1.0 - a2) * c * c).sqrt())
}

/// Samples a visible normal of the GGX distribution seen from `wo` (Heitz 2018).
pub fn sample_vndf(wo: Vec3, alpha: f32, u1: f32, u2: f32) -> Vec3 {
    let vh = Vec3::new(alpha * wo.x, alpha * wo.y, wo.z).normalize();
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = if lensq > 0.0 {
        Vec3::new(-vh.y, vh.x, 0.0) / lensq.sqrt()
    } else {
        Vec3::X
    };
    let t2 = vh.cross(t1);
    let r = u1.sqrt();
    let (sin, cos) = sin_cos_turns(u2);
    let p1 = r * cos;
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * r * sin;
    let nh = t1 * p1 + t2 * p2 + vh * (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
    Vec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(1e-6)).normalize()
}

/// Cosine-weighted direction on the upper hemisphere.
pub fn sample_cosine(u1: f32, u2: f32) -> Vec3 {
    let r = u1.sqrt();
    let (sin, cos) = sin_cos_turns(u2);
    Vec3::new(r * cos, r * sin, (1.0 - u1).max(0.0).sqrt())
}

impl Bsdf {
    /// From glTF parameters: base colour, metalness, perceptual roughness, specular
    /// factor and colour (`KHR_materials_specular`) and index of refraction.
    pub fn new(
        base: Vec3,
        metallic: f32,
        roughness: f32,
        specular_factor: f32,
        specular_color: Vec3,
        ior: f32,
    ) -> Self {
        let r0 = ((ior - 1.0) / (ior + 1.0)).powi(2);
        // A negative factor would make F0 negative while `has_specular` says no lobe.
        let specular_factor = specular_factor.max(0.0);
        let metallic = metallic.clamp(0.0, 1.0);
        Self {
            base,
            metallic,
            alpha: (roughness * roughness).max(MIN_ALPHA),
            f0: (specular_color * r0).min(Vec3::ONE) * specular_factor,
            f90: specular_factor,
            diffuse: metallic < 1.0 && base.max_element() > 0.0,
            specular: metallic > 0.0 || specular_factor > 0.0,
        }
    }

    #[inline(always)]
    fn has_specular(&self) -> bool {
        self.specular
    }

    /// Whether [`Bsdf::sample`] reads its lobe-choice number (both lobes exist).
    #[inline(always)]
    pub fn chooses_lobe(&self) -> bool {
        self.has_diffuse() && self.has_specular()
    }

    #[inline(always)]
    fn has_diffuse(&self) -> bool {
        self.diffuse
    }

    /// Probability of choosing the specular lobe for viewer direction `wo`.
    #[inline(always)]
    fn specular_probability(&self, wo: Vec3) -> f32 {
        match (self.has_diffuse(), self.has_specular()) {
            (false, false) | (true, false) => 0.0,
            (false, true) => 1.0,
            (true, true) => {
                let fd = luminance(schlick(self.f0, self.f90, wo.z));
                let fm = luminance(schlick(self.base, 1.0, wo.z));
                let spec = (1.0 - self.metallic) * fd + self.metallic * fm;
                let diff = (1.0 - self.metallic) * luminance(self.base) * (1.0 - fd);
                (spec / (spec + diff).max(1e-8))
                    .clamp(MIN_LOBE_PROBABILITY, 1.0 - MIN_LOBE_PROBABILITY)
            }
        }
    }

    /// The BSDF value f(wo, wi) (without the cosine), zero below either hemisphere.
    #[inline(always)]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return Vec3::ZERO;
        }
        if !self.has_specular() {
            // No metal and F90 = 0, so F0 = 0 too: the Fresnel term is 0 everywhere.
            return self.base * FRAC_1_PI * (1.0 - self.metallic);
        }
        let h = (wo + wi).normalize_or_zero();
        if h == Vec3::ZERO {
            return Vec3::ZERO;
        }
        let voh = wo.dot(h).max(0.0);
        let fd = schlick(self.f0, self.f90, voh);
        let diffuse = self.base * FRAC_1_PI * (1.0 - fd.max_element());
        let spec = ggx_d(h.z, self.alpha) * smith_g1(wo.z, self.alpha) * smith_g1(wi.z, self.alpha)
            / (4.0 * wo.z * wi.z);
        let fm = schlick(self.base, 1.0, voh);
        (diffuse + fd * spec) * (1.0 - self.metallic) + fm * spec * self.metallic
    }

    /// Solid-angle density with which [`Bsdf::sample`] picks `wi`.
    #[inline(always)]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return 0.0;
        }
        let ps = self.specular_probability(wo);
        let diffuse = wi.z * FRAC_1_PI;
        let spec = if ps > 0.0 {
            let h = (wo + wi).normalize_or_zero();
            if h.z <= 0.0 {
                0.0
            } else {
                ggx_d(h.z, self.alpha) * smith_g1(wo.z, self.alpha) / (4.0 * wo.z)
            }
        } else {
            0.0
        };
        (1.0 - ps) * diffuse + ps * spec
    }

    /// Samples `wi` for `wo` with three uniform numbers (lobe choice, then direction).
    #[inline(always)]
    pub fn sample(&self, wo: Vec3, u_lobe: f32, u1: f32, u2: f32) -> Option<BsdfSample> {
        if wo.z <= 0.0 {
            return None;
        }
        let ps = self.specular_probability(wo);
        let wi = if u_lobe < ps {
            let h = sample_vndf(wo, self.alpha, u1, u2);
            2.0 * wo.dot(h) * h - wo
        } else {
            sample_cosine(u1, u2)
        };
        if wi.z <= 0.0 {
            return None;
        }
        let pdf = self.pdf(wo, wi);
        (pdf > 0.0).then(|| BsdfSample {
            wi,
            f: self.eval(wo, wi),
            pdf,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::{Draws, SampleKey};
    use std::f32::consts::TAU;

    /// Lambertian, plastic, metal, half-metal and a glossy dielectric. Roughness goes
    /// down to 0.15 (α = 0.0225): narrower lobes need adaptive integration of the χ²
    /// test's expected counts, which the fixed 24×24 sub-cells here cannot resolve.
    fn materials() -> Vec<Bsdf> {
        vec![
            Bsdf::new(Vec3::new(0.8, 0.5, 0.2), 0.0, 1.0, 0.0, Vec3::ONE, 1.5),
            Bsdf::new(Vec3::new(0.8, 0.5, 0.2), 0.0, 0.3, 1.0, Vec3::ONE, 1.5),
            Bsdf::new(Vec3::new(0.9, 0.6, 0.3), 1.0, 0.2, 1.0, Vec3::ONE, 1.5),
            Bsdf::new(Vec3::splat(0.5), 0.5, 0.6, 1.0, Vec3::ONE, 1.5),
            Bsdf::new(Vec3::splat(0.7), 0.0, 0.15, 1.0, Vec3::ONE, 1.5),
        ]
    }

    fn dir(theta: f32, phi: f32) -> Vec3 {
        Vec3::new(
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        )
    }

    /// χ² test of the sampling routine against its own pdf (as Mitsuba does): histogram
    /// sampled directions over (cos θ, φ) cells and compare with the pdf integrated over
    /// each cell; cells expecting fewer than 5 samples are pooled.
    #[test]
    fn sampling_matches_pdf_chi_square() {
        const NT: usize = 16;
        const NP: usize = 32;
        const N: u32 = 400_000;
        for (mi, m) in materials().iter().enumerate() {
            for &theta_o in &[0.3f32, 1.2] {
                let wo = dir(theta_o, 0.4);
                let mut observed = vec![0f64; NT * NP];
                let mut lost = 0u32;
                for i in 0..N {
                    let mut s = SampleKey {
                        seed: 11,
                        frame: mi as u32,
                        pixel: i,
                        index: 0,
                    }
                    .stream();
                    let (a, b, c) = (s.next_1d(), s.next_1d(), s.next_1d());
                    match m.sample(wo, a, b, c) {
                        Some(smp) => {
                            let ct = smp.wi.z.clamp(0.0, 1.0 - 1e-7);
                            let phi = smp.wi.y.atan2(smp.wi.x).rem_euclid(TAU);
                            let ti = ((1.0 - ct) * NT as f32) as usize;
                            let pi = ((phi / TAU) * NP as f32) as usize;
                            observed[ti.min(NT - 1) * NP + pi.min(NP - 1)] += 1.0;
                        }
                        None => lost += 1,
                    }
                }
                // Expected counts: pdf integrated over each cell (in cos θ, φ), 6×6
                // midpoint sub-cells; dω = d(cos θ) dφ.
                let mut expected = vec![0f64; NT * NP];
                let sub = 24;
                for ti in 0..NT {
                    for pi in 0..NP {
                        let mut acc = 0.0f64;
                        for a in 0..sub {
                            for b in 0..sub {
                                let ct =
                                    1.0 - (ti as f32 + (a as f32 + 0.5) / sub as f32) / NT as f32;
                                let phi =
                                    TAU * (pi as f32 + (b as f32 + 0.5) / sub as f32) / NP as f32;
                                let wi = dir(ct.acos(), phi);
                                acc += m.pdf(wo, wi) as f64;
                            }
                        }
                        let cell = (1.0 / NT as f64) * (TAU as f64 / NP as f64);
                        expected[ti * NP + pi] = acc / (sub * sub) as f64 * cell * N as f64;
                    }
                }
                let total_expected: f64 = expected.iter().sum();
                // Samples below the horizon are rejected; they are what the pdf misses.
                assert!(
                    (total_expected + lost as f64 - N as f64).abs() < 0.02 * N as f64,
                    "material {mi}, θo {theta_o}: pdf integrates to {} of {N} (lost {lost})",
                    total_expected
                );
                let mut chi2 = 0.0;
                let mut dof = 0;
                let (mut po, mut pe) = (0.0, 0.0);
                for (o, e) in observed.iter().zip(&expected) {
                    if *e < 5.0 {
                        po += o;
                        pe += e;
                    } else {
                        chi2 += (o - e) * (o - e) / e;
                        dof += 1;
                    }
                }
                if pe >= 5.0 {
                    chi2 += (po - pe) * (po - pe) / pe;
                    dof += 1;
                }
                // Wilson–Hilferty bound on the 99.9 % χ² quantile, plus slack for the
                // numerical integration of the expected counts.
                let k = dof as f64;
                let q = k * (1.0 - 2.0 / (9.0 * k) + 3.09 * (2.0 / (9.0 * k)).sqrt()).powi(3);
                assert!(
                    chi2 < q * 1.3,
                    "material {mi}, θo {theta_o}: χ² = {chi2:.1} for {dof} cells (bound {q:.1})"
                );
            }
        }
    }

    #[test]
    fn reciprocal_and_energy_conserving() {
        for (mi, m) in materials().iter().enumerate() {
            for (a, b) in [(0.2f32, 1.1f32), (0.7, 0.3), (1.4, 0.9)] {
                let (x, y) = (dir(a, 0.3), dir(b, 2.0));
                let (f1, f2) = (m.eval(x, y), m.eval(y, x));
                assert!(
                    (f1 - f2).abs().max_element() <= 1e-5 * f1.max_element().max(1.0),
                    "material {mi}"
                );
            }
        }
        // White furnace: a white, fully metallic surface (F = 1) must not gain energy:
        // ∫ f cos dωi ≤ 1 for every viewing angle (separable Smith loses a little).
        for alpha_r in [0.05f32, 0.3, 0.7, 1.0] {
            let m = Bsdf::new(Vec3::ONE, 1.0, alpha_r, 1.0, Vec3::ONE, 1.5);
            for theta_o in [0.0f32, 0.5, 1.0, 1.45] {
                let wo = dir(theta_o, 0.0);
                let n = 100_000;
                let mut sum = 0.0f64;
                for i in 0..n {
                    let mut s = SampleKey {
                        seed: 5,
                        frame: 0,
                        pixel: i,
                        index: 0,
                    }
                    .stream();
                    let (a, b, c) = (s.next_1d(), s.next_1d(), s.next_1d());
                    if let Some(smp) = m.sample(wo, a, b, c) {
                        sum += (smp.f.x * smp.wi.z / smp.pdf) as f64;
                    }
                }
                let albedo = sum / n as f64;
                assert!(
                    albedo <= 1.01,
                    "roughness {alpha_r}, θo {theta_o}: albedo {albedo}"
                );
                if alpha_r <= 0.3 && theta_o < 1.2 {
                    assert!(
                        albedo > 0.9,
                        "smooth metal should reflect nearly all: {albedo}"
                    );
                }
            }
        }
        // A white Lambertian surface reflects exactly all light: f = 1/π.
        let lambert = Bsdf::new(Vec3::ONE, 0.0, 1.0, 0.0, Vec3::ONE, 1.5);
        assert!((lambert.eval(dir(0.3, 0.0), dir(0.9, 1.0)).x - FRAC_1_PI).abs() < 1e-6);
    }
}
