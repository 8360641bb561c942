//! The quadtrees of the EC map: node statistics pooled from children, the split
//! structure of a cell, and the trees kept between updates.

/// Pooled statistics of a quadtree node that change as samples are added, in f32. The
/// quadtree sums pairwise (four children at a time), so f32 rounding grows only with the
/// tree's depth, far below the precision of the f32 per-pixel input sums. (What stays
/// the same all frame long is pooled once, in [`Fixed`].)
#[derive(Clone, Copy, Default)]
pub(super) struct Agg {
    /// Σr, Σg, Σb.
    pub(super) sum: [f32; 3],
    /// Samples.
    pub(super) count: f32,
    /// Σr², Σg², Σb².
    pub(super) sum_sq: [f32; 3],
    /// Σ of the pixels' own relative errors.
    pub(super) error_sum: f32,
    /// Pixels with an error estimate.
    pub(super) estimated: f32,
}

/// Pooled statistics of a quadtree node that stay the same within a frame.
#[derive(Clone, Copy, Default)]
pub(super) struct Fixed {
    /// Σ motion, x and y, pixels per frame.
    pub(super) motion: [f32; 2],
    /// Pixels.
    pub(super) pixels: f32,
    /// Pixels of importance above 0.
    pub(super) important: f32,
    /// Largest saliency.
    pub(super) sal: f32,
}

/// Node statistics pooled from children.
pub(super) trait Pooled: Copy + Default {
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
        self.count += o.count;
        self.error_sum += o.error_sum;
        self.estimated += o.estimated;
    }
}

impl Pooled for Fixed {
    #[inline(always)]
    fn merge(&mut self, o: &Fixed) {
        self.motion[0] += o.motion[0];
        self.motion[1] += o.motion[1];
        self.pixels += o.pixels;
        self.important += o.important;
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
pub(super) struct NodeConst {
    pub(super) csf: f32,
    pub(super) sal: f32,
}

/// Pools the children `(first, count)` in x and y of a node from the next level's
/// row-major node array (`nx` nodes a row).
#[inline(always)]
pub(super) fn pool<T: Pooled>(
    children: &[T],
    nx: usize,
    (fx, cx): (u32, u32),
    (fy, cy): (u32, u32),
) -> T {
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
pub(super) struct Axis {
    /// (start, length) of each interval, per depth.
    pub(super) intervals: Vec<Vec<(u32, u32)>>,
    /// For depth d < last: (first child, child count) at depth d + 1.
    pub(super) children: Vec<Vec<(u32, u32)>>,
}

impl Axis {
    pub(super) fn new(len: usize, depths: usize) -> Self {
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
    pub(super) fn depths(len: usize) -> usize {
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
pub(super) struct CellShape {
    pub(super) x: Axis,
    pub(super) y: Axis,
    /// Depth of the base level.
    pub(super) base: usize,
    /// Offset of each stored depth's nodes in the flat node arrays.
    pub(super) offsets: Vec<usize>,
    /// Nodes of depths `0..=base`.
    pub(super) total: usize,
    /// Base-level x-interval of each column of the cell.
    pub(super) x_parent: Vec<u32>,
    /// Base-level y-interval of each row of the cell.
    pub(super) y_parent: Vec<u32>,
}

impl CellShape {
    pub(super) fn new(w: usize, h: usize) -> Self {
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

    pub(super) fn base_nodes(&self) -> usize {
        self.x.intervals[self.base].len() * self.y.intervals[self.base].len()
    }
}

/// The quadtrees of the last map computed, kept so that an update re-evaluates only the
/// nodes whose pixels changed.
#[derive(Clone, Default)]
pub(super) struct Tree {
    /// What the trees were built for: width, height, cell size in pixels, and whether
    /// single pixels lie beyond the frequency cut-off.
    pub(super) key: (usize, usize, usize, bool),
    /// Per band of cells (one cell high), left to right; empty when the map was computed
    /// without keeping them.
    pub(super) bands: Vec<Band>,
    /// The frame's highest importance.
    pub(super) highest: f64,
    /// ρ of each node size (see [`Ctx`]).
    pub(super) rho: Vec<f64>,
    /// The quadtree shape of each cell size.
    pub(super) shapes: std::collections::HashMap<(usize, usize), CellShape>,
}

impl std::fmt::Debug for Tree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tree")
            .field("bands", &self.bands.len())
            .finish_non_exhaustive()
    }
}

#[derive(Clone, Default)]
pub(super) struct Band {
    pub(super) cells: Vec<CellTree>,
    /// Single-pixel ECs of the band's rows (empty when single pixels lie beyond the
    /// frequency cut-off).
    pub(super) pix_ec: Vec<f32>,
}

/// One cell's quadtree.
#[derive(Clone, Default)]
pub(super) struct CellTree {
    /// Pooled statistics of every node of depths `0..=base` (see [`CellShape`]).
    pub(super) agg: Vec<Agg>,
    /// EC of every node.
    pub(super) ec: Vec<f32>,
    /// Per base node, the largest EC of itself and its ancestors: what its pixels show.
    pub(super) down: Vec<f32>,
    /// Per node, whether the update in progress changed it (working memory).
    pub(super) dirty: Vec<bool>,
    /// Per node, [`Ctx::node_const`]: the same all frame long.
    pub(super) node: Vec<NodeConst>,
    /// Per node, what stays the same all frame long, pooled (working memory of a fresh
    /// tree, from which `node` is found).
    pub(super) fixed: Vec<Fixed>,
    /// Per base node, which of its pixels are important.
    pub(super) important: Vec<Importance>,
}

/// Which pixels of a base node have an importance above 0 (the others show no EC).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) enum Importance {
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
    pub(super) fn reset(&mut self, shape: &CellShape) {
        self.agg.resize(shape.total, Agg::default());
        self.dirty.resize(shape.total, false);
        self.node.resize(shape.total, NodeConst::default());
        self.fixed.resize(shape.total, Fixed::default());
        self.important.resize(shape.base_nodes(), Importance::None);
        self.ec.resize(shape.total, 0.0);
        self.down.resize(shape.base_nodes(), 0.0);
    }
}
