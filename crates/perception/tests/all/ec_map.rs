//! Properties of the conspicuity formula and of the EC map on synthetic buffers.

use attend_perception::{
    Accuracy, Csf, EcParams, FrameData, Neighbourhood, Tracking, Viewing, ec_map,
    error_conspicuity, saliency,
};
use proptest::prelude::*;

/// Saliency by its definition, pixel by pixel: the largest importance within the
/// neighbourhood, 0 where the pixel's own importance is 0.
fn saliency_by_hand(imp: &[f32], w: usize, h: usize, d: usize, shape: Neighbourhood) -> Vec<f32> {
    let d = d as i64;
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            if imp[i] <= 0.0 {
                return 0.0;
            }
            let mut best = imp[i];
            for (j, &v) in imp.iter().enumerate() {
                let (dx, dy) = ((j % w) as i64 - x, (j / w) as i64 - y);
                let near = match shape {
                    Neighbourhood::Disc => dx * dx + dy * dy <= d * d,
                    Neighbourhood::Cross => {
                        (dx == 0 && dy.abs() == d) || (dy == 0 && dx.abs() == d)
                    }
                };
                if near && v > best {
                    best = v;
                }
            }
            best
        })
        .collect()
}

proptest! {
    #[test]
    fn saliency_is_the_neighbourhoods_largest_importance(
        w in 1usize..24, h in 1usize..24, d in 1usize..6,
        levels in proptest::collection::vec(0usize..4, 576),
    ) {
        // Importance 0, 1, 1.5 and 3, as task maps hold.
        let imp: Vec<f32> = levels[..w * h].iter().map(|&l| [0.0, 1.0, 1.5, 3.0][l]).collect();
        for shape in [Neighbourhood::Disc, Neighbourhood::Cross] {
            prop_assert_eq!(
                saliency(&imp, w, h, d, shape),
                saliency_by_hand(&imp, w, h, d, shape),
                "{:?}", shape
            );
        }
    }

    #[test]
    fn ec_is_nonnegative_and_zero_below_threshold(
        s in 0.0f64..3.0, e in 0.0f64..2.0, rho in 0.1f64..30.0, v in 0.01f64..80.0,
    ) {
        let csf = Csf::default().sensitivity(rho, v);
        let ec = error_conspicuity(s, e, csf, 2.0);
        prop_assert!(ec >= 0.0);
        if e * csf <= 2.0 {
            prop_assert_eq!(ec, 0.0);
        }
        // Importance 0 gives EC 0.
        prop_assert_eq!(error_conspicuity(0.0, e, csf, 2.0), 0.0);
    }

    #[test]
    fn ec_grows_with_saliency_and_error(
        s in 0.01f64..3.0, ds in 0.0f64..1.0, e in 0.0f64..2.0, de in 0.0f64..1.0, csf in 1.0f64..300.0,
    ) {
        let base = error_conspicuity(s, e, csf, 2.0);
        prop_assert!(error_conspicuity(s + ds, e, csf, 2.0) >= base);
        prop_assert!(error_conspicuity(s, e + de, csf, 2.0) >= base);
    }

    #[test]
    fn csf_peak_moves_down_as_velocity_grows(v in 0.01f64..40.0, dv in 0.01f64..40.0) {
        let c = Csf::default();
        prop_assert!(c.peak_rho(v + dv) < c.peak_rho(v));
        // The peak really is a maximum along ρ.
        let p = c.peak_rho(v);
        prop_assert!(c.sensitivity(p, v) >= c.sensitivity(p * 1.05, v));
        prop_assert!(c.sensitivity(p, v) >= c.sensitivity(p * 0.95, v));
    }

    #[test]
    fn tracked_object_has_drift_velocity(v in 0.0f64..79.85, top in 1.0f64..3.0) {
        let t = Tracking::default();
        let s_max = t.s_max(top);
        prop_assert!((t.retinal_velocity(v, s_max, s_max) - 0.15).abs() < 1e-9);
    }
}

/// A synthetic frame with test helpers.
struct Synthetic(FrameData);

impl std::ops::Deref for Synthetic {
    type Target = FrameData;
    fn deref(&self) -> &FrameData {
        &self.0
    }
}

impl std::ops::DerefMut for Synthetic {
    fn deref_mut(&mut self) -> &mut FrameData {
        &mut self.0
    }
}

impl Synthetic {
    /// Every pixel has `k` samples of mean `m` and per-sample standard deviation
    /// `sigma` (sums set exactly so the sample variance is sigma²).
    fn uniform(w: usize, h: usize, k: u32, m: f32, sigma: f32, importance: f32) -> Self {
        let kf = k as f32;
        let s = m * kf;
        // Σc² = (k−1)σ² + k·m².
        let s2 = (kf - 1.0) * sigma * sigma + kf * m * m;
        let rel = sigma / (kf.sqrt() * m);
        let mut f = FrameData::new(w, h);
        f.sum.fill([s; 3]);
        f.sum_sq.fill([s2; 3]);
        f.count.fill(k);
        f.accuracy.fill(Accuracy::Estimated(rel));
        f.importance.fill(importance);
        Self(f)
    }

    fn set_rect(
        &mut self,
        x0: usize,
        y0: usize,
        x1: usize,
        y1: usize,
        f: impl Fn(&mut Self, usize),
    ) {
        for y in y0..y1 {
            for x in x0..x1 {
                f(self, y * self.width + x);
            }
        }
    }
}

fn mean_over(map: &[f32], w: usize, x0: usize, y0: usize, x1: usize, y1: usize) -> f32 {
    let mut s = 0.0;
    for y in y0..y1 {
        for x in x0..x1 {
            s += map[y * w + x];
        }
    }
    s / ((x1 - x0) * (y1 - y0)) as f32
}

#[test]
fn noisy_task_object_is_conspicuous_fast_background_is_not() {
    // 160×120 frame at the paper's viewing conditions for a 640-wide image (ppd 15.3).
    // Background: importance 1, moving 12 px/frame (≈ 19 deg/s) and untracked.
    // Task object (left half of the frame, importance 3): the same noise, static.
    let (w, h) = (160, 120);
    let mut s = Synthetic::uniform(w, h, 2, 0.5, 0.5, 1.0);
    for m in &mut s.motion {
        *m = [12.0, 0.0];
    }
    s.set_rect(0, 0, 60, 120, |s, i| {
        s.importance[i] = 3.0;
        s.motion[i] = [0.0, 0.0];
    });
    let map = ec_map(&s.buffers(), Viewing::paper(640), &EcParams::default()).unwrap();
    let on_task = mean_over(&map.ec, w, 5, 5, 45, 115);
    let on_background = mean_over(&map.ec, w, 100, 5, 155, 115);
    assert!(on_task > 1.0, "task object must be conspicuous: {on_task}");
    assert!(
        on_background < on_task * 0.1,
        "background {on_background} vs task {on_task}"
    );
}

#[test]
fn tiny_uniform_error_gives_all_zero_map() {
    // 1000 samples per pixel with 0.1 % noise: E ≈ 3e-5 everywhere, far below threshold.
    let s = Synthetic::uniform(96, 64, 1000, 0.5, 0.0005, 3.0);
    let map = ec_map(&s.buffers(), Viewing::paper(640), &EcParams::default()).unwrap();
    assert!(map.is_zero(), "max EC {}", map.max());
}

#[test]
fn importance_zero_removes_region() {
    let (w, h) = (64, 64);
    let mut s = Synthetic::uniform(w, h, 2, 0.5, 0.5, 2.0);
    s.set_rect(0, 0, 32, 64, |s, i| s.importance[i] = 0.0);
    let map = ec_map(&s.buffers(), Viewing::paper(640), &EcParams::default()).unwrap();
    for y in 0..h {
        for x in 0..32 {
            assert_eq!(map.ec[y * w + x], 0.0);
        }
    }
    assert!(mean_over(&map.ec, w, 40, 0, 64, 64) > 0.0);
}

#[test]
fn unknown_pixels_stay_conspicuous_and_exact_ones_do_not() {
    let (w, h) = (64, 64);
    let mut s = Synthetic::uniform(w, h, 1000, 0.5, 0.0005, 1.0);
    // An unsampled block (unknown error) and a block known exactly.
    s.set_rect(8, 8, 12, 12, |s, i| {
        s.count[i] = 0;
        s.sum[i] = [0.0; 3];
        s.sum_sq[i] = [0.0; 3];
        s.accuracy[i] = Accuracy::Unknown;
    });
    s.set_rect(40, 40, 48, 48, |s, i| s.accuracy[i] = Accuracy::Exact);
    let map = ec_map(&s.buffers(), Viewing::paper(640), &EcParams::default()).unwrap();
    assert!(map.ec[9 * w + 9] > 0.0, "unknown pixel must be conspicuous");
    assert_eq!(map.ec[44 * w + 44], 0.0);
    assert!(!map.is_zero());
}

#[test]
fn motion_blur_masks_fast_regions() {
    let (w, h) = (64, 64);
    let mut s = Synthetic::uniform(w, h, 2, 0.5, 0.5, 3.0);
    for m in &mut s.motion {
        *m = [40.0, 0.0];
    }
    let still = ec_map(&s.buffers(), Viewing::paper(640), &EcParams::default()).unwrap();
    let blurred = ec_map(
        &s.buffers(),
        Viewing::paper(640),
        &EcParams {
            shutter: 1.0,
            ..EcParams::default()
        },
    )
    .unwrap();
    // A 40-px streak covers every node of a 31-px cell: (40)² ≥ 4·rad² for all nodes.
    assert!(!still.is_zero());
    assert!(blurred.is_zero());
}

#[test]
fn result_does_not_depend_on_thread_count() {
    let mut s = Synthetic::uniform(200, 150, 3, 0.4, 0.3, 1.0);
    s.set_rect(50, 20, 120, 90, |s, i| {
        s.importance[i] = 2.5;
        s.motion[i] = [2.0, -1.0];
    });
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| ec_map(&s.buffers(), Viewing::paper(800), &EcParams::default()).unwrap())
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn bad_buffers_and_parameters_are_errors() {
    let s = Synthetic::uniform(8, 8, 1, 0.5, 0.1, 1.0);
    let mut b = s.buffers();
    b.count = &s.count[..10];
    assert!(ec_map(&b, Viewing::paper(640), &EcParams::default()).is_err());
    let e = ec_map(&s.buffers(), Viewing::from_ppd(0.0), &EcParams::default()).unwrap_err();
    assert!(e.to_string().contains("ppd"));
}

#[test]
fn low_ppd_map_is_repeatable_on_many_threads() {
    // At 7.6 pixels per degree single pixels are below the 30 cpd cut-off, so their own
    // nodes are evaluated too.
    let mut s = Synthetic::uniform(320, 240, 3, 0.4, 0.3, 1.0);
    s.set_rect(50, 20, 120, 90, |s, i| {
        s.importance[i] = 2.5;
        s.motion[i] = [2.0, -1.0];
    });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap();
    let first = pool
        .install(|| ec_map(&s.buffers(), Viewing::from_ppd(7.6), &EcParams::default()).unwrap());
    for _ in 0..20 {
        let again = pool.install(|| {
            ec_map(&s.buffers(), Viewing::from_ppd(7.6), &EcParams::default()).unwrap()
        });
        assert_eq!(first, again);
    }
}

#[test]
fn updating_changed_nodes_equals_a_full_recompute() {
    use attend_perception::{ec_map_into, ec_map_update};
    let (w, h) = (203usize, 151usize);
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move |m: usize| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % m as u64) as usize
    };
    // ppd 7.6: single pixels within the 30 cpd cut-off (their own ECs count); 15.3: not;
    // 40: large cells. With and without motion-blur masking.
    for (ppd, shutter) in [(7.6, 0.0), (15.3, 0.0), (15.3, 0.5), (40.0, 0.0)] {
        let mut s = Synthetic::uniform(w, h, 3, 0.4, 0.3, 1.0);
        s.set_rect(50, 20, 120, 90, |s, i| {
            s.importance[i] = 2.5;
            s.motion[i] = [2.0, -1.0];
        });
        s.set_rect(130, 100, 200, 150, |s, i| s.importance[i] = 0.0);
        let p = EcParams {
            shutter,
            ..EcParams::default()
        };
        let v = Viewing::from_ppd(ppd);
        let mut map = attend_perception::EcMap::new();
        ec_map_into(&s.buffers(), v, &p, &mut map).unwrap();
        // A map whose first computation is an update (of a new map): the update computes
        // it in full, keeps its trees, and the next updates start from those.
        let mut updated_only = attend_perception::EcMap::new();
        // Rounds of refinement from a few scattered pixels to nearly all of them (the
        // update re-pools node by node when few change, cell-wide when most do), some
        // rounds clustered in one region.
        for (round, per_mille) in [1usize, 20, 150, 600, 950, 5, 300].into_iter().enumerate() {
            let mut changed = attend_perception::PixelMask::new(w, h);
            let (x0, x1) = if round % 2 == 0 { (0, w) } else { (40, 110) };
            for y in 0..h {
                for x in x0..x1 {
                    if rnd(1000) >= per_mille {
                        continue;
                    }
                    let i = y * w + x;
                    let v = rnd(1000) as f32 / 500.0;
                    for c in 0..3 {
                        s.sum[i][c] += v;
                        s.sum_sq[i][c] += v * v;
                    }
                    s.count[i] += 1;
                    s.accuracy[i] = match rnd(10) {
                        0 => Accuracy::Unknown,
                        1 => Accuracy::Exact,
                        _ => Accuracy::Estimated(rnd(1000) as f32 / 2000.0),
                    };
                    changed.insert(i);
                }
            }
            ec_map_update(&s.buffers(), v, &p, &mut map, &changed).unwrap();
            ec_map_update(&s.buffers(), v, &p, &mut updated_only, &changed).unwrap();
            let full = ec_map(&s.buffers(), v, &p).unwrap();
            assert!(
                updated_only == full,
                "ppd {ppd}, round {round}: updates of a new map"
            );
            assert!(
                map == full,
                "ppd {ppd}, shutter {shutter}, round {round}: {} pixels differ",
                map.ec.iter().zip(&full.ec).filter(|(a, b)| a != b).count()
            );
            assert!(
                full.ec.iter().any(|&e| e > 0.0),
                "a map with something to update"
            );
        }
    }
}
