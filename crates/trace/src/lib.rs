//! Rendering for attend: ray queries behind a small trait ([`RayQuery`]), with the
//! `obvhs` compressed-wide BVH as the first backend, a pinhole camera, and a quick
//! eye-light preview renderer. The path tracer (two-level BVH, materials, lights,
//! deterministic sampling) grows here.
//!
//! ```
//! use attend_scene::demo::demo_shot;
//! use attend_trace::{Camera, FlatBvh, preview};
//!
//! let shot = demo_shot();
//! let at = shot.scene.at(0.0, 0.0);
//! let bvh = FlatBvh::build(&shot.scene, &at);
//! let camera = Camera::new(shot.camera_at(0.0).unwrap(), [32, 24]);
//! let image = preview(&shot.scene, &at, &bvh, &camera);
//! assert_eq!(image.len(), 32 * 24);
//! assert!(image.iter().any(|c| c.max_element() > 0.0));
//! ```
#![deny(missing_docs)]

mod camera;
mod flat;
mod preview;

pub use camera::Camera;
pub use flat::FlatBvh;
pub use preview::preview;

use glam::Vec3;

/// A ray hit: which instance and triangle, where along the ray, and the barycentric
/// coordinates (weights of vertices 1 and 2) of the hit point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction.
    pub t: f32,
    /// Index into [`attend_scene::SceneAt::instances`].
    pub instance: u32,
    /// Triangle index within that instance's mesh.
    pub triangle: u32,
    /// Barycentric weight of the triangle's second vertex.
    pub u: f32,
    /// Barycentric weight of the triangle's third vertex.
    pub v: f32,
}

/// Ray queries against a placed scene. The seam that lets a faster backend (Embree, a
/// GPU) replace `obvhs`.
pub trait RayQuery: Sync {
    /// The closest hit along `origin + t·dir` for `t` in `(t_min, t_max)`.
    fn closest(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit>;
    /// Whether anything lies along the ray in `(t_min, t_max)` (shadow rays).
    fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool;
}
