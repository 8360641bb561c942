//! Scenes for attend: the scene model, glTF 2.0 and OBJ loading, animation evaluated at
//! any time, shot files (camera, extra models and lights, frames, resolution, viewing
//! conditions, task) and the built-in demo.
//!
//! A renderer builds one acceleration structure per [`Mesh`] and re-places
//! [`Instance`]s every frame from [`Scene::at`]; object names ([`Object::name`]) are what
//! task files refer to.
//!
//! ```
//! use attend_scene::{demo, Scene};
//!
//! let shot = demo::demo_shot();
//! let scene: &Scene = &shot.scene;
//! assert_eq!(scene.objects.iter().filter(|o| o.name.starts_with("teapot")).count(), 5);
//!
//! // The scene half a second in, with motion over one frame interval.
//! let at = scene.at(0.5, shot.frames.interval());
//! assert_eq!(at.instances.len(), scene.objects.len());
//! let camera = shot.camera_at(0.5).unwrap();
//! assert!(camera.eye().is_finite());
//! ```
#![deny(missing_docs)]

pub mod anim;
pub mod build;
pub mod demo;
mod error;
pub mod eval;
mod fingerprint;
pub mod gltf_load;
pub mod model;
pub mod names;
pub mod obj_load;
pub mod shapes;
pub mod shot;
pub mod task;
pub mod texture;

use std::path::Path;

pub use error::{Result, SceneError};
pub use eval::{CameraView, Emitter, Instance, PlacedLight, SceneAt, luminance};
pub use model::*;
pub use shot::{BudgetSpec, CameraRig, Frames, ModelSpec, SamplerSpec, Shot, ViewingSpec};
pub use task::{Importance, Task};

/// Loads a scene file (`.gltf`, `.glb` or `.obj`, or a `.zip` holding one), chosen by
/// extension, or a built-in model (`builtin:office`, `builtin:teapot`).
///
/// Third-party parsers run behind a panic guard: should one of them panic on a malformed
/// file, the panic becomes a [`SceneError::Malformed`] naming the file.
pub fn load_scene(path: &Path) -> Result<Scene> {
    if let Some(name) = path
        .to_str()
        .and_then(|p| p.strip_prefix(shot::BUILTIN_PREFIX))
    {
        return demo::builtin(name).ok_or_else(|| SceneError::UnknownBuiltin {
            name: name.to_owned(),
            known: demo::BUILTINS.join(", "),
        });
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let load = match ext.as_str() {
        "gltf" | "glb" => gltf_load::load,
        "obj" => obj_load::load,
        "zip" => return load_scene(&archive::extract(path)?),
        _ => {
            return Err(SceneError::UnknownFormat {
                path: path.to_path_buf(),
            });
        }
    };
    load(path)
}

/// What [`load`] found: a bare scene file or a shot file.
#[derive(Debug)]
pub enum Loaded {
    /// A `.gltf`, `.glb` or `.obj` file.
    Scene(Box<Scene>),
    /// A `.toml` shot file.
    Shot(Box<Shot>),
}

/// Loads a scene or a shot file, chosen by extension (`.toml` is a shot).
pub fn load(path: &Path) -> Result<Loaded> {
    let is_toml = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    if is_toml {
        guard(path, || Shot::load(path)).map(|s| Loaded::Shot(Box::new(s)))
    } else {
        load_scene(path).map(|s| Loaded::Scene(Box::new(s)))
    }
}

/// Loads either kind of file as a shot (a bare scene gets [`Shot::from_scene`]).
pub fn load_shot(path: &Path) -> Result<Shot> {
    Ok(match load(path)? {
        Loaded::Scene(s) => Shot::from_scene(*s),
        Loaded::Shot(s) => *s,
    })
}

mod archive;

std::thread_local! {
    /// Whether this thread is inside [`guard`], whose panics become errors and so must
    /// not also be printed by the panic hook.
    static GUARDED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`, turning a panic of a third-party parser into an error naming `path`. The
/// panic hook is wrapped once so that a panic caught here prints nothing (the error says
/// what failed); panics anywhere else reach the hook that was installed before.
pub(crate) fn guard<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    static QUIET_HOOK: std::sync::Once = std::sync::Once::new();
    QUIET_HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !GUARDED.with(|g| g.get()) {
                previous(info);
            }
        }));
    });
    let was = GUARDED.with(|g| g.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    GUARDED.with(|g| g.set(was));
    result.unwrap_or_else(|p| {
        let msg = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown cause".into());
        Err(SceneError::malformed(
            path,
            "file",
            format!("the parser failed on malformed input ({msg})"),
        ))
    })
}
