//! EC-map cost as the best of many runs, on one thread and on all threads: the least
//! time a map takes on this machine, free of interference from other work on a shared
//! host (which only ever adds time). Complements the criterion means of `ec_map`.
//! Run with `cargo bench -p attend-perception --bench ec_map_best`.

use std::time::Instant;

use attend_perception::{EcMap, EcParams, Viewing, ec_map_into};

mod common;
use common::{CASES, case_frame};

/// Runs per configuration.
const RUNS: usize = 200;

fn main() {
    println!(
        "{:<28} {:>12} {:>12}",
        "ec_map (best of 200)", "1 thread", "all threads"
    );
    for (w, h, label) in CASES {
        let f = case_frame(w, h, label);
        let b = f.buffers();
        let viewing = Viewing::paper(w as u32);
        let params = EcParams::default();
        let mut row = format!("{:<28}", format!("{w}x{h} {label}"));
        for threads in [1usize, 0] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a thread pool");
            let mut map = EcMap::new();
            let mut best = f64::INFINITY;
            for _ in 0..RUNS {
                let t = Instant::now();
                pool.install(|| ec_map_into(&b, viewing, &params, &mut map))
                    .expect("valid buffers");
                best = best.min(t.elapsed().as_secs_f64());
            }
            row.push_str(&format!(" {:>9.3} ms", best * 1e3));
        }
        println!("{row}");
    }
}
