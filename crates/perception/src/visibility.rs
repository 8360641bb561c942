//! How conspicuous a pixel's error is, as a function of that error alone: the EC map of
//! SPEC §5 with everything that does not depend on the samples worked out once a frame.
//!
//! The EC map evaluates each quadtree node of a cell with the relative error of the
//! node's mean. If the noise of a pixel's estimate is x (its standard error over the
//! adaptation luminance), a node of N pixels with the same noise has error x/√N, seen
//! with sensitivity `K = CSF(ρ, v_R)·F(ρ, e)/(ND·√N)`: frequency ρ, retinal velocity
//! v_R, eccentricity fall-off F and noticeable difference ND are the node's and fixed
//! within a frame. The pixel's error is weighted by the pixel's own saliency S (its
//! importance dilated by the paper's 4-neighbour check): the paper weights a node by
//! the largest saliency in it, which spreads a task object's weight over every pixel of
//! each cell it touches (measured on the demo: blocky 2° halos took two thirds of the
//! samples meant for the teapots). A pixel's EC is then the largest over its nodes,
//! `S·max(x·K − 1, 0)` with K the largest over them: two numbers a pixel, fixed for the
//! frame. Refinement re-evaluates only the pixels it sampled, whose x changed — and a
//! pixel's EC never depends on its neighbours' samples, which is what keeps adaptive
//! refinement from biasing the image (see the framework's noise model).
//!
//! ```
//! use attend_perception::{EcParams, Viewing, visibility::{Visibility, VisibilityInputs}};
//!
//! let (w, h) = (64, 48);
//! let inputs = VisibilityInputs {
//!     width: w,
//!     height: h,
//!     motion: &vec![[0.0; 2]; w * h],
//!     importance: &vec![1.0; w * h],
//!     eccentricity: None,
//!     pursuit: None,
//! };
//! let v = Visibility::new(&inputs, Viewing::paper(640), &EcParams::default()).unwrap();
//! // 30 % noise is visible, 1 % is not; more noise is more conspicuous.
//! assert!(v.ec(0, 0.30) > v.ec(0, 0.15));
//! assert_eq!(v.ec(0, 0.01), 0.0);
//! assert!(v.threshold(0) > 0.01 && v.threshold(0) < 0.30);
//! ```

use rayon::prelude::*;

use crate::ec::{EcParams, MIN_RETINAL_VELOCITY, PerceptionError, saliency};
use crate::viewing::Viewing;

/// What the per-pixel curves are made from: the frame's maps.
#[derive(Clone, Copy, Debug)]
pub struct VisibilityInputs<'a> {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Image motion in pixels per frame (zero where unknown).
    pub motion: &'a [[f32; 2]],
    /// Task importance S(x) per pixel (the task map; 1 everywhere for a task-blind map).
    pub importance: &'a [f32],
    /// Eccentricity in degrees per pixel (see [`crate::eccentricity::eccentricity_deg`]);
    /// `None`: every pixel seen foveally.
    pub eccentricity: Option<&'a [f32]>,
    /// Per pixel, the image motion (pixels per frame) of what the eye follows from there
    /// — the nearest task object's, with [`crate::tracking::Pursuit::TaskObject`];
    /// `None`: the paper's saliency-driven pursuit.
    pub pursuit: Option<&'a [[f32; 2]]>,
}

/// Per pixel, EC as a function of the relative noise x of its estimate (module docs).
#[derive(Clone, Debug, Default)]
pub struct Visibility {
    width: usize,
    height: usize,
    /// Per pixel, the sensitivity of its most sensitive node (0: never seen).
    sensitivity: Vec<f32>,
    /// Saliency per pixel (importance dilated by the 4-neighbour check; 0 where the
    /// importance is 0).
    pub saliency: Vec<f32>,
    ec_floor: f32,
}

struct Ctx<'a> {
    inputs: &'a VisibilityInputs<'a>,
    sal: &'a [f32],
    /// Per pixel, its image motion less the eye's (pixels per frame), where the eye
    /// follows a task object.
    relative: Option<Vec<[f32; 2]>>,
    params: &'a EcParams,
    ppd: f64,
    s_max: f64,
}

impl Visibility {
    /// The curves of a frame.
    pub fn new(
        inputs: &VisibilityInputs,
        viewing: Viewing,
        params: &EcParams,
    ) -> Result<Self, PerceptionError> {
        params.check(&viewing)?;
        let (w, h) = (inputs.width, inputs.height);
        let n = w * h;
        for (name, len) in [
            ("motion", inputs.motion.len()),
            ("importance", inputs.importance.len()),
            ("eccentricity", inputs.eccentricity.map_or(n, <[f32]>::len)),
            ("pursuit", inputs.pursuit.map_or(n, <[[f32; 2]]>::len)),
        ] {
            if len != n {
                return Err(PerceptionError::BufferSize {
                    name,
                    len,
                    expected: n,
                });
            }
        }
        let ppd = viewing.ppd;
        let cell = ((params.cell_deg * ppd).round() as usize).max(1);
        let half_cell = ((params.cell_deg * 0.5 * ppd).round() as usize).max(1);
        let sal = saliency(inputs.importance, w, h, half_cell, params.saliency);
        let highest = inputs.importance.iter().copied().fold(0.0f32, f32::max) as f64;
        let px_per_deg_s = ppd / params.fps;
        let relative = inputs.pursuit.map(|target| {
            inputs
                .motion
                .par_iter()
                .zip(target)
                .map(|(m, &t)| {
                    let eye = params.tracking.eye_motion(t, px_per_deg_s);
                    [(m[0] as f64 - eye[0]) as f32, (m[1] as f64 - eye[1]) as f32]
                })
                .collect()
        });
        let ctx = Ctx {
            inputs,
            sal: &sal,
            relative,
            params,
            ppd,
            s_max: params.tracking.s_max(highest),
        };
        let mut sensitivity = vec![0.0f32; n];
        if w > 0 && h > 0 {
            sensitivity
                .par_chunks_mut(cell * w)
                .enumerate()
                .for_each(|(b, rows)| {
                    let y0 = b * cell;
                    for x0 in (0..w).step_by(cell) {
                        let node = Node {
                            x0,
                            y0,
                            w: cell.min(w - x0),
                            h: cell.min(h - y0),
                        };
                        ctx.build(node, y0, rows);
                    }
                });
        }
        Ok(Self {
            width: w,
            height: h,
            sensitivity,
            saliency: sal,
            ec_floor: params.ec_floor as f32,
        })
    }

    /// Image width.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Error conspicuity of pixel `i` when its estimate has relative noise `x` (SPEC §5;
    /// values below the EC floor count as 0).
    pub fn ec(&self, i: usize, x: f32) -> f32 {
        let e = self.saliency[i] * (x * self.sensitivity[i] - 1.0).max(0.0);
        if e < self.ec_floor { 0.0 } else { e }
    }

    /// How close pixel `i`'s error is to being seen, weighted by saliency: S·x·K (above
    /// S where the error is conspicuous). Ranks pixels whose EC is 0.
    pub fn visibility(&self, i: usize, x: f32) -> f32 {
        self.saliency[i] * x * self.sensitivity[i]
    }

    /// The largest relative noise of pixel `i` that no viewer would see (∞ where none
    /// ever would: importance 0, beyond the frequency cut-off, masked by blur).
    pub fn threshold(&self, i: usize) -> f32 {
        if self.saliency[i] > 0.0 && self.sensitivity[i] > 0.0 {
            1.0 / self.sensitivity[i]
        } else {
            f32::INFINITY
        }
    }
}

/// A quadtree node: a rectangle of pixels.
#[derive(Clone, Copy, Debug)]
struct Node {
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
}

impl Node {
    /// The children of the paper's quadtree: each side split into ⌈n/2⌉ and ⌊n/2⌋, a side
    /// of 1 left whole.
    fn children(self) -> impl Iterator<Item = Node> {
        let halves = |s: usize, n: usize| -> [(usize, usize); 2] {
            if n > 1 {
                [(s, n.div_ceil(2)), (s + n.div_ceil(2), n / 2)]
            } else {
                [(s, n), (s, 0)]
            }
        };
        let (xs, ys) = (halves(self.x0, self.w), halves(self.y0, self.h));
        ys.into_iter()
            .flat_map(move |(y0, h)| xs.into_iter().map(move |(x0, w)| Node { x0, y0, w, h }))
            .filter(|c| c.w > 0 && c.h > 0)
    }
}

impl Ctx<'_> {
    /// This node's sensitivity K to the relative noise of one of its pixels, if its
    /// error can be seen at all.
    fn sensitivity(&self, node: Node) -> Option<f32> {
        let p = self.params;
        let (nw, nh) = (node.w as f64, node.h as f64);
        let rad2 = (nw * nw + nh * nh) / 8.0;
        let rho = self.ppd / rad2.sqrt();
        let (w, inputs) = (self.inputs.width, self.inputs);
        // Per frame, one degree per second of motion is this many pixels.
        let px_per_deg_s = self.ppd / p.fps;
        let (mut m, mut rel, mut sal, mut ecc) = ([0.0f64; 2], [0.0f64; 2], 0.0f32, f32::INFINITY);
        for y in node.y0..node.y0 + node.h {
            for i in y * w + node.x0..y * w + node.x0 + node.w {
                let mi = inputs.motion[i];
                m[0] += mi[0] as f64;
                m[1] += mi[1] as f64;
                if let Some(r) = &self.relative {
                    rel[0] += r[i][0] as f64;
                    rel[1] += r[i][1] as f64;
                }
                sal = sal.max(self.sal[i]);
                ecc = ecc.min(inputs.eccentricity.map_or(0.0, |e| e[i]));
            }
        }
        if sal <= 0.0 {
            return None;
        }
        let pixels = nw * nh;
        let speed = (m[0] / pixels).hypot(m[1] / pixels);
        let streak = p.shutter * speed;
        if p.shutter > 0.0 && streak * streak >= 4.0 * rad2 {
            return None;
        }
        let v_r = match self.relative {
            Some(_) => p
                .tracking
                .relative_velocity((rel[0] / pixels).hypot(rel[1] / pixels) / px_per_deg_s),
            None => p
                .tracking
                .retinal_velocity(speed / px_per_deg_s, sal as f64, self.s_max),
        }
        .max(MIN_RETINAL_VELOCITY);
        let csf = p.csf.sensitivity(rho, v_r) * p.eccentricity.factor(rho, ecc as f64);
        let k = csf / (p.nd * pixels.sqrt());
        (k > 0.0 && k.is_finite()).then_some(k as f32)
    }

    /// Walks `node`'s subtree, raising each pixel's sensitivity in `rows` (the band of
    /// rows from `y0`) to its nodes'; a node beyond the frequency cut-off ends the walk
    /// (its children lie further beyond).
    fn build(&self, node: Node, y0: usize, rows: &mut [f32]) {
        let (nw, nh) = (node.w as f64, node.h as f64);
        let rho = self.ppd / ((nw * nw + nh * nh) / 8.0).sqrt();
        if rho > self.params.max_cpd {
            return;
        }
        if let Some(k) = self.sensitivity(node) {
            let w = self.inputs.width;
            for y in node.y0..node.y0 + node.h {
                for s in &mut rows[(y - y0) * w + node.x0..(y - y0) * w + node.x0 + node.w] {
                    *s = s.max(k);
                }
            }
        }
        if node.w > 1 || node.h > 1 {
            for c in node.children() {
                self.build(c, y0, rows);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::csf::Csf;
    use crate::eccentricity::Eccentricity;

    fn inputs<'a>(
        w: usize,
        h: usize,
        motion: &'a [[f32; 2]],
        importance: &'a [f32],
    ) -> VisibilityInputs<'a> {
        VisibilityInputs {
            width: w,
            height: h,
            motion,
            importance,
            eccentricity: None,
            pursuit: None,
        }
    }

    /// A 2×2 image at 10 ppd with a 0.2° cell is one node of 2×2 pixels above four
    /// single pixels: ρ = ppd/√((4+4)/8) = 10 cpd for the node, 20 cpd for the pixels.
    /// With importance 1 (S_max = 1/0.82 floors it), a still image (v_I = 0, v_R = 0.15)
    /// and ND = 2: K = CSF(ρ, 0.15)/(2·√N), so EC(x) = max(CSF(10)/4·x, CSF(20)/2·x) − 1.
    #[test]
    fn a_pixel_shows_its_most_conspicuous_node() {
        let (motion, importance) = (vec![[0.0; 2]; 4], vec![1.0; 4]);
        let params = EcParams {
            cell_deg: 0.2,
            ..EcParams::default()
        };
        let v = Visibility::new(
            &inputs(2, 2, &motion, &importance),
            Viewing::from_ppd(10.0),
            &params,
        )
        .unwrap();
        let csf = Csf::default();
        let k = (csf.sensitivity(10.0, 0.15) / 4.0).max(csf.sensitivity(20.0, 0.15) / 2.0);
        for x in [0.05f32, 0.2, 1.0] {
            let expected = (k * x as f64 - 1.0).max(0.0);
            let expected = if expected < params.ec_floor {
                0.0
            } else {
                expected
            };
            assert!(
                (v.ec(3, x) as f64 - expected).abs() < 1e-4 * expected.max(1.0),
                "x = {x}"
            );
        }
        assert!((v.threshold(0) as f64 - 1.0 / k).abs() < 1e-6);
    }

    /// Importance scales EC, importance 0 removes the pixel, and eccentricity lowers
    /// sensitivity: pixels far from the task object need more noise to show.
    #[test]
    fn importance_and_eccentricity_shape_the_curves() {
        let (w, h) = (60usize, 20usize);
        let motion = vec![[0.0; 2]; w * h];
        let mut importance = vec![1.0f32; w * h];
        for y in 8..12 {
            for x in 2..6 {
                importance[y * w + x] = 3.0;
            }
        }
        importance[10 * w + 59] = 0.0;
        let ecc = crate::eccentricity::eccentricity_deg(&importance, w, h, 10.0).unwrap();
        let mut i = inputs(w, h, &motion, &importance);
        let flat = Visibility::new(&i, Viewing::from_ppd(10.0), &EcParams::default()).unwrap();
        i.eccentricity = Some(&ecc);
        let params = EcParams {
            eccentricity: Eccentricity::geisler_perry(),
            ..EcParams::default()
        };
        let foveated = Visibility::new(&i, Viewing::from_ppd(10.0), &params).unwrap();
        let (task, near, far) = (10 * w + 3, 10 * w + 30, 10 * w + 57);
        assert!(flat.ec(task, 0.5) > 2.0 * flat.ec(far, 0.5));
        assert_eq!(flat.ec(10 * w + 59, 10.0), 0.0);
        assert_eq!(flat.threshold(10 * w + 59), f32::INFINITY);
        assert_eq!(foveated.threshold(task), flat.threshold(task));
        assert!(foveated.threshold(near) > flat.threshold(near));
        assert!(foveated.threshold(far) > foveated.threshold(near));
    }

    /// Fast motion masked by the motion blur it causes shows no error.
    #[test]
    fn blur_masks_the_streak() {
        let (w, h) = (32usize, 32usize);
        let motion = vec![[40.0, 0.0]; w * h];
        let importance = vec![1.0; w * h];
        let params = EcParams {
            shutter: 1.0,
            ..EcParams::default()
        };
        let v = Visibility::new(
            &inputs(w, h, &motion, &importance),
            Viewing::from_ppd(10.0),
            &params,
        )
        .unwrap();
        assert_eq!(v.ec(100, 5.0), 0.0);
    }

    #[test]
    fn empty_and_mismatched_inputs() {
        let v = Visibility::new(
            &inputs(0, 0, &[], &[]),
            Viewing::from_ppd(10.0),
            &EcParams::default(),
        )
        .unwrap();
        assert_eq!(v.width(), 0);
        let err = Visibility::new(
            &inputs(2, 2, &[[0.0; 2]; 3], &[1.0; 4]),
            Viewing::from_ppd(10.0),
            &EcParams::default(),
        );
        assert!(matches!(
            err,
            Err(PerceptionError::BufferSize { name: "motion", .. })
        ));
    }
}
