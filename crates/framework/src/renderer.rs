//! The seam between the perceptual framework and any renderer: a path tracer, a GPU
//! renderer, or a test double with known noise. The renderer knows nothing of
//! perception; the framework knows nothing of rays.

/// Object id meaning "no object": the ray escaped to the background.
pub const NO_OBJECT: u32 = u32::MAX;

/// What a ray through a pixel centre first hits (no shading).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primary {
    /// Task-level entity hit ([`NO_OBJECT`] for the background).
    pub object: u32,
    /// Distance along the ray (∞ for the background).
    pub depth: f32,
    /// Where the surface point was in the previous frame, relative to this pixel:
    /// displacement in pixels (previous − current), `None` when unknown (first frame,
    /// background, or off-screen before).
    pub motion: Option<[f32; 2]>,
    /// Distance from the previous frame's camera to where the surface point was then
    /// (in the units of `depth`), `None` when unknown: image-based reuse compares it with
    /// the depth the previous frame stored at that position (SPEC §2's 3 % check). Without
    /// it the current depth stands in, which is wrong by the camera's advance.
    pub previous_depth: Option<f32>,
}

impl Primary {
    /// A background pixel.
    pub const BACKGROUND: Self = Self {
        object: NO_OBJECT,
        depth: f32::INFINITY,
        motion: None,
        previous_depth: None,
    };

    /// Whether the ray hit an object.
    pub fn is_object(&self) -> bool {
        self.object != NO_OBJECT
    }
}

/// Rendering quality of a sample (SPEC §7).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// The cheap first-order sample.
    First,
    /// A full-quality refinement sample.
    Full,
}

/// One shaded sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Shaded {
    /// Linear RGB.
    pub color: [f32; 3],
    /// Rays the sample cost (for ray budgets and statistics).
    pub rays: u32,
}

/// One sample the framework asks of a renderer: sample `index` of pixel (x, y).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Request {
    /// Column.
    pub x: u32,
    /// Row.
    pub y: u32,
    /// The sample's index in the pixel's sequence (its samples so far).
    pub index: u32,
}

/// What the framework needs of a renderer for one frame.
pub trait Renderer: Sync {
    /// Image width and height in pixels.
    fn size(&self) -> [u32; 2];
    /// The primary hit through the centre of pixel (x, y).
    fn primary(&self, x: u32, y: u32) -> Primary;
    /// Sample `index` of pixel (x, y) at quality `q`: deterministic in (pixel, index,
    /// frame), whatever thread asks and in whatever order.
    fn shade(&self, x: u32, y: u32, index: u32, q: Quality) -> Shaded;
    /// Shades a list of samples at quality `q`, `out[k]` for `requests[k]` (the two have
    /// one length): the framework hands every batch over as one list (SPEC §7), so a
    /// GPU or a packet tracer can override this and trace them together. The default
    /// shades them one by one across the thread pool; an override must give what
    /// [`Self::shade`] would, for determinism.
    fn shade_batch(&self, requests: &[Request], q: Quality, out: &mut [Shaded]) {
        use rayon::prelude::*;
        requests
            .par_iter()
            .zip(out.par_iter_mut())
            .for_each(|(r, o)| *o = self.shade(r.x, r.y, r.index, q));
    }
}
