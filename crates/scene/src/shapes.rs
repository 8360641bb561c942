//! Procedural meshes: boxes, quads, lathe (surface-of-revolution) solids, and Newell's
//! Bézier teapot, all with analytic normals.

use std::f32::consts::TAU;

use glam::{Vec2, Vec3};

use crate::model::{MaterialId, Mesh};

/// An axis-aligned box centred on the origin with the given full extents, flat-shaded
/// (each face has its own vertices), outward-facing.
pub fn cuboid(name: &str, size: Vec3, material: MaterialId) -> Mesh {
    let h = size * 0.5;
    let mut m = empty(name);
    // (normal, u axis, v axis) with u × v = normal.
    let faces = [
        (Vec3::X, Vec3::NEG_Z, Vec3::Y),
        (Vec3::NEG_X, Vec3::Z, Vec3::Y),
        (Vec3::Y, Vec3::X, Vec3::NEG_Z),
        (Vec3::NEG_Y, Vec3::X, Vec3::Z),
        (Vec3::Z, Vec3::X, Vec3::Y),
        (Vec3::NEG_Z, Vec3::NEG_X, Vec3::Y),
    ];
    for (n, u, v) in faces {
        let c = n * h;
        let (eu, ev) = (u * h, v * h);
        push_quad(&mut m, c - eu - ev, eu * 2.0, ev * 2.0, n, material);
    }
    m
}

/// A single parallelogram `corner`, `corner + u`, `corner + u + v`, `corner + v`, facing
/// `u × v`.
pub fn quad(name: &str, corner: Vec3, u: Vec3, v: Vec3, material: MaterialId) -> Mesh {
    let mut m = empty(name);
    push_quad(
        &mut m,
        corner,
        u,
        v,
        u.cross(v).normalize_or_zero(),
        material,
    );
    m
}

fn empty(name: &str) -> Mesh {
    Mesh {
        name: name.into(),
        normals: Some(Vec::new()),
        uvs: Some(Vec::new()),
        ..Mesh::default()
    }
}

fn push_quad(m: &mut Mesh, corner: Vec3, u: Vec3, v: Vec3, n: Vec3, material: MaterialId) {
    let b = m.positions.len() as u32;
    m.positions
        .extend([corner, corner + u, corner + u + v, corner + v]);
    m.normals.get_or_insert_with(Vec::new).extend([n; 4]);
    m.uvs.get_or_insert_with(Vec::new).extend([
        Vec2::new(0.0, 1.0),
        Vec2::new(1.0, 1.0),
        Vec2::new(1.0, 0.0),
        Vec2::new(0.0, 0.0),
    ]);
    m.triangles.extend([[b, b + 1, b + 2], [b, b + 2, b + 3]]);
    m.triangle_materials.extend([material; 2]);
}

/// A surface of revolution about +Y. `profile` lists (radius, height) points from bottom to
/// top; a point of radius 0 closes the solid there. Normals come from the profile's
/// tangent, so the surface is smooth around and along the profile.
pub fn lathe(name: &str, profile: &[Vec2], segments: usize, material: MaterialId) -> Mesh {
    let mut m = empty(name);
    let segments = segments.max(3);
    let np = profile.len();
    if np < 2 {
        return m;
    }
    for (i, p) in profile.iter().enumerate() {
        // Tangent along the profile by central differences.
        let prev = profile[i.saturating_sub(1)];
        let next = profile[(i + 1).min(np - 1)];
        let t = (next - prev).normalize_or_zero();
        // Outward normal in the (r, y) plane: rotate the tangent by −90°.
        let n2 = Vec2::new(t.y, -t.x);
        for s in 0..=segments {
            let phi = TAU * s as f32 / segments as f32;
            let (sin, cos) = phi.sin_cos();
            m.positions.push(Vec3::new(p.x * cos, p.y, -p.x * sin));
            m.normals
                .get_or_insert_with(Vec::new)
                .push(Vec3::new(n2.x * cos, n2.y, -n2.x * sin).normalize_or(Vec3::Y));
            m.uvs.get_or_insert_with(Vec::new).push(Vec2::new(
                s as f32 / segments as f32,
                1.0 - i as f32 / (np - 1) as f32,
            ));
        }
    }
    let row = segments as u32 + 1;
    for i in 0..np as u32 - 1 {
        for s in 0..segments as u32 {
            let a = i * row + s;
            let b = a + 1;
            let c = a + row;
            let d = c + 1;
            // Counter-clockwise seen from outside (normal = (b − a) × (c − a) points out).
            for t in [[a, b, d], [a, d, c]] {
                let area = (m.positions[t[1] as usize] - m.positions[t[0] as usize])
                    .cross(m.positions[t[2] as usize] - m.positions[t[0] as usize])
                    .length_squared();
                if area > 1e-14 {
                    m.triangles.push(t);
                    m.triangle_materials.push(material);
                }
            }
        }
    }
    m
}

/// Newell's teapot data (32 bicubic patches), compiled in; see `assets/README.md`.
const NEWELL_TEAPOT: &str = include_str!("../assets/newell_teapot.txt");

/// Bicubic Bézier patches: 16 control points each, row-major (u fastest).
pub fn newell_teapot_patches() -> Vec<[Vec3; 16]> {
    parse_patches(NEWELL_TEAPOT).expect("the compiled-in teapot data is well formed")
}

/// Parses the teaset text format: patch count, one line of 16 one-based indices per patch,
/// vertex count, one `x,y,z` line per vertex. Converts Newell's Z-up to Y-up.
pub fn parse_patches(text: &str) -> Result<Vec<[Vec3; 16]>, String> {
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    let mut next = |what: &str| lines.next().ok_or_else(|| format!("missing {what}"));
    let count: usize = next("patch count")?
        .parse()
        .map_err(|e| format!("patch count: {e}"))?;
    let mut idx = Vec::with_capacity(count);
    for p in 0..count {
        let l = next("patch line")?;
        let v: Vec<usize> = l
            .split(',')
            .map(|s| s.trim().parse::<usize>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("patch {p}: {e}"))?;
        if v.len() != 16 || v.contains(&0) {
            return Err(format!("patch {p}: 16 one-based indices expected"));
        }
        idx.push(v);
    }
    let nv: usize = next("vertex count")?
        .parse()
        .map_err(|e| format!("vertex count: {e}"))?;
    let mut verts = Vec::with_capacity(nv);
    for i in 0..nv {
        let l = next("vertex line")?;
        let c: Vec<f32> = l
            .split(',')
            .map(|s| s.trim().parse::<f32>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("vertex {i}: {e}"))?;
        if c.len() != 3 {
            return Err(format!("vertex {i}: x,y,z expected"));
        }
        verts.push(Vec3::new(c[0], c[2], -c[1]));
    }
    idx.iter()
        .enumerate()
        .map(|(p, v)| {
            let mut out = [Vec3::ZERO; 16];
            for (o, &i) in out.iter_mut().zip(v) {
                *o = *verts
                    .get(i - 1)
                    .ok_or_else(|| format!("patch {p}: vertex {i} does not exist"))?;
            }
            Ok(out)
        })
        .collect()
}

fn bernstein(t: f32) -> [f32; 4] {
    let s = 1.0 - t;
    [s * s * s, 3.0 * t * s * s, 3.0 * t * t * s, t * t * t]
}

fn bernstein_d(t: f32) -> [f32; 4] {
    let s = 1.0 - t;
    [
        -3.0 * s * s,
        3.0 * s * s - 6.0 * t * s,
        6.0 * t * s - 3.0 * t * t,
        3.0 * t * t,
    ]
}

/// Point and (un-normalised) partial derivatives of a bicubic patch at (u, v).
fn eval_patch(cp: &[Vec3; 16], u: f32, v: f32) -> (Vec3, Vec3, Vec3) {
    let (bu, bv, du, dv) = (bernstein(u), bernstein(v), bernstein_d(u), bernstein_d(v));
    let mut p = Vec3::ZERO;
    let mut pu = Vec3::ZERO;
    let mut pv = Vec3::ZERO;
    for j in 0..4 {
        for i in 0..4 {
            let c = cp[j * 4 + i];
            p += c * (bu[i] * bv[j]);
            pu += c * (du[i] * bv[j]);
            pv += c * (bu[i] * dv[j]);
        }
    }
    (p, pu, pv)
}

/// Tessellates Bézier patches on an `n × n` grid each, with normals from the analytic
/// derivatives (nudged inward where a patch degenerates to a point, as at the lid's knob
/// and the bottom's centre). Triangle winding follows the normal.
pub fn tessellate_patches(
    name: &str,
    patches: &[[Vec3; 16]],
    n: usize,
    material: MaterialId,
) -> Mesh {
    let n = n.max(1);
    let mut m = empty(name);
    const NUDGE: f32 = 1e-3;
    for cp in patches {
        let base = m.positions.len() as u32;
        for j in 0..=n {
            for i in 0..=n {
                let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                let (p, pu, pv) = eval_patch(cp, u, v);
                let mut nrm = pu.cross(pv);
                if nrm.length_squared() < 1e-12 {
                    let (_, pu2, pv2) =
                        eval_patch(cp, u.clamp(NUDGE, 1.0 - NUDGE), v.clamp(NUDGE, 1.0 - NUDGE));
                    nrm = pu2.cross(pv2);
                }
                m.positions.push(p);
                m.normals
                    .get_or_insert_with(Vec::new)
                    .push(nrm.normalize_or(Vec3::Y));
                m.uvs.get_or_insert_with(Vec::new).push(Vec2::new(u, v));
            }
        }
        let row = n as u32 + 1;
        for j in 0..n as u32 {
            for i in 0..n as u32 {
                let a = base + j * row + i;
                let (b, c, d) = (a + 1, a + row, a + row + 1);
                for t in [[a, b, d], [a, d, c]] {
                    let [p0, p1, p2] = t.map(|k| m.positions[k as usize]);
                    let face = (p1 - p0).cross(p2 - p0);
                    if face.length_squared() < 1e-14 {
                        continue;
                    }
                    let navg: Vec3 = t
                        .iter()
                        .map(|&k| m.normals.as_ref().map_or(Vec3::ZERO, |nn| nn[k as usize]))
                        .sum();
                    let t = if face.dot(navg) < 0.0 {
                        [t[0], t[2], t[1]]
                    } else {
                        t
                    };
                    m.triangles.push(t);
                    m.triangle_materials.push(material);
                }
            }
        }
    }
    m
}

/// Newell's teapot tessellated at `n × n` per patch (n = 8 gives 4,000-odd triangles),
/// Y up, about 3.2 units tall and 6 long, its base on y = 0.
pub fn teapot(name: &str, n: usize, material: MaterialId) -> Mesh {
    tessellate_patches(name, &newell_teapot_patches(), n, material)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn teapot_data_parses_and_is_closed_enough() {
        let patches = newell_teapot_patches();
        assert_eq!(patches.len(), 32);
        let m = teapot("t", 6, 0);
        m.validate(1).unwrap();
        let (lo, hi) = m.bounds().unwrap();
        // Convex-hull property: the surface stays inside the control points' box, which
        // for Newell's data (Y up after conversion) is x ∈ [−3, 3.525], y ∈ [0, 3.15],
        // z ∈ [−2, 2]. Patch corners are interpolated, so the base (y = 0), the knob top
        // (y = 3.15), the handle's back (x = −3) and the body's widest ring (|z| = 2)
        // are reached exactly; the spout tip lies between its rim corner x = 3.2 and 3.525.
        assert!(lo.abs_diff_eq(Vec3::new(-3.0, 0.0, -2.0), 1e-4), "{lo}");
        assert!(
            (hi.y - 3.15).abs() < 1e-4 && (hi.z - 2.0).abs() < 1e-4,
            "{hi}"
        );
        assert!(hi.x > 3.2 && hi.x <= 3.525, "{hi}");
        // Every normal is unit length and agrees with its triangle's winding.
        let nrm = m.normals.as_ref().unwrap();
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let f = (b - a).cross(c - a);
            let avg: Vec3 = t.iter().map(|&i| nrm[i as usize]).sum();
            assert!(f.dot(avg) >= 0.0);
        }
    }

    #[test]
    fn lathe_cylinder_normals_point_outward() {
        let m = lathe("c", &[Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0)], 16, 0);
        let n = m.normals.as_ref().unwrap();
        for (p, n) in m.positions.iter().zip(n) {
            let radial = Vec3::new(p.x, 0.0, p.z).normalize();
            assert!(n.dot(radial) > 0.999, "{p} {n}");
        }
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let f = (b - a).cross(c - a);
            let mid = (a + b + c) / 3.0;
            assert!(f.dot(Vec3::new(mid.x, 0.0, mid.z)) > 0.0);
        }
    }

    #[test]
    fn cuboid_faces_point_outward() {
        let m = cuboid("b", Vec3::new(1.0, 2.0, 3.0), 0);
        assert_eq!(m.triangle_count(), 12);
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let f = (b - a).cross(c - a);
            assert!(f.dot((a + b + c) / 3.0) > 0.0);
        }
        assert_eq!(
            m.bounds().unwrap(),
            (Vec3::new(-0.5, -1.0, -1.5), Vec3::new(0.5, 1.0, 1.5))
        );
    }
}
