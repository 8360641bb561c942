//! Deterministic sampling: the `dim`-th random number of sample `index` of pixel `pixel`
//! in frame `frame` is a pure function of `(seed, frame, pixel, index, dim)`, so any
//! subset of pixels can be refined in any order on any thread and give the same values.
//!
//! The numbers come from a counter-based hash (a keyed, 64-bit finaliser chain in the
//! style of SplitMix64 / Murmur3's fmix64 — statistically strong, cheap, and stateless).
//! They are independent uniform variates, not a low-discrepancy sequence.

/// Identifies one pixel sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SampleKey {
    /// The render's seed.
    pub seed: u64,
    /// Frame number.
    pub frame: u32,
    /// Pixel index (y · width + x).
    pub pixel: u32,
    /// Sample number within the pixel (0, 1, 2, …).
    pub index: u32,
}

/// Murmur3's 64-bit finaliser.
#[inline(always)]
fn fmix64(mut k: u64) -> u64 {
    k ^= k >> 33;
    k = k.wrapping_mul(0xff51_afd7_ed55_8ccd);
    k ^= k >> 33;
    k = k.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    k ^ (k >> 33)
}

impl SampleKey {
    /// A stream of numbers for this sample.
    #[inline]
    pub fn stream(&self) -> SampleStream {
        let a = fmix64(self.seed ^ 0x9E37_79B9_7F4A_7C15);
        let b = fmix64(a ^ ((self.frame as u64) << 32 | self.pixel as u64));
        SampleStream {
            base: fmix64(b ^ (self.index as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)),
            dim: 0,
        }
    }

    /// The `dim`-th number of this sample, in [0, 1).
    pub fn get(&self, dim: u32) -> f32 {
        let mut s = self.stream();
        s.dim = dim;
        s.next_1d()
    }
}

/// The numbers of one sample, dimension by dimension.
#[derive(Clone, Copy, Debug)]
pub struct SampleStream {
    base: u64,
    dim: u32,
}

impl SampleStream {
    /// The next number in [0, 1) (24 bits of precision, so never 1.0).
    #[inline]
    pub fn next_1d(&mut self) -> f32 {
        let h = fmix64(self.base ^ (self.dim as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        self.dim += 1;
        (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// Two numbers.
    #[inline]
    pub fn next_2d(&mut self) -> (f32, f32) {
        (self.next_1d(), self.next_1d())
    }

    /// Jumps to dimension `dim` (so every bounce can start at a fixed dimension).
    pub fn at(&mut self, dim: u32) -> &mut Self {
        self.dim = dim;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_values_in_any_order() {
        let keys: Vec<SampleKey> = (0..200)
            .map(|i| SampleKey {
                seed: 7,
                frame: i % 3,
                pixel: i * 37,
                index: i % 5,
            })
            .collect();
        let forward: Vec<Vec<f32>> = keys
            .iter()
            .map(|k| (0..16).map(|d| k.get(d)).collect())
            .collect();
        let mut backward: Vec<Vec<f32>> = keys
            .iter()
            .rev()
            .map(|k| {
                let mut s = k.stream();
                (0..16).map(|_| s.next_1d()).collect()
            })
            .collect();
        backward.reverse();
        assert_eq!(forward, backward);
    }

    #[test]
    fn uniform_and_uncorrelated() {
        // χ² over 64 bins of 64k draws: 63 degrees of freedom, the 99.9 % quantile is 103.4.
        let mut bins = [0u32; 64];
        let mut corr = 0.0f64;
        let n = 65_536;
        for i in 0..n {
            let k = SampleKey {
                seed: 1,
                frame: 0,
                pixel: i,
                index: 0,
            };
            let mut s = k.stream();
            let (a, b) = s.next_2d();
            bins[(a * 64.0) as usize] += 1;
            corr += (a as f64 - 0.5) * (b as f64 - 0.5);
        }
        let e = n as f64 / 64.0;
        let chi2: f64 = bins.iter().map(|&o| (o as f64 - e).powi(2) / e).sum();
        assert!(chi2 < 103.4, "χ² = {chi2}");
        // Correlation of consecutive dimensions: |r| < 4σ = 4/√n.
        let r = corr / n as f64 / (1.0 / 12.0);
        assert!(r.abs() < 4.0 / (n as f64).sqrt(), "r = {r}");
    }
}
