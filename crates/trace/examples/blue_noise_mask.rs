//! Regenerates the sampler's blue-noise mask, `crates/trace/src/blue_noise_64.bin`:
//!
//! ```text
//! cargo run --release -p attend-trace --example blue_noise_mask [OUT]
//! ```
//!
//! Deterministic: the same swaps from the same seed give the same file.
use attend_trace::blue_noise::{SIZE, encode, generate};

/// Pairs of texels tried: 600 a texel, past which the energy no longer falls visibly.
const SWAPS: u64 = 600 * (SIZE * SIZE) as u64;
/// The generator's seed.
const SEED: u64 = 0x0b1e_0015e;

fn main() -> std::io::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/src/blue_noise_64.bin").into());
    let mask = generate(SIZE, SWAPS, SEED);
    let tmp = format!("{out}.tmp");
    std::fs::write(&tmp, encode(&mask))?;
    std::fs::rename(&tmp, &out)?;
    println!("wrote {out}: {SIZE}×{SIZE} texels, {SWAPS} swaps tried");
    Ok(())
}
