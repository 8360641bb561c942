//! attend's path tracer driven by the perceptual framework over a shot: the adapter
//! that shows the tracer to the framework's [`attend_framework::Renderer`] seam (with
//! motion vectors between frames), the frame settings a shot asks for, a [`Sequence`]
//! that renders a shot's frames in order with image-based reuse, importance per pixel
//! from files (maps or a gaze trace), and the files a frame is written as. The command
//! line and the Python package are both front ends of this crate.
//!
//! ```
//! use attend_framework::FrameSettings;
//! use attend_pipeline::{Sequence, frame_settings};
//!
//! let mut shot = attend_scene::demo::demo_shot();
//! shot.resolution = [32, 24];
//! let settings = FrameSettings {
//!     samples: 32 * 24 * 4,
//!     ..frame_settings(&shot, 0.0, 1.0)
//! };
//! let mut frames = Sequence::new(&shot, 7);
//! let (first, _) = frames.render(0, &settings, None, None, &|_| {}).unwrap();
//! assert_eq!(first.stats.samples, 32 * 24 * 4);
//! frames.keep(0, first);
//! let (second, _) = frames.render(1, &settings, None, None, &|_| {}).unwrap();
//! assert!(second.stats.reused_share > 0.0);
//! ```
#![deny(missing_docs)]

pub mod budget;
pub mod importance;
pub mod output;
mod sequence;
mod settings;
pub mod stats;
mod traced;

pub use importance::{ImportanceSource, ImportanceSourceError};
pub use sequence::{Outside, Sequence};
pub use settings::{frame_settings, viewing};
pub use traced::{TracedFrame, traced_frame};

/// Opens a shot by name: `builtin:demo` (the demo shot), a scene file or a shot `.toml`.
pub fn open_shot(name: &str) -> attend_scene::Result<attend_scene::Shot> {
    if name == "builtin:demo" {
        return Ok(attend_scene::demo::demo_shot());
    }
    attend_scene::load_shot(std::path::Path::new(name))
}

/// A plain still of `shot` at `time`: `spp` samples per pixel (fractional rates spread
/// evenly, as [`attend_trace::PathTracer::render_rate`]) from the shot's camera at its
/// resolution, seeded by `seed` — what `attend still --spp` renders.
pub fn still(
    shot: &attend_scene::Shot,
    time: f32,
    spp: f64,
    seed: u64,
) -> attend_scene::Result<attend_trace::RenderedImage> {
    use attend_trace::{Camera, MeshBvhs, PathTracer, TraceSettings};
    let view = shot.camera_at(time)?;
    let meshes = MeshBvhs::build(&shot.scene);
    let tracer = PathTracer::new(
        &shot.scene,
        &meshes,
        shot.scene.at(time, 0.0),
        Camera::new(view, shot.resolution),
        TraceSettings {
            seed,
            sampler: shot.sampler,
            ..TraceSettings::default()
        },
        0,
    );
    Ok(tracer.render_rate(spp, &|_| {}))
}
