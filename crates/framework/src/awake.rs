//! Sequential steps between parallel passes, run with the pool's other threads kept
//! awake.
//!
//! A refinement round alternates parallel passes with short sequential steps (choosing
//! the k-th key, checking the ray budget). Rayon's idle threads go to sleep after a few
//! microseconds without work, and waking them takes far longer than that: on the 2-core
//! virtual machines of BENCHMARKS.md a pass of 2 × 50 µs started 50 µs or more after the
//! last one takes 130–140 µs instead of 58 µs, several times a round. [`awake`] keeps
//! the other threads spinning (on cores that would idle anyway) while its step runs, so
//! that the next pass starts at once.

use std::sync::atomic::{AtomicBool, Ordering};

/// Runs `step` — sequential work, no parallel passes inside — on this thread while every
/// other thread of the current pool spins until it is done.
pub fn awake<R: Send>(step: impl FnOnce() -> R + Send) -> R {
    let others = rayon::current_num_threads().saturating_sub(1);
    if others == 0 {
        return step();
    }
    let done = AtomicBool::new(false);
    rayon::scope(|s| {
        for _ in 0..others {
            s.spawn(|_| {
                while !done.load(Ordering::Acquire) {
                    std::hint::spin_loop();
                }
            });
        }
        let r = step();
        done.store(true, Ordering::Release);
        r
    })
}
