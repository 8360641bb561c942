//! A quick preview: primary rays with eye-light shading (base colour × |cos| plus
//! emission), no shadows or indirect light. For checking a scene and camera, not for
//! judging quality.

use attend_scene::{Scene, SceneAt};
use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::{Camera, RayQuery};

/// Share of the eye-light shading that does not depend on the angle, so surfaces seen
/// edge-on stay visible.
pub const PREVIEW_AMBIENT: f32 = 0.2;

/// Renders the preview: linear RGB, row-major from the top-left, one ray per pixel
/// through its centre.
pub fn preview(scene: &Scene, at: &SceneAt, rays: &dyn RayQuery, camera: &Camera) -> Vec<Vec3> {
    let [w, h] = camera.size;
    (0..w as usize * h as usize)
        .into_par_iter()
        .map(|i| {
            let p = Vec2::new((i % w as usize) as f32 + 0.5, (i / w as usize) as f32 + 0.5);
            let (o, d) = camera.ray(p);
            let Some(hit) = rays.closest(o, d, 0.0, f32::INFINITY) else {
                return Vec3::ZERO;
            };
            let inst = &at.instances[hit.instance as usize];
            let mesh = &scene.meshes[inst.mesh];
            let tri = mesh.triangles[hit.triangle as usize];
            let [a, b, c] =
                tri.map(|k| inst.transform.transform_point3(mesh.positions[k as usize]));
            let n = (b - a).cross(c - a).normalize_or_zero();
            let mat = &scene.materials[mesh.triangle_materials[hit.triangle as usize]];
            let cos = n.dot(d).abs();
            mat.base_color.truncate() * (PREVIEW_AMBIENT + (1.0 - PREVIEW_AMBIENT) * cos)
                + mat.emissive
        })
        .collect()
}
