//! A single BVH over all world-space triangles of a placed scene (`obvhs` CWBVH). Simple
//! and fast to query; rebuilt whenever instances move. The two-level structure (per-mesh
//! BLAS, per-frame TLAS) replaces it for animation.

use std::time::Duration;

use attend_scene::{Scene, SceneAt};
use glam::{Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;

use crate::{Hit, RayQuery};

/// World-space triangles in BVH order with their origin (instance, triangle).
pub struct FlatBvh {
    bvh: CwBvh,
    tris: Vec<Triangle>,
    ids: Vec<(u32, u32)>,
}

impl FlatBvh {
    /// Builds the BVH over every instance of `at`.
    pub fn build(scene: &Scene, at: &SceneAt) -> Self {
        let mut tris = Vec::new();
        let mut ids = Vec::new();
        for (ii, inst) in at.instances.iter().enumerate() {
            let mesh = &scene.meshes[inst.mesh];
            for (ti, t) in mesh.triangles.iter().enumerate() {
                let p = t.map(|i| {
                    Vec3A::from(inst.transform.transform_point3(mesh.positions[i as usize]))
                });
                tris.push(Triangle {
                    v0: p[0],
                    v1: p[1],
                    v2: p[2],
                });
                ids.push((ii as u32, ti as u32));
            }
        }
        if tris.is_empty() {
            return Self {
                bvh: CwBvh::default(),
                tris,
                ids,
            };
        }
        let bvh = build_cwbvh_from_tris(
            &tris,
            BvhBuildParams::fast_build(),
            &mut Duration::default(),
        );
        let tris_ordered = bvh
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        let ids = bvh
            .primitive_indices
            .iter()
            .map(|&i| ids[i as usize])
            .collect();
        Self {
            bvh,
            tris: tris_ordered,
            ids,
        }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// Whether it holds no triangle.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }
}

/// Möller–Trumbore barycentrics of a known hit.
fn barycentrics(t: &Triangle, o: Vec3A, d: Vec3A) -> (f32, f32) {
    let e1 = t.v1 - t.v0;
    let e2 = t.v2 - t.v0;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-20 {
        return (0.0, 0.0);
    }
    let inv = 1.0 / det;
    let s = o - t.v0;
    let u = s.dot(p) * inv;
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    (u, v)
}

impl RayQuery for FlatBvh {
    fn closest(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        if self.tris.is_empty() {
            return None;
        }
        let (o, d) = (Vec3A::from(origin), Vec3A::from(dir));
        let ray = Ray::new(o, d, t_min, t_max);
        let mut hit = RayHit::none();
        if !self
            .bvh
            .ray_traverse(ray, &mut hit, |r, id| self.tris[id].intersect(r))
        {
            return None;
        }
        let k = hit.primitive_id as usize;
        let (u, v) = barycentrics(&self.tris[k], o, d);
        let (instance, triangle) = self.ids[k];
        Some(Hit {
            t: hit.t,
            instance,
            triangle,
            u,
            v,
        })
    }

    fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        if self.tris.is_empty() {
            return false;
        }
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), t_min, t_max);
        !self
            .bvh
            .ray_traverse_miss(ray, |r, id| self.tris[id].intersect(r))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use attend_scene::shapes::quad;
    use attend_scene::{LocalTransform, Material};

    #[test]
    fn hits_a_quad_at_the_right_distance() {
        let mut s = Scene::default();
        let m = s.add_material(Material::diffuse("g", Vec3::ONE));
        let mesh = s.add_mesh(quad(
            "q",
            Vec3::new(-1.0, -1.0, -2.0),
            Vec3::X * 2.0,
            Vec3::Y * 2.0,
            m,
        ));
        s.add_object("q", mesh, LocalTransform::default());
        let at = s.at(0.0, 0.0);
        let bvh = FlatBvh::build(&s, &at);
        let h = bvh
            .closest(Vec3::ZERO, Vec3::NEG_Z, 0.0, f32::INFINITY)
            .unwrap();
        assert!((h.t - 2.0).abs() < 1e-5);
        assert_eq!(h.instance, 0);
        assert!(bvh.occluded(Vec3::ZERO, Vec3::NEG_Z, 0.0, 10.0));
        assert!(!bvh.occluded(Vec3::ZERO, Vec3::NEG_Z, 0.0, 1.5));
        assert!(
            bvh.closest(Vec3::ZERO, Vec3::Z, 0.0, f32::INFINITY)
                .is_none()
        );
    }
}
