//! Image-based reuse (SPEC §4) against scripted renderers: what may and may not be copied
//! from the previous frame.

use attend_framework::{FrameSettings, Primary, Quality, Renderer, Shaded, render_frame};

use crate::support;
use support::hash;

/// Two objects split at column `split`; constant depth and colour per object, uniform
/// noise; a fixed reported motion.
struct Scripted {
    split: u32,
    depth: [f32; 2],
    mean: [f32; 2],
    motion: Option<[f32; 2]>,
    /// Depth of each object as the previous camera saw it (None: not reported).
    previous_depth: Option<[f32; 2]>,
    frame: u64,
}

const W: u32 = 64;
const H: u32 = 48;

impl Renderer for Scripted {
    fn size(&self) -> [u32; 2] {
        [W, H]
    }
    fn primary(&self, x: u32, _y: u32) -> Primary {
        let o = (x >= self.split) as u32;
        Primary {
            object: o,
            depth: self.depth[o as usize],
            motion: self.motion,
            previous_depth: self.previous_depth.map(|d| d[o as usize]),
        }
    }
    fn shade(&self, x: u32, y: u32, k: u32, _q: Quality) -> Shaded {
        let o = (x >= self.split) as usize;
        let u = hash((self.frame << 50) ^ ((y as u64) << 32) ^ ((x as u64) << 16) ^ k as u64);
        Shaded {
            color: [self.mean[o] * (0.8 + 0.4 * u); 3],
            rays: 1,
        }
    }
}

fn settings() -> FrameSettings {
    FrameSettings {
        samples: (W * H * 4) as u64,
        ..FrameSettings::default()
    }
}

/// A previous frame rendered at 16 samples per pixel, four times the current budget: its
/// pixels' errors are about half the current frame's first-order estimates' (so the
/// 15 % test passes with near certainty, where at equal budgets the noise of both
/// estimates decides for about a fifth of the pixels), and its means agree with any
/// current sample within the 32 % colour tolerance (±20 % noise around means within
/// ±2.5 % of each other).
fn previous(renderer: &Scripted) -> attend_framework::Previous {
    let settings = FrameSettings {
        samples: (W * H * 16) as u64,
        ..FrameSettings::default()
    };
    render_frame(renderer, &[1.0, 1.0], &settings, None).into_previous()
}

fn still(frame: u64) -> Scripted {
    Scripted {
        split: 32,
        depth: [2.0, 2.0],
        mean: [0.5, 0.5],
        motion: Some([0.0, 0.0]),
        previous_depth: None,
        frame,
    }
}

#[test]
fn a_static_view_reuses_nearly_every_pixel() {
    let first = render_frame(&still(0), &[1.0, 1.0], &settings(), None);
    assert_eq!(first.stats.reused_share, 0.0);
    let second = render_frame(
        &still(1),
        &[1.0, 1.0],
        &settings(),
        Some(&previous(&still(0))),
    );
    // All but the two boundary columns are candidates.
    assert!(
        second.stats.reused_share > 0.9,
        "reused {}",
        second.stats.reused_share
    );
    // Reused estimates are free: the budget still buys as many fresh samples, and the
    // frame's estimates are worth more than those.
    assert_eq!(second.stats.samples, settings().samples);
    // (The first-order samples of reused pixels were replaced.)
    let shaded: u64 = second.samples.count.iter().map(|&c| c as u64).sum();
    assert!(shaded <= second.stats.samples);
    let worth: f64 = (0..(W * H) as usize)
        .map(|i| second.samples.worth(i) as f64)
        .sum();
    assert!(
        worth > 1.5 * shaded as f64,
        "worth {worth}, shaded {shaded}"
    );
}

#[test]
fn no_reuse_without_motion_on_the_first_frame_or_across_objects() {
    let first = render_frame(&still(0), &[1.0, 1.0], &settings(), None);
    let unknown = Scripted {
        motion: None,
        ..still(1)
    };
    let f = render_frame(
        &unknown,
        &[1.0, 1.0],
        &settings(),
        Some(&first.clone().into_previous()),
    );
    assert_eq!(f.stats.reused_share, 0.0, "unknown motion must not reuse");
    // Motion pointing 40 px to the right sends object-0 pixels (x < 24) onto object 1.
    let across = Scripted {
        motion: Some([40.0, 0.0]),
        ..still(1)
    };
    let f = render_frame(
        &across,
        &[1.0, 1.0],
        &settings(),
        Some(&first.clone().into_previous()),
    );
    assert_eq!(
        f.stats.reused_share, 0.0,
        "motion onto another object must not reuse"
    );
}

#[test]
fn no_reuse_across_a_depth_discontinuity() {
    let first = render_frame(&still(0), &[1.0, 1.0], &settings(), None);
    // Object 1 is now 10 % farther: beyond the 3 % tolerance; object 0 unchanged.
    let moved = Scripted {
        depth: [2.0, 2.2],
        ..still(1)
    };
    let f = render_frame(
        &moved,
        &[1.0, 1.0],
        &settings(),
        Some(&first.clone().into_previous()),
    );
    for (i, &r) in f.reused.iter().enumerate() {
        if i % W as usize >= 32 {
            assert!(!r, "pixel {i} on the moved object was reused");
        }
    }
    assert!(
        f.stats.reused_share > 0.3 && f.stats.reused_share < 0.55,
        "only the left half reuses: {}",
        f.stats.reused_share
    );
}

#[test]
fn a_dolly_reuses_through_the_previous_depth() {
    let first = previous(&still(0));
    // The camera moved 10 % closer: every depth shrank beyond the 3 % tolerance, but the
    // renderer reports where each point was before, at the depth the last frame stored.
    let closer = Scripted {
        depth: [1.8, 1.8],
        previous_depth: Some([2.0, 2.0]),
        ..still(1)
    };
    let f = render_frame(&closer, &[1.0, 1.0], &settings(), Some(&first));
    assert!(
        f.stats.reused_share > 0.9,
        "the same surfaces are reused: {}",
        f.stats.reused_share
    );
    // Without the previous depth the current one stands in, and nothing matches.
    let unreported = Scripted {
        previous_depth: None,
        ..closer
    };
    let f = render_frame(&unreported, &[1.0, 1.0], &settings(), Some(&first));
    assert_eq!(f.stats.reused_share, 0.0);
}

#[test]
fn no_reuse_of_a_moved_highlight() {
    let first = render_frame(&still(0), &[1.0, 1.0], &settings(), None);
    // Object 1 three times as bright (a highlight moved onto it): with ±20 % noise the
    // old and new samples differ by at least (1.2 − 0.6) / 1.2 = 50 % > 32 %.
    let lit = Scripted {
        mean: [0.5, 1.5],
        ..still(1)
    };
    let f = render_frame(
        &lit,
        &[1.0, 1.0],
        &settings(),
        Some(&first.clone().into_previous()),
    );
    assert!(
        f.stats.reused_share > 0.3 && f.stats.reused_share < 0.55,
        "only the left half reuses: {}",
        f.stats.reused_share
    );
    for (i, &r) in f.reused.iter().enumerate() {
        if i % W as usize >= 32 {
            assert!(!r, "pixel {i} under the moved highlight was reused");
            if f.samples.count[i] > 0 {
                let m = f.samples.sum[i][0] / f.samples.count[i] as f32;
                assert!(m >= 1.5 * 0.8 - 1e-6, "pixel {i}: stale colour {m}");
            }
        }
    }
}

/// A reused pixel's estimate is the previous frame's, with the degraded error IBR gave
/// it (its previous error over 1 − IBR_IMPROVEMENT), until refinement adds samples: with
/// the default estimator the old mean becomes a prior worth as many samples as that
/// error says; with the paper's, the pixel's one sample, which keeps the degraded error.
#[test]
fn reused_pixels_keep_their_degraded_error() {
    use attend_framework::Estimator;
    use attend_framework::ibr::IBR_IMPROVEMENT;
    use attend_perception::Accuracy;
    for estimator in [Estimator::Pilot, Estimator::Paper] {
        // Half a sample per pixel: most reused pixels are not refined.
        let s = FrameSettings {
            estimator,
            samples: (W * H / 2) as u64,
            ..settings()
        };
        let prev = render_frame(
            &still(0),
            &[1.0, 1.0],
            &FrameSettings {
                samples: (W * H * 16) as u64,
                ..s
            },
            None,
        )
        .into_previous();
        let f = render_frame(&still(1), &[1.0, 1.0], &s, Some(&prev));
        let alone = if estimator == Estimator::Pilot { 0 } else { 1 };
        let mut checked = 0;
        for i in 0..(W * H) as usize {
            if f.reused[i] && f.samples.count[i] == alone {
                let Accuracy::Estimated(before) = prev.accuracy[i] else {
                    panic!("pixel {i} was reused without an estimate");
                };
                let degraded = before / (1.0 - IBR_IMPROVEMENT);
                let Accuracy::Estimated(now) = f.accuracy[i] else {
                    panic!("pixel {i}: {:?}", f.accuracy[i]);
                };
                assert!(
                    (now / degraded - 1.0).abs() < 1e-5,
                    "{estimator:?}, pixel {i}: {now} vs {degraded}"
                );
                assert!(
                    same(f.samples.mean(i), prev.samples.mean(i)),
                    "{estimator:?}, pixel {i}"
                );
                checked += 1;
            }
        }
        assert!(
            checked > 100,
            "{estimator:?}: only {checked} pixels kept their reused estimate alone"
        );
    }
}

/// IBR replaces a pixel's estimate (paper §4, ranimove's `refine_first`) rather than
/// adding the old colour to it: a first-order pixel that takes the previous frame's
/// estimate holds none of its own first-order samples.
#[test]
fn reuse_replaces_the_pixels_estimate() {
    use attend_framework::{Estimator, FirstOrderDensity};
    for estimator in [Estimator::Pilot, Estimator::Paper] {
        // A budget of the first-order pass alone (two samples per first-order pixel for
        // the default estimator, one for the paper's): nothing is refined after reuse.
        let first_order = (W * H / 8) as u64;
        let s = FrameSettings {
            estimator,
            samples: if estimator == Estimator::Pilot {
                2 * first_order
            } else {
                first_order
            },
            ..settings()
        };
        let prev = previous(&still(0));
        let f = render_frame(&still(1), &[1.0, 1.0], &s, Some(&prev));
        let mut checked = 0;
        for i in 0..(W * H) as usize {
            let (x, y) = (i % W as usize, i / W as usize);
            if f.reused[i] && FirstOrderDensity::OneInEight.contains(x, y) {
                assert!(
                    same(f.samples.mean(i), prev.samples.mean(i)),
                    "{estimator:?}, pixel {i}"
                );
                checked += 1;
            }
        }
        assert!(
            checked > 50,
            "{estimator:?}: {checked} first-order pixels reused"
        );
    }
}

/// Equal colours up to the rounding of a weighted mean.
fn same(a: [f32; 3], b: [f32; 3]) -> bool {
    a.iter()
        .zip(b)
        .all(|(&a, b)| (a - b).abs() <= 1e-6 * b.abs().max(1e-6))
}
