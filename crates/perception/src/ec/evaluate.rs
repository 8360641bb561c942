//! Evaluating a cell's quadtree: pooling its pixels (row by row or node by node), each
//! node's EC, the largest carried down to the pixels.

use super::quadtree::*;
use super::*;

/// One cell of a band at work: its quadtree's shape, its top-left pixel, and whether its
/// tree is pooled afresh (motion and saliency too: the frame's first map).
#[derive(Clone, Copy)]
pub(super) struct CellAt<'a> {
    pub(super) shape: &'a CellShape,
    pub(super) origin: (usize, usize),
    pub(super) fresh: bool,
}

/// What working on a cell writes: its tree, the band's single-pixel ECs, and the
/// thread's CSF memo.
pub(super) struct CellWork<'a> {
    pub(super) tree: &'a mut CellTree,
    pub(super) pix_ec: &'a mut [f32],
    pub(super) cache: &'a mut CsfCache,
}

pub(super) struct Ctx<'a> {
    pub(super) b: &'a FrameBuffers<'a>,
    pub(super) sal: &'a [f32],
    pub(super) p: &'a EcParams,
    pub(super) s_max: f64,
    pub(super) leaf_beyond_cutoff: bool,
    /// Image velocity in deg/s of one pixel per frame: fps / ppd.
    pub(super) deg_s_per_px_frame: f64,
    /// Cell size in pixels.
    pub(super) cell: u32,
    /// ρ = ppd / √((w² + h²) / 8) for node sizes w, h ≤ cell, at `w · (cell + 1) + h`.
    pub(super) rho: &'a [f64],
}

/// One pixel's inputs to the EC map that change as samples are added.
pub(super) struct Px {
    pub(super) sum: [f32; 3],
    pub(super) sum_sq: [f32; 3],
    pub(super) count: u32,
    pub(super) accuracy: Accuracy,
}

/// Adds one pixel's motion and saliency to a node's pooled statistics, and `important`
/// (1 for a pixel of importance above 0, else 0) to its count of such pixels.
#[inline(always)]
pub(super) fn add_fixed(f: &mut Fixed, motion: [f32; 2], important: f32, sal: f32) {
    f.motion[0] += motion[0];
    f.motion[1] += motion[1];
    f.pixels += 1.0;
    f.important += important;
    if sal > f.sal {
        f.sal = sal;
    }
}

/// Adds one pixel's samples and error estimate to a node's pooled statistics.
#[inline(always)]
pub(super) fn add_values(a: &mut Agg, p: Px) {
    let err = match p.accuracy {
        Accuracy::Exact => return,
        Accuracy::Estimated(e) => e,
        Accuracy::Unknown => UNKNOWN_RELATIVE_ERROR as f32,
    };
    a.estimated += 1.0;
    a.error_sum += err;
    if p.count == 0 {
        // Most pixels of a first-order frame: nothing to pool but the estimate.
        return;
    }
    let (s, q) = (p.sum, p.sum_sq);
    for (a, v) in a.sum.iter_mut().zip(s) {
        *a += v;
    }
    a.count += p.count as f32;
    for (a, v) in a.sum_sq.iter_mut().zip(q) {
        *a += v;
    }
}

impl Ctx<'_> {
    /// Adds pixel `i`'s samples and estimate to `a`.
    #[inline(always)]
    pub(super) fn add_pixel(&self, a: &mut Agg, i: usize) {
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
    pub(super) fn relative_error(&self, a: &Agg) -> f64 {
        let n = a.count as f64;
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
            a.error_sum as f64 / a.estimated as f64
        }
    }

    /// The part of a node's EC that stays the same within a frame, since it depends only
    /// on the node's size, mean motion and saliency (see [`NodeConst`]).
    pub(super) fn node_const(&self, f: &Fixed, w: u32, h: u32, cache: &mut CsfCache) -> NodeConst {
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
        let inv_px = 1.0 / f.pixels as f64;
        let (mx, my) = (f.motion[0] as f64 * inv_px, f.motion[1] as f64 * inv_px);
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
    pub(super) fn node_ec_from(&self, a: &Agg, c: NodeConst) -> f32 {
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
    pub(super) fn mark(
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
    pub(super) fn pool_row(&self, cell: CellAt<'_>, ly: usize, work: &mut CellWork<'_>) {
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
    pub(super) fn finish(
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
                    ct.important[k] = if f.important == f.pixels {
                        Importance::All
                    } else if f.important > 0.0 {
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
    pub(super) fn pixel_ec(&self, i: usize, cache: &mut CsfCache) -> f32 {
        let (mut a, mut f) = (Agg::default(), Fixed::default());
        self.add_pixel(&mut a, i);
        add_fixed(&mut f, self.b.motion[i], 0.0, self.sal[i]);
        self.node_ec_from(&a, self.node_const(&f, 1, 1, cache))
    }
}

/// Number of entries of the per-thread CSF memo (direct-mapped).
pub(super) const CSF_CACHE_SIZE: usize = 64;

/// Remembers recent CSF values: neighbouring nodes often share ρ (their size) and v_R
/// (every still region has v_R = v_min exactly), and the CSF costs a log and an exp.
pub(super) struct CsfCache {
    pub(super) entries: [(u64, u64, f64); CSF_CACHE_SIZE],
}

impl CsfCache {
    pub(super) fn new() -> Self {
        Self {
            entries: [(u64::MAX, u64::MAX, 0.0); CSF_CACHE_SIZE],
        }
    }

    #[inline]
    pub(super) fn get(&mut self, csf: &Csf, rho: f64, v_r: f64) -> f64 {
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
pub(super) struct Scratch {
    /// The quadtrees of a band's cells, when the map keeps none.
    pub(super) cells: Vec<CellTree>,
    /// How each cell of the band is re-pooled.
    pub(super) repool: Vec<Repool>,
    /// Per node of the cell being finished: the largest EC of itself and its ancestors.
    pub(super) down: Vec<f32>,
    pub(super) cache: CsfCache,
}

/// How a cell's base nodes are re-pooled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Repool {
    /// None changed.
    Nothing,
    /// Node by node, the changed ones.
    Nodes,
    /// All of them, the band's inputs streamed row by row.
    Rows,
}
