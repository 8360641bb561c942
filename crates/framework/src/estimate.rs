//! Per-pixel sample accumulation and the relative error estimate (SPEC §3).

use attend_perception::ec::{LUMINANCE_FLOOR, LUMINANCE_WEIGHTS, luminance};
use attend_perception::{Accuracy, PixelMask};

use crate::maps::Maps;
use crate::renderer::NO_OBJECT;

/// How many same-object sampled neighbours pool into the estimate of a pixel with at
/// most one sample (SPEC §3, ranimove).
pub const NEIGHBOURS: usize = 5;
/// Half width of the neighbour window (7×7, SPEC §3).
pub const NEIGHBOUR_RADIUS: i32 = 3;

/// Rows per parallel task when adding a batch of samples.
const BATCH_BAND_ROWS: usize = 8;

/// The sums of a pixel with sample `c` added. (By value: the sums then stay in
/// registers for the estimate that follows, where reading back what was just stored
/// channel by channel stalls on store forwarding.)
#[inline(always)]
fn added(sum: [f32; 3], sum_sq: [f32; 3], count: u32, c: [f32; 3]) -> ([f32; 3], [f32; 3], u32) {
    (
        [sum[0] + c[0], sum[1] + c[1], sum[2] + c[2]],
        [
            sum_sq[0] + c[0] * c[0],
            sum_sq[1] + c[1] * c[1],
            sum_sq[2] + c[2] * c[2],
        ],
        count + 1,
    )
}

/// What [`Samples::add_noted`] notes of each pixel it adds to.
#[derive(Debug)]
struct Note<'a> {
    /// The background pixels (exact once sampled): [`Maps::background`]. (Bits, read
    /// for every sample added, where the object map would cost a cache miss each.)
    background: &'a PixelMask,
    /// The pixels that took a refinement sample this frame.
    refined: &'a mut PixelMask,
    /// Per pixel: the relative error, updated where it rests on the pixel's own samples.
    accuracy: &'a mut [Accuracy],
    /// What changed since the last evaluation (to be spread to neighbours with
    /// [`Changes::spread`]).
    changes: &'a mut Changes,
}

/// Several samples of one pixel, summed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Run {
    /// The pixel.
    pub pixel: usize,
    /// How many samples.
    pub samples: u32,
    /// Their Σc.
    pub sum: [f32; 3],
    /// Their Σc² per channel.
    pub sum_sq: [f32; 3],
}

/// A pixel's estimate carried over from the previous frame by image-based reuse, worth
/// `weight` samples of this frame (0: none).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Prior {
    /// The previous frame's mean colour at the pixel's previous position.
    pub color: [f32; 3],
    /// How many of this frame's samples it is worth.
    pub weight: f32,
}

/// Running sums of each pixel's samples, and what image-based reuse carried over.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Samples {
    /// Σc per pixel.
    pub sum: Vec<[f32; 3]>,
    /// Σc² per pixel and channel.
    pub sum_sq: Vec<[f32; 3]>,
    /// Samples per pixel in the sums (also the index of the pixel's next sample).
    pub count: Vec<u32>,
    /// Per pixel, the estimate reused from the previous frame (weight 0: none).
    pub prior: Vec<Prior>,
}

impl Samples {
    /// Empty sums for `n` pixels.
    pub fn new(n: usize) -> Self {
        Self {
            sum: vec![[0.0; 3]; n],
            sum_sq: vec![[0.0; 3]; n],
            count: vec![0; n],
            prior: vec![Prior::default(); n],
        }
    }

    /// How many samples pixel `i`'s estimate is worth: its own and its prior's weight.
    pub fn worth(&self, i: usize) -> f32 {
        self.count[i] as f32 + self.prior[i].weight
    }

    /// Replaces pixel `i`'s estimate by one reused from the previous frame (SPEC §4):
    /// with `as_sample`, the paper's way — the old colour becomes the pixel's one sample;
    /// else it becomes the pixel's prior, worth `weight` samples, and the pixel's own
    /// samples are dropped.
    pub fn reuse(&mut self, i: usize, color: [f32; 3], weight: f32, as_sample: bool) {
        self.sum[i] = [0.0; 3];
        self.sum_sq[i] = [0.0; 3];
        self.count[i] = 0;
        self.prior[i] = Prior::default();
        if as_sample {
            self.add(i, color);
        } else {
            self.prior[i] = Prior { color, weight };
        }
    }

    /// Whether pixel `i` has an estimate: a sample or a prior.
    pub fn is_sampled(&self, i: usize) -> bool {
        self.count[i] > 0 || self.prior[i].weight > 0.0
    }

    /// Adds one sample to pixel `i`.
    pub fn add(&mut self, i: usize, c: [f32; 3]) {
        (self.sum[i], self.sum_sq[i], self.count[i]) =
            added(self.sum[i], self.sum_sq[i], self.count[i], c);
    }

    /// Adds a batch of samples — (pixel, colour), each pixel at most once — in parallel
    /// over bands of rows, `width` pixels a row. The result does not depend on the
    /// batch's order or the thread count. ([`PixelErrors::add`] also keeps the error
    /// estimates up to date.)
    ///
    /// `in_pixel_order`: the caller knows that the batch is sorted by pixel (as the lists
    /// of the scheduler's `top_pixels` are); else it is sorted here first. (Checking
    /// costs more than it seems: a batch just shaded lies in the other threads' caches.)
    pub fn add_batch(
        &mut self,
        width: usize,
        batch: &mut [(usize, [f32; 3])],
        in_pixel_order: bool,
    ) {
        self.add_noted(width, batch, in_pixel_order, None);
    }

    /// [`Samples::add_batch`], with `note` also re-estimating each pixel's error from its
    /// own samples where it has two or more, in the same pass (while the pixel's sums are
    /// in cache), and marking it refined and changed (see [`Changes`]).
    fn add_noted(
        &mut self,
        width: usize,
        batch: &mut [(usize, [f32; 3])],
        in_pixel_order: bool,
        note: Option<Note<'_>>,
    ) {
        use rayon::prelude::*;
        if batch.is_empty() {
            return;
        }
        if !in_pixel_order {
            batch.sort_unstable_by_key(|p| p.0);
        }
        debug_assert!(batch.is_sorted_by_key(|p| p.0), "a batch in pixel order");
        let bp = BATCH_BAND_ROWS * width.max(1);
        let batch = &*batch;
        // Each band finds its samples in the batch by binary search, in the parallel
        // pass (each probe misses the caches: the batch was just shaded).
        let mine = |b: usize| {
            let at = |p: usize| batch.partition_point(|&(i, _)| i < p);
            &batch[at(b * bp)..at((b + 1) * bp)]
        };
        let sums = self
            .sum
            .par_chunks_mut(bp)
            .zip(self.sum_sq.par_chunks_mut(bp))
            .zip(self.count.par_chunks_mut(bp))
            .enumerate();
        let Some(note) = note else {
            sums.for_each(|(b, ((sum, sq), count))| {
                for &(i, c) in mine(b) {
                    let j = i - b * bp;
                    (sum[j], sq[j], count[j]) = added(sum[j], sq[j], count[j], c);
                }
            });
            return;
        };
        let words = note.changes.few.words_per_row();
        let band_words = BATCH_BAND_ROWS * words;
        let masks = note
            .refined
            .words_mut()
            .par_chunks_mut(band_words)
            .zip(note.changes.changed.words_mut().par_chunks_mut(band_words))
            .zip(note.changes.few.words_mut().par_chunks_mut(band_words))
            .zip(note.background.words().par_chunks(band_words));
        sums.zip(note.accuracy.par_chunks_mut(bp))
            .zip(masks)
            .for_each(
                |(((b, ((sum, sq), count)), accuracy), (((refined, changed), few), background))| {
                    // The batch is in pixel order: the row is followed, not divided out.
                    let (mut row, mut row_start) = (0, 0);
                    let mine = mine(b);
                    for &(i, c) in mine {
                        let j = i - b * bp;
                        let (s, q, n) = added(sum[j], sq[j], count[j], c);
                        (sum[j], sq[j], count[j]) = (s, q, n);
                        while j >= row_start + width {
                            row += 1;
                            row_start += width;
                        }
                        let x = j - row_start;
                        let (word, bit) = (row * words + x / 64, 1u64 << (x % 64));
                        if let Some(a) = own_estimate(background[word] & bit != 0, &s, &q, n) {
                            accuracy[j] = a;
                        }
                        refined[word] |= bit;
                        changed[word] |= bit;
                        if count[j] == 2 {
                            few[word] &= !bit;
                        }
                    }
                },
            );
    }

    /// Adds runs of samples — (pixel, samples, Σc, Σc²), each pixel at most once, in pixel
    /// order — in parallel over bands of rows, `width` pixels a row.
    pub fn add_runs(&mut self, width: usize, runs: &[Run]) {
        use rayon::prelude::*;
        debug_assert!(runs.is_sorted_by_key(|r| r.pixel), "runs in pixel order");
        let bp = BATCH_BAND_ROWS * width.max(1);
        self.sum
            .par_chunks_mut(bp)
            .zip(self.sum_sq.par_chunks_mut(bp))
            .zip(self.count.par_chunks_mut(bp))
            .enumerate()
            .for_each(|(b, ((sum, sq), count))| {
                let at = |p: usize| runs.partition_point(|r| r.pixel < p);
                for r in &runs[at(b * bp)..at((b + 1) * bp)] {
                    let j = r.pixel - b * bp;
                    for c in 0..3 {
                        sum[j][c] += r.sum[c];
                        sq[j][c] += r.sum_sq[c];
                    }
                    count[j] += r.samples;
                }
            });
    }

    /// Mean colour of pixel `i`, its prior weighted in (black without either).
    pub fn mean(&self, i: usize) -> [f32; 3] {
        let p = self.prior[i];
        let n = self.count[i] as f32 + p.weight;
        if n <= 0.0 {
            return [0.0; 3];
        }
        std::array::from_fn(|c| (self.sum[i][c] + p.weight * p.color[c]) / n)
    }
}

/// Relative error of every pixel (SPEC §3):
/// * background pixels are exact after one sample;
/// * n ≥ 2: standard error of the mean over mean luminance (largest channel variance);
/// * n ≤ 1: relative standard deviation of up to [`NEIGHBOURS`] nearest sampled pixels on
///   the same object within the 7×7 window, divided by √max(n, 1); too few → unknown.
///
/// A pixel whose only sample was reused from the previous frame (`reused[i]`) keeps the
/// degraded error IBR gave it.
pub fn relative_errors(s: &Samples, maps: &Maps, reused: &[Option<f32>], out: &mut Vec<Accuracy>) {
    out.clear();
    out.resize(maps.width * maps.height, Accuracy::Unknown);
    estimate_rows(s, maps, reused, out, None);
}

/// The relative error of every pixel of a frame (SPEC §3), kept up to date as samples
/// are added: [`PixelErrors::add`] re-estimates the pixels that took samples as it adds
/// them, and notes which neighbours' pooled estimates they touch; [`PixelErrors::update`]
/// re-estimates those. What it holds after an update equals [`relative_errors`] of the
/// same samples (the test oracle).
#[derive(Clone, Debug)]
pub struct PixelErrors {
    accuracy: Vec<Accuracy>,
    /// Whether `accuracy`, with what `changes` notes, describes the samples (else the
    /// next update estimates every pixel).
    current: bool,
    /// What the samples added since the last update change.
    changes: Changes,
    /// The pixels the last update re-estimated, unless it estimated all of them.
    updated: Option<PixelMask>,
    /// Per pixel whose one sample was reused, the degraded error it keeps.
    reused: Vec<Option<f32>>,
    background: PixelMask,
}

/// What the last [`PixelErrors::update`] changed.
#[derive(Clone, Copy, Debug)]
pub enum Updated<'a> {
    /// Every pixel was estimated afresh.
    All,
    /// Only these pixels' estimates (or samples) changed.
    Pixels(&'a PixelMask),
}

impl PixelErrors {
    /// No estimate yet for a frame with `maps` whose samples so far are `samples`.
    pub fn new(samples: &Samples, maps: &Maps) -> Self {
        Self {
            accuracy: Vec::new(),
            current: false,
            changes: Changes::new(samples, maps.width, maps.height),
            updated: None,
            reused: vec![None; maps.width * maps.height],
            background: maps.background(),
        }
    }

    /// Every pixel's error as of `samples`, computed afresh (nothing kept).
    pub fn estimate(&self, samples: &Samples, maps: &Maps) -> Vec<Accuracy> {
        let mut out = Vec::new();
        relative_errors(samples, maps, &self.reused, &mut out);
        out
    }

    /// Replaces pixel `i`'s estimate the paper's way (SPEC §4): the reused colour becomes
    /// its one sample, which keeps the degraded `error` until the pixel is refined.
    pub fn reuse(&mut self, samples: &mut Samples, i: usize, color: [f32; 3], error: f32) {
        samples.reuse(i, color, 1.0, true);
        self.reused[i] = Some(error);
        self.current = false;
    }

    /// Adds a batch of samples (each pixel at most once; see [`Samples::add_batch`]),
    /// marking the pixels in `refined` and re-estimating those the new samples decide.
    pub fn add(
        &mut self,
        samples: &mut Samples,
        width: usize,
        batch: &mut [(usize, [f32; 3])],
        in_pixel_order: bool,
        refined: &mut PixelMask,
    ) {
        if !self.current {
            samples.add_batch(width, batch, in_pixel_order);
            for &(i, _) in batch.iter() {
                refined.insert(i);
            }
            return;
        }
        let note = Note {
            background: &self.background,
            refined,
            accuracy: &mut self.accuracy,
            changes: &mut self.changes,
        };
        samples.add_noted(width, batch, in_pixel_order, Some(note));
        self.changes.spread();
    }

    /// Brings every pixel's estimate up to date with `samples`.
    pub fn update(&mut self, samples: &Samples, maps: &Maps) {
        if self.current {
            update_errors(
                samples,
                maps,
                &self.reused,
                &mut self.accuracy,
                &self.changes,
            );
            let updated = self
                .updated
                .get_or_insert_with(|| PixelMask::new(maps.width, maps.height));
            self.changes.hand_over(updated);
        } else {
            relative_errors(samples, maps, &self.reused, &mut self.accuracy);
            self.changes = Changes::new(samples, maps.width, maps.height);
            self.updated = None;
            self.current = true;
        }
    }

    /// What the last [`PixelErrors::update`] changed.
    pub fn updated(&self) -> Updated<'_> {
        self.updated.as_ref().map_or(Updated::All, Updated::Pixels)
    }

    /// Each pixel's error as of the last update (empty before the first).
    pub fn accuracy(&self) -> &[Accuracy] {
        &self.accuracy
    }
}

/// The estimate of a pixel with these sums — on the `background` or not — when it
/// rests on its own samples alone (two or more), else None.
fn own_estimate(background: bool, sum: &[f32; 3], sum_sq: &[f32; 3], n: u32) -> Option<Accuracy> {
    (n >= 2).then(|| {
        if background {
            Accuracy::Exact
        } else {
            own_error(sum, sum_sq, n)
        }
    })
}

/// Recomputes the relative error of the changed pixels (see [`Changes`])
/// that have at most one sample — whose estimate pools neighbours or was reused; the
/// others keep their value in `out`, which must hold an earlier result of
/// [`relative_errors`] for the same frame, brought up to date by [`Samples::add_noted`]
/// for every pixel that took samples since.
fn update_errors(
    s: &Samples,
    maps: &Maps,
    reused: &[Option<f32>],
    out: &mut [Accuracy],
    changes: &Changes,
) {
    estimate_rows(s, maps, reused, out, Some(changes));
}

/// Estimates every pixel (or only the changed ones with at most one sample), rows in
/// parallel.
fn estimate_rows(
    s: &Samples,
    maps: &Maps,
    reused: &[Option<f32>],
    out: &mut [Accuracy],
    dirty: Option<&Changes>,
) {
    use rayon::prelude::*;
    let w = maps.width;
    out.par_chunks_mut(w.max(1)).enumerate().for_each_init(
        || Vec::with_capacity(49),
        |near: &mut Vec<(i32, usize)>, (y, row)| {
            let mut estimate = |x: usize, slot: &mut Accuracy| {
                let i = y * w + x;
                // (The count first: `reused` is read only for single-sample pixels.)
                *slot = match s.count[i] == 1 {
                    true => match reused.get(i).copied().flatten() {
                        Some(e) => Accuracy::Estimated(e),
                        None => pixel_error(s, maps, (x, y), near),
                    },
                    false => pixel_error(s, maps, (x, y), near),
                };
            };
            match dirty {
                None => {
                    for (x, slot) in row.iter_mut().enumerate() {
                        estimate(x, slot);
                    }
                }
                Some(c) => {
                    let rows = c.changed.row(y).iter().zip(c.few.row(y));
                    for (k, (&changed, &few)) in rows.enumerate() {
                        let mut bits = changed & few;
                        while bits != 0 {
                            let x = k * 64 + bits.trailing_zeros() as usize;
                            bits &= bits - 1;
                            estimate(x, &mut row[x]);
                        }
                    }
                }
            }
        },
    );
}

/// What new samples change: the pixels that took them, noted as they are added, then
/// spread to the neighbours whose estimates pool them.
///
/// Dilated rather than scattered pixel by pixel: the changed pixels' row spans of the 7×7
/// window are taken 64 pixels to a word, then a parallel pass over the rows ORs the spans
/// of the rows within reach and keeps the pixels whose estimate pools neighbours, instead
/// of visiting each changed pixel's 49 neighbours one by one.
#[derive(Clone, Debug)]
struct Changes {
    /// The pixels whose samples or estimate changed since the last [`Changes::clear`].
    changed: PixelMask,
    /// The pixels with at most one sample: those whose estimates pool neighbours. Kept
    /// up to date by the [`Note`]s of the samples added.
    few: PixelMask,
    /// Working memory of [`Changes::spread`]: pixel (x, y) lies within the window's half
    /// width of a changed pixel along its row.
    across: PixelMask,
}

impl Changes {
    /// Nothing changed yet, in a `width × height` image whose samples so far are `s`.
    /// Samples added later must be noted ([`Samples::add_noted`] with a [`Note`]).
    fn new(s: &Samples, width: usize, height: usize) -> Self {
        Self {
            changed: PixelMask::new(width, height),
            few: PixelMask::from_fn(width, height, |i| s.count[i] <= 1),
            across: PixelMask::new(width, height),
        }
    }

    /// Forgets what changed (once the estimates have taken it in), handing it to `to`.
    fn hand_over(&mut self, to: &mut PixelMask) {
        std::mem::swap(&mut self.changed, to);
        self.changed.clear();
    }

    /// Marks as changed every pixel with at most one sample within the 7×7 window of a
    /// changed pixel. Pixels an earlier spread marked count as changed too: that only
    /// re-estimates more pixels, never changes a result.
    fn spread(&mut self) {
        use rayon::prelude::*;
        let (w, h, words) = (
            self.changed.width(),
            self.changed.height(),
            self.changed.words_per_row(),
        );
        if w == 0 || h == 0 {
            return;
        }
        let r = NEIGHBOUR_RADIUS as usize;
        let changed = &self.changed;
        self.across
            .words_mut()
            .par_chunks_mut(words)
            .enumerate()
            .for_each(|(y, out)| dilate_row(changed.row(y), out, r, w));
        let (a, few) = (&self.across, &self.few);
        // Along columns, for the pixels whose estimate pools neighbours — in rows that
        // have any (after the first rounds, most pixels have two samples or more).
        self.changed
            .words_mut()
            .par_chunks_mut(words)
            .enumerate()
            .for_each_init(
                || vec![0u64; words],
                |near, (y, d)| {
                    let few = few.row(y);
                    if few.iter().all(|&f| f == 0) {
                        return;
                    }
                    near.fill(0);
                    for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
                        for (n, &x) in near.iter_mut().zip(a.row(yy)) {
                            *n |= x;
                        }
                    }
                    for ((d, &reach), &f) in d.iter_mut().zip(near.iter()).zip(few) {
                        *d |= reach & f;
                    }
                },
            );
    }
}

/// Sets `out` (a row's words, `w` pixels) to `row` dilated by `r` < 64 pixels left and
/// right.
fn dilate_row(row: &[u64], out: &mut [u64], r: usize, w: usize) {
    for (k, o) in out.iter_mut().enumerate() {
        let v = row[k];
        let (prev, next) = (
            if k > 0 { row[k - 1] } else { 0 },
            row.get(k + 1).copied().unwrap_or(0),
        );
        let mut d = v;
        for s in 1..=r {
            d |= v << s | v >> s | prev >> (64 - s) | next << (64 - s);
        }
        *o = d;
    }
    if let Some(last) = out.last_mut()
        && w % 64 != 0
    {
        *last &= u64::MAX >> (64 - w % 64);
    }
}

/// The offsets of the 7×7 window (centre included), as (d², dx, dy), nearest first; ties
/// by row, then column.
fn window_offsets() -> &'static [(i32, i32, i32)] {
    static OFFSETS: std::sync::OnceLock<Vec<(i32, i32, i32)>> = std::sync::OnceLock::new();
    OFFSETS.get_or_init(|| {
        let r = NEIGHBOUR_RADIUS;
        let mut v: Vec<(i32, i32, i32)> = (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (dx * dx + dy * dy, dx, dy)))
            .collect();
        v.sort_by_key(|&(d2, dx, dy)| (d2, dy, dx));
        v
    })
}

/// The relative error of an object pixel with two samples or more: the standard error of
/// its mean over its mean luminance (largest channel variance).
fn own_error(sum: &[f32; 3], sum_sq: &[f32; 3], n: u32) -> Accuracy {
    // Per channel n Σ(c − mean)² = n Σc² − (Σc)²; with M the largest of these over the
    // channels and L = Σ luminance, SEM / mean luminance = √(M / (n − 1)) / L, computed
    // with one division (the floor test, mean luminance L / n < floor, multiplied out).
    let nf = n as f64;
    let mut m = 0.0f64;
    let mut lum_sum = 0.0;
    for ((&sum, &sum_sq), wt) in sum.iter().zip(sum_sq).zip(LUMINANCE_WEIGHTS) {
        let (sum, sum_sq) = (sum as f64, sum_sq as f64);
        m = m.max(nf * sum_sq - sum * sum);
        lum_sum += wt * sum;
    }
    Accuracy::Estimated(if lum_sum < LUMINANCE_FLOOR * nf {
        1.0
    } else {
        ((m / ((nf - 1.0) * lum_sum * lum_sum)) as f32).sqrt()
    })
}

/// The relative error of pixel (x, y) (see [`relative_errors`]); `near` is scratch space.
fn pixel_error(
    s: &Samples,
    maps: &Maps,
    (x, y): (usize, usize),
    near: &mut Vec<(i32, usize)>,
) -> Accuracy {
    let (w, h) = (maps.width, maps.height);
    let i = y * w + x;
    let n = s.count[i];
    if maps.object[i] == NO_OBJECT {
        return if n >= 1 {
            Accuracy::Exact
        } else {
            Accuracy::Unknown
        };
    }
    if n >= 2 {
        return own_error(&s.sum[i], &s.sum_sq[i], n);
    }
    // Nearest sampled same-object neighbours in the 7×7 window, scanning offsets by
    // increasing distance (ties: row, then column) and stopping at the fifth.
    let (x, y) = (x as i32, y as i32);
    near.clear();
    for &(d2, dx, dy) in window_offsets() {
        let (nx, ny) = (x + dx, y + dy);
        if nx < 0 || ny < 0 || nx >= w as i32 || ny >= h as i32 {
            continue;
        }
        let j = ny as usize * w + nx as usize;
        if s.count[j] > 0 && maps.object[j] == maps.object[i] {
            near.push((d2, j));
            if near.len() == NEIGHBOURS {
                break;
            }
        }
    }
    if near.len() < 2 {
        return Accuracy::Unknown;
    }
    let lums: [f64; NEIGHBOURS] =
        std::array::from_fn(|k| near.get(k).map_or(0.0, |&(_, j)| luminance(s.mean(j))));
    let lums = &lums[..near.len()];
    let m = lums.iter().sum::<f64>() / lums.len() as f64;
    let var = lums.iter().map(|l| (l - m).powi(2)).sum::<f64>() / (lums.len() - 1) as f64;
    Accuracy::Estimated(if m < LUMINANCE_FLOOR {
        1.0
    } else {
        (var.sqrt() / m / (n.max(1) as f64).sqrt()) as f32
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Re-estimates, from their own samples, the pixels of `pixels` that have two samples
    /// or more: their estimate depends on nothing else. [`update_errors`] does the rest.
    /// (What [`Samples::add_noted`] does as it adds samples, pixel by pixel.)
    fn own_errors(s: &Samples, maps: &Maps, pixels: &[usize], out: &mut [Accuracy]) {
        for &i in pixels {
            let background = maps.object[i] == NO_OBJECT;
            if let Some(a) = own_estimate(background, &s.sum[i], &s.sum_sq[i], s.count[i]) {
                out[i] = a;
            }
        }
    }

    /// Marks what a change of the samples of `changed` pixels — now in `s` — can affect: the
    /// pixels themselves, and every pixel within the 7×7 window of one that still has at
    /// most one sample (its estimate pools its neighbours). (What [`Changes::spread`] does
    /// with the pixels noted as samples are added.)
    fn mark_changed(s: &Samples, maps: &Maps, changed: &[usize]) -> Changes {
        let mut c = Changes::new(s, maps.width, maps.height);
        for &j in changed {
            c.changed.insert(j);
        }
        c.spread();
        c
    }

    /// A pixel's own estimate is the textbook standard error of its mean over its mean
    /// luminance, taking the channel that varies most. Expected values by hand:
    /// * samples 0.4 and 0.6 in every channel: mean 0.5, sample variance
    ///   (0.1² + 0.1²) / 1 = 0.02, SEM √(0.02 / 2) = 0.1, relative 0.1 / 0.5 = 0.2;
    /// * red 0.2, 0.5, 0.8 with green and blue 0.5: red's sample variance 0.09 is the
    ///   largest, SEM √(0.09 / 3) = 0.173205, mean luminance 0.5 (the Rec. 709 weights
    ///   sum to 1), relative 0.346410;
    /// * a black pixel (mean luminance under the floor) counts as 100 % error.
    #[test]
    fn own_error_is_the_relative_standard_error_of_the_mean() {
        let estimate = |samples: &[[f32; 3]]| {
            let mut s = Samples::new(1);
            for &c in samples {
                s.add(0, c);
            }
            match own_error(&s.sum[0], &s.sum_sq[0], s.count[0]) {
                Accuracy::Estimated(e) => e as f64,
                other => panic!("{other:?}"),
            }
        };
        let two = estimate(&[[0.4; 3], [0.6; 3]]);
        assert!((two - 0.2).abs() < 1e-6, "{two}");
        let three = estimate(&[[0.2, 0.5, 0.5], [0.5, 0.5, 0.5], [0.8, 0.5, 0.5]]);
        assert!((three - 0.346_410).abs() < 1e-5, "{three}");
        assert_eq!(estimate(&[[0.0; 3], [0.0; 3]]), 1.0);
    }

    /// The gathered marking equals marking each changed pixel's 7×7 window directly.
    #[test]
    fn marking_equals_the_direct_window_scan() {
        // One word of mask per row, and several (spans crossing word boundaries).
        for (w, h) in [(37usize, 23usize), (150, 17)] {
            marking_matches(w, h);
        }
    }

    fn marking_matches(w: usize, h: usize) {
        let maps = Maps {
            width: w,
            height: h,
            ..Maps::default()
        };
        let mut state = 99u64;
        let mut rnd = move |m: u64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state % m
        };
        for density in [1, 5, 40] {
            let mut s = Samples::new(w * h);
            for c in &mut s.count {
                *c = rnd(3) as u32;
            }
            let changed: Vec<usize> = (0..w * h).filter(|_| rnd(100) < density).collect();
            let mut direct = vec![false; w * h];
            for &j in &changed {
                direct[j] = true;
                let (x, y) = ((j % w) as i32, (j / w) as i32);
                for &(_, dx, dy) in window_offsets() {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx >= 0 && ny >= 0 && nx < w as i32 && ny < h as i32 {
                        let q = ny as usize * w + nx as usize;
                        if s.count[q] <= 1 {
                            direct[q] = true;
                        }
                    }
                }
            }
            let gathered = mark_changed(&s, &maps, &changed);
            let gathered: Vec<bool> = (0..w * h).map(|i| gathered.changed.contains(i)).collect();
            assert_eq!(gathered, direct, "{w}x{h}, density {density} %");
        }
    }

    /// What adding a batch with a note does, pixel by pixel: the sums, each pixel's own
    /// error estimate once it has two samples, the refined and changed pixels, the pixels
    /// left with at most one sample — whatever the batch's order or the thread count.
    #[test]
    fn adding_a_noted_batch_does_its_bookkeeping() {
        let (w, h) = (150usize, 40usize);
        let n = w * h;
        let object = (0..n)
            .map(|i| {
                if i % 7 == 0 {
                    NO_OBJECT
                } else {
                    (i % w / 50) as u32
                }
            })
            .collect();
        let maps = Maps::flat(w, h, object);
        let colour = |i: usize, k: u32| {
            let v = ((i * 7919 + k as usize * 104_729) % 1000) as f32 / 1000.0;
            [v, 0.5 * v, 1.0 - v]
        };
        let mut start = Samples::new(n);
        for i in 0..n {
            for k in 0..(i % 4) as u32 {
                start.add(i, colour(i, k));
            }
        }
        let mut acc = Vec::new();
        relative_errors(&start, &maps, &vec![None; n], &mut acc);
        let list: Vec<usize> = (0..n).filter(|i| (i * 31) % 11 < 4).collect();
        // Expected: each listed pixel's sample added one by one, its estimate redone.
        let mut s = start.clone();
        let mut a = acc.clone();
        for &i in &list {
            s.add(i, colour(i, start.count[i]));
        }
        own_errors(&s, &maps, &list, &mut a);
        let mut marked = PixelMask::new(w, h);
        let mut few = PixelMask::new(w, h);
        for i in 0..n {
            if list.contains(&i) {
                marked.insert(i);
            }
            if s.count[i] <= 1 {
                few.insert(i);
            }
        }
        let mut shuffled: Vec<(usize, [f32; 3])> = list
            .iter()
            .map(|&i| (i, colour(i, start.count[i])))
            .collect();
        shuffled.reverse();
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut batch = shuffled.clone();
            let (mut got, mut got_acc) = (start.clone(), acc.clone());
            let mut refined = PixelMask::new(w, h);
            let mut changes = Changes::new(&start, w, h);
            let background = maps.background();
            pool.install(|| {
                let note = Note {
                    background: &background,
                    refined: &mut refined,
                    accuracy: &mut got_acc,
                    changes: &mut changes,
                };
                got.add_noted(w, &mut batch, false, Some(note));
            });
            assert!(got == s && got_acc == a, "{threads} threads");
            assert_eq!((&refined, &changes.changed), (&marked, &marked));
            assert_eq!(changes.few, few);
        }
    }

    /// Kept up to date round after round — batches of new samples, a reused pixel now
    /// and then — the estimates equal a full recomputation after every update, whatever
    /// the thread count; and each update reports the pixels it changed.
    #[test]
    fn kept_estimates_equal_a_full_recompute() {
        let (w, h) = (40usize, 30usize);
        let n = w * h;
        let object = (0..n)
            .map(|i| {
                if i % w < 25 {
                    0
                } else if i % w < 35 {
                    1
                } else {
                    NO_OBJECT
                }
            })
            .collect();
        let maps = Maps::flat(w, h, object);
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut state = 7u64;
            let mut rnd = move || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 33) as usize
            };
            let mut s = Samples::new(n);
            for _ in 0..200 {
                let i = rnd() % n;
                s.add(i, [(rnd() % 100) as f32 / 100.0; 3]);
            }
            let mut errors = PixelErrors::new(&s, &maps);
            let mut refined = PixelMask::new(w, h);
            pool.install(|| errors.update(&s, &maps));
            assert!(matches!(errors.updated(), Updated::All));
            let mut reused = vec![None; n];
            for round in 0..8 {
                if round % 3 == 2 {
                    let i = rnd() % n;
                    errors.reuse(&mut s, i, [0.3; 3], 0.2);
                    reused[i] = Some(0.2);
                }
                for _ in 0..2 {
                    let mut pixels: Vec<usize> = (0..150 + round * 40).map(|_| rnd() % n).collect();
                    pixels.sort_unstable();
                    pixels.dedup();
                    let mut batch: Vec<(usize, [f32; 3])> = pixels
                        .iter()
                        .map(|&i| (i, [(rnd() % 100) as f32 / 100.0; 3]))
                        .collect();
                    batch.reverse();
                    pool.install(|| errors.add(&mut s, w, &mut batch, false, &mut refined));
                }
                pool.install(|| errors.update(&s, &maps));
                let mut full = Vec::new();
                relative_errors(&s, &maps, &reused, &mut full);
                assert_eq!(
                    errors.accuracy(),
                    &full[..],
                    "{threads} threads, round {round}"
                );
                let reported = match errors.updated() {
                    Updated::All => None,
                    Updated::Pixels(m) => Some(m.clone()),
                };
                if round % 3 == 2 {
                    assert!(reported.is_none(), "after reuse, every pixel is estimated");
                } else {
                    let m = reported.expect("an incremental update");
                    assert!(
                        (0..n)
                            .filter(|&i| refined.contains(i))
                            .all(|i| m.contains(i))
                    );
                }
                refined.clear();
            }
        }
    }
}
