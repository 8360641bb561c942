//! Where samples go: the first-order pattern (SPEC §3) and the refinement order (SPEC §6).

use attend_perception::Accuracy;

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

/// Keys of a strided sample taken to estimate the selection threshold: one in this many.
/// A prime, so that the sampled pixels do not fall in the same few columns of every row
/// (as one in 128 would on a frame 640 or 1920 pixels wide), which would miss a small
/// task object and leave the estimate far too loose.
const THRESHOLD_SAMPLE_STRIDE: usize = 131;

/// Pixels per parallel task when collecting keys: small enough for the threads to share
/// the work when the candidates crowd into a few rows (a small task object).
const KEY_BAND: usize = 4096;

/// [`Priority::packed_prefix`] inverted: ascending in `x` as f32::total_cmp orders, and
/// without branches, so that a scan over many pixels vectorises.
#[inline(always)]
fn ascending(x: f32) -> u32 {
    let b = x.to_bits();
    // Negative: all bits flipped; else the sign bit set.
    b ^ (((b as i32) >> 31) as u32 | 0x8000_0000)
}

/// The `k` smallest keys (all of them with `None`) of the pixels `0..n`, in pixel order;
/// `key(i)` is pixel i's packed key, or None when it takes no part. Keys are distinct
/// (each holds its pixel).
///
/// Writing a key for every pixel would cost more than choosing among them, so a strided
/// sample first estimates the k-th key, with a safety margin; only keys up to that
/// estimate — a few more than `k` — are collected, in parallel, and the `k` smallest of
/// them kept. If the estimate falls short, every key is collected. Either way the result
/// is exactly the `k` smallest keys.
///
/// `ec`, when given, holds each pixel's error conspicuity — the top 32 bits of its key,
/// [`Priority::packed_prefix`] — cheaper to scan than the keys: a pixel whose EC ranks
/// below the estimate's is passed over without its key. `None`: the top bits are the
/// same for every pixel.
pub fn top_keys<F>(n: usize, k: Option<usize>, ec: Option<&[f32]>, key: F) -> Vec<u128>
where
    F: Fn(usize) -> Option<u128> + Sync,
{
    use rayon::prelude::*;
    let collect = |threshold: u128| -> Vec<u128> {
        // A pixel can rank within the threshold only if its EC does.
        let least = !((threshold >> 96) as u32);
        let bands: Vec<Vec<u128>> = (0..n.div_ceil(KEY_BAND))
            .into_par_iter()
            .map(|b| {
                let range = b * KEY_BAND..((b + 1) * KEY_BAND).min(n);
                let mut out = Vec::new();
                let mut take = |i: usize| {
                    if let Some(x) = key(i).filter(|&x| x <= threshold) {
                        out.push(x);
                    }
                };
                match ec {
                    Some(ec) => {
                        // 64 pixels at a time: a mask of those whose EC ranks high
                        // enough, then only those.
                        for (c, chunk) in ec[range.clone()].chunks(64).enumerate() {
                            // Most chunks hold no candidate: a reduction without early
                            // exit, which vectorises, says so first.
                            if !chunk
                                .iter()
                                .fold(false, |a, &e| a | (ascending(e) >= least))
                            {
                                continue;
                            }
                            let mut mask = 0u64;
                            for (j, &e) in chunk.iter().enumerate() {
                                mask |= ((ascending(e) >= least) as u64) << j;
                            }
                            while mask != 0 {
                                let j = mask.trailing_zeros() as usize;
                                mask &= mask - 1;
                                take(range.start + c * 64 + j);
                            }
                        }
                    }
                    None => range.for_each(&mut take),
                }
                out
            })
            .collect();
        bands.concat()
    };
    let Some(k) = k else {
        return collect(u128::MAX);
    };
    let threshold = sampled_threshold(n, k, &key);
    let mut pool = collect(threshold);
    if pool.len() < k && threshold != u128::MAX {
        pool = collect(u128::MAX);
    }
    if k < pool.len() {
        // The k-th smallest key, found in a copy so that the pool keeps pixel order.
        let mut copy = pool.clone();
        let kth = *copy.select_nth_unstable(k - 1).1;
        pool.retain(|&x| x <= kth);
    }
    pool
}

/// An estimate, from a strided sample, of a key that a few more than the `k` smallest
/// keys do not exceed (`u128::MAX` when the sample is too small to tell).
fn sampled_threshold<F>(n: usize, k: usize, key: &F) -> u128
where
    F: Fn(usize) -> Option<u128>,
{
    let mut sample: Vec<u128> = (0..n)
        .step_by(THRESHOLD_SAMPLE_STRIDE)
        .filter_map(key)
        .collect();
    if sample.len() < 16 {
        return u128::MAX;
    }
    // The sample stands for about `stride` times as many keys.
    let expected = (k as f64 / THRESHOLD_SAMPLE_STRIDE as f64).ceil();
    let margin = 4.0 * expected.sqrt() + 4.0;
    let index = (expected + margin) as usize;
    if index < sample.len() {
        *sample.select_nth_unstable(index).1
    } else {
        u128::MAX
    }
}

/// The pixels of `keys` in refinement order (SPEC §6).
pub fn in_rank_order(mut keys: Vec<u128>) -> Vec<usize> {
    use rayon::prelude::*;
    keys.par_sort_unstable();
    keys.into_iter().map(Priority::pixel_of).collect()
}

/// The pixels of `keys` in their order (for [`top_keys`]' result, pixel order: for a
/// batch that is shaded in full, where the order cannot change the result, and
/// neighbouring pixels shade faster together).
pub fn pixels_of(keys: &[u128]) -> Vec<usize> {
    keys.iter().map(|&k| Priority::pixel_of(k)).collect()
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
        let key = |i: usize| {
            let (x, y) = (i % w, i / w);
            let ec = if (1..=80).contains(&x) { 10.0 } else { 1.0 };
            let error = ((x * 7 + y * 13) % 101) as f32 / 100.0;
            Some(
                Priority {
                    ec,
                    error,
                    count: 1,
                    pixel: i as u32,
                }
                .packed(),
            )
        };
        let threshold = sampled_threshold(n, k, &key);
        let passing = (0..n).filter(|&i| key(i).unwrap() <= threshold).count();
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

        /// Selecting the top k then sorting gives the first k of a full sort.
        #[test]
        fn top_selection_is_a_prefix_of_the_full_order(
            keys in proptest::collection::vec((0u32..5, 0u32..5, 0u32..3), 1..200),
            k in 1usize..50,
        ) {
            let ps: Vec<Priority> = keys.iter().enumerate().map(|(i, &(e, r, c))| Priority {
                ec: e as f32 * 0.5, error: r as f32, count: c, pixel: i as u32,
            }).collect();
            let mut sorted = ps.clone();
            sorted.sort_by(Priority::rank);
            let full: Vec<usize> = sorted.iter().map(|p| p.pixel as usize).collect();
            let key = |i: usize| Some(ps[i].packed());
            let ec: Vec<f32> = ps.iter().map(|p| p.ec).collect();
            let top = in_rank_order(top_keys(ps.len(), Some(k), Some(&ec), key));
            prop_assert_eq!(&top[..], &full[..k.min(full.len())]);
            let mut by_pixel = full[..k.min(full.len())].to_vec();
            by_pixel.sort_unstable();
            let keys = top_keys(ps.len(), Some(k), Some(&ec), key);
            prop_assert_eq!(pixels_of(&keys), by_pixel);
        }

        /// The sampled threshold never changes which keys are selected.
        #[test]
        fn sampled_threshold_selects_exactly(
            seed in any::<u64>(), n in 600usize..40000, k in 1usize..5000, zeros in 0usize..100,
        ) {
            // Many equal EC values (as in a converged region), a few distinct ones, and
            // now and then a negative one (never made by the EC map, but ordered all the
            // same).
            let ecs: Vec<f32> = (0..n).map(|i| {
                let h = (i as u64 ^ seed).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                match h % 100 {
                    x if x < zeros as u64 => 0.0,
                    99 => -((h >> 40) as f32),
                    _ => (h >> 40) as f32,
                }
            }).collect();
            let ps: Vec<u128> = (0..n).map(|i| {
                let h = (i as u64 ^ seed).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                Priority { ec: ecs[i], error: (h >> 20 & 0xff) as f32, count: (h & 3) as u32, pixel: i as u32 }.packed()
            }).collect();
            // Every third pixel takes no part.
            let key = |i: usize| (i % 3 != 1).then_some(ps[i]);
            let mut all: Vec<u128> = (0..n).filter_map(key).collect();
            all.sort_unstable();
            let top = top_keys(n, Some(k), Some(&ecs), key);
            // In pixel order, and exactly the k smallest.
            prop_assert!(top.windows(2).all(|p| Priority::pixel_of(p[0]) < Priority::pixel_of(p[1])));
            let mut top = top;
            top.sort_unstable();
            prop_assert_eq!(&top[..], &all[..k.min(all.len())]);
            let mut same_ec = top_keys(n, Some(k), None, key);
            same_ec.sort_unstable();
            prop_assert_eq!(&same_ec[..], &all[..k.min(all.len())]);
            prop_assert_eq!(top_keys(n, None, Some(&ecs), key).len(), all.len());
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
