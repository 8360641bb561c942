//! EC-map speed at 640×480 and 1920×1080, on one thread and on all threads.
//! Run with `cargo bench -p attend-perception --bench ec_map`.

use attend_perception::{EcMap, EcParams, Viewing, ec_map_into};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

mod common;
use common::{CASES, case_frame};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ec_map");
    for (w, h, label) in CASES {
        let f = case_frame(w, h, label);
        let b = f.buffers();
        let viewing = Viewing::paper(w as u32);
        let params = EcParams::default();
        for threads in [1usize, 0] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let threads_label = if threads == 1 {
                "1 thread".to_string()
            } else {
                format!("{} threads", pool.current_num_threads())
            };
            // As the progressive renderer calls it: into a reused map.
            let mut map = EcMap::new();
            g.bench_with_input(
                BenchmarkId::new(format!("{w}x{h} {label}"), threads_label),
                &b,
                |bench, b| {
                    bench.iter(|| {
                        pool.install(|| ec_map_into(b, viewing, &params, &mut map).unwrap())
                    })
                },
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
