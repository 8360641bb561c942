//! The path tracer of attend. It knows nothing of perception: the framework asks it for
//! samples of pixels, one at a time, and it answers deterministically.
//!
//! * Ray queries sit behind a small trait ([`RayQuery`]); the backend is an 8-wide BVH
//!   ([`wide`]: `obvhs` builds a binary BVH, we collapse it to nodes of eight boxes and
//!   leaves of eight triangles tested together), two-level: one BVH per mesh built once
//!   ([`MeshBvhs`]), a top level over the instances rebuilt per frame ([`SceneBvh`]).
//!   `obvhs`'s own compressed-wide BVH stays as the reference ([`accel::Backend`]).
//! * [`PathTracer`] traces paths with next-event estimation and multiple importance
//!   sampling, through the glTF metallic-roughness BSDF ([`bsdf`]).
//! * The `k`-th sample of pixel `p` in frame `f` is a pure function of
//!   `(seed, f, p, k, dimension)` ([`sampler`]), whatever thread draws it.
//!
//! ```
//! use attend_scene::demo::demo_shot;
//! use attend_trace::{Camera, MeshBvhs, PathTracer, TraceSettings};
//!
//! let shot = demo_shot();
//! let meshes = MeshBvhs::build(&shot.scene);
//! let camera = Camera::new(shot.camera_at(0.0).unwrap(), [16, 12]);
//! let tracer = PathTracer::new(&shot.scene, &meshes, shot.scene.at(0.0, 0.0), camera, TraceSettings::default(), 0);
//! let image = tracer.render(2, &|_| {});
//! assert_eq!(image.pixels.len(), 16 * 12);
//! // The same sample, asked for again, is bit-identical.
//! assert_eq!(tracer.sample(5, 7, 1), tracer.sample(5, 7, 1));
//! ```
#![deny(missing_docs)]

pub mod accel;
pub mod blue_noise;
pub mod bsdf;
mod camera;
pub mod integrator;
pub mod lights;
mod math;
mod preview;
pub mod sampler;
pub mod wide;

pub use accel::{MeshBvhs, SceneBvh};
pub use camera::Camera;
pub use integrator::{PathTracer, PixelSample, PrimaryHit, RenderedImage, TraceSettings};
pub use preview::preview;
pub use sampler::Sampler;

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

/// Ray queries against a placed scene. The seam that lets another backend (Embree, a
/// GPU) replace ours.
pub trait RayQuery: Sync {
    /// The closest hit along `origin + t·dir` for `t` in `(t_min, t_max)`.
    fn closest(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit>;
    /// Whether anything lies along the ray in `(t_min, t_max)` (shadow rays).
    fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool;
}
