//! The framework against an analytic renderer with known mean and noise per object.

use attend_framework::{
    Frame, FrameSettings, Mode, NO_OBJECT, Primary, Quality, Renderer, Shaded, Stop, render_frame,
};

use crate::support;
use support::hash;

/// Three vertical bands: object 0, object 1, background. Each object has a known mean
/// grey and noise of known standard deviation (uniform, from a hash of pixel and index).
struct Bands {
    w: u32,
    h: u32,
    mean: [f32; 2],
    sigma: [f32; 2],
    background: f32,
}

impl Bands {
    fn object(&self, x: u32) -> u32 {
        match 3 * x / self.w {
            0 => 0,
            1 => 1,
            _ => NO_OBJECT,
        }
    }
}

impl Renderer for Bands {
    fn size(&self) -> [u32; 2] {
        [self.w, self.h]
    }
    fn primary(&self, x: u32, _y: u32) -> Primary {
        let object = self.object(x);
        if object == NO_OBJECT {
            Primary::BACKGROUND
        } else {
            Primary {
                object,
                depth: 1.0,
                motion: Some([0.0, 0.0]),
                previous_depth: Some(1.0),
            }
        }
    }
    fn shade(&self, x: u32, y: u32, k: u32, _q: Quality) -> Shaded {
        let o = self.object(x);
        if o == NO_OBJECT {
            return Shaded {
                color: [self.background; 3],
                rays: 1,
            };
        }
        let u = hash(((y as u64) << 40) ^ ((x as u64) << 20) ^ k as u64);
        // Uniform on [−√3σ, √3σ] has standard deviation σ.
        let v = self.mean[o as usize] + (2.0 * u - 1.0) * 3f32.sqrt() * self.sigma[o as usize];
        Shaded {
            color: [v; 3],
            rays: 3,
        }
    }
}

fn bands(sigma: f32) -> Bands {
    Bands {
        w: 96,
        h: 64,
        mean: [0.5, 0.5],
        sigma: [sigma, sigma],
        background: 0.2,
    }
}

fn per_object_spp(frame: &attend_framework::Frame, r: &Bands) -> [f64; 2] {
    let mut s = [0.0f64; 2];
    let mut n = [0.0f64; 2];
    for (i, &c) in frame.samples.count.iter().enumerate() {
        let o = r.object((i % r.w as usize) as u32);
        if o != NO_OBJECT {
            s[o as usize] += c as f64;
            n[o as usize] += 1.0;
        }
    }
    [s[0] / n[0], s[1] / n[1]]
}

#[test]
fn sample_budget_is_respected_exactly() {
    let r = bands(0.2);
    for budget in [100u64, 96 * 64, 96 * 64 * 3 + 17] {
        let f = render_frame(
            &r,
            &[1.0, 1.0],
            &FrameSettings {
                samples: budget,
                ..FrameSettings::default()
            },
            None,
        );
        assert_eq!(f.stats.samples, budget);
        assert_eq!(
            f.samples.count.iter().map(|&c| c as u64).sum::<u64>(),
            budget
        );
        assert!(
            matches!(f.stats.stop, Stop::Samples | Stop::Rays | Stop::Time),
            "{:?}",
            f.stats.stop
        );
        assert!(f.stats.rays >= budget);
    }
}

/// The task model's own allocation (no equal passes first).
#[test]
fn refinement_goes_where_importance_is_high() {
    let r = bands(0.3);
    let settings = FrameSettings {
        samples: 96 * 64 * 4,
        equal_share: 0.0,
        ..FrameSettings::default()
    };
    let f = render_frame(&r, &[3.0, 1.0], &settings, None);
    let [a, b] = per_object_spp(&f, &r);
    assert!(
        a > 1.5 * b,
        "important object {a:.2} spp, ordinary {b:.2} spp"
    );
    // Swapping the task swaps where the samples go.
    let g = render_frame(&r, &[1.0, 3.0], &settings, None);
    let [c, d] = per_object_spp(&g, &r);
    assert!(d > 1.5 * c, "{c:.2} vs {d:.2}");
}

#[test]
fn uniform_mode_ignores_the_task() {
    let r = bands(0.3);
    let base = FrameSettings {
        samples: 96 * 64 * 3,
        mode: Mode::Uniform,
        ..FrameSettings::default()
    };
    let a = render_frame(&r, &[3.0, 1.0], &base, None);
    let b = render_frame(&r, &[0.0, 2.5], &base, None);
    assert_eq!(a.samples.count, b.samples.count);
    let [x, y] = per_object_spp(&a, &r);
    assert!(
        (x / y - 1.0).abs() < 0.15,
        "uniform mode should split evenly: {x:.2} vs {y:.2}"
    );
}

#[test]
fn until_invisible_stops_with_a_zero_map() {
    let r = bands(0.004);
    let settings = FrameSettings {
        samples: 96 * 64 * 64,
        until_invisible: true,
        ..FrameSettings::default()
    };
    let f = render_frame(&r, &[3.0, 1.0], &settings, None);
    assert_eq!(f.stats.stop, Stop::Invisible);
    assert!(f.ec.is_zero());
    assert!(f.stats.samples < settings.samples);
}

#[test]
fn background_is_exact_after_one_sample_and_never_refined() {
    let r = bands(0.3);
    let f = render_frame(
        &r,
        &[1.0, 1.0],
        &FrameSettings {
            samples: 96 * 64 * 3,
            ..FrameSettings::default()
        },
        None,
    );
    for (i, &c) in f.samples.count.iter().enumerate() {
        if r.object((i % 96) as u32) == NO_OBJECT {
            assert_eq!(c, 1, "background pixel {i}");
            assert_eq!(f.pixels[i], [0.2; 3]);
        }
    }
}

#[test]
fn error_estimate_matches_the_known_noise() {
    // σ = 0.1 on a mean of 0.5 with n samples: relative standard error 0.2 / √n.
    let r = bands(0.1);
    let f = render_frame(
        &r,
        &[1.0, 1.0],
        &FrameSettings {
            samples: 96 * 64 * 8,
            mode: Mode::Uniform,
            ..FrameSettings::default()
        },
        None,
    );
    let mut ratio = 0.0;
    let mut k = 0.0;
    for (i, a) in f.accuracy.iter().enumerate() {
        let n = f.samples.count[i];
        if let (attend_perception::Accuracy::Estimated(e), true) = (a, n >= 4) {
            ratio += *e as f64 / (0.2 / (n as f64).sqrt());
            k += 1.0;
        }
    }
    let mean_ratio = ratio / k;
    // The sample standard deviation is biased low by a few per cent for small n.
    assert!(
        (mean_ratio - 1.0).abs() < 0.1,
        "estimated / true relative error = {mean_ratio}"
    );
}

#[test]
fn noiseless_objects_fill_exactly_from_the_first_order_pass() {
    let r = Bands {
        w: 96,
        h: 64,
        mean: [0.7, 0.3],
        sigma: [0.0, 0.0],
        background: 0.1,
    };
    let first_order = (96 * 64 / 8) as u64;
    let f = render_frame(
        &r,
        &[1.0, 1.0],
        &FrameSettings {
            samples: first_order,
            ..FrameSettings::default()
        },
        None,
    );
    for (i, p) in f.pixels.iter().enumerate() {
        let expected = match r.object((i % 96) as u32) {
            0 => 0.7,
            1 => 0.3,
            _ => 0.1,
        };
        // Same-object neighbours first: band edges do not bleed.
        assert!(
            (p[0] - expected).abs() < 1e-6,
            "pixel {i}: {} vs {expected}",
            p[0]
        );
    }
}

/// A frame of `r` (object 0 twice as important as object 1) rendered on `threads`
/// threads.
fn on_threads(threads: usize, r: &Bands, settings: &FrameSettings) -> Frame {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| render_frame(r, &[2.0, 1.0], settings, None))
}

#[test]
fn identical_frames_for_one_and_two_threads() {
    let r = bands(0.3);
    let settings = FrameSettings {
        samples: 96 * 64 * 3,
        ..FrameSettings::default()
    };
    let (a, b) = (on_threads(1, &r, &settings), on_threads(2, &r, &settings));
    assert_eq!(a.samples, b.samples);
    assert_eq!(a.pixels, b.pixels);
}

#[test]
fn ray_budget_is_never_exceeded() {
    // Object pixels cost 3 rays, background 1: a ray budget stops mid-batch, exactly.
    let r = bands(0.2);
    for rays in [1_000u64, 20_001, 50_000] {
        let settings = FrameSettings {
            samples: u64::MAX,
            rays: Some(rays),
            ..FrameSettings::default()
        };
        let f = render_frame(&r, &[1.0, 1.0], &settings, None);
        assert!(
            f.stats.rays <= rays && f.stats.rays + 3 > rays,
            "{} rays for a budget of {rays}",
            f.stats.rays
        );
        assert!(
            matches!(f.stats.stop, Stop::Samples | Stop::Rays | Stop::Time),
            "{:?}",
            f.stats.stop
        );
    }
}

#[test]
fn time_budget_stops_the_frame() {
    /// Bands whose samples take a while, so that the frame needs its time budget.
    struct Slow(Bands);
    impl Renderer for Slow {
        fn size(&self) -> [u32; 2] {
            self.0.size()
        }
        fn primary(&self, x: u32, y: u32) -> Primary {
            self.0.primary(x, y)
        }
        fn shade(&self, x: u32, y: u32, k: u32, q: Quality) -> Shaded {
            std::thread::sleep(std::time::Duration::from_micros(20));
            self.0.shade(x, y, k, q)
        }
    }
    let r = Slow(bands(0.2));
    let budget = 0.3;
    let settings = FrameSettings {
        samples: u64::MAX,
        seconds: Some(budget),
        ..FrameSettings::default()
    };
    let t = std::time::Instant::now();
    let f = render_frame(&r, &[1.0, 1.0], &settings, None);
    let elapsed = t.elapsed().as_secs_f64();
    assert_eq!(f.stats.stop, Stop::Time);
    // It ran to its budget, and past it by at most one round: a full pass of W·H
    // samples at 20 µs each on one thread (a generous bound on a loaded machine).
    let pass = (96 * 64) as f64 * 20e-6;
    assert!(
        elapsed >= budget,
        "stopped after {elapsed:.3} s of a {budget} s budget"
    );
    assert!(
        elapsed < budget + 2.0 * pass + 0.5,
        "{elapsed:.3} s for a {budget} s budget"
    );
    assert!(f.stats.samples > 0);
}

/// Each destination pixel is divided by the weight it received (ranimove's
/// `filter_frame`): a frame of one colour stays that colour whatever moves, where a smear
/// that only adds would brighten the pixels a streak passes over and darken those it
/// leaves.
#[test]
fn motion_blur_keeps_a_plain_frame_plain() {
    use attend_framework::Maps;
    use attend_framework::blur::motion_blur;
    let (w, h) = (40usize, 30usize);
    let n = w * h;
    let mut maps = Maps::flat(w, h, vec![0; n]);
    // A block moving fast to the right over a still background.
    for y in 10..20 {
        for x in 5..15 {
            maps.motion[y * w + x] = [-9.0, 0.0];
        }
    }
    let px = vec![[0.4f32, 0.5, 0.6]; n];
    let out = motion_blur(&px, &maps, 1.0);
    for (i, c) in out.iter().enumerate() {
        for (a, b) in c.iter().zip([0.4f32, 0.5, 0.6]) {
            assert!((a - b).abs() < 1e-5, "pixel {i}: {c:?}");
        }
    }
}

#[test]
fn motion_blur_preserves_energy_and_leaves_still_images_alone() {
    use attend_framework::Maps;
    use attend_framework::blur::motion_blur;
    let (w, h) = (40usize, 30usize);
    let mut maps = Maps::flat(w, h, vec![0; w * h]);
    let mut px = vec![[0.1f32; 3]; w * h];
    px[15 * w + 20] = [5.0, 4.0, 3.0];
    assert_eq!(motion_blur(&px, &maps, 1.0), px, "no motion, no blur");
    for m in &mut maps.motion {
        *m = [-8.0, 2.0];
    }
    let out = motion_blur(&px, &maps, 0.5);
    let sum = |p: &[[f32; 3]]| p.iter().map(|c| c[0] as f64).sum::<f64>();
    assert!(
        (sum(&out) - sum(&px)).abs() < 1e-3,
        "{} vs {}",
        sum(&out),
        sum(&px)
    );
    // The bright pixel is spread over a 4-pixel streak: its peak drops.
    assert!(out[15 * w + 20][0] < 2.5, "{}", out[15 * w + 20][0]);
    assert_eq!(
        motion_blur(&px, &maps, 0.01),
        px,
        "below the 0.02 shutter threshold"
    );
}

/// `blur::sources` names every pixel a region's blurred values depend on: with every
/// other pixel made NaN, the region's pixels come out bit for bit as from the whole
/// image (any dependence missed would turn one into NaN). The motion varies from pixel
/// to pixel, streaks leave the image and some pixels have no known motion.
#[test]
fn motion_blur_sources_are_all_a_region_depends_on() {
    use attend_framework::Maps;
    use attend_framework::blur::{motion_blur, sources};
    let (w, h) = (48usize, 36usize);
    let n = w * h;
    let mut maps = Maps::flat(w, h, vec![0; n]);
    let hash = |i: usize, k: u64| {
        let mut z = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ k;
        z = (z ^ (z >> 31)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        ((z ^ (z >> 29)) >> 40) as f32 / (1u64 << 24) as f32
    };
    for i in 0..n {
        maps.motion[i] = [30.0 * hash(i, 1) - 15.0, 20.0 * hash(i, 2) - 10.0];
        maps.motion_known[i] = hash(i, 3) > 0.1;
    }
    let px: Vec<[f32; 3]> = (0..n)
        .map(|i| [hash(i, 4), hash(i, 5), 2.0 * hash(i, 6)])
        .collect();
    let region: Vec<bool> = (0..n)
        .map(|i| (18..26).contains(&(i % w)) && (12..20).contains(&(i / w)))
        .collect();
    for shutter in [0.0f32, 0.3, 1.0] {
        let needed = sources(&maps, shutter, &region);
        assert!(region.iter().zip(&needed).all(|(&r, &s)| !r || s));
        let count = needed.iter().filter(|&&s| s).count();
        if shutter > 0.0 {
            assert!(
                count > 64 && count < n / 2,
                "{count} sources at shutter {shutter}"
            );
        }
        let masked: Vec<[f32; 3]> = px
            .iter()
            .zip(&needed)
            .map(|(&c, &s)| if s { c } else { [f32::NAN; 3] })
            .collect();
        let (whole, part) = (
            motion_blur(&px, &maps, shutter),
            motion_blur(&masked, &maps, shutter),
        );
        for i in (0..n).filter(|&i| region[i]) {
            assert_eq!(
                whole[i].map(f32::to_bits),
                part[i].map(f32::to_bits),
                "pixel {i} at shutter {shutter}"
            );
        }
    }
}

/// The paper estimator's error estimates and EC map a frame ends with — kept up to date
/// incrementally, round after round — are exactly what a full recomputation from its
/// final samples gives.
#[test]
fn incremental_estimates_equal_a_full_recomputation() {
    use attend_framework::estimate::relative_errors;
    use attend_perception::{FrameBuffers, ec_map};
    let r = bands(0.3);
    for budget in [96 * 64 * 2, 96 * 64 * 5 + 311] {
        let settings = FrameSettings {
            samples: budget,
            ..FrameSettings::paper()
        };
        let f = render_frame(&r, &[3.0, 1.0], &settings, None);
        assert!(f.stats.rounds > 3, "{} rounds", f.stats.rounds);
        let mut full = Vec::new();
        relative_errors(&f.samples, &f.maps, &vec![None; 96 * 64], &mut full);
        assert_eq!(f.accuracy, full, "budget {budget}");
        let buffers = FrameBuffers {
            width: 96,
            height: 64,
            sum: &f.samples.sum,
            sum_sq: &f.samples.sum_sq,
            count: &f.samples.count,
            accuracy: &full,
            motion: &f.maps.motion,
            importance: &f.maps.task,
        };
        let ec = ec_map(&buffers, settings.viewing, &settings.ec).unwrap();
        assert!(f.ec == ec, "budget {budget}: EC maps differ");
    }
}

/// Empty, degenerate and word-boundary sizes (the change masks keep 64 pixels to a word,
/// the sample bands 8 rows): every frame renders, takes exactly its sample budget (an
/// empty one takes none), and equals itself on one and on two threads.
#[test]
fn odd_sizes_render_exactly_on_budget() {
    for (w, h) in [
        (0u32, 0u32),
        (0, 5),
        (5, 0),
        (1, 1),
        (1, 9),
        (9, 1),
        (63, 2),
        (64, 3),
        (65, 17),
        (130, 9),
    ] {
        let r = Bands {
            w,
            h,
            mean: [0.5, 0.4],
            sigma: [0.3, 0.2],
            background: 0.2,
        };
        let budget = (w * h) as u64 * 3 + 1;
        let settings = FrameSettings {
            samples: budget,
            ..FrameSettings::default()
        };
        let (a, b) = (on_threads(1, &r, &settings), on_threads(2, &r, &settings));
        let expected = if w * h == 0 { 0 } else { budget };
        assert_eq!(a.stats.samples, expected, "{w}x{h}");
        assert_eq!(a.pixels.len(), (w * h) as usize);
        assert_eq!(a.samples, b.samples, "{w}x{h}");
        assert_eq!(a.pixels, b.pixels, "{w}x{h}");
    }
}

/// Heavy-tailed noise, as path tracing has: nine samples in ten are dark, one in ten a
/// firefly ten times brighter, around a true value that grows across the frame. Object 0
/// (the left third) is the task object.
struct Fireflies {
    seed: u64,
}

impl Fireflies {
    const W: u32 = 96;
    const H: u32 = 64;

    /// The true value of pixel (x, y).
    fn truth(x: u32) -> f32 {
        0.2 + 0.6 * x as f32 / Self::W as f32
    }
}

impl Renderer for Fireflies {
    fn size(&self) -> [u32; 2] {
        [Self::W, Self::H]
    }
    fn primary(&self, x: u32, _y: u32) -> Primary {
        Primary {
            object: (3 * x / Self::W).min(1),
            depth: 1.0,
            motion: Some([0.0, 0.0]),
            previous_depth: Some(1.0),
        }
    }
    fn shade(&self, x: u32, y: u32, k: u32, _q: Quality) -> Shaded {
        let key = (self.seed << 48) ^ ((y as u64) << 32) ^ ((x as u64) << 16) ^ k as u64;
        let (u, v) = (hash(key), hash(key ^ 0x5555_5555_5555));
        // Mean 0.9·0.5 + 0.1·5.5 = 1 times the truth.
        let m = Self::truth(x);
        let value = if u < 0.9 {
            m * (0.25 + 0.5 * v)
        } else {
            m * 11.0 * v
        };
        Shaded {
            color: [value; 3],
            rays: 1,
        }
    }
}

/// What a frame's mean is, relative to the truth, averaged over `seeds` seeds: (mean,
/// standard error of that mean).
fn relative_mean(settings: &FrameSettings, seeds: u64) -> (f64, f64) {
    let ratios: Vec<f64> = (0..seeds)
        .map(|seed| {
            let f = render_frame(&Fireflies { seed }, &[3.0, 1.0], settings, None);
            let (mut got, mut truth) = (0.0f64, 0.0f64);
            for (i, p) in f.pixels.iter().enumerate() {
                got += p[0] as f64;
                truth += Fireflies::truth(i as u32 % Fireflies::W) as f64;
            }
            got / truth
        })
        .collect();
    let n = ratios.len() as f64;
    let mean = ratios.iter().sum::<f64>() / n;
    let var = ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Refinement that chooses pixels from their own samples skews every mean (a pixel left
/// alone after lucky samples keeps its luck). Under heavy-tailed noise the frame's mean,
/// over many seeds, equals the true one in every mode of the default estimator, with and
/// without equal passes first — within 3.5 standard errors of the seeds' spread — while
/// the paper's literal estimate, which reads each pixel's own σ/μ, is off by many
/// standard errors (the test can tell).
#[test]
fn adaptive_refinement_is_unbiased() {
    let seeds = 48;
    for spp in [4u64, 12] {
        let base = FrameSettings {
            samples: (Fireflies::W * Fireflies::H) as u64 * spp,
            ..FrameSettings::default()
        };
        for mode in [Mode::Task, Mode::Adaptive, Mode::Uniform] {
            for equal_share in [0.0, attend_framework::EQUAL_SHARE] {
                let s = FrameSettings {
                    mode,
                    equal_share,
                    ..base
                };
                let (mean, se) = relative_mean(&s, seeds);
                assert!(
                    (mean - 1.0).abs() < 3.5 * se,
                    "{mode:?} at {spp} spp, equal share {equal_share}: mean {mean:.4} ± {se:.4} of the truth"
                );
            }
        }
        let (mean, se) = relative_mean(
            &FrameSettings {
                samples: base.samples,
                ..FrameSettings::paper()
            },
            seeds,
        );
        assert!(
            (mean - 1.0).abs() > 6.0 * se,
            "the paper's estimate at {spp} spp: {mean:.4} ± {se:.4}"
        );
    }
}

/// The equal passes: with a share φ of the budget spent on them first, every pixel not
/// exact has at least ⌊φ·B⌋ samples (B the budget per pixel), and the rest of the budget
/// still goes where the task is.
#[test]
fn equal_passes_keep_a_floor_under_every_pixel() {
    let r = bands(0.3);
    let settings = FrameSettings {
        samples: 96 * 64 * 8,
        equal_share: 0.75,
        ..FrameSettings::default()
    };
    let f = render_frame(&r, &[3.0, 1.0], &settings, None);
    for (i, &c) in f.samples.count.iter().enumerate() {
        if r.object((i % 96) as u32) != NO_OBJECT {
            assert!(c >= 6, "pixel {i}: {c} samples");
        }
    }
    let [a, b] = per_object_spp(&f, &r);
    assert!(a > b + 1.0, "important {a:.2} spp, ordinary {b:.2}");
    assert_eq!(f.stats.samples, settings.samples);
}

/// A round spends its samples, not its pixels, where they are worth most: what the
/// equal passes leave goes to a small task object and its surround, and the rest of the
/// frame keeps what the passes gave it. (Rounds of W·H/8 pixels a sample each put
/// seven eighths of every round outside an object of 1 % of the frame.)
#[test]
fn what_the_equal_passes_leave_goes_to_the_task() {
    struct Spot;
    impl Renderer for Spot {
        fn size(&self) -> [u32; 2] {
            [96, 64]
        }
        fn primary(&self, x: u32, y: u32) -> Primary {
            let spot = (40..48).contains(&x) && (28..36).contains(&y);
            Primary {
                object: u32::from(spot),
                depth: 1.0,
                motion: Some([0.0, 0.0]),
                previous_depth: Some(1.0),
            }
        }
        fn shade(&self, x: u32, y: u32, k: u32, _q: Quality) -> Shaded {
            let u = hash(((y as u64) << 40) ^ ((x as u64) << 20) ^ k as u64);
            Shaded {
                color: [0.5 + 0.9 * (u - 0.5); 3],
                rays: 1,
            }
        }
    }
    let settings = FrameSettings {
        samples: 96 * 64 * 6,
        ..FrameSettings::default()
    };
    let f = render_frame(&Spot, &[1.0, 3.0], &settings, None);
    // Beyond 20 pixels of the spot (its 1° surround at this viewing distance is 15).
    let far = |i: usize| {
        let (x, y) = ((i % 96) as i64, (i / 96) as i64);
        let dx = (40 - x).max(x - 47).max(0);
        let dy = (28 - y).max(y - 35).max(0);
        dx * dx + dy * dy > 20 * 20
    };
    let equal = (settings.equal_share * 6.0).ceil() as u32;
    let (mut near, mut n_far, mut above) = (0u64, 0u64, 0u64);
    for (i, &c) in f.samples.count.iter().enumerate() {
        if far(i) {
            assert!(c <= equal + 1, "pixel {i}, far from the task: {c} samples");
            above += u64::from(c > equal);
            n_far += 1;
        } else {
            near += c as u64;
        }
    }
    assert!(
        above * 100 < n_far,
        "{above} of {n_far} pixels far from the task above the equal passes' {equal}"
    );
    let left = settings.samples as f64 * (1.0 - settings.equal_share);
    let n_near = 96 * 64 - n_far;
    let extra = near as f64 - n_near as f64 * settings.equal_share * 6.0;
    assert!(
        extra > 0.9 * left,
        "{extra:.0} of the {left:.0} samples left by the equal passes near the task"
    );
    assert_eq!(f.stats.samples, settings.samples);
}

/// Over an animation the equal passes count what reuse brings: a pixel reused from the
/// previous frame is worth its prior's samples, and where that is already the equal
/// share of plain rendering's samples it takes no fresh ones, so what the passes would
/// have spent there goes to the task. (Spending the share whatever reuse gave, the far
/// part of the ordinary object took 5.2 fresh samples a pixel in the second frame, more
/// than the 3.0 of the first.)
#[test]
fn equal_passes_count_what_reuse_brings() {
    // The ordinary object's noise stays below what a viewer sees, so that away from the
    // important object only the equal passes give it samples.
    let r = Bands {
        sigma: [0.3, 0.002],
        ..bands(0.3)
    };
    // An equal share below what a reused pixel is worth (IBR degrades a reused estimate).
    let settings = FrameSettings {
        samples: 96 * 64 * 8,
        equal_share: 0.3,
        ..FrameSettings::default()
    };
    let importance = [3.0, 1.0];
    let first = render_frame(&r, &importance, &settings, None);
    let second = render_frame(
        &r,
        &importance,
        &settings,
        Some(&first.clone().into_previous()),
    );
    assert!(
        second.stats.reused_share > 0.5,
        "{}",
        second.stats.reused_share
    );
    assert_eq!(second.stats.samples, settings.samples);
    // The ordinary object beyond 20 pixels of the important one (its 1° surround is 15).
    let far: Vec<usize> = (0..96 * 64)
        .filter(|&i| (52..64).contains(&(i % 96)))
        .collect();
    let mean =
        |f: &Frame| far.iter().map(|&i| f.samples.count[i] as f64).sum::<f64>() / far.len() as f64;
    let (before, after) = (mean(&first), mean(&second));
    assert!(
        after < 0.6 * before,
        "far from the task: {after:.2} fresh samples a pixel with reuse, {before:.2} without"
    );
    let level = (settings.equal_share * 8.0) as f32;
    for &i in &far {
        let w = second.samples.worth(i);
        assert!(w >= level - 1.0, "pixel {i} is worth only {w} samples");
    }
    // What the far part no longer takes goes to the task: the important object and its
    // surround.
    let near = |f: &Frame| {
        (0..96 * 64)
            .filter(|&i| i % 96 < 47)
            .map(|i| f.samples.count[i] as f64)
            .sum::<f64>()
    };
    let (n1, n2) = (near(&first), near(&second));
    assert!(
        n2 > n1,
        "near the task: {n2} fresh samples with reuse, {n1} without"
    );
}

/// With `equal_falloff` the equal passes' share falls with eccentricity from the task
/// object as the model's sensitivity does (at the display's Nyquist frequency): the
/// ordinary object's far side, 25–32 pixels away, takes fewer samples than with one
/// share everywhere, and each pixel still reaches its own share of the level.
#[test]
fn equal_falloff_lowers_the_floor_away_from_the_task() {
    let r = Bands {
        sigma: [0.3, 0.002],
        ..bands(0.3)
    };
    let plain = FrameSettings {
        samples: 96 * 64 * 8,
        ..FrameSettings::default()
    };
    let falloff = FrameSettings {
        equal_falloff: true,
        ..plain
    };
    let importance = [3.0, 1.0];
    let a = render_frame(&r, &importance, &plain, None);
    let b = render_frame(&r, &importance, &falloff, None);
    assert_eq!(b.stats.samples, falloff.samples);
    let far: Vec<usize> = (0..96 * 64)
        .filter(|&i| (56..64).contains(&(i % 96)))
        .collect();
    let mean =
        |f: &Frame| far.iter().map(|&i| f.samples.count[i] as f64).sum::<f64>() / far.len() as f64;
    let (with, without) = (mean(&b), mean(&a));
    assert!(
        with < 0.7 * without,
        "far from the task: {with:.2} samples a pixel with the fall-off, {without:.2} without"
    );
    // The default fall-off (cortical magnification, c = 0.1, q = 0.72) at half the
    // pixels per degree, 32 pixels away: 1/(1 + c·e·ρ^q).
    let ppd = plain.viewing.ppd;
    let share = 1.0 / (1.0 + 0.1 * (32.0 / ppd) * (0.5 * ppd).powf(0.72));
    let floor = (falloff.equal_share * 8.0 * share) as f32 - 1.0;
    for &i in &far {
        assert!(
            b.samples.worth(i) >= floor,
            "pixel {i}: {} samples",
            b.samples.worth(i)
        );
    }
    let [a0, _] = per_object_spp(&a, &r);
    let [b0, _] = per_object_spp(&b, &r);
    assert!(
        b0 > a0,
        "the task object: {b0:.2} spp with the fall-off, {a0:.2} without"
    );
}
