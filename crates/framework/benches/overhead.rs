//! The framework's own cost per refinement round, without the cost of shading: an
//! analytic renderer whose samples cost almost nothing renders a 640×480 frame (and the
//! frame after it, which reuses it through IBR) under a sample budget as large as a
//! 10 s frame of the office shot takes (16 samples per pixel, about 120 rounds of
//! W·H/8), and the time per stage is reported per round.
//!
//! A path tracer evicts the framework's per-pixel state from the caches between two
//! rounds (its scene is far larger than them), which makes the framework's passes
//! several tens of percent slower than on a renderer that touches no memory. So each
//! sample here also reads [`POLLUTION_LINES`] cache lines at random from a buffer of
//! [`POLLUTION_MB`] MiB, as a tracer's traversal would; `--clean` leaves that out.
//!
//! `cargo bench -p attend-framework --bench overhead [-- [--runs N] [--clean] THREADS...]`
//! (default: 1 and 2 threads). Each configuration runs `RUNS` times (or N); the least
//! time per stage is shown, since the machines these run on are noisy.

use attend_framework::{
    FrameSettings, NO_OBJECT, Primary, Quality, REFINE_FRACTION, Renderer, STAGES, Shaded,
    render_frame,
};

#[path = "../tests/all/support/mod.rs"]
mod support;
use support::hash;

/// Repetitions per configuration.
const RUNS: usize = 5;
/// Average samples per pixel per frame: about what the office shot at 640×480 takes
/// in 10 s on the 2-core machine of BENCHMARKS.md.
const SPP: u64 = 16;
/// Size of the buffer each sample reads from at random, MiB: well beyond the caches, as
/// a real scene's acceleration structure and textures are.
const POLLUTION_MB: usize = 64;
/// Cache lines each sample reads from it: enough for every thread to refill its 2 MiB
/// L2 cache with other data between two rounds.
const POLLUTION_LINES: u64 = 32;

/// A room seen through a panning camera: a background strip, a wall, a floor and three
/// task objects (discs), each with its own mean colour, texture and noise. The noise is
/// heavy-tailed, like a path tracer's.
struct Room {
    w: u32,
    h: u32,
    /// Camera pan in pixels per frame.
    pan: f32,
    /// What each sample reads at random (empty: nothing).
    scene: Vec<u64>,
}

impl Room {
    fn object(&self, x: u32, y: u32) -> u32 {
        let (fx, fy) = (x as f32 / self.w as f32, y as f32 / self.h as f32);
        for (k, (cx, cy)) in [(0.25, 0.6), (0.5, 0.55), (0.75, 0.62)].iter().enumerate() {
            let (dx, dy) = (fx - cx, (fy - cy) * 0.75);
            if dx * dx + dy * dy < 0.006 {
                return 2 + k as u32;
            }
        }
        if fy < 0.08 {
            NO_OBJECT
        } else if fy < 0.65 {
            0
        } else {
            1
        }
    }
}

impl Renderer for Room {
    fn size(&self) -> [u32; 2] {
        [self.w, self.h]
    }

    fn primary(&self, x: u32, y: u32) -> Primary {
        let object = self.object(x, y);
        if object == NO_OBJECT {
            return Primary::BACKGROUND;
        }
        let depth = 2.0 + object as f32 + y as f32 / self.h as f32;
        Primary {
            object,
            depth,
            // A pan seen in perspective: nearer points move faster.
            motion: Some([
                self.pan * 3.0 / depth,
                0.1 * (x as f32 / self.w as f32 - 0.5),
            ]),
            previous_depth: Some(depth),
        }
    }

    fn shade(&self, x: u32, y: u32, k: u32, _q: Quality) -> Shaded {
        let o = self.object(x, y);
        if o == NO_OBJECT {
            return Shaded {
                color: [0.3, 0.4, 0.6],
                rays: 1,
            };
        }
        let key = ((y as u64) << 40) ^ ((x as u64) << 20) ^ k as u64;
        if !self.scene.is_empty() {
            // Eight words to a 64-byte line.
            let lines = self.scene.len() as u64 / 8;
            let read: u64 = (0..POLLUTION_LINES)
                .map(|j| {
                    let at = (hash(key ^ (j << 56)) as f64 * lines as f64) as usize;
                    self.scene[at.min(lines as usize - 1) * 8]
                })
                .fold(0, |a, v| a ^ v);
            std::hint::black_box(read);
        }
        let texture = if (x / 8 + y / 8) % 2 == 0 { 1.0 } else { 0.7 };
        let mean = (0.2 + 0.1 * o as f32) * texture;
        let u = hash(key);
        // Mostly small noise, now and then a bright sample.
        let v = mean * (0.5 + u + 8.0 * u.powi(16));
        Shaded {
            color: [v, v * 0.9, v * 0.8],
            rays: 3,
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut runs = RUNS;
    let mut threads = Vec::new();
    let mut clean = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--clean" {
            clean = true;
        } else if a == "--runs" {
            runs = it.next().and_then(|r| r.parse().ok()).unwrap_or(RUNS);
        } else if let Ok(t) = a.parse() {
            threads.push(t);
        }
    }
    let threads = if threads.is_empty() {
        vec![1, 2]
    } else {
        threads
    };
    let room = Room {
        w: 640,
        h: 480,
        pan: 1.5,
        scene: if clean {
            Vec::new()
        } else {
            (0..POLLUTION_MB << 17).map(|i| i as u64).collect()
        },
    };
    let n = (room.w * room.h) as u64;
    let importance = [1.0, 1.0, 3.0, 3.0, 3.0];
    let settings = FrameSettings {
        samples: SPP * n,
        viewing: attend_perception::Viewing::paper(room.w),
        ..FrameSettings::default()
    };
    println!(
        "framework overhead per refinement round, {}x{}, {SPP} spp (W·H/{REFINE_FRACTION} samples a round), {}, least of {runs} runs, ms",
        room.w,
        room.h,
        if clean {
            "samples reading nothing".to_string()
        } else {
            format!("each sample reading {POLLUTION_LINES} lines of {POLLUTION_MB} MiB")
        }
    );
    for t in threads {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .expect("a thread pool");
        let mut best = [f64::INFINITY; STAGES.len()];
        let mut rounds = 0;
        for _ in 0..runs {
            let frame = pool.install(|| {
                let first = render_frame(&room, &importance, &settings, None);
                render_frame(&room, &importance, &settings, Some(&first.into_previous()))
            });
            rounds = frame.stats.rounds;
            for (b, s) in best.iter_mut().zip(frame.stats.seconds) {
                *b = b.min(s);
            }
        }
        let per_round = |s: f64| s * 1e3 / rounds.max(1) as f64;
        let stages: Vec<String> = STAGES
            .iter()
            .zip(best)
            .map(|(name, s)| format!("{name} {:.3}", per_round(s)))
            .collect();
        let outside: f64 = STAGES
            .iter()
            .zip(best)
            .filter(|(name, _)| !matches!(**name, "refinement" | "first_order"))
            .map(|(_, s)| s)
            .sum();
        println!(
            "{t} thread(s), {rounds} rounds: {}; outside shading {:.3} ms a round",
            stages.join(", "),
            per_round(outside)
        );
    }
}
