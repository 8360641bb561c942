//! What a sequential step between two parallel passes costs the second pass: a pass of
//! two 50 µs halves on a 2-thread pool, started after a sequential step of 0–1000 µs,
//! with the step run plainly (the idle thread falls asleep and must be woken) and inside
//! [`attend_framework::awake::awake`] (the idle thread spins until the step is done).
//!
//! `cargo bench -p attend-framework --bench wake`

use std::time::{Duration, Instant};

use attend_framework::awake::awake;

/// Passes per configuration.
const PASSES: u32 = 300;
/// Each half of a pass, µs.
const HALF_US: u64 = 50;

fn busy(us: u64) {
    let t = Instant::now();
    while t.elapsed() < Duration::from_micros(us) {
        std::hint::spin_loop();
    }
}

fn main() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a thread pool");
    println!("a pass of 2 x {HALF_US} us after a sequential step, mean of {PASSES}, 2 threads");
    pool.install(|| {
        for step in [0u64, 10, 20, 50, 100, 200, 1000] {
            let mut plain = Duration::ZERO;
            let mut kept_awake = Duration::ZERO;
            for _ in 0..PASSES {
                busy(step);
                let t = Instant::now();
                rayon::join(|| busy(HALF_US), || busy(HALF_US));
                plain += t.elapsed();
                awake(|| busy(step));
                let t = Instant::now();
                rayon::join(|| busy(HALF_US), || busy(HALF_US));
                kept_awake += t.elapsed();
            }
            let us = |d: Duration| d.as_secs_f64() * 1e6 / PASSES as f64;
            println!(
                "step {step:4} us: pass {:6.1} us after a plain step, {:6.1} us after awake()",
                us(plain),
                us(kept_awake)
            );
        }
    });
}
