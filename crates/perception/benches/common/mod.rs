//! The synthetic frames both EC-map benchmarks measure.

use attend_perception::{Accuracy, FrameBuffers};

/// A synthetic frame after a first-order pass: 1 sample in 8 pixels, the rest estimated
/// from neighbours; a task object (importance 3) moving over a still background.
pub struct Frame {
    pub w: usize,
    pub h: usize,
    pub sum: Vec<[f32; 3]>,
    pub sum_sq: Vec<[f32; 3]>,
    pub count: Vec<u32>,
    pub accuracy: Vec<Accuracy>,
    pub motion: Vec<[f32; 2]>,
    pub importance: Vec<f32>,
}

pub fn frame(w: usize, h: usize) -> Frame {
    frame_with(w, h, false)
}

/// The same scene later in a frame: every pixel refined to 4 samples.
pub fn refined(w: usize, h: usize) -> Frame {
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

impl Frame {
    /// The frame as the EC map's input.
    pub fn buffers(&self) -> FrameBuffers<'_> {
        FrameBuffers {
            width: self.w,
            height: self.h,
            sum: &self.sum,
            sum_sq: &self.sum_sq,
            count: &self.count,
            accuracy: &self.accuracy,
            motion: &self.motion,
            importance: &self.importance,
        }
    }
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
