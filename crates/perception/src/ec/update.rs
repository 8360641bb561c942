//! Computing a map in full or updating it after samples were added: bands of cells in
//! parallel, only the nodes holding a changed pixel re-pooled.

use rayon::prelude::*;

use super::evaluate::*;
use super::quadtree::*;
use super::saliency::*;
use super::*;

/// The map, re-pooling only the nodes of `changed` pixels where the map holds the same
/// frame's trees, else in full; `keep`: the trees are kept for later updates.
pub(super) fn compute(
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
