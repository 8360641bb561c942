//! Where samples go: the first-order pattern (SPEC §3) and the refinement order (SPEC §6).

use attend_perception::{Accuracy, PixelMask};

/// Which pixels the first-order pass shades.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FirstOrderDensity {
    /// ranimove's quincunx, 1 pixel in 8: rows y ≡ 0 (mod 4) take x ≡ 0 (mod 4), rows
    /// y ≡ 2 (mod 4) take x ≡ 2 (mod 4).
    #[default]
    OneInEight,
    /// The paper's 1 in 16: rows y ≡ 0 (mod 4) only, alternate rows of that set offset
    /// by 2.
    OneInSixteen,
}

impl FirstOrderDensity {
    /// Whether pixel (x, y) belongs to the first-order pattern.
    pub fn contains(self, x: usize, y: usize) -> bool {
        match self {
            Self::OneInEight => (y % 4 == 0 && x % 4 == 0) || (y % 4 == 2 && x % 4 == 2),
            Self::OneInSixteen => y % 4 == 0 && x % 4 == if (y / 4) % 2 == 0 { 0 } else { 2 },
        }
    }

    /// The pattern's spacing in pixels: the window the fill searches.
    pub fn spacing(self) -> usize {
        4
    }

    /// The pattern repeats every this many pixels along both axes.
    pub fn period(self) -> usize {
        match self {
            Self::OneInEight => 4,
            Self::OneInSixteen => 8,
        }
    }
}

/// Sort key of a pixel for refinement: EC descending, then relative error descending
/// (unknown first), then sample count ascending (SPEC §6). Smaller keys come first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Priority {
    /// Error conspicuity (0 in uniform mode).
    pub ec: f32,
    /// Relative error (∞ for unknown).
    pub error: f32,
    /// Samples so far.
    pub count: u32,
    /// Pixel index (ties broken by position, so the order is total and deterministic).
    pub pixel: u32,
}

impl Priority {
    /// The key of a pixel.
    pub fn new(pixel: usize, ec: f32, accuracy: Accuracy, count: u32) -> Self {
        let error = match accuracy {
            Accuracy::Unknown => f32::INFINITY,
            Accuracy::Estimated(e) => e,
            Accuracy::Exact => 0.0,
        };
        Self {
            ec,
            error,
            count,
            pixel: pixel as u32,
        }
    }

    /// Total order: EC ↓, error ↓, count ↑, pixel ↑.
    pub fn rank(&self, o: &Self) -> std::cmp::Ordering {
        o.ec.total_cmp(&self.ec)
            .then(o.error.total_cmp(&self.error))
            .then(self.count.cmp(&o.count))
            .then(self.pixel.cmp(&o.pixel))
    }

    /// The key as one integer whose ascending order is [`Priority::rank`]'s: integer
    /// comparisons make selecting and sorting several times faster than comparing the
    /// fields.
    pub fn packed(&self) -> u128 {
        // f32::total_cmp's order as unsigned integers, inverted for descending order.
        let descending = |x: f32| Self::packed_prefix(x) as u128;
        descending(self.ec) << 96
            | descending(self.error) << 64
            | (self.count as u128) << 32
            | self.pixel as u128
    }

    /// The top 32 bits of [`Priority::packed`] for a pixel of error conspicuity `ec`.
    pub fn packed_prefix(ec: f32) -> u32 {
        let b = ec.to_bits();
        let ascending = if b >> 31 == 1 { !b } else { b ^ 0x8000_0000 };
        !ascending
    }

    /// The pixel of a packed key.
    pub fn pixel_of(packed: u128) -> usize {
        packed as u32 as usize
    }
}

/// Pixels of a strided sample taken to estimate the selection threshold: one in this
/// many. A prime, so that the sampled pixels do not fall in the same few columns of every
/// row (as one in 128 would on a frame 640 or 1920 pixels wide), which would miss a small
/// task object and leave the estimate far too loose.
const THRESHOLD_SAMPLE_STRIDE: usize = 131;

/// Sampled pixels per parallel task when sampling for the threshold.
const SAMPLE_TASK_PIXELS: usize = 256;

/// Pixels per parallel task when collecting candidates (whole rows, at least one): small
/// enough for the threads to share the work when the candidates crowd into a few rows (a
/// small task object).
const CANDIDATE_BAND_PIXELS: usize = 4096;

/// [`Priority::packed_prefix`] inverted: ascending in `x` as f32::total_cmp orders, and
/// without branches, so that a scan over many pixels vectorises.
#[inline(always)]
fn ascending(x: f32) -> u32 {
    let b = x.to_bits();
    // Negative: all bits flipped; else the sign bit set.
    b ^ (((b as i32) >> 31) as u32 | 0x8000_0000)
}

/// Bit masks of the values of `chunk` (at most 64) whose [`ascending`] order lies above
/// `least`, and of those equal to it: bit j for `chunk[j]`.
#[inline(always)]
fn compare_masks(chunk: &[f32], least: u32) -> (u64, u64) {
    let (mut above, mut equal) = (0u64, 0u64);
    for (j, &e) in chunk.iter().enumerate() {
        let a = ascending(e);
        above |= ((a > least) as u64) << j;
        equal |= ((a == least) as u64) << j;
    }
    (above, equal)
}

/// Where the `k` smallest keys end, estimated from a strided sample with safety margins:
/// keys up to `(prefix, key)` — a prefix (the top 32 bits, [`Priority::packed_prefix`]
/// of the EC) below `prefix`, or equal to it and the whole key at most `key` — are a few
/// more than `k`; keys of a prefix below `sure` a few fewer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Threshold {
    prefix: u32,
    key: u128,
    sure: u32,
}

impl Threshold {
    /// Every key, none of them sure.
    const ALL: Self = Self {
        prefix: u32::MAX,
        key: u128::MAX,
        sure: 0,
    };
}

/// The pixels of the `k` smallest keys among the pixels of `part` (all of them when
/// `part` holds no more), in pixel order. `key(i)` is the packed key ([`Priority::packed`]) of a pixel
/// of `part`; keys are distinct (each holds its pixel).
///
/// `ec`, when given, holds each pixel's error conspicuity, whose
/// [`Priority::packed_prefix`] is the top 32 bits of its key; `None`: the top bits are
/// the same for every pixel. Most pixels then rank by their EC alone, which a scan over
/// the EC map reads 64 pixels at a time: a pixel's whole key — its error estimate and
/// sample count, read from memory the renderer has long since evicted from the caches —
/// is built only where EC ties decide. So:
///
/// 1. a strided sample estimates where the `k`-th key lies, with a safety margin;
/// 2. one parallel scan collects the candidates up to that estimate: by EC where the EC
///    ranks strictly better, by whole key where it ties with the estimate's;
/// 3. the `k`-th is found among them — by EC, then by whole key among the pixels that
///    share the deciding EC — or, if the estimate fell short, among every pixel.
///
/// Either way the result is exactly the `k` smallest keys' pixels. `pool` is working
/// memory, best kept from one call to the next.
pub fn top_pixels<F>(
    k: usize,
    ec: Option<&[f32]>,
    part: &PixelMask,
    key: F,
    pool: &mut Pool,
) -> Vec<usize>
where
    F: Fn(usize) -> u128 + Sync,
{
    if k == 0 {
        return Vec::new();
    }
    let prefix = |i: usize| ec.map_or(0, |ec| Priority::packed_prefix(ec[i]));
    strided_sample(part, &prefix, &mut pool.sample);
    let mut threshold = sampled_threshold(k, &mut pool.sample, &key);
    pool.collect(ec, part, &key, threshold);
    if pool.len() < k && threshold != Threshold::ALL {
        threshold = Threshold::ALL;
        pool.collect(ec, part, &key, threshold);
    }
    if pool.len() <= k {
        return pool.concat_pixels(None);
    }
    let cut = pool.cut(k, &key);
    pool.concat_pixels(Some(&cut))
}

/// Where [`top_pixels`] cuts its candidates.
enum Cut {
    /// Those of EC prefix below `deciding`, and of the pixels with that prefix the
    /// `chosen` ones (ascending); none of those collected by whole key.
    ByEc { deciding: u32, chosen: Vec<u32> },
    /// All those collected by EC, and those collected by whole key up to this key.
    ByKey(u128),
}

/// The candidates of one band of rows, each list in pixel order.
#[derive(Default)]
struct Candidates {
    /// The band's pixels.
    pixels: std::ops::Range<usize>,
    /// Pixels whose EC prefix ranks strictly within the threshold, as prefix << 32 | pixel.
    by_ec: Vec<u64>,
    /// Those of them whose prefix is not below the threshold's `sure`: the ones among
    /// which [`Pool::cut`] looks for the k-th (a copy, so that it reads no others).
    unsure: Vec<u64>,
    /// Whole keys of the pixels whose EC prefix ties with the threshold's.
    by_key: Vec<u128>,
}

impl Candidates {
    /// The pixels of `chosen` (ascending) that lie in this band.
    fn chosen_here<'a>(&self, chosen: &'a [u32]) -> &'a [u32] {
        let at = |p: usize| chosen.partition_point(|&c| (c as usize) < p);
        &chosen[at(self.pixels.start)..at(self.pixels.end)]
    }

    /// How many of the candidates `cut` keeps (all of them with None).
    fn kept(&self, cut: Option<&Cut>) -> usize {
        match cut {
            Some(Cut::ByEc { deciding, chosen }) => {
                // (A count that vectorises: most candidates are kept by their EC.)
                let below = self
                    .by_ec
                    .iter()
                    .filter(|&&x| ((x >> 32) as u32) < *deciding);
                below.count() + self.chosen_here(chosen).len()
            }
            Some(Cut::ByKey(last)) => {
                self.by_ec.len() + self.by_key.iter().filter(|&&x| x <= *last).count()
            }
            None => self.by_ec.len() + self.by_key.len(),
        }
    }

    /// Writes the pixels of the candidates `cut` keeps, in pixel order, to `out` (as long
    /// as [`Candidates::kept`] says).
    fn write_kept(&self, cut: Option<&Cut>, out: &mut [usize]) {
        let by_ec = self.by_ec.iter().map(|&x| x as u32 as usize);
        match cut {
            Some(Cut::ByEc { deciding, chosen }) => {
                // Both lists ascend: the chosen ties are met in turn.
                let mut chosen = self.chosen_here(chosen).iter().peekable();
                let mut j = 0;
                for &x in &self.by_ec {
                    let (p, pixel) = ((x >> 32) as u32, x as u32);
                    if p < *deciding || (p == *deciding && chosen.next_if_eq(&&pixel).is_some()) {
                        out[j] = pixel as usize;
                        j += 1;
                    }
                }
            }
            Some(Cut::ByKey(last)) => {
                let key = self.by_key.iter().filter(|&&x| x <= *last);
                merge_into(by_ec, key.map(|&x| Priority::pixel_of(x)), out);
            }
            None => merge_into(
                by_ec,
                self.by_key.iter().map(|&x| Priority::pixel_of(x)),
                out,
            ),
        }
    }
}

/// The working memory of [`top_pixels`]: every band's candidates. Kept from one call to
/// the next, its lists stop growing after the first: growing them anew every round, from
/// every thread at once, made the threads queue for the allocator.
#[derive(Default)]
pub struct Pool {
    bands: Vec<Candidates>,
    /// The candidates among which the k-th is found.
    rest: Vec<u64>,
    /// The whole keys among which the k-th is found.
    keys: Vec<u128>,
    /// A list handed back ([`Pool::recycle`]) for the next result to be written into.
    spare: Vec<usize>,
    /// The strided sample of [`strided_sample`].
    sample: Vec<(u32, usize)>,
}

impl Pool {
    /// Takes back a list [`top_pixels`] returned, to write the next one into its memory.
    pub fn recycle(&mut self, list: Vec<usize>) {
        self.spare = list;
    }

    /// Where to cut the candidates (more than `k`, collected up to a threshold) so that
    /// exactly the `k` smallest keys are kept.
    fn cut<F>(&mut self, k: usize, key: &F) -> Cut
    where
        F: Fn(usize) -> u128,
    {
        let by_ec: usize = self.bands.iter().map(|b| b.by_ec.len()).sum();
        if by_ec >= k {
            // The k-th ranks by its EC: find that EC among those not surely taken (unless
            // more than k are), then break its ties by whole key.
            let unsure: usize = self.bands.iter().map(|b| b.unsure.len()).sum();
            let mut sure = by_ec - unsure;
            let mut rest = std::mem::take(&mut self.rest);
            rest.clear();
            for b in &self.bands {
                rest.extend_from_slice(if sure < k { &b.unsure } else { &b.by_ec });
            }
            if sure >= k {
                sure = 0;
            }
            let deciding = (*rest.select_nth_unstable(k - sure - 1).1 >> 32) as u32;
            let mut better = sure;
            let mut ties = std::mem::take(&mut self.keys);
            ties.clear();
            for &x in &rest {
                let p = (x >> 32) as u32;
                if p < deciding {
                    better += 1;
                } else if p == deciding {
                    ties.push(key(x as u32 as usize));
                }
            }
            let last = *ties.select_nth_unstable(k - better - 1).1;
            let mut chosen: Vec<u32> = ties
                .iter()
                .filter(|&&t| t <= last)
                .map(|&t| t as u32)
                .collect();
            chosen.sort_unstable();
            (self.rest, self.keys) = (rest, ties);
            Cut::ByEc { deciding, chosen }
        } else {
            // Every pixel collected by EC is taken, and the best of the rest by whole key.
            let rest = &mut self.keys;
            rest.clear();
            rest.extend(self.bands.iter().flat_map(|b| b.by_key.iter().copied()));
            Cut::ByKey(*rest.select_nth_unstable(k - by_ec - 1).1)
        }
    }

    /// Collects the candidates up to `t`: the pixels of `part` whose EC prefix is below
    /// `t.prefix` (by EC), or equal to it with a key at most `t.key` (by key); in parallel
    /// over bands of rows.
    fn collect<F>(&mut self, ec: Option<&[f32]>, part: &PixelMask, key: &F, t: Threshold)
    where
        F: Fn(usize) -> u128 + Sync,
    {
        use rayon::prelude::*;
        let (w, h) = (part.width(), part.height());
        let rows = (CANDIDATE_BAND_PIXELS / w.max(1)).max(1);
        // In ascending order (see `ascending`): a pixel is a candidate if its EC is at least
        // `least`; by EC if above it.
        let least = !t.prefix;
        self.bands
            .resize_with(h.div_ceil(rows), Candidates::default);
        self.bands.par_iter_mut().enumerate().for_each(|(b, c)| {
            c.pixels = b * rows * w..((b + 1) * rows).min(h) * w;
            c.by_ec.clear();
            c.unsure.clear();
            c.by_key.clear();
            for y in b * rows..((b + 1) * rows).min(h) {
                for (word, &bits) in part.row(y).iter().enumerate() {
                    if bits == 0 {
                        continue;
                    }
                    let start = y * w + word * 64;
                    let len = (w - word * 64).min(64);
                    let (mut above, mut equal) = (0u64, bits);
                    if let Some(ec) = ec {
                        let chunk = &ec[start..start + len];
                        // Most words hold no candidate: a reduction without early exit,
                        // which vectorises, says so first.
                        if !chunk
                            .iter()
                            .fold(false, |a, &e| a | (ascending(e) >= least))
                        {
                            continue;
                        }
                        (above, equal) = compare_masks(chunk, least);
                        above &= bits;
                        equal &= bits;
                    }
                    while above != 0 {
                        let j = above.trailing_zeros() as usize;
                        above &= above - 1;
                        let i = start + j;
                        let p = Priority::packed_prefix(ec.map_or(0.0, |ec| ec[i]));
                        let x = (p as u64) << 32 | i as u64;
                        c.by_ec.push(x);
                        if p >= t.sure {
                            c.unsure.push(x);
                        }
                    }
                    while equal != 0 {
                        let j = equal.trailing_zeros() as usize;
                        equal &= equal - 1;
                        let x = key(start + j);
                        if x <= t.key {
                            c.by_key.push(x);
                        }
                    }
                }
            }
        });
    }

    fn len(&self) -> usize {
        self.bands
            .iter()
            .map(|b| b.by_ec.len() + b.by_key.len())
            .sum()
    }

    /// The candidates' pixels that `cut` keeps (all of them with None), in pixel order.
    fn concat_pixels(&mut self, cut: Option<&Cut>) -> Vec<usize> {
        use rayon::prelude::*;
        // How many each band keeps, then each band writes its own part of the list.
        let kept: Vec<usize> = self.bands.par_iter().map(|b| b.kept(cut)).collect();
        let mut out = std::mem::take(&mut self.spare);
        out.clear();
        out.resize(kept.iter().sum(), 0);
        let mut parts = Vec::with_capacity(kept.len());
        let mut rest = &mut out[..];
        for &n in &kept {
            let (part, tail) = rest.split_at_mut(n);
            parts.push(part);
            rest = tail;
        }
        self.bands
            .par_iter()
            .zip(parts)
            .for_each(|(b, part)| b.write_kept(cut, part));
        out
    }
}

/// Two ascending lists of pixels merged into `out` (as long as both together).
fn merge_into(a: impl Iterator<Item = usize>, b: impl Iterator<Item = usize>, out: &mut [usize]) {
    let (mut a, mut b) = (a.peekable(), b.peekable());
    for o in out {
        let next = match (a.peek(), b.peek()) {
            (Some(&x), Some(&y)) if y < x => b.next(),
            (Some(_), _) => a.next(),
            _ => b.next(),
        };
        *o = next.expect("the lists hold as many pixels as the output");
    }
}

/// Every [`THRESHOLD_SAMPLE_STRIDE`]-th pixel that lies in `part`, with its key's prefix,
/// into `sample`: read in parallel (each read misses the caches, which the renderer has
/// filled with its own data since the last round).
fn strided_sample<P>(part: &PixelMask, prefix: &P, sample: &mut Vec<(u32, usize)>)
where
    P: Fn(usize) -> u32 + Sync,
{
    use rayon::prelude::*;
    let n = part.width() * part.height();
    (0..n.div_ceil(THRESHOLD_SAMPLE_STRIDE))
        .into_par_iter()
        .with_min_len(SAMPLE_TASK_PIXELS)
        .map(|j| {
            let i = j * THRESHOLD_SAMPLE_STRIDE;
            // (Pixels outside the part are marked by an index past the end.)
            if part.contains(i) {
                (prefix(i), i)
            } else {
                (0, n)
            }
        })
        .collect_into_vec(sample);
    sample.retain(|s| s.1 < n);
}

/// An estimate, from a strided sample of the pixels of `part` with their prefixes, of
/// a [`Threshold`] that a few more than the `k` smallest keys do not exceed
/// ([`Threshold::ALL`] when the sample is too small to tell). Whole keys are built only
/// for the sampled pixels whose EC ties with the estimate's. The sample is reordered.
fn sampled_threshold<F>(k: usize, sample: &mut [(u32, usize)], key: &F) -> Threshold
where
    F: Fn(usize) -> u128,
{
    if sample.len() < 16 {
        return Threshold::ALL;
    }
    // The sample stands for about `stride` times as many keys.
    let expected = (k as f64 / THRESHOLD_SAMPLE_STRIDE as f64).ceil();
    let margin = 4.0 * expected.sqrt() + 4.0;
    let index = (expected + margin) as usize;
    if index >= sample.len() {
        return Threshold::ALL;
    }
    let p = sample.select_nth_unstable(index).1.0;
    let better = sample.iter().filter(|s| s.0 < p).count();
    let mut ties: Vec<u128> = sample
        .iter()
        .filter(|s| s.0 == p)
        .map(|s| key(s.1))
        .collect();
    // Fewer than k keys lie below the prefix as far under the estimate as the margin.
    let sure = (expected - margin).floor();
    let sure = if sure >= 1.0 {
        // (The sample is partitioned around `index`: what lies below it, below.)
        sample[..index].select_nth_unstable(sure as usize).1.0
    } else {
        0
    };
    Threshold {
        prefix: p,
        key: *ties.select_nth_unstable(index - better).1,
        sure,
    }
}

/// `pixels` in refinement order (SPEC §6): by `key` ([`Priority::packed`]).
pub fn in_rank_order<F>(pixels: &[usize], key: F) -> Vec<usize>
where
    F: Fn(usize) -> u128 + Sync,
{
    use rayon::prelude::*;
    let mut keys: Vec<u128> = pixels.par_iter().map(|&i| key(i)).collect();
    keys.par_sort_unstable();
    keys.into_iter().map(Priority::pixel_of).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sampled threshold stays tight when the best keys lie in a few columns of a
    /// 640-pixel-wide frame (a small task object): no more than 1.5 k keys pass it. (A
    /// sample of every 128th pixel sees only columns 0, 128, … and misses them all.)
    #[test]
    fn the_threshold_sample_sees_every_column() {
        let (w, h) = (640usize, 480usize);
        let n = w * h;
        let k = n / 8;
        // Columns 1..=80 hold the highest EC (the smallest keys).
        let ec = |i: usize| {
            if (1..=80).contains(&(i % w)) {
                10.0
            } else {
                1.0
            }
        };
        let key = |i: usize| {
            let (x, y) = (i % w, i / w);
            let error = ((x * 7 + y * 13) % 101) as f32 / 100.0;
            Priority {
                ec: ec(i),
                error,
                count: 1,
                pixel: i as u32,
            }
            .packed()
        };
        let all = PixelMask::from_fn(w, h, |_| true);
        let prefix = |i: usize| Priority::packed_prefix(ec(i));
        let mut sample = Vec::new();
        strided_sample(&all, &prefix, &mut sample);
        let threshold = sampled_threshold(k, &mut sample, &key);
        assert_eq!((threshold.key >> 96) as u32, threshold.prefix);
        let passing = (0..n).filter(|&i| key(i) <= threshold.key).count();
        assert!(
            passing >= k && passing <= k * 3 / 2,
            "{passing} keys pass for k = {k}"
        );
    }

    #[test]
    fn patterns_have_their_densities() {
        for (d, per) in [
            (FirstOrderDensity::OneInEight, 8),
            (FirstOrderDensity::OneInSixteen, 16),
        ] {
            let n = (0..64)
                .flat_map(|y| (0..64).map(move |x| (x, y)))
                .filter(|&(x, y)| d.contains(x, y))
                .count();
            assert_eq!(n, 64 * 64 / per);
        }
    }

    use proptest::prelude::*;

    fn float() -> impl Strategy<Value = f32> {
        prop_oneof![
            Just(0.0f32),
            Just(-0.0f32),
            Just(f32::INFINITY),
            0.0f32..10.0,
            any::<f32>().prop_filter("not NaN", |x| !x.is_nan()),
        ]
    }

    proptest! {
        /// The masks agree with f32::total_cmp against the value whose order `least` is,
        /// at any length up to 64, for values of both signs, zeros of both signs, ties
        /// and NaNs.
        #[test]
        fn compare_masks_follow_total_order(
            bits in proptest::collection::vec(any::<u32>(), 0..=64),
            pick in any::<prop::sample::Index>(), specials in any::<u64>(),
        ) {
            let special = [0.0f32, -0.0, f32::NAN, -f32::NAN, f32::INFINITY, 1.0];
            let values: Vec<f32> = bits.iter().enumerate().map(|(j, &b)| {
                if specials >> j & 1 == 1 { special[b as usize % special.len()] } else { f32::from_bits(b) }
            }).collect();
            let pivot = if values.is_empty() { 1.5 } else { values[pick.index(values.len())] };
            let (above, equal) = compare_masks(&values, ascending(pivot));
            for (j, v) in values.iter().enumerate() {
                let order = v.total_cmp(&pivot);
                prop_assert_eq!(above >> j & 1 == 1, order == std::cmp::Ordering::Greater);
                prop_assert_eq!(equal >> j & 1 == 1, order == std::cmp::Ordering::Equal);
            }
            prop_assert!(values.len() == 64 || above >> values.len() == 0 && equal >> values.len() == 0);
        }

        /// The packed key orders exactly as the field comparison.
        #[test]
        fn packed_order_is_rank(a in (float(), float(), 0u32..4, 0u32..4),
                                b in (float(), float(), 0u32..4, 0u32..4)) {
            let p = Priority { ec: a.0, error: a.1, count: a.2, pixel: a.3 };
            let q = Priority { ec: b.0, error: b.1, count: b.2, pixel: b.3 };
            prop_assert_eq!(p.packed().cmp(&q.packed()), p.rank(&q));
            prop_assert_eq!(Priority::pixel_of(p.packed()), p.pixel as usize);
            prop_assert_eq!(Priority::packed_prefix(p.ec), (p.packed() >> 96) as u32);
            prop_assert_eq!(!ascending(p.ec), Priority::packed_prefix(p.ec));
        }

        /// Selecting the top k then sorting gives the first k of a full sort, on frames
        /// of any width.
        #[test]
        fn top_selection_is_a_prefix_of_the_full_order(
            keys in proptest::collection::vec((0u32..5, 0u32..5, 0u32..3), 1..200),
            k in 1usize..50,
            w in 1usize..20,
        ) {
            let n = keys.len();
            let h = n.div_ceil(w);
            let ps: Vec<Priority> = keys.iter().enumerate().map(|(i, &(e, r, c))| Priority {
                ec: e as f32 * 0.5, error: r as f32, count: c, pixel: i as u32,
            }).collect();
            let mut sorted = ps.clone();
            sorted.sort_by(Priority::rank);
            let full: Vec<usize> = sorted.iter().map(|p| p.pixel as usize).collect();
            let key = |i: usize| ps[i].packed();
            let mut ec: Vec<f32> = ps.iter().map(|p| p.ec).collect();
            ec.resize(w * h, f32::INFINITY);
            let part = PixelMask::from_fn(w, h, |i| i < n);
            let top = top_pixels(k, Some(&ec), &part, key, &mut Pool::default());
            prop_assert_eq!(in_rank_order(&top, key), &full[..k.min(n)]);
            let mut by_pixel = full[..k.min(n)].to_vec();
            by_pixel.sort_unstable();
            prop_assert_eq!(top, by_pixel);
        }

        /// The sampled threshold and the cut by EC never change which pixels are
        /// selected: the result is exactly the k smallest keys' pixels, in pixel order,
        /// whatever the ties.
        #[test]
        fn sampled_threshold_selects_exactly(
            seed in any::<u64>(), n in 600usize..40000, k in 1usize..5000, zeros in 0usize..100,
            run in 1usize..9, w in 1usize..700,
        ) {
            // Many equal EC values (as in a converged region), runs of pixels sharing
            // their EC (as the pixels of a quadtree node do), and now and then a
            // negative one (never made by the EC map, but ordered all the same).
            let hash = |i: usize| (i as u64 ^ seed).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let ecs: Vec<f32> = (0..n).map(|i| {
                let h = hash(i / run);
                match h % 100 {
                    x if x < zeros as u64 => 0.0,
                    99 => -((h >> 40) as f32),
                    _ => (h >> 40) as f32,
                }
            }).collect();
            let ps: Vec<u128> = (0..n).map(|i| {
                let h = hash(i);
                Priority { ec: ecs[i], error: (h >> 20 & 0xff) as f32, count: (h & 3) as u32, pixel: i as u32 }.packed()
            }).collect();
            let h = n.div_ceil(w);
            let mut ecs = ecs;
            ecs.resize(w * h, 0.0);
            // Every third pixel takes no part.
            let part = PixelMask::from_fn(w, h, |i| i < n && i % 3 != 1);
            let key = |i: usize| ps[i];
            let mut all: Vec<u128> = (0..n).filter(|&i| part.contains(i)).map(key).collect();
            all.sort_unstable();
            let mut best: Vec<usize> = all[..k.min(all.len())].iter().map(|&x| Priority::pixel_of(x)).collect();
            best.sort_unstable();
            // One pool for all calls: what an earlier call left in it changes nothing.
            let mut pool = Pool::default();
            prop_assert_eq!(top_pixels(k, Some(&ecs), &part, key, &mut pool), best.clone());
            // Keys whose top bits differ although no EC is given: still exact.
            prop_assert_eq!(top_pixels(k, None, &part, key, &mut pool), best.clone());
            // More asked for than take part: all of them.
            prop_assert_eq!(top_pixels(all.len() + 1, Some(&ecs), &part, key, &mut pool).len(), all.len());
            prop_assert_eq!(top_pixels(k, Some(&ecs), &part, key, &mut pool), best);
        }
    }

    #[test]
    fn priority_order() {
        let a = Priority::new(0, 2.0, Accuracy::Estimated(0.1), 3);
        let b = Priority::new(1, 1.0, Accuracy::Unknown, 0);
        let c = Priority::new(2, 1.0, Accuracy::Estimated(0.5), 0);
        let d = Priority::new(3, 1.0, Accuracy::Estimated(0.5), 2);
        let mut v = [d, c, b, a];
        v.sort_by(Priority::rank);
        assert_eq!(v.map(|p| p.pixel), [0, 1, 2, 3]);
    }
}
