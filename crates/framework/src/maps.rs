//! Per-frame maps from primary rays (SPEC §2): object ids, depth, motion, the task map
//! and object boundaries.

use attend_perception::PixelMask;
use rayon::prelude::*;

use crate::renderer::{NO_OBJECT, Renderer};

/// Importance of a pixel on no object (SPEC §2: pixels on no object get 1).
pub const BACKGROUND_IMPORTANCE: f32 = 1.0;

/// The maps of one frame, row-major from the top-left.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Maps {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Object id per pixel ([`NO_OBJECT`] = background).
    pub object: Vec<u32>,
    /// Depth per pixel (∞ on the background).
    pub depth: Vec<f32>,
    /// Motion to the previous frame, pixels; zero where unknown.
    pub motion: Vec<[f32; 2]>,
    /// Whether the motion of the pixel is known.
    pub motion_known: Vec<bool>,
    /// Distance from the previous camera to the surface point's previous position.
    pub previous_depth: Vec<Option<f32>>,
    /// Task map S(x): the importance of the object under each pixel.
    pub task: Vec<f32>,
    /// Whether a 4-neighbour has a different object id.
    pub boundary: Vec<bool>,
}

impl Maps {
    /// Casts one primary ray per pixel centre and looks the objects up in the entity
    /// ranking `importance` (indexed by object id; ids beyond it count as 1).
    pub fn build(renderer: &dyn Renderer, importance: &[f32]) -> Self {
        let [w, h] = renderer.size();
        let (w, h) = (w as usize, h as usize);
        let prim: Vec<_> = (0..w * h)
            .into_par_iter()
            .map(|i| renderer.primary((i % w) as u32, (i / w) as u32))
            .collect();
        // Every map in parallel too: seven passes over all pixels.
        let object: Vec<u32> = prim.par_iter().map(|p| p.object).collect();
        let task = object
            .par_iter()
            .map(|&o| {
                if o == NO_OBJECT {
                    BACKGROUND_IMPORTANCE
                } else {
                    importance.get(o as usize).copied().unwrap_or(1.0)
                }
            })
            .collect();
        let boundary = (0..w * h)
            .into_par_iter()
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let o = object[i];
                (x > 0 && object[i - 1] != o)
                    || (x + 1 < w && object[i + 1] != o)
                    || (y > 0 && object[i - w] != o)
                    || (y + 1 < h && object[i + w] != o)
            })
            .collect();
        Self {
            width: w,
            height: h,
            depth: prim.par_iter().map(|p| p.depth).collect(),
            motion: prim
                .par_iter()
                .map(|p| p.motion.unwrap_or([0.0; 2]))
                .collect(),
            motion_known: prim.par_iter().map(|p| p.motion.is_some()).collect(),
            previous_depth: prim.par_iter().map(|p| p.previous_depth).collect(),
            object,
            task,
            boundary,
        }
    }

    /// The pixels on no object, as a set.
    pub fn background(&self) -> PixelMask {
        PixelMask::from_fn(self.width, self.height, |i| self.object[i] == NO_OBJECT)
    }

    /// Highest importance visible in the frame.
    pub fn highest_importance(&self) -> f32 {
        self.task.iter().copied().fold(0.0, f32::max)
    }
}

impl Maps {
    /// Maps of a still frame: `object` ids on a surface at depth 1, every pixel's motion
    /// known and zero, importance 1, no boundaries (for tests and synthetic inputs).
    pub fn flat(width: usize, height: usize, object: Vec<u32>) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            object,
            depth: vec![1.0; n],
            motion: vec![[0.0; 2]; n],
            motion_known: vec![true; n],
            previous_depth: vec![Some(1.0); n],
            task: vec![1.0; n],
            boundary: vec![false; n],
        }
    }
}
