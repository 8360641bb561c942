//! A shot's frames rendered in order, each reusing the pixels of the one before.

use attend_framework::{
    Attention, Combine, Frame, FrameSettings, PixelImportance, Progress, ibr::Previous,
    render_frame_with_progress,
};
use std::borrow::Borrow;

use attend_scene::Shot;
use attend_trace::MeshBvhs;

use crate::traced::traced_frame;

/// Importance per pixel from outside the task file, and how it combines with the task
/// map.
pub type Outside<'a> = (&'a dyn PixelImportance, Combine);

/// The frames of one shot rendered in order, as `attend render` does: each frame reuses
/// the previous one's pixels (IBR) when it follows it directly, and a key frame
/// ([`attend_scene::BudgetSpec::keyframe_every`]) starts afresh. It borrows its shot
/// (`Sequence<&Shot>`) or owns it (`Sequence<Arc<Shot>>`, for a front end that keeps it
/// across calls).
pub struct Sequence<S: Borrow<Shot>> {
    shot: S,
    meshes: MeshBvhs,
    seed: u64,
    /// The last frame kept and what the next frame's reuse needs of it.
    previous: Option<(u32, Previous)>,
}

impl<S: Borrow<Shot>> Sequence<S> {
    /// A sequence over `shot`, its paths seeded by `seed` (the mesh BVHs are built here,
    /// once for all frames).
    pub fn new(shot: S, seed: u64) -> Self {
        Self {
            meshes: MeshBvhs::build(&shot.borrow().scene),
            shot,
            seed,
            previous: None,
        }
    }

    /// The shot.
    pub fn shot(&self) -> &Shot {
        self.shot.borrow()
    }

    /// Renders frame `f` under `settings` (budgets included), with importance from
    /// outside and where the viewer looks ([`attend_framework::Attention::fixations`])
    /// if given, calling `progress` before every refinement round; returns the
    /// frame and the seconds the scene update took (animation, instance BVH, cameras),
    /// which the frame's own stage times do not count. Call [`Self::keep`] with the
    /// frame for the next one to reuse it.
    pub fn render(
        &mut self,
        f: u32,
        settings: &FrameSettings,
        outside: Option<Outside<'_>>,
        fixations: Option<&[[f32; 2]]>,
        progress: &(dyn Fn(Progress<'_>) + Sync),
    ) -> attend_scene::Result<(Frame, f64)> {
        let start = std::time::Instant::now();
        let shot = self.shot.borrow();
        if shot.budget.is_keyframe(f) {
            self.previous = None;
        }
        let previous = self
            .previous
            .as_ref()
            .filter(|(last, _)| last + 1 == f)
            .map(|(_, p)| p);
        let importance = shot.task.at_frame(f);
        let renderer = traced_frame(shot, &self.meshes, f, self.seed)?;
        let scene_seconds = start.elapsed().as_secs_f64();
        let attention = Attention {
            pixels: outside.map(|(p, _)| p),
            combine: outside.map_or(Combine::default(), |(_, c)| c),
            fixations,
            ..Attention::objects(&importance)
        };
        let frame = render_frame_with_progress(&renderer, &attention, settings, previous, progress);
        Ok((frame, scene_seconds))
    }

    /// Keeps frame `f` for the next frame's reuse.
    pub fn keep(&mut self, f: u32, frame: Frame) {
        self.previous = Some((f, frame.into_previous()));
    }

    /// Continues after frame `f`, whose reuse state is `previous` (a resumed run).
    pub fn resume(&mut self, f: u32, previous: Previous) {
        self.previous = Some((f, previous));
    }

    /// The last frame kept and its reuse state.
    pub fn previous(&self) -> Option<(u32, &Previous)> {
        self.previous.as_ref().map(|(f, p)| (*f, p))
    }
}
