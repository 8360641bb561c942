//! The path tracer seen through the framework's renderer seam.

use attend_framework::{Primary, Quality, Renderer, Shaded};
use attend_scene::Shot;
use attend_trace::{Camera, MeshBvhs, PathTracer, TraceSettings};
use glam::{Mat4, Vec2, Vec3};

/// The path tracer for one frame of a shot, with the previous frame's camera and
/// instance transforms for motion vectors.
pub struct TracedFrame<'a> {
    tracer: PathTracer<'a>,
    /// Previous camera and each instance's object → previous-world transform composed
    /// with its current world → object transform, `None` on the first frame.
    previous: Option<(Camera, Vec<Mat4>)>,
}

impl TracedFrame<'_> {
    /// The path tracer itself (for plain stills and benchmarks).
    pub fn tracer(&self) -> &PathTracer<'_> {
        &self.tracer
    }
}

impl Renderer for TracedFrame<'_> {
    fn size(&self) -> [u32; 2] {
        self.tracer.camera().size
    }

    fn primary(&self, x: u32, y: u32) -> Primary {
        let pos = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
        let Some(h) = self.tracer.primary(pos) else {
            return Primary::BACKGROUND;
        };
        let before = self.previous.as_ref().and_then(|(cam, to_prev)| {
            let before: Vec3 = to_prev[h.instance as usize].transform_point3(h.position);
            let q = cam.project(before)?;
            let [w, hh] = cam.size;
            (q.x >= 0.0 && q.y >= 0.0 && q.x < w as f32 && q.y < hh as f32)
                .then(|| ([q.x - pos.x, q.y - pos.y], cam.depth_of(before)))
        });
        Primary {
            object: h.object,
            depth: h.depth,
            motion: before.map(|b| b.0),
            previous_depth: before.and_then(|b| b.1),
        }
    }

    fn shade(&self, x: u32, y: u32, index: u32, _q: Quality) -> Shaded {
        let s = self.tracer.sample(x, y, index);
        Shaded {
            color: s.radiance.to_array(),
            rays: s.rays,
        }
    }
}

/// The path tracer for frame `f` of `shot`, with motion vectors from frame f − 1.
pub fn traced_frame<'a>(
    shot: &'a Shot,
    meshes: &'a MeshBvhs,
    f: u32,
    seed: u64,
) -> attend_scene::Result<TracedFrame<'a>> {
    let dt = shot.frames.interval();
    let t = shot.frames.time(f);
    let at = shot.scene.at(t, if f > 0 { dt } else { 0.0 });
    let camera = Camera::new(shot.camera_at(t)?, shot.resolution);
    let previous = if f > 0 {
        let cam = Camera::new(shot.camera_at(t - dt)?, shot.resolution);
        let to_prev = at
            .instances
            .iter()
            .map(|i| i.prev_transform * i.transform.inverse())
            .collect();
        Some((cam, to_prev))
    } else {
        None
    };
    let tracer = PathTracer::new(
        &shot.scene,
        meshes,
        at,
        camera,
        TraceSettings {
            seed,
            sampler: shot.sampler,
            ..TraceSettings::default()
        },
        f,
    );
    Ok(TracedFrame { tracer, previous })
}
