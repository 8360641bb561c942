//! A set of pixels as one bit per pixel, row by row: what changed since the EC map was
//! last brought up to date ([`crate::ec_map_update`]).
//!
//! ```
//! use attend_perception::PixelMask;
//!
//! let mut m = PixelMask::new(100, 3);
//! m.insert(2 * 100 + 70);
//! assert!(m.contains(270) && !m.contains(269));
//! assert_eq!(m.len(), 1);
//! m.clear();
//! assert!(!m.contains(270));
//! ```

/// One bit per pixel of a `width × height` image; each row starts a new 64-bit word, so
/// bands of rows can be handed to threads separately ([`PixelMask::words_mut`]).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PixelMask {
    width: usize,
    height: usize,
    /// Words per row.
    words: usize,
    bits: Vec<u64>,
}

impl PixelMask {
    /// The empty set.
    pub fn new(width: usize, height: usize) -> Self {
        let words = width.div_ceil(64);
        Self {
            width,
            height,
            words,
            bits: vec![0; words * height],
        }
    }

    /// The set of the pixels `i` (row-major index) for which `f(i)` holds, rows in
    /// parallel.
    pub fn from_fn(width: usize, height: usize, f: impl Fn(usize) -> bool + Sync) -> Self {
        use rayon::prelude::*;
        let mut m = Self::new(width, height);
        if m.words > 0 {
            m.bits
                .par_chunks_mut(m.words)
                .enumerate()
                .for_each(|(y, row)| {
                    for x in 0..width {
                        if f(y * width + x) {
                            row[x / 64] |= 1 << (x % 64);
                        }
                    }
                });
        }
        m
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// 64-bit words per row.
    pub fn words_per_row(&self) -> usize {
        self.words
    }

    /// Adds pixel `i` (row-major index).
    pub fn insert(&mut self, i: usize) {
        let (x, y) = (i % self.width, i / self.width);
        self.bits[y * self.words + x / 64] |= 1 << (x % 64);
    }

    /// Whether pixel `i` is in the set.
    pub fn contains(&self, i: usize) -> bool {
        let (x, y) = (i % self.width, i / self.width);
        self.bits[y * self.words + x / 64] >> (x % 64) & 1 == 1
    }

    /// How many pixels are in the set.
    pub fn len(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.bits.iter().all(|&w| w == 0)
    }

    /// Empties the set.
    pub fn clear(&mut self) {
        self.bits.fill(0);
    }

    /// The words of row `y` (bit `x % 64` of word `x / 64` is pixel x).
    pub fn row(&self, y: usize) -> &[u64] {
        &self.bits[y * self.words..(y + 1) * self.words]
    }

    /// The words, all rows, in order.
    pub fn words(&self) -> &[u64] {
        &self.bits
    }

    /// The words, all rows, in order (for parallel iteration over bands of rows).
    pub fn words_mut(&mut self) -> &mut [u64] {
        &mut self.bits
    }
}

/// The words of `row` that overlap the pixels `xs`, each masked to them, with the index
/// of the word.
fn words_in(row: &[u64], xs: std::ops::Range<usize>) -> impl Iterator<Item = (usize, u64)> + '_ {
    let (a, b) = (xs.start, xs.end);
    (a / 64..b.div_ceil(64).min(row.len())).filter_map(move |k| {
        let lo = if k == a / 64 { a % 64 } else { 0 };
        let hi = (b - k * 64).min(64);
        (lo < hi).then(|| {
            let mask = (u64::MAX << lo) & (u64::MAX >> (64 - hi));
            (k, row[k] & mask)
        })
    })
}

/// Whether any pixel of `row` with x in `xs` is in the set.
pub(crate) fn any_in(row: &[u64], xs: std::ops::Range<usize>) -> bool {
    words_in(row, xs).any(|(_, w)| w != 0)
}

/// The pixels of `row` in the set with x in `xs`, ascending.
pub(crate) fn bits_of(row: &[u64], xs: std::ops::Range<usize>) -> impl Iterator<Item = usize> + '_ {
    words_in(row, xs).flat_map(|(k, mut w)| {
        std::iter::from_fn(move || {
            (w != 0).then(|| {
                let b = w.trailing_zeros() as usize;
                w &= w - 1;
                k * 64 + b
            })
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The mask agrees with a set of indices, row queries included.
        #[test]
        fn behaves_as_a_set(w in 1usize..200, h in 1usize..5, picks in proptest::collection::vec(any::<u32>(), 0..60),
                            a in 0usize..200, len in 0usize..200) {
            let n = w * h;
            let mut m = PixelMask::new(w, h);
            let mut set = std::collections::BTreeSet::new();
            for p in picks {
                let i = p as usize % n;
                m.insert(i);
                set.insert(i);
            }
            for i in 0..n {
                prop_assert_eq!(m.contains(i), set.contains(&i));
            }
            let (a, b) = (a.min(w), (a + len).min(w));
            for y in 0..h {
                let expect: Vec<usize> = set.iter().filter(|&&i| i / w == y).map(|&i| i % w).collect();
                prop_assert_eq!(bits_of(m.row(y), 0..w).collect::<Vec<_>>(), expect.clone());
                let inside: Vec<usize> = expect.iter().copied().filter(|x| (a..b).contains(x)).collect();
                prop_assert_eq!(bits_of(m.row(y), a..b).collect::<Vec<_>>(), inside);
            }
            prop_assert_eq!(m.len(), set.len());
            prop_assert_eq!(m.is_empty(), set.is_empty());
            m.clear();
            prop_assert!((0..n).all(|i| !m.contains(i)));
        }
    }
}
