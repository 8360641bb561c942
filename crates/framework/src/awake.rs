//! Sequential steps between parallel passes, run with the pool's other threads kept
//! awake.
//!
//! A refinement round alternates parallel passes with short sequential steps (choosing
//! the k-th key, finding a batch's bands). Rayon's idle threads go to sleep after a few
//! microseconds without work, and waking them takes longer than a short pass itself
//! (measured by `cargo bench -p attend-framework --bench wake`; figures in
//! BENCHMARKS.md). [`awake`] keeps the other threads
//! spinning (on cores that would idle anyway) while its step runs, so that the next pass
//! starts at once.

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
        // Set however the step ends: a panic in it must not leave the others spinning.
        let _release = Release(&done);
        step()
    })
}

/// Sets its flag when dropped.
struct Release<'a>(&'a AtomicBool);

impl Drop for Release<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The step's result comes back, on pools of one and of several threads, and a step
    /// that panics releases the spinning threads (the panic then reaches the caller
    /// instead of the pool hanging).
    #[test]
    fn awake_returns_the_step_and_survives_a_panic() {
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a thread pool");
            assert_eq!(pool.install(|| awake(|| 6 * 7)), 42);
            let caught = pool.install(|| {
                std::panic::catch_unwind(|| awake(|| -> u32 { panic!("in the step") }))
            });
            assert!(caught.is_err());
            assert_eq!(pool.install(|| awake(|| 1)), 1);
        }
    }
}
