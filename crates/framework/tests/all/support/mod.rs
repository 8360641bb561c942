//! What the framework's tests and its overhead benchmark share.

/// A uniform number in [0, 1) from a 64-bit key (a splitmix-style finaliser): the
/// analytic renderers' noise, the same whatever thread asks.
pub fn hash(mut x: u64) -> f32 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    x ^= x >> 33;
    (x >> 40) as f32 / (1u64 << 24) as f32
}
