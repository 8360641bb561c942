//! The synthetic frames both EC-map benchmarks measure.

use attend_perception::{Accuracy, FrameData};

/// A synthetic frame after a first-order pass: 1 sample in 8 pixels, the rest estimated
/// from neighbours; a task object (importance 3) moving over a still background.
pub type Frame = FrameData;

pub fn frame(w: usize, h: usize) -> Frame {
    frame_with(w, h, false)
}

/// The same scene later in a frame: every pixel refined to 4 samples.
pub fn refined(w: usize, h: usize) -> Frame {
    frame_with(w, h, true)
}

fn frame_with(w: usize, h: usize, all_sampled: bool) -> Frame {
    let mut f = FrameData::new(w, h);
    f.accuracy.fill(Accuracy::Estimated(0.2));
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

/// The benchmarked configurations: size and label.
pub const CASES: [(usize, usize, &str); 3] = [
    (640, 480, "first-order"),
    (1920, 1080, "first-order"),
    (640, 480, "refined"),
];

/// The frame of a configuration.
pub fn case_frame(w: usize, h: usize, label: &str) -> Frame {
    if label == "refined" {
        refined(w, h)
    } else {
        frame(w, h)
    }
}
