//! Importance from outside the task file, and bottom-up saliency, against a renderer
//! whose pixels all look alike but for what the test marks.

use attend_framework::{
    Attention, Combine, FrameSettings, Maps, Mode, Primary, Quality, Renderer, Shaded,
    render_frame, render_frame_with_progress,
};

use crate::support::hash;

const W: u32 = 96;
const H: u32 = 64;

/// One object (id 0) over the whole frame, mean grey 0.5 with uniform noise; within
/// `patch` (x0, y0, side) it is brighter, so that it stands out to bottom-up saliency.
struct Field {
    patch: Option<(u32, u32, u32)>,
}

impl Field {
    fn in_patch(&self, x: u32, y: u32) -> bool {
        self.patch
            .is_some_and(|(x0, y0, s)| (x0..x0 + s).contains(&x) && (y0..y0 + s).contains(&y))
    }
}

impl Renderer for Field {
    fn size(&self) -> [u32; 2] {
        [W, H]
    }
    fn primary(&self, _x: u32, _y: u32) -> Primary {
        Primary {
            object: 0,
            depth: 1.0,
            motion: Some([0.0, 0.0]),
            previous_depth: Some(1.0),
        }
    }
    fn shade(&self, x: u32, y: u32, k: u32, _q: Quality) -> Shaded {
        let u = hash(((y as u64) << 40) ^ ((x as u64) << 20) ^ k as u64);
        let mean = if self.in_patch(x, y) { 2.0 } else { 0.5 };
        Shaded {
            color: [mean + (2.0 * u - 1.0) * 0.3; 3],
            rays: 1,
        }
    }
}

fn mean_spp_where(frame: &attend_framework::Frame, inside: impl Fn(u32, u32) -> bool) -> f64 {
    let (mut sum, mut n) = (0.0, 0.0);
    for (i, &c) in frame.samples.count.iter().enumerate() {
        let (x, y) = (i as u32 % W, i as u32 / W);
        if inside(x, y) {
            sum += c as f64;
            n += 1.0;
        }
    }
    sum / n
}

fn settings() -> FrameSettings {
    FrameSettings {
        samples: (W * H * 6) as u64,
        ..FrameSettings::default()
    }
}

/// A gaze-like map that marks the left third draws the samples there, whether it
/// replaces the task map or multiplies it; the budget is kept exactly.
#[test]
fn outside_importance_moves_the_samples_to_what_it_marks() {
    let r = Field { patch: None };
    let left = |x: u32, _y: u32| x < W / 3;
    let marks = |m: &Maps| -> Vec<f32> {
        (0..m.width * m.height)
            .map(|i| {
                if left((i % m.width) as u32, 0) {
                    4.0
                } else {
                    0.25
                }
            })
            .collect()
    };
    let plain = render_frame(&r, &[1.0], &settings(), None);
    for combine in [Combine::Replace, Combine::Multiply] {
        let attention = Attention {
            pixels: Some(&marks),
            combine,
            ..Attention::objects(&[1.0])
        };
        let f = render_frame_with_progress(&r, &attention, &settings(), None, &|_| {});
        assert_eq!(f.stats.samples, plain.stats.samples);
        assert_eq!(f.maps.task[0], 4.0);
        assert_eq!(f.maps.task[(W - 1) as usize], 0.25);
        let (on, off) = (
            mean_spp_where(&f, left),
            mean_spp_where(&f, |x, y| !left(x, y)),
        );
        assert!(
            on > 1.5 * off,
            "{combine:?}: {on:.2} spp marked, {off:.2} not"
        );
        assert!(
            (mean_spp_where(&plain, left) - mean_spp_where(&plain, |x, y| !left(x, y))).abs() < 0.5,
            "without the map the samples spread evenly"
        );
    }
    // Task-blind modes ignore it.
    let attention = Attention {
        pixels: Some(&marks),
        combine: Combine::Replace,
        ..Attention::objects(&[1.0])
    };
    let uniform = FrameSettings {
        mode: Mode::Uniform,
        ..settings()
    };
    let f = render_frame_with_progress(&r, &attention, &uniform, None, &|_| {});
    assert!(f.maps.task.iter().all(|&t| t == 1.0));
}

/// With `saliency_weight` the odd patch of the first-order image raises the task map
/// there, and draws samples; at weight 0 the map is the entity ranking's.
#[test]
fn bottom_up_saliency_raises_the_task_map_where_the_image_stands_out() {
    let patch = (60, 20, 12);
    let r = Field { patch: Some(patch) };
    let inside = |x: u32, y: u32| r.in_patch(x, y);
    let off = render_frame(&r, &[3.0], &settings(), None);
    assert!(off.maps.task.iter().all(|&t| t == 3.0));
    let salient = FrameSettings {
        saliency_weight: 0.7,
        ..settings()
    };
    let on = render_frame(&r, &[3.0], &salient, None);
    let task_at = |f: &attend_framework::Frame, inside: &dyn Fn(u32, u32) -> bool| {
        let (mut s, mut n) = (0.0, 0.0);
        for (i, &t) in f.maps.task.iter().enumerate() {
            if inside(i as u32 % W, i as u32 / W) {
                s += t as f64;
                n += 1.0;
            }
        }
        s / n
    };
    let (patch_task, rest_task) = (task_at(&on, &inside), task_at(&on, &|x, y| !inside(x, y)));
    assert!(
        patch_task > 2.0 * rest_task,
        "task map {patch_task:.2} on the patch, {rest_task:.2} elsewhere"
    );
    assert!(
        on.maps
            .task
            .iter()
            .all(|&t| (0.0..=3.0 + 1e-5).contains(&t))
    );
    let (with, without) = (mean_spp_where(&on, inside), mean_spp_where(&off, inside));
    assert!(
        with > 1.2 * without,
        "{with:.2} spp on the patch, {without:.2} without saliency"
    );
}

/// Where the viewer is known to look, the error is judged at the fovea: samples gather
/// around the fixation (eccentricity measured from it), where without one — and with no
/// task object in view — nothing tells the model where the viewer looks.
#[test]
fn known_fixations_move_the_fovea() {
    let r = Field { patch: None };
    let near = |x: u32, y: u32| (x as f32 - 12.0).hypot(y as f32 - 32.0) < 10.0;
    let far = |x: u32, _y: u32| x > W - 24;
    let blind = render_frame(&r, &[1.0], &settings(), None);
    let looked = [[12.0f32, 32.0]];
    let attention = Attention {
        fixations: Some(&looked),
        ..Attention::objects(&[1.0])
    };
    let f = render_frame_with_progress(&r, &attention, &settings(), None, &|_| {});
    assert_eq!(f.stats.samples, blind.stats.samples);
    let (at, away) = (mean_spp_where(&f, near), mean_spp_where(&f, far));
    assert!(
        at > 1.5 * away,
        "{at:.2} spp at the fixation, {away:.2} far from it"
    );
    let (b_at, b_away) = (mean_spp_where(&blind, near), mean_spp_where(&blind, far));
    assert!(
        (b_at - b_away).abs() < 0.25 * b_away,
        "{b_at:.2} / {b_away:.2} without it"
    );
    // A fixation outside the frame is ignored.
    let outside = [[-5.0f32, 500.0]];
    let g = render_frame_with_progress(
        &r,
        &Attention {
            fixations: Some(&outside),
            ..Attention::objects(&[1.0])
        },
        &settings(),
        None,
        &|_| {},
    );
    assert_eq!(g.samples.count, blind.samples.count);
}
