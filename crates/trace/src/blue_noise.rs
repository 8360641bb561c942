//! A tileable mask of 2-D blue noise: 64 × 64 texels, each a point of [0, 1)², placed so
//! that texels holding nearby points lie far apart (after Georgiev & Fajardo 2016,
//! "Blue-noise dithered sampling", SIGGRAPH talk: swaps that lower a Gaussian energy over
//! both distances, here with kernels narrow in the points as well, see
//! [`SIGMA_VALUE`]). The set of points is a (0, 12, 2)-net (Sobol's first 4096 points),
//! so every channel is exactly uniform over the mask; only where each point sits is
//! optimised. [`crate::sampler::Sampler::BlueNoise`] flips a shared sequence's leading
//! digits by it, which moves the error of a few samples per pixel toward high spatial
//! frequencies, where the eye is least sensitive.
//!
//! The mask is generated once ([`generate`], by `cargo run --release -p attend-trace
//! --example blue_noise_mask`) and stored in `blue_noise_64.bin`: 4096 texels, row by
//! row, each two little-endian 16-bit fractions.

/// Texels along each side of the mask.
pub const SIZE: usize = 64;

/// Spatial width of the energy's kernel, texels (Georgiev & Fajardo's σᵢ).
pub const SIGMA_SPACE: f64 = 2.1;
/// Width of the energy's kernel over the points, in the unit square: about the spacing
/// of the ~28 points within 3 texels of one, so that points closer than that are kept
/// apart on the mask and any box of values is held by texels spread like blue noise.
/// (Georgiev & Fajardo's σₛ = 1 over distances up to 0.7 is nearly linear: it rewards
/// neighbours half a period apart and leaves regions of like values in between.)
pub const SIGMA_VALUE: f64 = 0.12;
/// Width of the kernels over each coordinate alone: the spacing of 28 values on the
/// line, so that a 1-D draw (one channel) is blue noise too.
pub const SIGMA_CHANNEL: f64 = 0.035;
/// Texels either side of a texel that its energy counts: exp(−(7/2.1)²) < 2·10⁻⁵, so
/// farther texels change nothing a swap decides.
const RADIUS: i32 = 7;

const MASK_BYTES: &[u8; SIZE * SIZE * 4] = include_bytes!("blue_noise_64.bin");

/// The stored mask, decoded at compile time: texel (x, y) is `MASK[y * SIZE + x]`, each
/// coordinate a 16-bit binary fraction.
pub static MASK: [[u16; 2]; SIZE * SIZE] = {
    let mut m = [[0u16; 2]; SIZE * SIZE];
    let mut i = 0;
    while i < SIZE * SIZE {
        let b = &MASK_BYTES;
        m[i] = [
            u16::from_le_bytes([b[4 * i], b[4 * i + 1]]),
            u16::from_le_bytes([b[4 * i + 2], b[4 * i + 3]]),
        ];
        i += 1;
    }
    m
};

/// The mask's texel at (x, y), wrapping around (the mask tiles the plane).
#[inline(always)]
pub fn texel(x: u32, y: u32) -> [u16; 2] {
    MASK[(y as usize % SIZE) * SIZE + x as usize % SIZE]
}

/// SplitMix64: the generator's own random numbers, so that the stored mask can be
/// regenerated bit for bit.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Fisher–Yates shuffle of `values` by [`splitmix`] from `state`.
fn shuffle<T>(values: &mut [T], state: &mut u64) {
    for i in (1..values.len()).rev() {
        let j = (splitmix(state) % (i as u64 + 1)) as usize;
        values.swap(i, j);
    }
}

/// Distance between two 16-bit fractions on the unit circle.
fn wrapped(a: u16, b: u16) -> f64 {
    let d = a.wrapping_sub(b).min(b.wrapping_sub(a));
    d as f64 / 65536.0
}

/// A `size` × `size` mask of 2-D blue noise: Sobol's first `size²` points (`size` a power
/// of two), shuffled, then `swaps` random pairs of texels tried and each swap kept where
/// it lowers the energy Σ exp(−‖p − q‖²/σᵢ²)·(exp(−‖v_p − v_q‖²/σᵥ²) + Σ_c exp(−(v_p,c −
/// v_q,c)²/σ_c²)) over pairs of texels p, q holding points v (distances on the torus,
/// in texels and in the unit square; c each coordinate).
pub fn generate(size: usize, swaps: u64, seed: u64) -> Vec<[u16; 2]> {
    // 16-bit coordinates hold a net of at most 2^16 points exactly.
    assert!(
        size.is_power_of_two() && (4..=256).contains(&size),
        "a power of two from 4 to 256"
    );
    let n = size * size;
    let mut values: Vec<[u16; 2]> = (0..n as u32)
        .map(|i| {
            let x = i.reverse_bits();
            let y = crate::sampler::sobol_second_of(i);
            [(x >> 16) as u16, (y >> 16) as u16]
        })
        .collect();
    let mut state = seed;
    shuffle(&mut values, &mut state);
    let weights: Vec<(i32, i32, f64)> = (-RADIUS..=RADIUS)
        .flat_map(|dy| (-RADIUS..=RADIUS).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| (dx, dy) != (0, 0))
        .map(|(dx, dy)| {
            let r2 = (dx * dx + dy * dy) as f64;
            (dx, dy, (-r2 / (SIGMA_SPACE * SIGMA_SPACE)).exp())
        })
        .collect();
    let s = size as i32;
    let at = |x: i32, y: i32| (y.rem_euclid(s) * s + x.rem_euclid(s)) as usize;
    // The energy of the pairs texel `t` is part of, were it to hold `v`.
    let energy = |values: &[[u16; 2]], t: usize, v: [u16; 2]| -> f64 {
        let (x, y) = ((t % size) as i32, (t / size) as i32);
        weights
            .iter()
            .map(|&(dx, dy, w)| {
                let u = values[at(x + dx, y + dy)];
                let (a, b) = (wrapped(u[0], v[0]), wrapped(u[1], v[1]));
                let k = |d2: f64, s: f64| (-d2 / (s * s)).exp();
                w * (k(a * a + b * b, SIGMA_VALUE)
                    + k(a * a, SIGMA_CHANNEL)
                    + k(b * b, SIGMA_CHANNEL))
            })
            .sum()
    };
    for _ in 0..swaps {
        let r = splitmix(&mut state);
        let (a, b) = ((r % n as u64) as usize, ((r >> 32) % n as u64) as usize);
        if a == b {
            continue;
        }
        let (va, vb) = (values[a], values[b]);
        let before = energy(&values, a, va) + energy(&values, b, vb);
        values.swap(a, b);
        let after = energy(&values, a, vb) + energy(&values, b, va);
        if after >= before {
            values.swap(a, b);
        }
    }
    values
}

/// Mean power at frequencies of radius at most `r` (cycles per `size`, zero excluded)
/// of a `size` × `size` field of phases (row by row, values in [0, 1)), as a fraction of
/// white noise's. The sampler adds or flips them modulo 1, so 0.99 lies next to 0.01:
/// the field transformed is exp(2πi·v), by a direct discrete Fourier sum; for values
/// uniform and independent its mean power is 1 at every frequency but zero.
#[cfg(test)]
pub(crate) fn low_frequency_power(phases: &[f64], size: usize, r: usize) -> f64 {
    let tau = 2.0 * std::f64::consts::PI;
    let (mut sum, mut count) = (0.0, 0);
    for fy in 0..=r {
        for fx in 0..=r {
            if (fx, fy) == (0, 0) || fx * fx + fy * fy > r * r {
                continue;
            }
            let (mut re, mut im) = (0.0, 0.0);
            for (t, v) in phases.iter().enumerate() {
                let (x, y) = ((t % size) as f64, (t / size) as f64);
                let phase = tau * v - tau * (fx as f64 * x + fy as f64 * y) / size as f64;
                re += phase.cos();
                im += phase.sin();
            }
            sum += (re * re + im * im) / (size * size) as f64;
            count += 1;
        }
    }
    sum / count as f64
}

/// The mask as stored: texels row by row, each coordinate a little-endian `u16`.
pub fn encode(mask: &[[u16; 2]]) -> Vec<u8> {
    mask.iter()
        .flat_map(|[x, y]| x.to_le_bytes().into_iter().chain(y.to_le_bytes()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Mean power of one channel of a `size`² mask at frequencies of radius at most
    /// `r` (cycles per mask), zero excluded.
    fn low_power(mask: &[[u16; 2]], size: usize, channel: usize, r: usize) -> f64 {
        let phases: Vec<f64> = mask.iter().map(|v| v[channel] as f64 / 65536.0).collect();
        low_frequency_power(&phases, size, r)
    }

    /// The stored mask holds a (0, 12, 2)-net: one point in every elementary box of
    /// area 1/4096, of every shape, so each channel alone is exactly uniform.
    #[test]
    fn the_stored_mask_is_a_net() {
        for a in 0..=12u32 {
            let (nx, ny) = (1usize << a, 1usize << (12 - a));
            let mut seen = vec![false; SIZE * SIZE];
            for v in MASK.iter() {
                let cell = ((v[1] as usize * ny) >> 16) * nx + ((v[0] as usize * nx) >> 16);
                assert!(!seen[cell], "two points in one {nx}×{ny} box");
                seen[cell] = true;
            }
        }
    }

    /// Blue noise: the stored mask's power at low spatial frequencies (up to 8 cycles
    /// across its 64 texels, an eighth of the band) is a small fraction of white noise's
    /// (measured 0.11).
    /// White noise has mean power 1 there; the texels' positions shuffled at random give
    /// about that (the check below measures it, so the bound is not assumed).
    #[test]
    fn the_stored_mask_is_blue() {
        let mut shuffled = MASK.to_vec();
        shuffle(&mut shuffled, &mut 1);
        for channel in 0..2 {
            let white = low_power(&shuffled, SIZE, channel, 8);
            assert!((white - 1.0).abs() < 0.3, "white: {white}");
            let blue = low_power(&MASK, SIZE, channel, 8);
            assert!(
                blue < 0.2 * white,
                "channel {channel}: {blue} against white {white}"
            );
        }
    }

    /// Each swap kept lowers the energy, so more swaps leave less power at low
    /// frequencies; and the generator is deterministic.
    #[test]
    fn swaps_move_power_to_high_frequencies() {
        let none = generate(16, 0, 5);
        let some = generate(16, 20_000, 5);
        assert_eq!(some, generate(16, 20_000, 5));
        for channel in 0..2 {
            assert!(low_power(&some, 16, channel, 2) < 0.5 * low_power(&none, 16, channel, 2));
        }
    }
}
