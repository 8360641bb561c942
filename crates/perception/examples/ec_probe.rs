//! Times the EC map with and without CSF evaluation (a profiling aid).
use attend_perception::{Accuracy, EcParams, FrameBuffers, Viewing, ec_map};
use std::time::Instant;
fn main() {
    let (w, h): (usize, usize) = std::env::args()
        .nth(1)
        .map(|s| {
            let v: Vec<usize> = s.split("x").map(|x| x.parse().unwrap()).collect();
            (v[0], v[1])
        })
        .unwrap_or((640, 480));
    let n = w * h;
    let sum = vec![[1.0f32; 3]; n];
    let sum_sq = vec![[0.8f32; 3]; n];
    let count = vec![2u32; n];
    let acc = vec![Accuracy::Estimated(0.2); n];
    let motion: Vec<[f32; 2]> = (0..n).map(|i| [(i % 7) as f32, 0.5]).collect();
    let imp = vec![1.0f32; n];
    let b = FrameBuffers {
        width: w,
        height: h,
        sum: &sum,
        sum_sq: &sum_sq,
        count: &count,
        accuracy: &acc,
        motion: &motion,
        importance: &imp,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    for (label, p) in [
        ("full", EcParams::default()),
        (
            "no csf",
            EcParams {
                max_cpd: 0.001,
                ..EcParams::default()
            },
        ),
    ] {
        let t = Instant::now();
        for _ in 0..20 {
            pool.install(|| ec_map(&b, Viewing::paper(640), &p).unwrap());
        }
        println!(
            "{label}: {:.2} ms",
            t.elapsed().as_secs_f64() * 1000.0 / 20.0
        );
    }
}
