//! Cache hints for the passes that read per-pixel state a renderer has evicted between
//! two refinement rounds (the EC update here, the sample bookkeeping of the framework).

/// Asks for the cache line holding `x` to be fetched (a hint; nothing on targets other
/// than x86-64).
#[inline(always)]
pub fn prefetch<T>(x: &T) {
    prefetch_address(x as *const T as *const u8);
}

/// Asks for every cache line holding part of `xs` to be fetched (see [`prefetch`]).
#[inline(always)]
pub fn prefetch_lines<T>(xs: &[T]) {
    let start = xs.as_ptr() as *const u8;
    for offset in (0..std::mem::size_of_val(xs)).step_by(64) {
        prefetch_address(start.wrapping_add(offset));
    }
}

#[inline(always)]
fn prefetch_address(p: *const u8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch only hints the cache: it reads nothing and cannot fault,
    // whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p as *const i8);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}
