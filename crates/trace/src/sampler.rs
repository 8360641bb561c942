//! Deterministic sampling: the `dim`-th random number of sample `index` of pixel `pixel`
//! in frame `frame` is a pure function of `(seed, frame, pixel, index, dim)`, so any
//! subset of pixels can be refined in any order on any thread and give the same values.
//!
//! The numbers are an Owen-scrambled Sobol sequence per pixel, shuffled per dimension
//! (Burley 2020, "Practical Hash-based Owen Scrambling", JCGT 9(4)): a 1-D draw is the
//! van der Corput sequence and a 2-D draw Sobol's first two dimensions, at an index
//! shuffled by a nested uniform scramble, each coordinate Owen-scrambled with hash-based
//! seeds taken from the key and the dimension. The first 2^k samples of a pixel are then
//! stratified in every 1-D and 2-D draw (one point in each of 2^k equal intervals, and a
//! (0, k, 2)-net), whatever k, so a pixel may take any number of samples, in any number
//! of rounds; draws of different dimensions are independent, and so are pixels. The
//! seeds come from a counter-based hash (Murmur3's 64-bit finaliser chained over the
//! key).
//!
//! [`Sampler::BlueNoise`] keeps all of that for each pixel but makes neighbouring pixels
//! dependent in the first dimensions ([`SampleKey::stream_blue`]): they share a sequence,
//! each pixel's digits flipped by its texel of a blue-noise mask, so that the error of a
//! few samples per pixel is spread toward high spatial frequencies.

use crate::blue_noise;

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

/// Spreads consecutive dimensions over the hash's input (2⁶⁴ / φ).
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// A hash-based Owen scramble of a 32-bit binary fraction (bit 31 the first digit):
/// every digit is flipped by a pseudo-random function of the digits before it (Burley
/// 2020, §3: bit-reversal around Laine & Karras's permutation, with his constants), so
/// the scrambled points keep every stratification of the unscrambled ones. The draws
/// compute it through [`laine_karras`] and [`owen_of_reversed`]; the identities they
/// rest on are tested against this definition.
#[cfg(test)]
fn owen(x: u32, seed: u32) -> u32 {
    laine_karras(x.reverse_bits(), seed).reverse_bits()
}

/// The Owen scramble on the bit-reversed fraction (bit 0 the first digit): x86
/// has no instruction to reverse bits, so the draws keep their numbers reversed where
/// they can and reverse once at the end.
#[inline(always)]
fn laine_karras(mut v: u32, seed: u32) -> u32 {
    v = v.wrapping_add(seed);
    // Multiplying by an even constant moves each bit only toward the more significant
    // end, so every bit depends on those below it: of the fraction, on the digits before
    // it.
    v ^= v.wrapping_mul(0x6c50_b47c);
    v ^= v.wrapping_mul(0xb82f_1e52);
    v ^= v.wrapping_mul(0xc7af_e638);
    v ^= v.wrapping_mul(0x8d22_f6e6);
    v
}

/// The Owen scramble (`owen` in the tests) of the number whose bit reversal is
/// `x_reversed`.
#[inline(always)]
fn owen_of_reversed(x_reversed: u32, seed: u32) -> u32 {
    laine_karras(x_reversed, seed).reverse_bits()
}

/// Sobol's second dimension of the bits of `i`: direction numbers v₁ = ½,
/// vⱼ = vⱼ₋₁ ⊕ vⱼ₋₁/2 (the primitive polynomial x + 1), bit j of `i` adding vⱼ₊₁ in
/// binary (xor); `shift` says which bit `i`'s lowest one is.
const fn sobol_second_bits(mut i: u32, shift: u32) -> u32 {
    let mut v = 1u32 << 31;
    let mut j = 0;
    while j < shift {
        v ^= v >> 1;
        j += 1;
    }
    let mut x = 0u32;
    while i != 0 {
        if i & 1 != 0 {
            x ^= v;
        }
        i >>= 1;
        v ^= v >> 1;
    }
    x
}

/// [`sobol_second_bits`] of every byte in each of the four byte positions, bit-reversed
/// (the draws keep it reversed, and reversal distributes over the exclusive or of the
/// bytes' entries): a shuffled index has high bits set, so a bit-by-bit loop would run
/// 32 rounds a draw.
const SOBOL_SECOND_BYTES_REVERSED: [[u32; 256]; 4] = {
    let mut t = [[0u32; 256]; 4];
    let mut b = 0;
    while b < 4 {
        let mut v = 0;
        while v < 256 {
            t[b][v] = sobol_second_bits(v as u32, 8 * b as u32).reverse_bits();
            v += 1;
        }
        b += 1;
    }
    t
};

/// Sobol's second dimension at index `i`, bit-reversed.
#[inline(always)]
fn sobol_second_reversed(i: u32) -> u32 {
    let t = &SOBOL_SECOND_BYTES_REVERSED;
    t[0][(i & 0xff) as usize]
        ^ t[1][(i >> 8 & 0xff) as usize]
        ^ t[2][(i >> 16 & 0xff) as usize]
        ^ t[3][(i >> 24) as usize]
}

/// Sobol's second dimension at index `i`, as a 32-bit binary fraction.
pub(crate) fn sobol_second_of(i: u32) -> u32 {
    sobol_second_reversed(i).reverse_bits()
}

/// A 32-bit binary fraction as an `f32` in [0, 1) (24 bits kept, so never 1.0).
#[cfg(test)]
fn unit(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// The values of a fraction's 24 leading digits (those an `f32` in [0, 1) keeps), a byte
/// at a time, read from the bit-reversed fraction: entry `[k][b]` is byte `k` of the reversed fraction (its
/// digits 8k + 1 to 8k + 8, last digit first) as a fraction, `reverse(b) · 2^(−8(k+1))`.
const UNIT_OF_REVERSED_BYTES: [[f32; 256]; 3] = {
    let mut t = [[0.0f32; 256]; 3];
    let mut k = 0;
    while k < 3 {
        let mut b = 0;
        while b < 256 {
            let scale = 1.0 / (1u32 << (8 * (k + 1))) as f32;
            t[k][b] = (b as u8).reverse_bits() as f32 * scale;
            b += 1;
        }
        k += 1;
    }
    t
};

/// `unit(x.reverse_bits())` without the reversal (x86 has no instruction for it: a
/// dozen shifts and masks): the sum of its three bytes' values from a table. Each is a
/// multiple of 2⁻²⁴ and together they stay below 1, so the sum is exact: the same
/// `f32`, bit for bit (test `unit_of_reversed_is_unit_of_the_reversal`).
#[inline(always)]
fn unit_of_reversed(x: u32) -> f32 {
    let t = &UNIT_OF_REVERSED_BYTES;
    t[0][(x & 0xff) as usize] + t[1][(x >> 8 & 0xff) as usize] + t[2][(x >> 16 & 0xff) as usize]
}

/// How a path's numbers are drawn: the shot's `sampler` key itself, one type from the
/// shot file to the integrator. `Owen` gives every pixel its own sequence
/// ([`SampleKey::stream`]: white-noise error across pixels); `BlueNoise` lets the first
/// dimensions share one Owen-scrambled Sobol sequence per 64 × 64 tile, each pixel's
/// digitally shifted (its leading digits flipped) by its texel of the [`blue_noise`]
/// mask ([`SampleKey::stream_blue`]): neighbouring pixels then take points far apart,
/// so the error of a few samples a pixel moves toward high spatial frequencies (after
/// Georgiev & Fajardo 2016's dithered sampling, which shifts modulo 1). A digital shift
/// keeps every stratification of the pixel's own samples, so its variance is the same
/// as under `Owen` (a toroidal shift measured 4–5 % more relMSE); later dimensions are
/// drawn as by `Owen`.
pub use attend_scene::SamplerSpec as Sampler;

/// Texels between the mask positions of consecutive blue-noise dimensions: multiples of
/// (1, 28) up to the 39th lie at least 8.06 texels apart on the 64-texel torus (found by
/// search), beyond the few texels over which blue noise is correlated, so that the draws
/// of one pixel stay independent of each other.
const DIMENSION_STEP: [u32; 2] = [1, 28];

impl SampleKey {
    /// A stream of numbers for this sample, every dimension drawn as by
    /// [`Sampler::Owen`].
    #[inline]
    pub fn stream(&self) -> SampleStream {
        let a = fmix64(self.seed ^ GOLDEN);
        SampleStream {
            base: fmix64(a ^ ((self.frame as u64) << 32 | self.pixel as u64)),
            index_reversed: self.index.reverse_bits(),
            dim: 0,
        }
    }

    /// A stream whose dimensions below `dims` are drawn as by [`Sampler::BlueNoise`], for
    /// the pixel at column `x` and row `y` (the pixel this key names).
    #[inline]
    pub fn stream_blue(&self, x: u32, y: u32, dims: u32) -> BlueNoiseStream {
        let shared = fmix64(fmix64(self.seed ^ GOLDEN.rotate_left(17)) ^ self.frame as u64);
        // The mask's alignment moves with the seed and the frame, so that renders with
        // other seeds, and consecutive frames, do not repeat one pattern.
        let size = blue_noise::SIZE as u32;
        BlueNoiseStream {
            own: self.stream(),
            shared,
            texel: [
                x.wrapping_add(shared as u32 % size),
                y.wrapping_add((shared >> 32) as u32 % size),
            ],
            dims,
        }
    }

    /// The `dim`-th number of this sample drawn alone (as [`Draws::next_1d`]), in
    /// [0, 1).
    pub fn get(&self, dim: u32) -> f32 {
        let mut s = self.stream();
        s.dim = dim;
        s.next_1d()
    }
}

/// What a path draws its numbers from, dimension by dimension: [`SampleStream`] or
/// [`BlueNoiseStream`] (the integrator is generic over it, so that the independent
/// draws pay nothing for the blue-noise ones).
pub trait Draws {
    /// The next number in [0, 1): one stratified dimension.
    fn next_1d(&mut self) -> f32;
    /// Two numbers, stratified together (a 2-D Sobol point): for a pixel position, a
    /// point on a light, a direction.
    fn next_2d(&mut self) -> (f32, f32);
    /// Passes over `n` dimensions without drawing them (a draw the caller does not need
    /// costs nothing, and the dimensions after it stay where they were).
    fn skip(&mut self, n: u32);
    /// Jumps to dimension `dim` (so every bounce can start at a fixed dimension).
    fn at(&mut self, dim: u32) -> &mut Self;
    /// The next number in [0, 1) where `used`; else 0, its dimension passed over
    /// without drawing it (see [`Draws::skip`]).
    #[inline]
    fn next_1d_if(&mut self, used: bool) -> f32 {
        if used {
            self.next_1d()
        } else {
            self.skip(1);
            0.0
        }
    }
}

/// The numbers of one sample, dimension by dimension.
#[derive(Clone, Copy, Debug)]
pub struct SampleStream {
    /// Hash of (seed, frame, pixel): the pixel's scrambles.
    base: u64,
    /// The sample's number within its pixel, bit-reversed.
    index_reversed: u32,
    dim: u32,
}

impl SampleStream {
    /// Hash of the draw at the current dimension: the seeds of its index shuffle (low
    /// half) and of its first coordinate's scramble (high half).
    #[inline(always)]
    fn seeds(&self) -> u64 {
        fmix64(self.base ^ (self.dim as u64 + 1).wrapping_mul(GOLDEN))
    }

    /// The 1-D point of this sample under the seeds `h`, as a bit-reversed 32-bit
    /// fraction (moving on one dimension).
    #[inline(always)]
    fn point_1d_reversed(&mut self, h: u64) -> u32 {
        self.dim += 1;
        // The shuffled index i = owen(index), and the van der Corput point of i, owen-
        // scrambled: owen(reverse(i)) = reverse(laine_karras(i)).
        let i = owen_of_reversed(self.index_reversed, h as u32);
        laine_karras(i, (h >> 32) as u32)
    }

    /// The 2-D point of this sample under the seeds `h`, as bit-reversed 32-bit
    /// fractions (moving on two dimensions).
    #[inline(always)]
    fn point_2d_reversed(&mut self, h: u64) -> (u32, u32) {
        let g = fmix64(h ^ GOLDEN);
        self.dim += 2;
        let i = owen_of_reversed(self.index_reversed, h as u32);
        (
            laine_karras(i, (h >> 32) as u32),
            laine_karras(sobol_second_reversed(i), g as u32),
        )
    }
}

impl Draws for SampleStream {
    #[inline]
    fn next_1d(&mut self) -> f32 {
        unit_of_reversed(self.point_1d_reversed(self.seeds()))
    }
    #[inline]
    fn next_2d(&mut self) -> (f32, f32) {
        let (x, y) = self.point_2d_reversed(self.seeds());
        (unit_of_reversed(x), unit_of_reversed(y))
    }
    #[inline]
    fn skip(&mut self, n: u32) {
        self.dim += n;
    }
    #[inline]
    fn at(&mut self, dim: u32) -> &mut Self {
        self.dim = dim;
        self
    }
}

/// The numbers of one sample under [`Sampler::BlueNoise`]: its first dimensions drawn
/// from the sequence its 64 × 64 tile shares, digits flipped by the pixel's texel of the
/// mask; the rest as [`SampleStream`] draws them.
#[derive(Clone, Copy, Debug)]
pub struct BlueNoiseStream {
    /// The pixel's own stream: its dimension, and the draws past the blue ones.
    own: SampleStream,
    /// Hash of (seed, frame): the scrambles the pixels of a tile share.
    shared: u64,
    /// The pixel's position on the mask (before a dimension's own step).
    texel: [u32; 2],
    /// Dimensions below this are blue noise.
    dims: u32,
}

/// Odd multipliers (from SplitMix64's finaliser): `TILE_SPREAD` spreads a tile's
/// coordinates over the hash's input before the dimension is mixed in, `OWN_DIGITS`
/// turns a pixel's hash and a dimension into the digits below the mask's.
const TILE_SPREAD: u64 = 0xBF58_476D_1CE4_E5B9;
const OWN_DIGITS: u64 = 0x94D0_49BB_1331_11EB;

impl BlueNoiseStream {
    /// The seeds the tile shares at the current dimension (as [`SampleStream::seeds`]),
    /// and the digits the pixel's coordinates then flip (exclusive or), bit-reversed as
    /// the points they flip are.
    #[inline(always)]
    fn seeds(&self) -> (u64, [u32; 2]) {
        let dim = self.own.dim;
        let [x, y] =
            [0, 1].map(|a| self.texel[a].wrapping_add(dim.wrapping_mul(DIMENSION_STEP[a])));
        let size = blue_noise::SIZE as u32;
        let tile = ((y / size) as u64) << 32 | (x / size) as u64;
        let [dx, dy] = blue_noise::texel(x, y);
        let salt = (dim as u64 + 1).wrapping_mul(GOLDEN);
        // The mask sets the first 16 digits flipped; the rest are the pixel's own, lest
        // a draw that magnifies part of its interval (a light among many, then a point
        // on it) read digits the whole tile shares. They need no more than a multiply's
        // high bits of the pixel's hash: they only dither below 2^-16.
        let own = (self.own.base ^ salt).wrapping_mul(OWN_DIGITS);
        (
            fmix64(self.shared ^ tile.wrapping_mul(TILE_SPREAD) ^ salt),
            [
                (dx as u32) << 16 | (own >> 48) as u32,
                (dy as u32) << 16 | (own >> 32) as u32 & 0xffff,
            ]
            .map(u32::reverse_bits),
        )
    }
}

impl Draws for BlueNoiseStream {
    #[inline]
    fn next_1d(&mut self) -> f32 {
        if self.own.dim >= self.dims {
            return self.own.next_1d();
        }
        let (h, flip) = self.seeds();
        unit_of_reversed(self.own.point_1d_reversed(h) ^ flip[0])
    }
    #[inline]
    fn next_2d(&mut self) -> (f32, f32) {
        if self.own.dim >= self.dims {
            return self.own.next_2d();
        }
        let (h, flip) = self.seeds();
        let (x, y) = self.own.point_2d_reversed(h);
        (unit_of_reversed(x ^ flip[0]), unit_of_reversed(y ^ flip[1]))
    }
    #[inline]
    fn skip(&mut self, n: u32) {
        self.own.skip(n)
    }
    #[inline]
    fn at(&mut self, dim: u32) -> &mut Self {
        self.own.at(dim);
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

    /// The first 2^k samples of a pixel are stratified: one in each of 2^k intervals of a
    /// 1-D draw, and a (0, k, 2)-net in a 2-D draw (one point in every elementary box
    /// of area 2^-k, of every shape) — for each k, so that any power-of-two prefix is.
    #[test]
    fn every_power_of_two_prefix_is_stratified() {
        for pixel in [0u32, 17, 4711] {
            for dim in [0u32, 2, 11, 38] {
                for k in 0..=8u32 {
                    let n = 1u32 << k;
                    let draws: Vec<(f32, (f32, f32))> = (0..n)
                        .map(|index| {
                            let key = SampleKey {
                                seed: 3,
                                frame: 1,
                                pixel,
                                index,
                            };
                            let mut s = key.stream();
                            s.at(dim);
                            let one = s.next_1d();
                            s.at(dim);
                            (one, s.next_2d())
                        })
                        .collect();
                    let mut seen = vec![false; n as usize];
                    for &(x, _) in &draws {
                        let cell = (x * n as f32) as usize;
                        assert!(!seen[cell], "1-D: two of {n} in one interval");
                        seen[cell] = true;
                    }
                    let points: Vec<(f32, f32)> = draws.iter().map(|d| d.1).collect();
                    assert_net(&points, k);
                }
            }
        }
    }

    /// The shortcuts the draws take: owen(reverse(i)) = reverse(laine_karras(i)), owen
    /// of a reversed number, and the reversed Sobol tables against the bit-by-bit
    /// definition.
    #[test]
    fn reversal_shortcuts_equal_the_definitions() {
        let mut x = 0x1234_5678u32;
        for _ in 0..10_000 {
            x = x.wrapping_mul(0x9E37_79B9).wrapping_add(0x7F4A_7C15);
            let seed = x.rotate_left(13) ^ 0xdead_beef;
            assert_eq!(
                owen(x.reverse_bits(), seed),
                laine_karras(x, seed).reverse_bits()
            );
            assert_eq!(owen(x, seed), owen_of_reversed(x.reverse_bits(), seed));
            assert_eq!(
                sobol_second_bits(x, 0).reverse_bits(),
                sobol_second_reversed(x)
            );
        }
    }

    /// The draws' conversion of a reversed fraction is the reversal's conversion, bit
    /// for bit: at every value of each byte alone (the tables' entries), the extremes,
    /// and pseudo-random words.
    #[test]
    fn unit_of_reversed_is_unit_of_the_reversal() {
        let bytes = (0..3).flat_map(|k| (0..256u32).map(move |b| b << (8 * k)));
        let mut x = 0x8765_4321u32;
        let random = (0..100_000).map(move |_| {
            x = x.wrapping_mul(0x9E37_79B9).wrapping_add(0x7F4A_7C15);
            x
        });
        for v in bytes
            .chain([0, 1, u32::MAX, 0xff_ffff, 0x8000_0000])
            .chain(random)
        {
            assert_eq!(
                unit_of_reversed(v).to_bits(),
                unit(v.reverse_bits()).to_bits(),
                "{v:#010x}"
            );
            assert!(unit_of_reversed(v) < 1.0);
        }
    }

    /// The byte tables give Sobol's second dimension bit for bit. Its first values, in
    /// index order (not Gray-code order), from v₁ = 0.1₂, v₂ = 0.11₂, v₃ = 0.101₂:
    /// 0, v₁, v₂, v₁ ⊕ v₂ = 0.01₂, v₃, v₃ ⊕ v₁ = 0.001₂, v₃ ⊕ v₂ = 0.011₂, all three 0.111₂.
    #[test]
    fn sobol_second_dimension() {
        let first: Vec<f64> = (0..8)
            .map(|i| sobol_second_of(i) as f64 / 2f64.powi(32))
            .collect();
        assert_eq!(first, [0.0, 0.5, 0.75, 0.25, 0.625, 0.125, 0.375, 0.875]);
        for i in (0..1u32 << 16).chain([u32::MAX, 0x8000_0001, 0xdead_beef]) {
            assert_eq!(sobol_second_of(i), sobol_second_bits(i, 0), "index {i}");
        }
    }

    /// Different dimensions, and the same dimension of different pixels, are scrambled
    /// independently: their correlation over many samples is within noise.
    #[test]
    fn dimensions_and_pixels_are_independent() {
        let n = 4096u32;
        let draw = |pixel: u32, dim: u32, index: u32| {
            SampleKey {
                seed: 9,
                frame: 0,
                pixel,
                index,
            }
            .get(dim)
        };
        for (a, b) in [((0, 0), (0, 1)), ((0, 2), (0, 7)), ((5, 3), (6, 3))] {
            let r: f64 = (0..n)
                .map(|i| (draw(a.0, a.1, i) as f64 - 0.5) * (draw(b.0, b.1, i) as f64 - 0.5))
                .sum::<f64>()
                / n as f64
                / (1.0 / 12.0);
            assert!(r.abs() < 4.0 / (n as f64).sqrt(), "{a:?} vs {b:?}: r = {r}");
        }
    }

    /// `points` (2^k of them) form a (0, k, 2)-net: one in every elementary box of area
    /// 2^-k, of every shape.
    fn assert_net(points: &[(f32, f32)], k: u32) {
        let n = 1usize << k;
        assert_eq!(points.len(), n);
        for a in 0..=k {
            let (nx, ny) = (1usize << a, 1usize << (k - a));
            let mut seen = vec![false; n];
            for &(x, y) in points {
                let cell = (y * ny as f32) as usize * nx + (x * nx as f32) as usize;
                assert!(!seen[cell], "2-D: two of {n} in one {nx}×{ny} box");
                seen[cell] = true;
            }
        }
    }

    /// Low-frequency power (radius ≤ n/8) of the phases `v(x, y)` over an n × n grid,
    /// as a fraction of white noise's.
    fn low_power(n: usize, v: impl Fn(u32, u32) -> f32) -> f64 {
        let phases: Vec<f64> = (0..n * n)
            .map(|t| v((t % n) as u32, (t / n) as u32) as f64)
            .collect();
        crate::blue_noise::low_frequency_power(&phases, n, n / 8)
    }

    fn draw(blue: bool, x: u32, y: u32, index: u32, dim: u32) -> (f32, f32) {
        let key = SampleKey {
            seed: 3,
            frame: 2,
            pixel: y * 64 + x,
            index,
        };
        if blue {
            key.stream_blue(x, y, 20).at(dim).next_2d()
        } else {
            key.stream().at(dim).next_2d()
        }
    }

    /// Blue noise: over 64 × 64 pixels, the first coordinate of a blue-noise draw has at
    /// low frequencies (up to 8 cycles across) a small part of the power that
    /// independent pixels give (measured: 0.13–0.28 of white noise's, against 0.79–1.29
    /// for independent pixels), for each of the first samples and several dimensions.
    #[test]
    fn blue_noise_draws_are_blue_across_pixels() {
        for index in 0..4 {
            for dim in [0u32, 2, 11] {
                let blue = low_power(64, |x, y| draw(true, x, y, index, dim).0);
                let white = low_power(64, |x, y| draw(false, x, y, index, dim).0);
                assert!(
                    blue < 0.4 && white > 0.5,
                    "sample {index}, dim {dim}: {blue} against {white}"
                );
            }
        }
    }

    /// A pixel's blue-noise draws keep every stratification of its own samples (the
    /// digital shift carries elementary intervals onto elementary intervals), and
    /// dimensions past the blue ones are drawn exactly as without them.
    #[test]
    fn blue_noise_draws_keep_every_stratification() {
        for (x, y) in [(0u32, 0u32), (17, 5), (63, 40)] {
            for dim in [0u32, 2, 11] {
                for k in 0..=8u32 {
                    let n = 1u32 << k;
                    let points: Vec<(f32, f32)> =
                        (0..n).map(|i| draw(true, x, y, i, dim)).collect();
                    assert_net(&points, k);
                }
            }
            for index in 0..8 {
                assert_eq!(draw(true, x, y, index, 20), draw(false, x, y, index, 20));
            }
        }
    }
}
