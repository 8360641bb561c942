//! The error-conspicuity (EC) map of a frame (SPEC §5): how visible each pixel's
//! remaining rendering error is to a viewer doing the task.
//!
//! The image is cut into cells of `cell_deg` degrees; inside each cell a quadtree runs
//! down to single pixels. Every node pools its pixels' samples and evaluates
//! `EC = S · max(E · CSF(ρ, v_R) / ND − 1, 0)` with ρ from the node's size, E the
//! relative standard error of its pooled mean, v_R from its mean motion and saliency S.
//! A pixel's EC is the largest over the nodes that cover it.

use rayon::prelude::*;

use crate::cache::prefetch_lines;
use crate::csf::Csf;
use crate::eccentricity::Eccentricity;
use crate::mask::PixelMask;
use crate::tracking::Tracking;
use crate::viewing::Viewing;

/// Cell size, degrees of visual angle (SPEC §5: the 2° fovea; ranimove uses 1°).
pub const CELL_DEG: f64 = 2.0;
/// Noticeable difference: EC counts error beyond ND just-noticeable differences
/// (SPEC §5: ND = 2 JND).
pub const ND_JND: f64 = 2.0;
/// Nodes whose spatial frequency exceeds this are skipped, cycles/degree (SPEC §5).
pub const MAX_CPD: f64 = 30.0;
/// EC values below this count as zero (SPEC §5).
pub const EC_FLOOR: f64 = 0.01;
/// A node with fewer samples than this takes its pixels' own error estimates instead of
/// the pooled standard error (SPEC §5, the neighbour rule of §3).
pub const MIN_POOLED_SAMPLES: u64 = 5;
/// Mean luminance below which a relative error is taken as 1 (SPEC §3: floor 1e-14).
pub const LUMINANCE_FLOOR: f64 = 1e-14;
/// Smallest retinal velocity fed to the CSF, deg/s: k(v) has log(v) in it, so v_R = 0
/// (possible when pursuit exactly cancels image motion less drift) would give NaN.
pub const MIN_RETINAL_VELOCITY: f64 = 1e-6;
/// Relative error assumed for a pixel whose error is unknown: 100 %, which keeps it
/// conspicuous until it is sampled.
pub const UNKNOWN_RELATIVE_ERROR: f64 = 1.0;

/// Rec. 709 luminance weights, used to turn a colour's error into a relative one.
pub const LUMINANCE_WEIGHTS: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// Rec. 709 luminance of a linear RGB colour, by [`LUMINANCE_WEIGHTS`].
pub fn luminance(c: [f32; 3]) -> f64 {
    c.iter()
        .zip(LUMINANCE_WEIGHTS)
        .map(|(&v, w)| v as f64 * w)
        .sum()
}

/// How well a pixel's value is known.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Accuracy {
    /// No estimate yet (no samples, no same-object neighbours).
    #[default]
    Unknown,
    /// Relative error estimated (from own samples or same-object neighbours).
    Estimated(f32),
    /// Known exactly (e.g. a ray that escaped to a constant background).
    Exact,
}

/// Per-pixel buffers of a frame, all `width × height` long, row-major from the top-left.
#[derive(Clone, Copy, Debug)]
pub struct FrameBuffers<'a> {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Σc per pixel (linear RGB).
    pub sum: &'a [[f32; 3]],
    /// Σc² per pixel, per channel.
    pub sum_sq: &'a [[f32; 3]],
    /// Number of samples per pixel.
    pub count: &'a [u32],
    /// Per-pixel accuracy (the framework's estimate, SPEC §3).
    pub accuracy: &'a [Accuracy],
    /// Image motion in pixels per frame (zero where unknown).
    pub motion: &'a [[f32; 2]],
    /// Task importance S(x) (SPEC §2: the task map).
    pub importance: &'a [f32],
}

/// The per-pixel inputs of an EC map, owned: for a caller that assembles a frame itself
/// (another renderer's output, a test, a benchmark). [`FrameData::buffers`] lends them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameData {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Σc per pixel (linear RGB).
    pub sum: Vec<[f32; 3]>,
    /// Σc² per pixel, per channel.
    pub sum_sq: Vec<[f32; 3]>,
    /// Number of samples per pixel.
    pub count: Vec<u32>,
    /// Per-pixel accuracy.
    pub accuracy: Vec<Accuracy>,
    /// Image motion in pixels per frame.
    pub motion: Vec<[f32; 2]>,
    /// Task importance.
    pub importance: Vec<f32>,
}

impl FrameData {
    /// A `width × height` frame without samples: errors unknown, no motion, importance 1.
    pub fn new(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            sum: vec![[0.0; 3]; n],
            sum_sq: vec![[0.0; 3]; n],
            count: vec![0; n],
            accuracy: vec![Accuracy::Unknown; n],
            motion: vec![[0.0; 2]; n],
            importance: vec![1.0; n],
        }
    }

    /// The frame as the EC map's input.
    pub fn buffers(&self) -> FrameBuffers<'_> {
        FrameBuffers {
            width: self.width,
            height: self.height,
            sum: &self.sum,
            sum_sq: &self.sum_sq,
            count: &self.count,
            accuracy: &self.accuracy,
            motion: &self.motion,
            importance: &self.importance,
        }
    }
}

/// Parameters of the EC map; `Default` gives SPEC §5's values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EcParams {
    /// Cell size in degrees.
    pub cell_deg: f64,
    /// ND in JNDs.
    pub nd: f64,
    /// Spatial-frequency cut-off, cycles/degree.
    pub max_cpd: f64,
    /// EC below this is zero.
    pub ec_floor: f64,
    /// Fewest samples for the pooled error.
    pub min_pooled_samples: u64,
    /// Motion-blur shutter fraction in [0, 1] (0: no blur masking).
    pub shutter: f64,
    /// Frame rate, frames per second (image velocity = motion · fps / ppd).
    pub fps: f64,
    /// The CSF.
    pub csf: Csf,
    /// The eye-tracking model.
    pub tracking: Tracking,
    /// How sensitivity falls with eccentricity from the task objects (applied by
    /// [`crate::visibility::Visibility`]; the paper's quadtree map, [`ec_map`], is
    /// foveal everywhere).
    pub eccentricity: Eccentricity,
    /// Which pixels around a task object share its importance.
    pub saliency: Neighbourhood,
}

impl Default for EcParams {
    fn default() -> Self {
        Self {
            cell_deg: CELL_DEG,
            nd: ND_JND,
            max_cpd: MAX_CPD,
            ec_floor: EC_FLOOR,
            min_pooled_samples: MIN_POOLED_SAMPLES,
            shutter: 0.0,
            fps: 24.0,
            csf: Csf::default(),
            tracking: Tracking::default(),
            eccentricity: Eccentricity::magnification(),
            saliency: Neighbourhood::Disc,
        }
    }
}

/// Why an EC map cannot be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PerceptionError {
    /// A buffer's length is not width × height.
    #[error("buffer {name} has {len} entries, expected {expected} (width × height)")]
    BufferSize {
        /// Which buffer.
        name: &'static str,
        /// Its length.
        len: usize,
        /// width × height.
        expected: usize,
    },
    /// A parameter is out of range.
    #[error("parameter {name} = {value} is out of range: {expected}")]
    Parameter {
        /// Which parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
}

/// Error conspicuity per pixel.
///
/// Two maps are equal when their sizes, ECs and saliencies are; the quadtrees a map keeps
/// for [`ec_map_update`] take no part.
#[derive(Clone, Debug, Default)]
pub struct EcMap {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// EC per pixel (0 where invisible).
    pub ec: Vec<f32>,
    /// Saliency per pixel: the importance dilated by the 4-neighbour check (a
    /// diagnostic; see [`saliency`]).
    pub saliency: Vec<f32>,
    /// The quadtrees behind `ec`, for updates.
    tree: Tree,
}

impl PartialEq for EcMap {
    fn eq(&self, o: &Self) -> bool {
        self.width == o.width
            && self.height == o.height
            && self.ec == o.ec
            && self.saliency == o.saliency
    }
}

impl EcMap {
    /// An empty map, to be filled by [`ec_map_into`] (which reuses its buffers).
    pub fn new() -> Self {
        Self::default()
    }

    /// A map of per-pixel ECs and saliencies computed elsewhere (such as from
    /// [`crate::Visibility`]); it keeps no quadtrees, so [`ec_map_update`] recomputes it.
    pub fn from_parts(width: usize, height: usize, ec: Vec<f32>, saliency: Vec<f32>) -> Self {
        Self {
            width,
            height,
            ec,
            saliency,
            tree: Tree::default(),
        }
    }

    /// Whether no error is conspicuous anywhere (the "until invisible" stop rule).
    pub fn is_zero(&self) -> bool {
        self.ec.iter().all(|&e| e == 0.0)
    }

    /// Largest EC.
    pub fn max(&self) -> f32 {
        self.ec.iter().copied().fold(0.0, f32::max)
    }

    /// Mean EC over all pixels.
    pub fn mean(&self) -> f64 {
        if self.ec.is_empty() {
            return 0.0;
        }
        self.ec.iter().map(|&e| e as f64).sum::<f64>() / self.ec.len() as f64
    }
}

impl FrameBuffers<'_> {
    fn check(&self) -> Result<(), PerceptionError> {
        let expected = self.width * self.height;
        let lens = [
            ("sum", self.sum.len()),
            ("sum_sq", self.sum_sq.len()),
            ("count", self.count.len()),
            ("accuracy", self.accuracy.len()),
            ("motion", self.motion.len()),
            ("importance", self.importance.len()),
        ];
        for (name, len) in lens {
            if len != expected {
                return Err(PerceptionError::BufferSize {
                    name,
                    len,
                    expected,
                });
            }
        }
        Ok(())
    }
}

impl EcParams {
    /// The paper's model exactly: SPEC §5's constants, the paper's tracking (no drift
    /// floor), no eccentricity.
    pub fn paper() -> Self {
        Self {
            tracking: Tracking::paper(),
            eccentricity: Eccentricity::None,
            saliency: Neighbourhood::Cross,
            ..Self::default()
        }
    }

    pub(crate) fn check(&self, viewing: &Viewing) -> Result<(), PerceptionError> {
        let checks: [(&'static str, f64, bool, &'static str); 6] = [
            (
                "ppd",
                viewing.ppd,
                viewing.ppd > 0.0 && viewing.ppd.is_finite(),
                "> 0",
            ),
            (
                "cell_deg",
                self.cell_deg,
                self.cell_deg > 0.0 && self.cell_deg.is_finite(),
                "> 0",
            ),
            ("nd", self.nd, self.nd > 0.0 && self.nd.is_finite(), "> 0"),
            (
                "fps",
                self.fps,
                self.fps > 0.0 && self.fps.is_finite(),
                "> 0",
            ),
            (
                "shutter",
                self.shutter,
                (0.0..=1.0).contains(&self.shutter),
                "[0, 1]",
            ),
            ("max_cpd", self.max_cpd, self.max_cpd > 0.0, "> 0"),
        ];
        for (name, value, ok, expected) in checks {
            if !ok {
                return Err(PerceptionError::Parameter {
                    name,
                    value,
                    expected,
                });
            }
        }
        Ok(())
    }
}

/// Which pixels around an object share its importance in the saliency map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Neighbourhood {
    /// Every pixel within `cell_deg/2` of it, in any direction: the task objects
    /// dilated by a disc. A pixel 1° diagonally from a teapot is as close to the gaze on
    /// it as one 1° straight above, which the cross misses (measured on the demo: 27 % of
    /// the teapots' 1° surround, sampled at a quarter of the rest of it).
    #[default]
    Disc,
    /// The paper's 4-neighbour check (SPEC §5, ranimove): the pixel itself and the
    /// pixels exactly `cell_deg/2` up, down, left and right.
    Cross,
}

/// Per-pixel saliency: the largest importance of the pixel and of its neighbourhood of
/// radius `d` pixels (SPEC §5, d = cell_deg/2 in pixels). A pixel of importance 0 stays
/// 0: such regions are removed from the map entirely.
pub fn saliency(
    importance: &[f32],
    width: usize,
    height: usize,
    d: usize,
    shape: Neighbourhood,
) -> Vec<f32> {
    let mut out = vec![0.0; importance.len()];
    shaped_saliency_into(importance, width, height, d, shape, &mut out);
    out
}

/// [`saliency`] into `out`.
fn shaped_saliency_into(
    importance: &[f32],
    width: usize,
    height: usize,
    d: usize,
    shape: Neighbourhood,
    out: &mut [f32],
) {
    match shape {
        Neighbourhood::Cross => saliency_into(importance, width, height, d, out),
        Neighbourhood::Disc => disc_saliency_into(importance, width, height, d, out),
    }
}

/// [`Neighbourhood::Disc`]'s saliency: for each importance level above the lowest, in
/// ascending order, the pixels within `d` of one at that level or above (an exact
/// distance transform each; task maps hold a handful of levels).
fn disc_saliency_into(importance: &[f32], width: usize, height: usize, d: usize, out: &mut [f32]) {
    out.copy_from_slice(importance);
    let mut levels: Vec<f32> = importance.iter().copied().filter(|&v| v > 0.0).collect();
    levels.sort_unstable_by(f32::total_cmp);
    levels.dedup();
    let r2 = (d * d) as f64;
    for &level in levels.iter().skip(1) {
        let seeds: Vec<bool> = importance.iter().map(|&v| v >= level).collect();
        let d2 = crate::eccentricity::squared_distance(&seeds, width, height);
        out.par_iter_mut()
            .zip(&d2)
            .zip(importance)
            .for_each(|((o, &dd), &own)| {
                if own > 0.0 && dd <= r2 && level > *o {
                    *o = level;
                }
            });
    }
}

fn saliency_into(importance: &[f32], width: usize, height: usize, d: usize, out: &mut [f32]) {
    if width == 0 {
        return;
    }
    out.par_chunks_mut(width).enumerate().for_each(|(y, o)| {
        let row = &importance[y * width..(y + 1) * width];
        let up = (y >= d).then(|| &importance[(y - d) * width..(y - d + 1) * width]);
        let down = (y + d < height).then(|| &importance[(y + d) * width..(y + d + 1) * width]);
        // `if b > a { b } else { a }` rather than f32::max: it compiles to maxss/maxps
        // (importance is never NaN), so the interior loops vectorise.
        #[inline(always)]
        fn mx(a: f32, b: f32) -> f32 {
            if b > a { b } else { a }
        }
        o.copy_from_slice(row);
        if d < width {
            for (o, &v) in o[d..].iter_mut().zip(&row[..width - d]) {
                *o = mx(*o, v);
            }
            for (o, &v) in o[..width - d].iter_mut().zip(&row[d..]) {
                *o = mx(*o, v);
            }
        }
        for v in [up, down].into_iter().flatten() {
            for (o, &v) in o.iter_mut().zip(v) {
                *o = mx(*o, v);
            }
        }
        for (o, &own) in o.iter_mut().zip(row) {
            if own <= 0.0 {
                *o = 0.0;
            }
        }
    });
}

/// Pooled statistics of a quadtree node that change as samples are added, stored in f32
/// lanes the compiler adds as vectors. The quadtree sums pairwise (four children at a
/// time), so f32 rounding grows only with the tree's depth, far below the precision of
/// the f32 per-pixel input sums. (What stays the same all frame long is pooled once, in
/// [`Fixed`].)
#[derive(Clone, Copy, Default)]
struct Agg {
    /// Σr, Σg, Σb, sample count.
    sum: [f32; 4],
    /// Σr², Σg², Σb², Σ relative error.
    sum_sq: [f32; 4],
    /// Pixels with an error estimate.
    estimated: f32,
}

/// Pooled statistics of a quadtree node that stay the same within a frame.
#[derive(Clone, Copy, Default)]
struct Fixed {
    /// Σ motion x, Σ motion y, pixels, pixels of importance above 0 (lanes added as a
    /// vector).
    lanes: [f32; 4],
    /// Largest saliency.
    sal: f32,
}

/// Node statistics pooled from children.
trait Pooled: Copy + Default {
    fn merge(&mut self, o: &Self);
}

impl Pooled for Agg {
    #[inline(always)]
    fn merge(&mut self, o: &Agg) {
        for (a, b) in [(&mut self.sum, &o.sum), (&mut self.sum_sq, &o.sum_sq)] {
            for (a, b) in a.iter_mut().zip(b) {
                *a += b;
            }
        }
        self.estimated += o.estimated;
    }
}

impl Pooled for Fixed {
    #[inline(always)]
    fn merge(&mut self, o: &Fixed) {
        for (a, b) in self.lanes.iter_mut().zip(&o.lanes) {
            *a += b;
        }
        // A comparison, not f32::max: the NaN handling of max() costs here, and
        // saliencies are never NaN.
        if o.sal > self.sal {
            self.sal = o.sal;
        }
    }
}

/// What a node's EC needs besides its [`Agg`], fixed within a frame
/// ([`Ctx::node_const`]): the CSF at the node's frequency and retinal velocity (0 when
/// the node never shows error: no saliency, beyond the frequency cut-off, or masked by
/// motion blur) and the node's saliency.
#[derive(Clone, Copy, Default)]
struct NodeConst {
    csf: f32,
    sal: f32,
}

/// Pools the children `(first, count)` in x and y of a node from the next level's
/// row-major node array (`nx` nodes a row).
#[inline(always)]
fn pool<T: Pooled>(children: &[T], nx: usize, (fx, cx): (u32, u32), (fy, cy): (u32, u32)) -> T {
    let mut a = T::default();
    for y in fy..fy + cy {
        let row = &children[y as usize * nx..];
        for c in &row[fx as usize..(fx + cx) as usize] {
            a.merge(c);
        }
    }
    a
}

/// The quadtree's splits along one axis of a cell: at each depth the intervals of that
/// depth, each interval's children at the next depth, and each interval's parent. A node
/// of depth d is (x-interval at d) × (y-interval at d); an interval of length 1 carries
/// over to the next depth unchanged, exactly as a recursive split of w into ⌈w/2⌉ and
/// ⌊w/2⌋ (dropping empty halves) would leave it.
#[derive(Clone)]
struct Axis {
    /// (start, length) of each interval, per depth.
    intervals: Vec<Vec<(u32, u32)>>,
    /// For depth d < last: (first child, child count) at depth d + 1.
    children: Vec<Vec<(u32, u32)>>,
}

impl Axis {
    fn new(len: usize, depths: usize) -> Self {
        let mut intervals = vec![vec![(0u32, len as u32)]];
        let mut children = Vec::new();
        for _ in 1..depths {
            let prev = intervals.last().expect("depth 0 exists");
            let mut next = Vec::with_capacity(prev.len() * 2);
            let mut ch = Vec::with_capacity(prev.len());
            for &(s, l) in prev {
                let first = next.len() as u32;
                if l > 1 {
                    let l0 = l.div_ceil(2);
                    next.push((s, l0));
                    next.push((s + l0, l - l0));
                    ch.push((first, 2));
                } else {
                    next.push((s, l));
                    ch.push((first, 1));
                }
            }
            intervals.push(next);
            children.push(ch);
        }
        Self {
            intervals,
            children,
        }
    }

    /// Depths needed until every interval has length 1.
    fn depths(len: usize) -> usize {
        let mut d = 1;
        let mut l = len.max(1);
        while l > 1 {
            l = l.div_ceil(2);
            d += 1;
        }
        d
    }
}

/// The split structure of one cell size, shared by every cell of that size. Nodes of
/// depths `0..=base` are stored; `base` is the level just above single pixels (nodes of
/// at most 2×2 pixels), which is pooled straight from the input buffers.
#[derive(Clone)]
struct CellShape {
    x: Axis,
    y: Axis,
    /// Depth of the base level.
    base: usize,
    /// Offset of each stored depth's nodes in the flat node arrays.
    offsets: Vec<usize>,
    /// Nodes of depths `0..=base`.
    total: usize,
    /// Base-level x-interval of each column of the cell.
    x_parent: Vec<u32>,
    /// Base-level y-interval of each row of the cell.
    y_parent: Vec<u32>,
}

impl CellShape {
    fn new(w: usize, h: usize) -> Self {
        let depths = Axis::depths(w).max(Axis::depths(h));
        let x = Axis::new(w, depths);
        let y = Axis::new(h, depths);
        // With one depth the cell is a single pixel and is its own base level.
        let base = depths.saturating_sub(2);
        let base = if depths == 1 { 0 } else { base };
        let mut offsets = Vec::with_capacity(base + 1);
        let mut total = 0;
        for d in 0..=base {
            offsets.push(total);
            total += x.intervals[d].len() * y.intervals[d].len();
        }
        let parents = |axis: &Axis, len: usize| {
            let mut p = vec![0u32; len];
            for (k, &(s, l)) in axis.intervals[base].iter().enumerate() {
                for q in s..s + l {
                    p[q as usize] = k as u32;
                }
            }
            p
        };
        let x_parent = parents(&x, w);
        let y_parent = parents(&y, h);
        Self {
            x,
            y,
            base,
            offsets,
            total,
            x_parent,
            y_parent,
        }
    }

    fn base_nodes(&self) -> usize {
        self.x.intervals[self.base].len() * self.y.intervals[self.base].len()
    }
}

/// One cell of a band at work: its quadtree's shape, its top-left pixel, and whether its
/// tree is pooled afresh (motion and saliency too: the frame's first map).
#[derive(Clone, Copy)]
struct CellAt<'a> {
    shape: &'a CellShape,
    origin: (usize, usize),
    fresh: bool,
}

/// What working on a cell writes: its tree, the band's single-pixel ECs, and the
/// thread's CSF memo.
struct CellWork<'a> {
    tree: &'a mut CellTree,
    pix_ec: &'a mut [f32],
    cache: &'a mut CsfCache,
}

struct Ctx<'a> {
    b: &'a FrameBuffers<'a>,
    sal: &'a [f32],
    p: &'a EcParams,
    s_max: f64,
    leaf_beyond_cutoff: bool,
    /// Image velocity in deg/s of one pixel per frame: fps / ppd.
    deg_s_per_px_frame: f64,
    /// Cell size in pixels.
    cell: u32,
    /// ρ = ppd / √((w² + h²) / 8) for node sizes w, h ≤ cell, at `w · (cell + 1) + h`.
    rho: &'a [f64],
}

/// One pixel's inputs to the EC map that change as samples are added.
struct Px {
    sum: [f32; 3],
    sum_sq: [f32; 3],
    count: u32,
    accuracy: Accuracy,
}

/// Adds one pixel's motion and saliency to a node's pooled statistics, and `important`
/// (1 for a pixel of importance above 0, else 0) to its count of such pixels.
#[inline(always)]
fn add_fixed(f: &mut Fixed, motion: [f32; 2], important: f32, sal: f32) {
    for (a, v) in f
        .lanes
        .iter_mut()
        .zip([motion[0], motion[1], 1.0, important])
    {
        *a += v;
    }
    if sal > f.sal {
        f.sal = sal;
    }
}

/// Adds one pixel's samples and error estimate to a node's pooled statistics.
#[inline(always)]
fn add_values(a: &mut Agg, p: Px) {
    let err = match p.accuracy {
        Accuracy::Exact => return,
        Accuracy::Estimated(e) => e,
        Accuracy::Unknown => UNKNOWN_RELATIVE_ERROR as f32,
    };
    a.estimated += 1.0;
    a.sum_sq[3] += err;
    if p.count == 0 {
        // Most pixels of a first-order frame: nothing to pool but the estimate.
        return;
    }
    let (s, q) = (p.sum, p.sum_sq);
    for (a, v) in a.sum.iter_mut().zip([s[0], s[1], s[2], p.count as f32]) {
        *a += v;
    }
    for (a, v) in a.sum_sq[..3].iter_mut().zip(q) {
        *a += v;
    }
}

impl Ctx<'_> {
    /// Adds pixel `i`'s samples and estimate to `a`.
    #[inline(always)]
    fn add_pixel(&self, a: &mut Agg, i: usize) {
        add_values(
            a,
            Px {
                sum: self.b.sum[i],
                sum_sq: self.b.sum_sq[i],
                count: self.b.count[i],
                accuracy: self.b.accuracy[i],
            },
        );
    }

    /// Relative error of a node: pooled standard error of the mean when it has enough
    /// samples, else the mean of its pixels' own estimates.
    fn relative_error(&self, a: &Agg) -> f64 {
        let n = a.sum[3] as f64;
        if n >= self.p.min_pooled_samples as f64 {
            let inv_n = 1.0 / n;
            // Per channel Σ(c − mean)² = Σc² − (Σc)²/n; the luminance of the sums.
            let mut max_ss = 0.0f64;
            let mut lum_sum = 0.0;
            for ((&s, &s2), wt) in a.sum.iter().zip(&a.sum_sq).zip(LUMINANCE_WEIGHTS) {
                let (s, s2) = (s as f64, s2 as f64);
                max_ss = max_ss.max(s2 - s * s * inv_n);
                lum_sum += wt * s;
            }
            if lum_sum * inv_n < LUMINANCE_FLOOR {
                return 1.0;
            }
            // SEM / mean luminance = √(max_ss / (n (n − 1))) / (lum_sum / n)
            //                      = √(max_ss · n / ((n − 1) · lum_sum²)): one division.
            (max_ss.max(0.0) * n / ((n - 1.0) * lum_sum * lum_sum)).sqrt()
        } else {
            // `estimated` is > 0 here: node_ec_from checked it.
            a.sum_sq[3] as f64 / a.estimated as f64
        }
    }

    /// The part of a node's EC that stays the same within a frame, since it depends only
    /// on the node's size, mean motion and saliency (see [`NodeConst`]).
    fn node_const(&self, f: &Fixed, w: u32, h: u32, cache: &mut CsfCache) -> NodeConst {
        let never = NodeConst {
            csf: 0.0,
            sal: f.sal,
        };
        if f.sal <= 0.0 {
            return never;
        }
        let rad2 = ((w * w + h * h) as f64) / 8.0;
        let rho = self.rho[(w * (self.cell + 1) + h) as usize];
        if rho > self.p.max_cpd {
            return never;
        }
        let inv_px = 1.0 / f.lanes[2] as f64;
        let (mx, my) = (f.lanes[0] as f64 * inv_px, f.lanes[1] as f64 * inv_px);
        let speed = (mx * mx + my * my).sqrt();
        let streak = self.p.shutter * speed;
        if self.p.shutter > 0.0 && streak * streak >= 4.0 * rad2 {
            return never;
        }
        let v_i = speed * self.deg_s_per_px_frame;
        let v_r = self
            .p
            .tracking
            .retinal_velocity(v_i, f.sal as f64, self.s_max)
            .max(MIN_RETINAL_VELOCITY);
        NodeConst {
            csf: cache.get(&self.p.csf, rho, v_r) as f32,
            sal: f.sal,
        }
    }

    /// A node's EC given its [`Ctx::node_const`].
    #[inline]
    fn node_ec_from(&self, a: &Agg, c: NodeConst) -> f32 {
        if c.csf <= 0.0 || a.estimated == 0.0 {
            return 0.0;
        }
        let e = self.relative_error(a);
        if e <= 0.0 {
            return 0.0;
        }
        crate::error_conspicuity(c.sal as f64, e, c.csf as f64, self.p.nd) as f32
    }

    /// Marks the base nodes (≤ 2×2 pixels) of a cell that hold a changed pixel — all of
    /// them with `changed = None` — and says how to re-pool them. `(x0, y0)` is the
    /// cell's top-left pixel.
    fn mark(
        &self,
        shape: &CellShape,
        (x0, y0): (usize, usize),
        ct: &mut CellTree,
        changed: Option<&PixelMask>,
    ) -> Repool {
        let (bnx, nb) = (shape.x.intervals[shape.base].len(), shape.base_nodes());
        let boff = shape.offsets[shape.base];
        let cw = shape.x_parent.len();
        // Most cells hold no changed pixel: a look at the mask's words says so, and their
        // trees are left untouched.
        if let Some(c) = changed
            && !(0..shape.y_parent.len()).any(|ly| crate::mask::any_in(c.row(y0 + ly), x0..x0 + cw))
        {
            return Repool::Nothing;
        }
        ct.dirty.clear();
        ct.dirty.resize(shape.total, false);
        let Some(c) = changed else {
            ct.dirty[boff..].fill(true);
            return Repool::Rows;
        };
        let mut k = 0;
        for (ly, &py) in shape.y_parent.iter().enumerate() {
            let nodes = &mut ct.dirty[boff + py as usize * bnx..];
            for x in crate::mask::bits_of(c.row(y0 + ly), x0..x0 + cw) {
                let px = shape.x_parent[x - x0] as usize;
                if !nodes[px] {
                    nodes[px] = true;
                    k += 1;
                }
            }
        }
        if k == 0 {
            Repool::Nothing
        } else if 2 * k >= nb {
            // Most nodes changed: stream the inputs row by row through the whole cell.
            ct.dirty[boff..].fill(true);
            Repool::Rows
        } else {
            Repool::Nodes
        }
    }

    /// Adds the samples and estimates of row `ly` of a cell to its base nodes (which
    /// [`Repool::Rows`] starts from zero) — in a `fresh` tree its motion and saliency too
    /// — and with single-pixel ECs evaluates them into `pix_ec` (the band's rows).
    fn pool_row(&self, cell: CellAt<'_>, ly: usize, work: &mut CellWork<'_>) {
        let CellAt {
            shape,
            origin: (x0, y0),
            fresh,
        } = cell;
        let (ct, pix_ec, cache) = (&mut *work.tree, &mut *work.pix_ec, &mut *work.cache);
        let w = self.b.width;
        let bnx = shape.x.intervals[shape.base].len();
        let row = (y0 + ly) * w + x0;
        let cw = shape.x_parent.len();
        let first = shape.offsets[shape.base] + shape.y_parent[ly] as usize * bnx;
        let r = row..row + cw;
        // Row slices zipped: no per-array bounds checks per pixel.
        let b = self.b;
        if ly + ROW_PREFETCH_AHEAD < shape.y_parent.len() {
            // The row that many below, a cache line at a time: the renderer has evicted
            // it, and rows a frame's width apart defeat the hardware's prefetching.
            let ahead = row + ROW_PREFETCH_AHEAD * w..row + ROW_PREFETCH_AHEAD * w + cw;
            prefetch_lines(&b.sum[ahead.clone()]);
            prefetch_lines(&b.sum_sq[ahead.clone()]);
            prefetch_lines(&b.count[ahead.clone()]);
            prefetch_lines(&b.accuracy[ahead]);
        }
        let nodes = &mut ct.agg[first..];
        let inputs = b.sum[r.clone()]
            .iter()
            .zip(&b.sum_sq[r.clone()])
            .zip(&b.count[r.clone()])
            .zip(&b.accuracy[r.clone()]);
        let px = |(((&sum, &sum_sq), &count), &accuracy)| Px {
            sum,
            sum_sq,
            count,
            accuracy,
        };
        if fresh {
            // One pass over all seven inputs.
            let fixed = &mut ct.fixed[first..];
            let more = b.motion[r.clone()]
                .iter()
                .zip(&b.importance[r.clone()])
                .zip(&self.sal[r]);
            for ((&p, i), ((&m, &imp), &sal)) in shape.x_parent.iter().zip(inputs).zip(more) {
                let important = if imp > 0.0 { 1.0 } else { 0.0 };
                add_fixed(&mut fixed[p as usize], m, important, sal);
                add_values(&mut nodes[p as usize], px(i));
            }
        } else {
            for (&p, i) in shape.x_parent.iter().zip(inputs) {
                add_values(&mut nodes[p as usize], px(i));
            }
        }
        if !self.leaf_beyond_cutoff {
            for lx in 0..cw {
                pix_ec[ly * w + x0 + lx] = self.pixel_ec(row + lx, cache);
            }
        }
    }

    /// Finishes a cell [`Ctx::mark`] found changed: re-pools its marked base nodes one by
    /// one (unless [`Repool::Rows`] pooled them already), evaluates them and their
    /// ancestors, carries the largest EC down and rewrites the pixels whose value may
    /// have changed. `out` and `pix_ec` are the band of rows holding the cell. Every
    /// node is pooled in the same order whatever changed, so an update gives exactly a
    /// full recomputation's result.
    fn finish(
        &self,
        cell: CellAt<'_>,
        repool: Repool,
        work: &mut CellWork<'_>,
        out: &mut [f32],
        down: &mut Vec<f32>,
    ) {
        let CellAt {
            shape,
            origin: (x0, y0),
            fresh,
        } = cell;
        let (ct, pix_ec, cache) = (&mut *work.tree, &mut *work.pix_ec, &mut *work.cache);
        let w = self.b.width;
        let base = shape.base;
        let (xs, ys) = (&shape.x.intervals[base], &shape.y.intervals[base]);
        let (bnx, nb) = (xs.len(), shape.base_nodes());
        let boff = shape.offsets[base];
        let cw = shape.x_parent.len();
        let leaf = !self.leaf_beyond_cutoff;
        if repool == Repool::Nodes {
            for (j, &(sy, lh)) in ys.iter().enumerate() {
                for (i, &(sx, lw)) in xs.iter().enumerate() {
                    let k = j * bnx + i;
                    if !ct.dirty[boff + k] {
                        continue;
                    }
                    let mut a = Agg::default();
                    for ly in sy as usize..(sy + lh) as usize {
                        let row = (y0 + ly) * w + x0;
                        for lx in sx as usize..(sx + lw) as usize {
                            self.add_pixel(&mut a, row + lx);
                            if leaf {
                                pix_ec[ly * w + x0 + lx] = self.pixel_ec(row + lx, cache);
                            }
                        }
                    }
                    ct.agg[boff + k] = a;
                }
            }
        }
        if fresh {
            // What stays the same all frame long, from what `pool_row` pooled of it.
            for (j, &(_, lh)) in ys.iter().enumerate() {
                for (i, &(_, lw)) in xs.iter().enumerate() {
                    let k = j * bnx + i;
                    let f = &ct.fixed[boff + k];
                    let c = self.node_const(f, lw, lh, cache);
                    ct.node[boff + k] = c;
                    ct.important[k] = if f.lanes[3] == f.lanes[2] {
                        Importance::All
                    } else if f.lanes[3] > 0.0 {
                        Importance::Some
                    } else {
                        Importance::None
                    };
                    ct.ec[boff + k] = self.node_ec_from(&ct.agg[boff + k], c);
                }
            }
        } else {
            for k in boff..boff + nb {
                if ct.dirty[k] {
                    ct.ec[k] = self.node_ec_from(&ct.agg[k], ct.node[k]);
                }
            }
        }
        // Upper levels, bottom-up: a node changes when one of its children did.
        for d in (0..base).rev() {
            let (xc, yc) = (&shape.x.children[d], &shape.y.children[d]);
            let (off, child_off) = (shape.offsets[d], shape.offsets[d + 1]);
            let child_nx = shape.x.intervals[d + 1].len();
            let (xs, ys) = (&shape.x.intervals[d], &shape.y.intervals[d]);
            // Level d lies before level d + 1.
            let (lower, upper) = ct.agg.split_at_mut(child_off);
            let (fixed, fixed_children) = ct.fixed.split_at_mut(child_off);
            for (j, &(fy, ny)) in yc.iter().enumerate() {
                for (i, &(fx, nx)) in xc.iter().enumerate() {
                    // (Everything changed in a fresh tree.)
                    let any = fresh
                        || (fy..fy + ny).any(|cy| {
                            let s = child_off + cy as usize * child_nx + fx as usize;
                            ct.dirty[s..s + nx as usize].contains(&true)
                        });
                    if !any {
                        continue;
                    }
                    let a = pool(upper, child_nx, (fx, nx), (fy, ny));
                    let k = off + j * xc.len() + i;
                    if fresh {
                        let f = pool(fixed_children, child_nx, (fx, nx), (fy, ny));
                        ct.node[k] = self.node_const(&f, xs[i].1, ys[j].1, cache);
                        fixed[k] = f;
                    }
                    ct.ec[k] = self.node_ec_from(&a, ct.node[k]);
                    lower[k] = a;
                    ct.dirty[k] = true;
                }
            }
        }
        // Top-down: each node takes the largest EC of itself and its ancestors.
        down.clear();
        down.extend_from_slice(&ct.ec);
        for d in 0..base {
            let (xc, yc) = (&shape.x.children[d], &shape.y.children[d]);
            let nx = shape.x.intervals[d].len();
            let (off, child_off) = (shape.offsets[d], shape.offsets[d + 1]);
            let child_nx = shape.x.intervals[d + 1].len();
            for (j, &(fy, ny)) in yc.iter().enumerate() {
                for (i, &(fx, cnx)) in xc.iter().enumerate() {
                    let here = down[off + j * nx + i];
                    for cy in fy..fy + ny {
                        let s = child_off + cy as usize * child_nx + fx as usize;
                        for c in &mut down[s..s + cnx as usize] {
                            if here > *c {
                                *c = here;
                            }
                        }
                    }
                }
            }
        }
        // The pixels: all of them after a re-pool by rows, else those of the base nodes
        // whose carried-down EC (or, with single-pixel ECs, own samples) changed.
        let floor = self.p.ec_floor as f32;
        let imp = self.b.importance;
        let down = &down[boff..boff + nb];
        // A node's EC where its pixel is important, and 0 below the floor.
        let shown = |e: f32, class: Importance, own: f32| match class {
            Importance::All if e >= floor => e,
            Importance::Some if e >= floor && own > 0.0 => e,
            _ => 0.0,
        };
        if repool == Repool::Rows {
            for (ly, &py) in shape.y_parent.iter().enumerate() {
                let row = ly * w + x0;
                let node_row = &down[py as usize * bnx..];
                let imp = &imp[(y0 + ly) * w + x0..][..cw];
                let o = &mut out[row..row + cw];
                // The importance streams in with the row: read it for every pixel.
                for ((o, &px), &own) in o.iter_mut().zip(&shape.x_parent).zip(imp) {
                    let e = node_row[px as usize];
                    *o = if (own > 0.0) & (e >= floor) { e } else { 0.0 };
                }
                if leaf {
                    let p = &pix_ec[row..row + cw];
                    for ((o, &p), &own) in o.iter_mut().zip(p).zip(imp) {
                        if own > 0.0 && p >= floor && p > *o {
                            *o = p;
                        }
                    }
                }
            }
        } else {
            for (j, &(sy, lh)) in ys.iter().enumerate() {
                for (i, &(sx, lw)) in xs.iter().enumerate() {
                    let k = j * bnx + i;
                    let e = down[k];
                    if e.to_bits() == ct.down[k].to_bits() && !(leaf && ct.dirty[boff + k]) {
                        continue;
                    }
                    let class = ct.important[k];
                    if !leaf && class != Importance::Some {
                        // The same value for every pixel: no importance to read.
                        let v = shown(e, class, 1.0);
                        for ly in sy as usize..(sy + lh) as usize {
                            let row = ly * w + x0 + sx as usize;
                            out[row..row + lw as usize].fill(v);
                        }
                        continue;
                    }
                    for ly in sy as usize..(sy + lh) as usize {
                        let row = ly * w + x0;
                        for lx in sx as usize..(sx + lw) as usize {
                            let own = imp[(y0 + ly) * w + x0 + lx];
                            let mut o = shown(e, class, own);
                            let p = if leaf { pix_ec[row + lx] } else { 0.0 };
                            if own > 0.0 && p >= floor && p > o {
                                o = p;
                            }
                            out[row + lx] = o;
                        }
                    }
                }
            }
        }
        ct.down.copy_from_slice(down);
    }

    /// EC of pixel `i` as a 1×1 node.
    fn pixel_ec(&self, i: usize, cache: &mut CsfCache) -> f32 {
        let (mut a, mut f) = (Agg::default(), Fixed::default());
        self.add_pixel(&mut a, i);
        add_fixed(&mut f, self.b.motion[i], 0.0, self.sal[i]);
        self.node_ec_from(&a, self.node_const(&f, 1, 1, cache))
    }
}

/// How many rows ahead a re-pool by rows asks for a cell's inputs to be fetched.
const ROW_PREFETCH_AHEAD: usize = 2;

/// Number of entries of the per-thread CSF memo (direct-mapped).
const CSF_CACHE_SIZE: usize = 64;

/// Remembers recent CSF values: neighbouring nodes often share ρ (their size) and v_R
/// (every still region has v_R = v_min exactly), and the CSF costs a log and an exp.
struct CsfCache {
    entries: [(u64, u64, f64); CSF_CACHE_SIZE],
}

impl CsfCache {
    fn new() -> Self {
        Self {
            entries: [(u64::MAX, u64::MAX, 0.0); CSF_CACHE_SIZE],
        }
    }

    #[inline]
    fn get(&mut self, csf: &Csf, rho: f64, v_r: f64) -> f64 {
        let (kr, kv) = (rho.to_bits(), v_r.to_bits());
        let slot = ((kr ^ kv.rotate_left(17)).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 58) as usize;
        let e = &mut self.entries[slot % CSF_CACHE_SIZE];
        if e.0 != kr || e.1 != kv {
            *e = (kr, kv, csf.sensitivity(rho, v_r));
        }
        e.2
    }
}

/// Per-thread working memory of the EC map.
struct Scratch {
    /// The quadtrees of a band's cells, when the map keeps none.
    cells: Vec<CellTree>,
    /// How each cell of the band is re-pooled.
    repool: Vec<Repool>,
    /// Per node of the cell being finished: the largest EC of itself and its ancestors.
    down: Vec<f32>,
    cache: CsfCache,
}

/// How a cell's base nodes are re-pooled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Repool {
    /// None changed.
    Nothing,
    /// Node by node, the changed ones.
    Nodes,
    /// All of them, the band's inputs streamed row by row.
    Rows,
}

/// The quadtrees of the last map computed, kept so that an update re-evaluates only the
/// nodes whose pixels changed.
#[derive(Clone, Default)]
struct Tree {
    /// What the trees were built for: width, height, cell size in pixels, and whether
    /// single pixels lie beyond the frequency cut-off.
    key: (usize, usize, usize, bool),
    /// Per band of cells (one cell high), left to right; empty when the map was computed
    /// without keeping them.
    bands: Vec<Band>,
    /// The frame's highest importance.
    highest: f64,
    /// ρ of each node size (see [`Ctx`]).
    rho: Vec<f64>,
    /// The quadtree shape of each cell size.
    shapes: std::collections::HashMap<(usize, usize), CellShape>,
}

impl std::fmt::Debug for Tree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tree")
            .field("bands", &self.bands.len())
            .finish_non_exhaustive()
    }
}

#[derive(Clone, Default)]
struct Band {
    cells: Vec<CellTree>,
    /// Single-pixel ECs of the band's rows (empty when single pixels lie beyond the
    /// frequency cut-off).
    pix_ec: Vec<f32>,
}

/// One cell's quadtree.
#[derive(Clone, Default)]
struct CellTree {
    /// Pooled statistics of every node of depths `0..=base` (see [`CellShape`]).
    agg: Vec<Agg>,
    /// EC of every node.
    ec: Vec<f32>,
    /// Per base node, the largest EC of itself and its ancestors: what its pixels show.
    down: Vec<f32>,
    /// Per node, whether the update in progress changed it (working memory).
    dirty: Vec<bool>,
    /// Per node, [`Ctx::node_const`]: the same all frame long.
    node: Vec<NodeConst>,
    /// Per node, what stays the same all frame long, pooled (working memory of a fresh
    /// tree, from which `node` is found).
    fixed: Vec<Fixed>,
    /// Per base node, which of its pixels are important.
    important: Vec<Importance>,
}

/// Which pixels of a base node have an importance above 0 (the others show no EC).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
enum Importance {
    /// None of them.
    #[default]
    None,
    /// Some of them.
    Some,
    /// All of them.
    All,
}

impl CellTree {
    /// Sizes the tree for `shape`. A full recomputation overwrites every entry.
    fn reset(&mut self, shape: &CellShape) {
        self.agg.resize(shape.total, Agg::default());
        self.dirty.resize(shape.total, false);
        self.node.resize(shape.total, NodeConst::default());
        self.fixed.resize(shape.total, Fixed::default());
        self.important.resize(shape.base_nodes(), Importance::None);
        self.ec.resize(shape.total, 0.0);
        self.down.resize(shape.base_nodes(), 0.0);
    }
}

/// Computes the EC map of a frame. Runs in parallel over bands of cells; the result does
/// not depend on the thread count.
pub fn ec_map(
    buffers: &FrameBuffers,
    viewing: Viewing,
    params: &EcParams,
) -> Result<EcMap, PerceptionError> {
    let mut map = EcMap::new();
    ec_map_into(buffers, viewing, params, &mut map)?;
    Ok(map)
}

/// [`ec_map`] writing into `map`, reusing its buffers (the progressive renderer computes
/// a map after every refinement round).
pub fn ec_map_into(
    buffers: &FrameBuffers,
    viewing: Viewing,
    params: &EcParams,
    map: &mut EcMap,
) -> Result<(), PerceptionError> {
    compute(buffers, viewing, params, map, None, false)
}

/// Updates `map` — an earlier result of [`ec_map_into`] or of this function for the same
/// frame, with the same importance, motion, viewing and parameters — after the samples or
/// error estimates of the pixels in `changed` changed. The result equals a full
/// recomputation. The first update after [`ec_map_into`] — or of a map of another size,
/// such as a new one — computes the map in full and keeps its quadtrees (with what is
/// constant within the frame: each node's CSF, the highest importance); later ones
/// re-pool only the nodes holding a changed pixel and their ancestors.
pub fn ec_map_update(
    buffers: &FrameBuffers,
    viewing: Viewing,
    params: &EcParams,
    map: &mut EcMap,
    changed: &PixelMask,
) -> Result<(), PerceptionError> {
    let same_frame = map.width == buffers.width
        && map.height == buffers.height
        && map.ec.len() == buffers.width * buffers.height
        && changed.width() == buffers.width
        && changed.height() == buffers.height;
    compute(
        buffers,
        viewing,
        params,
        map,
        same_frame.then_some(changed),
        true,
    )
}

/// The map, re-pooling only the nodes of `changed` pixels where the map holds the same
/// frame's trees, else in full; `keep`: the trees are kept for later updates.
fn compute(
    buffers: &FrameBuffers,
    viewing: Viewing,
    params: &EcParams,
    map: &mut EcMap,
    changed: Option<&PixelMask>,
    keep: bool,
) -> Result<(), PerceptionError> {
    buffers.check()?;
    params.check(&viewing)?;
    let (w, h) = (buffers.width, buffers.height);
    map.width = w;
    map.height = h;
    map.ec.resize(w * h, 0.0);
    map.saliency.resize(w * h, 0.0);
    if w == 0 || h == 0 {
        return Ok(());
    }
    let ppd = viewing.ppd;
    let half_cell = ((params.cell_deg * 0.5 * ppd).round() as usize).max(1);
    let cell = ((params.cell_deg * ppd).round() as usize).max(1);
    // A 1×1 node has rad² = 1/4, so ρ = 2·ppd.
    let leaf_beyond_cutoff = 2.0 * ppd > params.max_cpd;
    let key = (w, h, cell, leaf_beyond_cutoff);
    // An update needs the trees of the same frame's last map; without them everything
    // is recomputed, and kept for the next update. A full computation keeps none: each
    // cell's tree then lives in per-thread memory, in cache, which halves its cost.
    let changed = changed.filter(|_| map.tree.key == key && !map.tree.bands.is_empty());
    if changed.is_none() {
        // An update keeps the saliency: importance does not change within a frame.
        let (imp, shape) = (buffers.importance, params.saliency);
        shaped_saliency_into(imp, w, h, half_cell, shape, &mut map.saliency);
        map.tree.key = key;
        map.tree.bands.clear();
        if keep {
            map.tree.bands.resize_with(h.div_ceil(cell), Band::default);
        }
    }
    if changed.is_none() {
        // What stays the same all frame long: the highest importance, the frequency of
        // every node size and the quadtree shapes of the cells (square except along the
        // right and bottom edges).
        let t = &mut map.tree;
        t.highest = buffers.importance.iter().copied().fold(0.0f32, f32::max) as f64;
        t.rho = (0..=cell)
            .flat_map(|w| (0..=cell).map(move |h| ppd / (((w * w + h * h) as f64) / 8.0).sqrt()))
            .collect();
        t.shapes = [cell, w % cell]
            .into_iter()
            .filter(|&cw| cw > 0)
            .flat_map(|cw| {
                [cell, h % cell]
                    .into_iter()
                    .filter(|&ch| ch > 0)
                    .map(move |ch| ((cw.min(w), ch.min(h)), CellShape::new(cw.min(w), ch.min(h))))
            })
            .collect();
    }
    let ctx = Ctx {
        b: buffers,
        sal: &map.saliency,
        p: params,
        s_max: params.tracking.s_max(map.tree.highest),
        leaf_beyond_cutoff,
        deg_s_per_px_frame: params.fps / ppd,
        cell: cell as u32,
        rho: &map.tree.rho,
    };
    let shapes = &map.tree.shapes;
    let cells_x = w.div_ceil(cell);
    // Without kept trees, the bands' cells use per-thread trees.
    let mut unkept: Vec<Band> = Vec::new();
    if !keep {
        unkept.resize_with(h.div_ceil(cell), Band::default);
    }
    let bands = if keep {
        &mut map.tree.bands
    } else {
        &mut unkept
    };
    map.ec
        .par_chunks_mut(cell * w)
        .zip(bands.par_iter_mut())
        .enumerate()
        .for_each_init(
            || Scratch {
                cells: Vec::new(),
                repool: Vec::new(),
                down: Vec::new(),
                cache: CsfCache::new(),
            },
            |sc, (b, (out, band))| {
                let y0 = b * cell;
                let ch = cell.min(h - y0);
                let shape = |cx: usize| &shapes[&(cell.min(w - cx * cell), ch)];
                if changed.is_none() {
                    band.cells
                        .resize_with(if keep { cells_x } else { 0 }, CellTree::default);
                    band.pix_ec.clear();
                    if !leaf_beyond_cutoff {
                        band.pix_ec.resize(w * ch, 0.0);
                    }
                }
                let Scratch {
                    cells,
                    repool,
                    down,
                    cache,
                } = sc;
                let cells = if keep {
                    &mut band.cells
                } else {
                    cells.resize_with(cells_x, CellTree::default);
                    cells
                };
                repool.clear();
                for (cx, ct) in cells.iter_mut().enumerate() {
                    if changed.is_none() {
                        ct.reset(shape(cx));
                    }
                    repool.push(ctx.mark(shape(cx), (cx * cell, y0), ct, changed));
                }
                // Cells re-pooled by rows: the band's inputs streamed row by row, across
                // the cells.
                let fresh = changed.is_none();
                for (ct, (cx, r)) in cells.iter_mut().zip(repool.iter().enumerate()) {
                    if *r == Repool::Rows {
                        let s = shape(cx);
                        ct.agg[s.offsets[s.base]..].fill(Agg::default());
                        if fresh {
                            ct.fixed[s.offsets[s.base]..].fill(Fixed::default());
                        }
                    }
                }
                let at = |cx: usize| CellAt {
                    shape: shape(cx),
                    origin: (cx * cell, y0),
                    fresh,
                };
                for ly in 0..ch {
                    for (ct, (cx, r)) in cells.iter_mut().zip(repool.iter().enumerate()) {
                        if *r == Repool::Rows {
                            let mut work = CellWork {
                                tree: ct,
                                pix_ec: &mut band.pix_ec,
                                cache: &mut *cache,
                            };
                            ctx.pool_row(at(cx), ly, &mut work);
                        }
                    }
                }
                for (ct, (cx, &r)) in cells.iter_mut().zip(repool.iter().enumerate()) {
                    if r != Repool::Nothing {
                        let mut work = CellWork {
                            tree: ct,
                            pix_ec: &mut band.pix_ec,
                            cache: &mut *cache,
                        };
                        ctx.finish(at(cx), r, &mut work, out, down);
                    }
                }
            },
        );
    Ok(())
}
