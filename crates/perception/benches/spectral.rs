//! Spectral-residual saliency of a frame's first-order image, as the framework computes
//! it once per frame with `[model] bottom_up`: downsampled to 64 px wide, the residual,
//! back to full size. Run with `cargo bench -p attend-perception --bench spectral`.

use attend_perception::spectral::{WIDTH, saliency_map, spectral_residual};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("spectral");
    // The residual alone, on the 64×48 image.
    let small: Vec<f32> = (0..WIDTH * 48)
        .map(|i| ((i * 2_654_435_761) % 1000) as f32 / 1000.0)
        .collect();
    g.bench_function("residual 64x48", |b| {
        b.iter(|| spectral_residual(&small, WIDTH, 48))
    });
    for (w, h) in [(320usize, 240usize), (640, 480), (1920, 1080)] {
        let image: Vec<f32> = (0..w * h)
            .map(|i| ((i * 2_654_435_761) % 1000) as f32 / 1000.0)
            .collect();
        // The first-order pattern: about one pixel in eight sampled.
        let known: Vec<bool> = (0..w * h).map(|i| i % 8 == 0).collect();
        g.bench_with_input(BenchmarkId::new("map", format!("{w}x{h}")), &(), |b, _| {
            b.iter(|| saliency_map(&image, &known, w, h))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
