//! EC-map speed at 640×480 and 1920×1080, on one thread and on all threads.
//! Run with `cargo bench -p attend-perception --bench ec_map`.

use attend_perception::{Accuracy, EcMap, EcParams, FrameBuffers, Viewing, ec_map_into};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

/// A synthetic frame after a first-order pass: 1 sample in 8 pixels, the rest estimated
/// from neighbours; a task object (importance 3) moving over a still background.
struct Frame {
    w: usize,
    h: usize,
    sum: Vec<[f32; 3]>,
    sum_sq: Vec<[f32; 3]>,
    count: Vec<u32>,
    accuracy: Vec<Accuracy>,
    motion: Vec<[f32; 2]>,
    importance: Vec<f32>,
}

fn frame(w: usize, h: usize) -> Frame {
    frame_with(w, h, false)
}

/// The same scene later in a frame: every pixel refined to 4 samples.
fn refined(w: usize, h: usize) -> Frame {
    frame_with(w, h, true)
}

fn frame_with(w: usize, h: usize, all_sampled: bool) -> Frame {
    let n = w * h;
    let mut f = Frame {
        w,
        h,
        sum: vec![[0.0; 3]; n],
        sum_sq: vec![[0.0; 3]; n],
        count: vec![0; n],
        accuracy: vec![Accuracy::Estimated(0.2); n],
        motion: vec![[0.0; 2]; n],
        importance: vec![1.0; n],
    };
    let mut state = 12345u32;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let on_object =
                (x as f32 - w as f32 * 0.5).hypot(y as f32 - h as f32 * 0.5) < h as f32 * 0.2;
            if on_object {
                f.importance[i] = 3.0;
                f.motion[i] = [3.0, 0.5];
            }
            let sampled = all_sampled || (y % 4 == 0 && x % 4 == 0) || (y % 4 == 2 && x % 4 == 2);
            if sampled {
                let k = if all_sampled { 4 } else { 2 };
                for _ in 0..k {
                    state ^= state << 13;
                    state ^= state >> 17;
                    state ^= state << 5;
                    let v = 0.5 + (state as f32 / u32::MAX as f32 - 0.5) * 0.4;
                    for c in 0..3 {
                        f.sum[i][c] += v;
                        f.sum_sq[i][c] += v * v;
                    }
                }
                f.count[i] = k;
            }
        }
    }
    f
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ec_map");
    for (w, h, label) in [
        (640usize, 480usize, "first-order"),
        (1920, 1080, "first-order"),
        (640, 480, "refined"),
    ] {
        let f = if label == "refined" {
            refined(w, h)
        } else {
            frame(w, h)
        };
        let b = FrameBuffers {
            width: f.w,
            height: f.h,
            sum: &f.sum,
            sum_sq: &f.sum_sq,
            count: &f.count,
            accuracy: &f.accuracy,
            motion: &f.motion,
            importance: &f.importance,
        };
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
